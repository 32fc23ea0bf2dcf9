r"""Reference generator (paper eqs. 4–6): adaptive index alpha, reference velocity and pose.

.. math::

    \alpha &= \mathrm{clip}_{[0,1]}\left(1 - \frac{\|\int_{t_c - W_l}^{t_c} v_{adm}\,dt\|}
                                           {\|\int_{t_c - W_l}^{t_c} v_h\,dt\| + \epsilon}\right)
        \qquad &(4) \\
    v_d &= v_{adm} + \alpha\, v_h &(5) \\
    x_d &= \int_0^{t_c} \dot x_d\,dt, \quad \dot x_d = [v_d^T, 0^T]^T &(6)

**Rest rule (a deliberate deviation from the bare formula):** alpha = 0 while
:math:`\|\int_{W_l} v_h\,dt\|` is below ``rest_threshold_m`` (default 5 mm). Eq. 4 alone has a
neutral fixed point (a robot that follows the human returns any alpha fed in) and gives alpha ≈ 1
at rest, so it reads a rigid rod as deformable; with the rule each motion starts from pure
admittance. Its cost is a dead time of ``r / |v_h|`` at motion onset; ``rest_ramp_m`` smooths the
release, ``rest_threshold_m = 0`` gives the paper's bare formula. The window integrals are exact
for samples held over their ``dt`` (zero-order hold), over the last W_l seconds of time, in O(1)
per step (:class:`SlidingWindowIntegral`). Derivation and measurements: ``docs/control.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .window import SlidingWindowIntegral, window_integral

__all__ = [
    "ReferenceGenerator",
    "ReferenceParams",
    "SlidingWindowIntegral",
    "adaptive_index",
    "blend_alpha",
    "displacement",
    "integrate_position",
    "quat_wxyz_to_matrix",
]


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def quat_wxyz_to_matrix(quat_wxyz: npt.ArrayLike) -> np.ndarray:
    """Rotation matrix of a unit quaternion (normalised first).

    Args:
        quat_wxyz: Quaternion (w, x, y, z), Shape (4,), non-zero.

    Returns:
        R, Shape (3, 3).
    """
    q = np.asarray(quat_wxyz, dtype=float)
    n = float(np.linalg.norm(q)) if q.shape == (4,) else 0.0
    if not (math.isfinite(n) and n > 0.0):
        raise ValueError(f"quat_wxyz must be 4 finite values, not all zero, got {quat_wxyz!r}")
    w, x, y, z = (q / n).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def displacement(v: np.ndarray) -> float:
    """Euclidean norm of a window integral, Shape (3,) [m]."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def integrate_position(p_d: np.ndarray, v_d: Sequence[float] | np.ndarray, dt: float) -> None:
    """Eq. 6's translation, explicit Euler: ``p_d += v_d dt`` [m], Shape (3,), in place."""
    p_d[0] += v_d[0] * dt
    p_d[1] += v_d[1] * dt
    p_d[2] += v_d[2] * dt


def adaptive_index(
    disp_adm_m: float,
    disp_h_m: float,
    eps_m: float,
    rest_threshold_m: float = 0.0,
    rest_ramp_m: float = 0.0,
) -> float:
    r"""Adaptive index alpha from the two window displacements (eq. 4 plus the rest rule).

    .. math::

        \alpha = \begin{cases}
            0 & d_h < r \\
            \mathrm{clip}_{[0,1]}\!\left(1 - \dfrac{d_{adm}}{d_h + \epsilon}\right)
                \cdot \min\!\left(1, \dfrac{d_h - r}{\rho}\right) & \text{otherwise}
        \end{cases}

    with :math:`d = \|\int_{W_l} v\,dt\|`, :math:`r` the rest threshold and :math:`\rho` the
    ramp (the factor is 1 when :math:`\rho = 0`).

    Args:
        disp_adm_m: :math:`\|\int v_{adm} dt\|` over the window [m], >= 0.
        disp_h_m: :math:`\|\int v_h dt\|` over the window [m], >= 0.
        eps_m: :math:`\epsilon` [m], > 0.
        rest_threshold_m: Rest threshold r [m], >= 0 (0: bare formula).
        rest_ramp_m: Ramp ρ above the threshold [m], >= 0 (0: hard switch).

    Returns:
        alpha in [0, 1].
    """
    if disp_h_m < rest_threshold_m:
        return 0.0
    alpha = 1.0 - disp_adm_m / (disp_h_m + eps_m)
    if alpha <= 0.0:
        return 0.0
    if alpha > 1.0:  # only reachable with inconsistent (negative) inputs
        alpha = 1.0
    if rest_ramp_m > 0.0:
        ramp = (disp_h_m - rest_threshold_m) / rest_ramp_m
        if ramp < 1.0:
            alpha *= ramp
    return alpha


