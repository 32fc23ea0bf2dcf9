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

__all__ = [
    "ReferenceGenerator",
    "ReferenceParams",
    "SlidingWindowIntegral",
    "adaptive_index",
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


class SlidingWindowIntegral:
    r"""O(1) integral of a sampled vector signal over the last ``window_s`` seconds.

    Sample k holds the value :math:`v_k` over :math:`(t_{k-1}, t_k]` (zero-order hold, length
    :math:`dt_k`). The integral over :math:`[t_c - W, t_c]` is

    .. math::

        I = \sum_{k \in \text{window}} v_k\,dt_k - \max(0, T - W)\, v_{oldest},

    where the ring buffer keeps exactly the samples that overlap the window (span
    :math:`T = \sum dt_k`, :math:`T - dt_{oldest} < W`) and the second term removes the part of
    the oldest sample that lies before the window. This is exact for any ``dt`` sequence.

    * Start-up / after :meth:`reset`: the signal is taken as 0 before the first sample, so the
      integral is the sum of everything pushed so far (:attr:`span_s` < ``window_s``) and grows
      into the full window.
    * Drift: the running sums are recomputed exactly (``math.fsum``) from the buffer every time
      as many samples as the buffer holds have been pushed (O(1) amortised).
    * :meth:`set_window` shrinking the window drops samples at once (still exact); growing it
      cannot recover discarded history, so the integral then covers the retained samples (the
      old window rounded up to whole samples, :attr:`span_s`) and grows into the new length as
      samples arrive, exactly as at start-up.

    Args:
        window_s: Window length W [s], > 0.
        dim: Signal dimension. Default 3.
        dt_hint: Expected sample period [s], sizes the buffer (it grows if needed).
    """

    def __init__(self, window_s: float, dim: int = 3, dt_hint: float = 0.002) -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"window_s must be finite and in (0, inf) [s], got {window_s}")
        if dim < 1:
            raise ValueError(f"dim must be >= 1, got {dim}")
        if not (math.isfinite(dt_hint) and dt_hint > 0.0):
            raise ValueError(f"dt_hint must be finite and in (0, inf) [s], got {dt_hint}")
        self._window = float(window_s)
        self._dim = int(dim)
        cap = math.ceil(window_s / dt_hint) + 2
        zero = (0.0,) * self._dim
        self._inc: list[tuple[float, ...]] = [zero] * cap  # v_k dt_k
        self._dts: list[float] = [0.0] * cap
        self._head = 0
        self._count = 0
        self._sum: list[float] = [0.0] * self._dim
        self._span = 0.0
        self._since_recompute = 0

    # ------------------------------------------------------------------ properties
    @property
    def window_s(self) -> float:
        """Window length W [s]."""
        return self._window

    @property
    def dim(self) -> int:
        """Signal dimension."""
        return self._dim

    @property
    def span_s(self) -> float:
        """Time covered by the retained samples [s] (< window_s until the window is full)."""
        return self._span

    @property
    def count(self) -> int:
        """Number of retained samples."""
        return self._count

    @property
    def is_full(self) -> bool:
        """Whether the retained samples cover the whole window."""
        return self._span >= self._window

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget all samples (the integral becomes 0)."""
        zero = (0.0,) * self._dim
        for i in range(len(self._inc)):
            self._inc[i] = zero
            self._dts[i] = 0.0
        self._head = 0
        self._count = 0
        self._sum = [0.0] * self._dim
        self._span = 0.0
        self._since_recompute = 0

    def copy_from(self, other: SlidingWindowIntegral) -> None:
        """Take over another window's samples (same dim); this window's length is kept.

        Args:
            other: Source window.
        """
        if other._dim != self._dim:
            raise ValueError(f"dim mismatch: {other._dim} vs {self._dim}")
        n = other._count
        cap = len(other._inc)
        order = [(other._head + i) % cap for i in range(n)]
        new_cap = max(len(self._inc), n + 2)
        zero = (0.0,) * self._dim
        self._inc = [other._inc[j] for j in order] + [zero] * (new_cap - n)
        self._dts = [other._dts[j] for j in order] + [0.0] * (new_cap - n)
        self._head = 0
        self._count = n
        self._recompute()
        self._trim()

    def set_window(self, window_s: float) -> None:
        """Change the window length (see the class docstring for what growing means).

        Args:
            window_s: New length W [s], > 0.
        """
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"window_s must be finite and in (0, inf) [s], got {window_s}")
        self._window = float(window_s)
        self._trim()

    def _recompute(self) -> None:
        cap = len(self._inc)
        idx = [(self._head + i) % cap for i in range(self._count)]
        self._sum = [math.fsum(self._inc[j][c] for j in idx) for c in range(self._dim)]
        self._span = math.fsum(self._dts[j] for j in idx)
        self._since_recompute = 0

    def _grow(self) -> None:
        cap = len(self._inc)
        order = [(self._head + i) % cap for i in range(self._count)]
        zero = (0.0,) * self._dim
        self._inc = [self._inc[j] for j in order] + [zero] * cap
        self._dts = [self._dts[j] for j in order] + [0.0] * cap
        self._head = 0

    def _trim(self) -> None:
        """Drop the oldest samples while the rest still cover the window."""
        inc, dts = self._inc, self._dts
        cap = len(inc)
        zero = (0.0,) * self._dim
        while self._count > 1 and self._span - dts[self._head] >= self._window:
            h = self._head
            old = inc[h]
            total = self._sum
            if self._dim == 3:  # unrolled: the per-step case (v_adm, v_h)
                total[0] -= old[0]
                total[1] -= old[1]
                total[2] -= old[2]
            else:
                for c in range(self._dim):
                    total[c] -= old[c]
            self._span -= dts[h]
            inc[h] = zero
            dts[h] = 0.0
            self._head = h + 1 if h + 1 < cap else 0
            self._count -= 1

    # ------------------------------------------------------------------ per step
    def push(self, v: Sequence[float] | np.ndarray, dt: float) -> None:
        """Add one sample held over ``dt``.

        Args:
            v: Sample value, Shape (dim,) (array or sequence of floats).
            dt: Its duration [s], > 0.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 [s], got {dt}")
        if isinstance(v, np.ndarray):
            v = v.tolist()
        if len(v) != self._dim:
            raise ValueError(f"sample must have {self._dim} values, got {len(v)}")
        inc_buf = self._inc
        if self._count == len(inc_buf):
            self._grow()
            inc_buf = self._inc
        cap = len(inc_buf)
        i = self._head + self._count
        if i >= cap:
            i -= cap
        total = self._sum
        if self._dim == 3:  # unrolled: the per-step case (v_adm, v_h); same arithmetic
            x, y, z = v
            inc = (x * dt, y * dt, z * dt)
            total[0] += inc[0]
            total[1] += inc[1]
            total[2] += inc[2]
        else:
            inc = tuple([x * dt for x in v])
            for c in range(self._dim):
                total[c] += inc[c]
        inc_buf[i] = inc
        self._dts[i] = dt
        self._span += dt
        self._count += 1
        if self._span - self._dts[self._head] >= self._window:
            self._trim()
        self._since_recompute += 1
        if self._since_recompute >= cap:
            self._recompute()

    def integral_list(self) -> list[float]:
        """The window integral as a list of floats (no numpy call), Shape (dim,)."""
        excess = self._span - self._window
        if excess <= 0.0 or self._count == 0:
            return list(self._sum)
        h = self._head
        frac = excess / self._dts[h]
        old = self._inc[h]
        return [s - frac * o for s, o in zip(self._sum, old, strict=True)]

    def integral(self) -> np.ndarray:
        r""":math:`\int_{t_c - W}^{t_c} v\,dt`, Shape (dim,) (a new array; [m] for velocities)."""
        return np.array(self.integral_list())

    def norm(self) -> float:
        """Euclidean norm of :meth:`integral` (a displacement [m] for velocities)."""
        return math.sqrt(math.fsum(x * x for x in self.integral_list()))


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
        self._p_d = [0.0, 0.0, 0.0]
        self._quat_d = _read_only(np.array([1.0, 0.0, 0.0, 0.0]))
        self._R_d = _read_only(np.eye(3))
        self._alpha = 0.0
        self._disp_adm = 0.0
        self._disp_h = 0.0

    # ------------------------------------------------------------------ properties
    @property
    def params(self) -> ReferenceParams:
        """Current parameters."""
        return self._params

    @property
    def alpha(self) -> float:
        """Last adaptive index [-] in [0, 1]."""
        return self._alpha

    @property
    def disp_adm_m(self) -> float:
        """Last :math:`\\|\\int v_{adm} dt\\|` over the window [m]."""
        return self._disp_adm

    @property
    def disp_h_m(self) -> float:
        """Last :math:`\\|\\int v_h dt\\|` over the window [m]."""
        return self._disp_h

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
        return np.array(self._p_d)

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
        self._p_d = p.tolist()
        self._win_adm.reset()
        self._win_h.reset()
        self._alpha = 0.0
        self._disp_adm = 0.0
        self._disp_h = 0.0

    def copy_state_from(self, other: ReferenceGenerator) -> None:
        """Take over another generator's windows, pose and alpha (this one's params are kept).

        Args:
            other: Source generator.
        """
        self._win_adm.copy_from(other._win_adm)
        self._win_h.copy_from(other._win_h)
        self._win_adm.set_window(self._params.window_s)
        self._win_h.set_window(self._params.window_s)
        self._p_d = list(other._p_d)
        self._quat_d = other._quat_d  # read-only: safe to share
        self._R_d = other._R_d
        self._alpha = other._alpha
        self._disp_adm = other._disp_adm
        self._disp_h = other._disp_h

    # ------------------------------------------------------------------ per step
    def estimate_alpha(self, v_adm: Sequence[float], v_h: Sequence[float], dt: float) -> float:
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
        ia = self._win_adm.integral_list()
        ih = self._win_h.integral_list()
        d_adm = math.sqrt(ia[0] * ia[0] + ia[1] * ia[1] + ia[2] * ia[2])
        d_h = math.sqrt(ih[0] * ih[0] + ih[1] * ih[1] + ih[2] * ih[2])
        p = self._params
        alpha = adaptive_index(d_adm, d_h, p.eps_m, p.rest_threshold_m, p.rest_ramp_m)
        self._alpha, self._disp_adm, self._disp_h = alpha, d_adm, d_h
        return alpha

    def integrate(self, v_d: Sequence[float], dt: float) -> None:
        """Advance the reference position: :math:`p_d \\mathrel{+}= v_d\\,dt` (eq. 6).

        Args:
            v_d: Reference velocity [m/s], Shape (3,).
            dt: Sample period [s].
        """
        p = self._p_d
        p[0] += v_d[0] * dt
        p[1] += v_d[1] * dt
        p[2] += v_d[2] * dt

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
