r"""F/T preprocessing: from the raw flange sensor reading to the human's force in the world frame.

MuJoCo's ``force``/``torque`` sensors on ``ft_site`` report what the flange exerts on the tool
subtree (hand + grasped object end), in the site frame: in equilibrium
:math:`R\,f_{site} = -m_h g - F_{obj \to hand}`. The human's force is therefore

.. math::

    F_H = -\left(R\,f_{site} + m_h g - F_0\right),\qquad
    \tau_H = -\left(R\,\tau_{site} + (R\,c_h) \times m_h g - \tau_0\right),

with :math:`R` = ``R_world_site``, :math:`g = (0, 0, -9.81)` m/s², :math:`F_0, \tau_0` the
world-frame bias stored at tare time and :math:`c_h` = ``hand_com_site_m``. The hand's gravity
torque is compensated by the current orientation, so a re-oriented hand produces no fake torque.
The sign matters: flipped, the admittance is positive feedback and blows up, so it is tested
against a synthetic equilibrium. Each signal is then low-pass filtered (exact first order) and
passed through a norm dead-band (:class:`WrenchParams`). Only :math:`F_H` feeds the admittance;
the torque path is for display and safety. Derivation: ``docs/control.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .kernels import check_kernel
from .wrench_step import force_step

__all__ = [
    "GRAVITY_M_S2",
    "WrenchParams",
    "WrenchPipeline",
    "apply_deadband",
    "force_step",
    "lowpass_coefficient",
]

GRAVITY_M_S2 = 9.81
"""Magnitude of gravity [m/s²]; the world's gravity vector is ``(0, 0, -GRAVITY_M_S2)``."""


def lowpass_coefficient(cutoff_hz: float, dt: float) -> float:
    r"""Per-sample coefficient of the first-order low-pass ``y += a (x - y)``.

    Exact zero-order-hold discretisation of :math:`\tau \dot y = x - y` with
    :math:`\tau = 1 / (2 \pi f_c)`:

    .. math:: a = 1 - e^{-2 \pi f_c\, dt}.

    At 500 Hz the ros2 ``admittance_controller`` default coefficient 0.05 corresponds to
    :math:`f_c \approx 4.08` Hz (:math:`\tau \approx 39` ms); 20 Hz gives :math:`a \approx 0.222`.

    Args:
        cutoff_hz: Cut-off frequency [Hz], > 0; ``math.inf`` disables the filter (a = 1).
        dt: Sample period [s], > 0.

    Returns:
        The coefficient a in (0, 1].
    """
    if not cutoff_hz > 0.0:
        raise ValueError(f"cutoff_hz must be > 0 (math.inf = no filter), got {cutoff_hz}")
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be finite and > 0 [s], got {dt}")
    if math.isinf(cutoff_hz):
        return 1.0
    return -math.expm1(-2.0 * math.pi * cutoff_hz * dt)


def apply_deadband(x: np.ndarray, deadband: float, out: np.ndarray | None = None) -> np.ndarray:
    r"""Continuous norm dead-band: zero inside the band, shrink the norm by the band outside.

    .. math::

        y = \begin{cases} 0 & \|x\| \le \delta \\
                          x \,(\|x\| - \delta) / \|x\| & \|x\| > \delta \end{cases}

    The direction is kept and the map is continuous (no step at the band edge), so small sensor
    noise does not make the admittance creep and a force that grows through the band does not
    kick the robot.

    Args:
        x: Input vector, Shape (3,).
        deadband: Band half-width δ (same unit as x), >= 0.
        out: Optional output buffer, Shape (3,); may be ``x`` itself.

    Returns:
        The dead-banded vector, Shape (3,) (``out`` when given).
    """
    if out is None:
        out = np.empty(3)
    x0, x1, x2 = x.tolist()
    norm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    if norm <= deadband:
        out.fill(0.0)
    else:
        np.multiply(x, (norm - deadband) / norm, out=out)
    return out