@dataclass(frozen=True)
class ReferenceParams:
    """Parameters of the reference generator.

    Attributes:
        window_s: Sliding window length W_l [s], in (0, 10]. Paper: 0.25 s.
        eps_m: Regulariser epsilon of eq. 4 [m], in (0, 1]. Default 1e-4 m: small against the
            rest threshold, so above it alpha ≈ 1 - |∫v_adm| / |∫v_h| within 2 %.
        rest_threshold_m: Rest rule r [m], in [0, 1]: alpha = 0 while |∫v_h| over the window
            is below it. Default 5 mm; 0 disables the rule (the paper's bare formula).
        rest_ramp_m: Ramp of alpha above the threshold [m], in [0, 1]. Default 0 (hard switch).
    """

    window_s: float = 0.25
    eps_m: float = 1e-4
    rest_threshold_m: float = 5e-3
    rest_ramp_m: float = 0.0

    def __post_init__(self) -> None:
        checks = (
            ("window_s", self.window_s, 0.0, 10.0, "(0, 10] [s]", False),
            ("eps_m", self.eps_m, 0.0, 1.0, "(0, 1] [m]", False),
            ("rest_threshold_m", self.rest_threshold_m, 0.0, 1.0, "[0, 1] [m]", True),
            ("rest_ramp_m", self.rest_ramp_m, 0.0, 1.0, "[0, 1] [m]", True),
        )
        for name, value, lo, hi, text, closed in checks:
            ok = (lo <= value if closed else lo < value) and value <= hi
            if not (math.isfinite(value) and ok):
                raise ValueError(f"{name} must be in {text}, got {value}")


