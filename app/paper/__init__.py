"""The paper's protocol, defined once: the path and its timing, min-jerk, the metrics."""
