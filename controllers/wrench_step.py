"""The wrench pipeline's per-step force (:class:`~.wrench.WrenchPipeline`, the module
docstring of :mod:`.wrench` derives it): a plain function over arrays, so the Python path runs
it as it is and :mod:`.wrench_kernel` compiles it.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["force_step"]


def force_step(
    f_site: np.ndarray,
    R_world_site: np.ndarray,
    f0: np.ndarray,
    f_filt: np.ndarray,
    a: float,
    weight_n: float,
    deadband_n: float,
    out: np.ndarray,
) -> None:
    r"""One force sample of the pipeline: :math:`\tilde F = -(R f + m_h g - F_0)`, the low-pass
    ``f_filt += a (F~ - f_filt)`` (in place) and the norm dead-band into ``out``.

    Args:
        f_site: Raw sensor force in the site frame [N], Shape (3,).
        R_world_site: The site's rotation, row-major, Shape (9,).
        f0: The tared world-frame bias [N], Shape (3,).
        f_filt: The filter's state [N], Shape (3,).
        a: The filter coefficient [-] (:func:`.wrench.lowpass_coefficient`).
        weight_n: The hand's weight m_h g0 [N].
        deadband_n: The dead-band [N].
        out: Written: F_H [N], Shape (3,).
    """
    R = R_world_site
    fx, fy, fz = f_site[0], f_site[1], f_site[2]
    x0 = f0[0] - (R[0] * fx + R[1] * fy + R[2] * fz)
    x1 = f0[1] - (R[3] * fx + R[4] * fy + R[5] * fz)
    x2 = f0[2] - ((R[6] * fx + R[7] * fy + R[8] * fz) - weight_n)
    y0 = f_filt[0] + (x0 - f_filt[0]) * a
    y1 = f_filt[1] + (x1 - f_filt[1]) * a
    y2 = f_filt[2] + (x2 - f_filt[2]) * a
    f_filt[0], f_filt[1], f_filt[2] = y0, y1, y2
    norm = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    if norm <= deadband_n:
        out[0], out[1], out[2] = 0.0, 0.0, 0.0
    else:
        g = (norm - deadband_n) / norm
        out[0], out[1], out[2] = y0 * g, y1 * g, y2 * g