class ReferenceGenerator:
    r"""Eqs. 4–6: alpha from the window integrals, :math:`v_d` and the integrated pose :math:`x_d`.

    The translation :math:`p_d` integrates :math:`v_d` (explicit Euler: the velocity of this
    step moves the pose over this step's ``dt``); the orientation is held at the value given to
    :meth:`reset` (the grasp), since :math:`\dot x_d` has zero angular part.

    Args:
        params: Window, epsilon and rest rule.
        dt: Nominal sample period [s] (sizes the window buffers).
    """

    def __init__(self, params: ReferenceParams | None = None, dt: float = 0.002) -> None:
        self._params = ReferenceParams() if params is None else params
        self._dt = float(dt)
        self._win_adm = SlidingWindowIntegral(self._params.window_s, 3, dt)
        self._win_h = SlidingWindowIntegral(self._params.window_s, 3, dt)
        self.p_d = np.zeros(3)
        """The reference position [m], Shape (3,), advanced in place (:meth:`integrate`)."""
        self.estimate = np.zeros(3)
        """The last ``[alpha, |∫v_adm|, |∫v_h|]`` ([-], [m], [m]), written in place."""
        self._quat_d = _read_only(np.array([1.0, 0.0, 0.0, 0.0]))
        self._R_d = _read_only(np.eye(3))
        self._int_adm = np.zeros(3)
        self._int_h = np.zeros(3)

    # ------------------------------------------------------------------ properties
    @property
    def params(self) -> ReferenceParams:
        """Current parameters."""
        return self._params

    @property
    def alpha(self) -> float:
        """Last adaptive index [-] in [0, 1]."""
        return float(self.estimate[0])

    @property
    def disp_adm_m(self) -> float:
        """Last :math:`\\|\\int v_{adm} dt\\|` over the window [m]."""
        return float(self.estimate[1])

    @property
    def disp_h_m(self) -> float:
        """Last :math:`\\|\\int v_h dt\\|` over the window [m]."""
        return float(self.estimate[2])

    @property
    def window_adm(self) -> SlidingWindowIntegral:
        """Window of v_adm (read it, do not push)."""
        return self._win_adm

    @property
    def window_h(self) -> SlidingWindowIntegral:
        """Window of v_h (read it, do not push)."""
        return self._win_h

    @property
    def p_world_d(self) -> np.ndarray:
        """Reference position [m], Shape (3,) (a new array)."""
        return self.p_d.copy()

    @property
    def quat_wxyz_d(self) -> np.ndarray:
        """Reference orientation (held since reset), wxyz, Shape (4,) (read-only, shared)."""
        return self._quat_d

    @property
    def R_world_d(self) -> np.ndarray:  # noqa: N802 (frame names, CONTRIBUTING.md)
        """Reference orientation as a matrix, Shape (3, 3) (read-only, shared)."""
        return self._R_d

    # ------------------------------------------------------------------ configuration
    def set_params(self, params: ReferenceParams) -> None:
        """Change window, epsilon or rest rule at runtime (the pose is untouched).

        A shorter window drops old samples at once; a longer one fills up as at start-up
        (:meth:`SlidingWindowIntegral.set_window`).

        Args:
            params: New parameters.
        """
        self._params = params
        self._win_adm.set_window(params.window_s)
        self._win_h.set_window(params.window_s)

    def reset(
        self,
        p_world_d: npt.ArrayLike = (0.0, 0.0, 0.0),
        quat_wxyz_d: npt.ArrayLike = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        """Grasp established: set the pose reference and clear both windows (alpha = 0).

        Args:
            p_world_d: Initial reference position [m], Shape (3,) (the current EE position).
            quat_wxyz_d: Orientation to hold, wxyz, Shape (4,) (the current EE orientation).
        """
        p = np.asarray(p_world_d, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"p_world_d must be 3 finite values [m], got {p_world_d!r}")
        self._R_d = _read_only(quat_wxyz_to_matrix(quat_wxyz_d))
        q = np.asarray(quat_wxyz_d, dtype=float)
        self._quat_d = _read_only(q / np.linalg.norm(q))
        self.p_d[:] = p
        self._win_adm.reset()
        self._win_h.reset()
        self.estimate.fill(0.0)

    def copy_state_from(self, other: ReferenceGenerator) -> None:
        """Take over another generator's windows, pose and alpha (this one's params are kept).

        Args:
            other: Source generator.
        """
        self._win_adm.copy_from(other._win_adm)
        self._win_h.copy_from(other._win_h)
        self._win_adm.set_window(self._params.window_s)
        self._win_h.set_window(self._params.window_s)
        self.p_d[:] = other.p_d
        self._quat_d = other._quat_d  # read-only: safe to share
        self._R_d = other._R_d
        self.estimate[:] = other.estimate

    # ------------------------------------------------------------------ per step
    def estimate_alpha(
        self, v_adm: Sequence[float] | np.ndarray, v_h: Sequence[float] | np.ndarray, dt: float
    ) -> float:
        """Push one sample of both velocities and return alpha (eq. 4 with the rest rule).

        Args:
            v_adm: Admittance velocity [m/s], Shape (3,) (list or array).
            v_h: Human hand velocity [m/s], Shape (3,).
            dt: Sample period [s], > 0.

        Returns:
            alpha in [0, 1].
        """
        self._win_adm.push(v_adm, dt)
        self._win_h.push(v_h, dt)
        wa, wh = self._win_adm, self._win_h
        window_integral(wa.buf, wa.ints, wa.floats, self._int_adm)
        window_integral(wh.buf, wh.ints, wh.floats, self._int_h)
        d_adm, d_h = displacement(self._int_adm), displacement(self._int_h)
        p = self._params
        alpha = adaptive_index(d_adm, d_h, p.eps_m, p.rest_threshold_m, p.rest_ramp_m)
        est = self.estimate
        est[0], est[1], est[2] = alpha, d_adm, d_h
        return alpha

    def make_room(self) -> None:
        """Grow a window that is full, so that one more sample needs no allocation."""
        for window in (self._win_adm, self._win_h):
            if not window.has_room:
                window.grow()

    def integrate(self, v_d: Sequence[float] | np.ndarray, dt: float) -> None:
        """Advance the reference position: :math:`p_d \\mathrel{+}= v_d\\,dt` (eq. 6).

        Args:
            v_d: Reference velocity [m/s], Shape (3,).
            dt: Sample period [s].
        """
        integrate_position(self.p_d, v_d, dt)

    def update(
        self, v_adm: npt.ArrayLike, v_h: npt.ArrayLike, dt: float
    ) -> tuple[float, np.ndarray]:
        """One step of eqs. 4–6.

        Args:
            v_adm: Admittance velocity [m/s], Shape (3,).
            v_h: Human hand velocity [m/s], Shape (3,).
            dt: Sample period [s], > 0.

        Returns:
            (alpha [-], v_d [m/s] Shape (3,)); :attr:`p_world_d` has advanced by v_d dt.
        """
        va = np.asarray(v_adm, dtype=float).tolist()
        vh = np.asarray(v_h, dtype=float).tolist()
        alpha = self.estimate_alpha(va, vh, dt)
        v_d = [va[0] + alpha * vh[0], va[1] + alpha * vh[1], va[2] + alpha * vh[2]]
        self.integrate(v_d, dt)
        return alpha, np.array(v_d)


def blend_alpha(target: float, blend: np.ndarray, dt: float, switch_blend_s: float) -> float:
    """The alpha used this step: ``target`` [-], or during a switch blend the linear blend from
    the alpha at the switch towards it; ``blend`` (``CollaborativeController._blend``) is
    advanced in place."""
    alpha = target
    if blend[3] != 0.0:
        blend[2] += dt
        w = blend[2] / switch_blend_s
        if w >= 1.0:
            blend[3] = 0.0
        else:
            alpha = blend[1] + w * (alpha - blend[1])
    blend[0] = alpha
    return alpha