def _as_rotation(R_world_site: npt.ArrayLike) -> np.ndarray:
    """View a rotation given as Shape (3, 3) or row-major Shape (9,) (``MjData.site_xmat``)."""
    return np.asarray(R_world_site, dtype=float).reshape(3, 3)


@dataclass(frozen=True)
class WrenchParams:
    """Parameters of the F/T preprocessing.

    Attributes:
        cutoff_hz: First-order low-pass cut-off [Hz], > 0; ``math.inf`` disables filtering.
            Default 20 Hz (τ ≈ 8 ms, a ≈ 0.22 per sample at 500 Hz): far less phase lag inside
            the force loop than the ros2 default coefficient 0.05 per sample (≈ 4.1 Hz at
            500 Hz); the loop is insensitive to it (``docs/calibration.md``).
        deadband_n: Norm dead-band on the human force [N], >= 0. Default 0.5 N.
        torque_deadband_nm: Norm dead-band on the human torque [N·m], >= 0. Default 0.05 N·m.
        hand_mass_kg: Mass of the tool (hand) below the sensor [kg], >= 0. Default 0: then the
            hand's weight is simply part of the tared bias (exact for forces, since the weight is
            constant in the world frame); pass the real value so torques are compensated too.
        hand_com_site_m: Tool centre of mass in the F/T site frame [m], Shape (3,).
            Default (0, 0, 0).
    """

    cutoff_hz: float = 20.0
    deadband_n: float = 0.5
    torque_deadband_nm: float = 0.05
    hand_mass_kg: float = 0.0
    hand_com_site_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not self.cutoff_hz > 0.0:
            raise ValueError(
                f"cutoff_hz must be in (0, inf] [Hz] (inf = no filter), got {self.cutoff_hz}"
            )
        for name in ("deadband_n", "torque_deadband_nm", "hand_mass_kg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and in [0, inf), got {value}")
        com = tuple(float(c) for c in np.asarray(self.hand_com_site_m, dtype=float).ravel())
        if len(com) != 3 or not all(math.isfinite(c) for c in com):
            raise ValueError(
                f"hand_com_site_m must be 3 finite numbers [m], got {self.hand_com_site_m!r}"
            )
        object.__setattr__(self, "hand_com_site_m", com)


