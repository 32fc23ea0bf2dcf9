"""SO(3) helpers of the whole-body task: plain functions over floats and arrays, so the
Python path runs them as they are and the compiled kernel (:mod:`.whole_body_kernel`) compiles
the same ones."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["inverse_right_jacobian_into"]


def inverse_right_jacobian_into(x: float, y: float, z: float, out: np.ndarray) -> None:
    r""":math:`J_r^{-1}(\varphi)` of the rotation vector :math:`\varphi = (x, y, z)` [rad],
    :math:`\|\varphi\| \le \pi`, into ``out`` (Shape (3, 3)): :math:`I + S/2 + c S^2`,
    :math:`S = [\varphi]_\times`."""
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-8:
        c = 1.0 / 12.0 + theta2 / 720.0
    else:
        theta = math.sqrt(theta2)
        # (1 + cos θ) / (2 θ sin θ) = 1 / (2 θ tan(θ/2)), finite up to θ = π.
        c = 1.0 / theta2 - 1.0 / (2.0 * theta * math.tan(0.5 * theta))
    # S² = phi phiᵀ - θ² I.
    out[0, 0] = 1.0 + c * (x * x - theta2)
    out[1, 1] = 1.0 + c * (y * y - theta2)
    out[2, 2] = 1.0 + c * (z * z - theta2)
    out[0, 1] = -0.5 * z + c * x * y
    out[1, 0] = 0.5 * z + c * x * y
    out[0, 2] = 0.5 * y + c * x * z
    out[2, 0] = -0.5 * y + c * x * z
    out[1, 2] = -0.5 * x + c * y * z
    out[2, 1] = 0.5 * x + c * y * z
