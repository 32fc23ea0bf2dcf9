"""The paper's protocol, defined once: the path of Fig. 3 with its movements and min-jerk timing
(path.py), and the metrics of sec. V, D_AM (eq. 7) included (metrics.py)."""