class WrenchPipeline:
    r"""Tare, gravity compensation, sign, low-pass and dead-band of the F/T reading.

    Per call (see the module docstring for the equilibrium this inverts):

    .. math::

        \tilde F &= -\left(R\,f_{site} + m_h g - F_0\right) \\
        \bar F_k &= \bar F_{k-1} + a\,(\tilde F_k - \bar F_{k-1}),
            \quad a = 1 - e^{-2\pi f_c dt} \\
        F_H &= \mathrm{deadband}(\bar F_k, \delta)

    Before the first tare the bias is zero, so the output contains the weight of everything
    below the sensor. :meth:`tare` (or :meth:`tare_begin` / :meth:`add_tare_sample` /
    :meth:`tare_end` to average several samples while the object settles) stores the bias so the
    tared reading maps to exactly zero human force, and restarts the filter from zero.

    Args:
        params: Preprocessing parameters.
        dt: Sample period [s], > 0 (0.002 at the 500 Hz control rate).
    """

    def __init__(
        self, params: WrenchParams | None = None, dt: float = 0.002, kernel: str = "numba"
    ) -> None:
        check_kernel(kernel)
        self.kernel = kernel
        """``numba``: the per-step force (:meth:`update` without a torque) in
        :mod:`.wrench_kernel`; ``python``: :func:`force_step` as Python. Bit for bit alike."""
        self._params = WrenchParams() if params is None else params
        self._dt = float(dt)
        self._a = lowpass_coefficient(self._params.cutoff_hz, self._dt)
        self._com = np.array(self._params.hand_com_site_m)
        self._f0 = np.zeros(3)
        self._t0 = np.zeros(3)
        self._f_filt = np.zeros(3)
        self._t_filt = np.zeros(3)
        self._f_out = np.zeros(3)
        self._t_out = np.zeros(3)
        self._tmp = np.zeros(3)
        self._tmp2 = np.zeros(3)
        self._tared = False
        self._tare_sum_f: np.ndarray | None = None
        self._tare_sum_t = np.zeros(3)
        self._tare_n = 0

    # ------------------------------------------------------------------ properties
    @property
    def params(self) -> WrenchParams:
        """Current parameters."""
        return self._params

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return self._dt

    @property
    def filter_coefficient(self) -> float:
        """Per-sample low-pass coefficient a [-] in (0, 1]."""
        return self._a

    @property
    def is_tared(self) -> bool:
        """Whether a bias has been stored since construction."""
        return self._tared

    @property
    def force_bias_world_n(self) -> np.ndarray:
        """Stored world-frame force bias F_0 [N], Shape (3,) (a copy)."""
        return self._f0.copy()

    @property
    def torque_bias_world_nm(self) -> np.ndarray:
        """Stored world-frame torque bias τ_0 [N·m], Shape (3,) (a copy)."""
        return self._t0.copy()

    @property
    def torque_world_nm(self) -> np.ndarray:
        """Last processed human torque τ_H [N·m], Shape (3,) (a copy; zero if never given)."""
        return self._t_out.copy()

    # ------------------------------------------------------------------ configuration
    def set_params(self, params: WrenchParams) -> None:
        """Change the parameters at runtime; the bias and the filter state are kept.

        Args:
            params: New parameters.
        """
        self._params = params
        self._a = lowpass_coefficient(params.cutoff_hz, self._dt)
        self._com[:] = params.hand_com_site_m

    def reset(self) -> None:
        """Restart the filter from zero (the bias is kept)."""
        self._f_filt.fill(0.0)
        self._t_filt.fill(0.0)
        self._f_out.fill(0.0)
        self._t_out.fill(0.0)

    # ------------------------------------------------------------------ tare
    def _compensated(
        self, f_site: npt.ArrayLike, R_world_site: npt.ArrayLike, out: np.ndarray
    ) -> np.ndarray:
        """World-frame flange force with the hand's weight removed: R f + m g. Shape (3,)."""
        np.dot(_as_rotation(R_world_site), np.asarray(f_site, dtype=float), out=out)
        out[2] -= self._params.hand_mass_kg * GRAVITY_M_S2
        return out

    def _compensated_torque(
        self, tau_site: npt.ArrayLike, R_world_site: npt.ArrayLike, out: np.ndarray
    ) -> np.ndarray:
        """World-frame flange torque with the hand's gravity torque removed. Shape (3,)."""
        R = _as_rotation(R_world_site)
        np.dot(R, np.asarray(tau_site, dtype=float), out=out)
        m = self._params.hand_mass_kg
        if m != 0.0:
            c = np.dot(R, self._com, out=self._tmp2)
            cx, cy, _ = c.tolist()
            # (R c) x (m g) with g = (0, 0, -g0): (-cy m g0, cx m g0, 0)
            mg = m * GRAVITY_M_S2
            out[0] -= cy * mg
            out[1] += cx * mg
        return out

    def tare_begin(self) -> None:
        """Start collecting tare samples (any previous unfinished collection is dropped)."""
        self._tare_sum_f = np.zeros(3)
        self._tare_sum_t.fill(0.0)
        self._tare_n = 0

    def add_tare_sample(
        self,
        f_site: npt.ArrayLike,
        R_world_site: npt.ArrayLike,
        tau_site: npt.ArrayLike | None = None,
    ) -> None:
        """Add one reading to the running tare average.

        Args:
            f_site: Raw sensor force in the site frame [N], Shape (3,).
            R_world_site: Rotation of the sensor site in the world, Shape (3, 3) or (9,).
            tau_site: Raw sensor torque in the site frame [N·m], Shape (3,), optional.

        Raises:
            RuntimeError: If :meth:`tare_begin` was not called.
        """
        if self._tare_sum_f is None:
            raise RuntimeError("add_tare_sample() called without tare_begin()")
        self._tare_sum_f += self._compensated(f_site, R_world_site, self._tmp)
        if tau_site is not None:
            self._tare_sum_t += self._compensated_torque(tau_site, R_world_site, self._tmp)
        self._tare_n += 1

    def tare_end(self) -> int:
        """Store the averaged bias, reset the filter and return the number of samples used.

        Raises:
            RuntimeError: If no collection is open or it holds no sample.
        """
        if self._tare_sum_f is None or self._tare_n == 0:
            raise RuntimeError("tare_end() needs tare_begin() and at least one add_tare_sample()")
        n = self._tare_n
        np.divide(self._tare_sum_f, n, out=self._f0)
        np.divide(self._tare_sum_t, n, out=self._t0)
        self._tare_sum_f = None
        self._tare_n = 0
        self._tared = True
        self.reset()
        return n

    def tare(
        self,
        f_site: npt.ArrayLike,
        R_world_site: npt.ArrayLike,
        tau_site: npt.ArrayLike | None = None,
    ) -> None:
        """Tare on a single reading: afterwards that reading maps to zero human force.

        Args:
            f_site: Raw sensor force in the site frame [N], Shape (3,).
            R_world_site: Rotation of the sensor site in the world, Shape (3, 3) or (9,).
            tau_site: Raw sensor torque in the site frame [N·m], Shape (3,), optional.
        """
        self.tare_begin()
        self.add_tare_sample(f_site, R_world_site, tau_site)
        self.tare_end()

    # ------------------------------------------------------------------ per step
    def update(
        self,
        f_site: npt.ArrayLike,
        R_world_site: npt.ArrayLike,
        tau_site: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Process one sensor reading.

        Args:
            f_site: Raw sensor force in the site frame [N], Shape (3,).
            R_world_site: Rotation of the sensor site in the world, Shape (3, 3) or (9,).
            tau_site: Raw sensor torque in the site frame [N·m], Shape (3,), optional; when
                given, :attr:`torque_world_nm` is updated the same way.

        Returns:
            F_H, the human's force in the world frame [N], Shape (3,) (a new array).
        """
        if (
            tau_site is None
            and type(f_site) is np.ndarray
            and type(R_world_site) is np.ndarray
            and f_site.shape == (3,)
            and R_world_site.size == 9
        ):
            return self._update_force(f_site, R_world_site)
        a = self._a
        raw = self._compensated(f_site, R_world_site, self._tmp)
        np.subtract(self._f0, raw, out=raw)  # -(R f + m g - F_0)
        np.subtract(raw, self._f_filt, out=raw)
        raw *= a
        self._f_filt += raw
        apply_deadband(self._f_filt, self._params.deadband_n, out=self._f_out)
        if tau_site is not None:
            raw_t = self._compensated_torque(tau_site, R_world_site, self._tmp)
            np.subtract(self._t0, raw_t, out=raw_t)
            np.subtract(raw_t, self._t_filt, out=raw_t)
            raw_t *= a
            self._t_filt += raw_t
            apply_deadband(self._t_filt, self._params.torque_deadband_nm, out=self._t_out)
        return self._f_out.copy()

    def _update_force(self, f_site: np.ndarray, R_world_site: np.ndarray) -> np.ndarray:
        """:meth:`update` without a torque, one :func:`force_step` (the per-step case)."""
        R = R_world_site if R_world_site.ndim == 1 else R_world_site.reshape(9)
        weight_n = self._params.hand_mass_kg * GRAVITY_M_S2
        step = force_step if self.kernel == "python" else _KERNEL[0] if _KERNEL else _load_kernel()
        step(f_site, R, self._f0, self._f_filt, self._a, weight_n, self._params.deadband_n,
             self._f_out)  # fmt: skip
        return self._f_out.copy()


_KERNEL: list[Any] = []
""":func:`.wrench_kernel.force_step` once loaded (:func:`_load_kernel`)."""


def _load_kernel() -> Any:
    """Import the compiled step on first use (numba loads LLVM), keep it in :data:`_KERNEL`."""
    from .wrench_kernel import force_step as compiled

    _KERNEL.append(compiled)
    return compiled
