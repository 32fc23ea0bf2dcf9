r"""Translational admittance (paper eq. 3): the velocity a mass-damper would reach under F_H.

.. math::

    V_{adm}(s) = \frac{F_H(s)}{M_{adm} s + D_{adm}}
    \quad\Longleftrightarrow\quad M_{adm} \dot v + D_{adm} v = F_H,

with diagonal :math:`M_{adm}, D_{adm}` (paper: diag{6, 6, 6} kg and diag{30, 30, 30} N·s/m,
time constant M/D = 0.2 s). Discretised exactly for a force held constant over each sample
(zero-order hold), per axis:

.. math::

    v_{k+1} = e^{-D\,dt/M}\, v_k + \left(1 - e^{-D\,dt/M}\right) F_k / D .

The only state is :math:`v` itself, so changing M or D mid-run only changes the coefficients:
the output is continuous.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["Admittance", "AdmittanceParams", "admittance_step"]


def _as_positive_3(value: npt.ArrayLike, name: str, unit: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a scalar or 3 values [{unit}], got {value!r}")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
        raise ValueError(f"{name} must be finite and in (0, inf) [{unit}], got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class AdmittanceParams:
    """Diagonal virtual mass and damping of the admittance (the paper's values by default).

    Scalars are broadcast to the three axes; the stored values are always 3-tuples.

    Attributes:
        mass_kg: Virtual mass diag(M_adm) [kg], > 0, scalar or Shape (3,). Default (6, 6, 6).
        damping_ns_m: Virtual damping diag(D_adm) [N·s/m], > 0, scalar or Shape (3,).
            Default (30, 30, 30).
    """

    mass_kg: tuple[float, float, float] | float = (6.0, 6.0, 6.0)
    damping_ns_m: tuple[float, float, float] | float = (30.0, 30.0, 30.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", _as_positive_3(self.mass_kg, "mass_kg", "kg"))
        object.__setattr__(
            self, "damping_ns_m", _as_positive_3(self.damping_ns_m, "damping_ns_m", "N·s/m")
        )

    @property
    def time_constant_s(self) -> tuple[float, float, float]:
        """Per-axis time constant M/D [s]."""
        m = np.asarray(self.mass_kg, dtype=float)
        d = np.asarray(self.damping_ns_m, dtype=float)
        t = m / d
        return (float(t[0]), float(t[1]), float(t[2]))


class Admittance:
    r"""Exact zero-order-hold discretisation of :math:`M \dot v + D v = F_H` (per axis).

    .. math::

        v_{k+1} = a\, v_k + b\, F_k,\qquad a = e^{-D\,dt/M},\quad b = (1 - a)/D .

    For a constant force from rest this reproduces :math:`v(t) = F/D\,(1 - e^{-D t/M})` exactly
    at every sample.

    Args:
        params: Mass and damping.
        dt: Nominal sample period [s], > 0.
    """

    def __init__(self, params: AdmittanceParams | None = None, dt: float = 0.002) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and in (0, inf) [s], got {dt}")
        self._params = AdmittanceParams() if params is None else params
        self._dt = float(dt)
        self._v = np.zeros(3)
        self._a = np.zeros(3)
        self._b = np.zeros(3)
        self._tmp = np.zeros(3)
        self._coefficients(self._dt)

    def _coefficients(self, dt: float) -> None:
        m = np.asarray(self._params.mass_kg, dtype=float)
        d = np.asarray(self._params.damping_ns_m, dtype=float)
        one_minus_a = -np.expm1(-d * dt / m)
        self._a[:] = 1.0 - one_minus_a
        self._b[:] = one_minus_a / d
        self._coef_dt = dt

    @property
    def params(self) -> AdmittanceParams:
        """Current mass and damping."""
        return self._params

    @property
    def dt(self) -> float:
        """Nominal sample period [s]."""
        return self._dt

    @property
    def v(self) -> np.ndarray:
        """Current admittance velocity v_adm [m/s], Shape (3,) (a copy)."""
        return self._v.copy()

    def set_params(self, params: AdmittanceParams) -> None:
        """Change M and D mid-run; v_adm is kept, so the output does not jump.

        Args:
            params: New mass and damping.
        """
        self._params = params
        self._coefficients(self._coef_dt)

    def reset(self, v0: npt.ArrayLike | None = None) -> None:
        """Set the state.

        Args:
            v0: Initial velocity [m/s], Shape (3,); zero when omitted.
        """
        if v0 is None:
            self._v.fill(0.0)
        else:
            v = np.asarray(v0, dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"v0 must be 3 finite values [m/s], got {v0!r}")
            self._v[:] = v

    def arrays_for(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The live state and coefficients ``(v, a, b)`` for a step of ``dt`` [s] (recomputed
        if ``dt`` changed), each Shape (3,): what :func:`admittance_step` advances."""
        if dt != self._coef_dt:
            if not (math.isfinite(dt) and dt > 0.0):
                raise ValueError(f"dt must be finite and in (0, inf) [s], got {dt}")
            self._coefficients(float(dt))
        return self._v, self._a, self._b

    def update(self, F_H: npt.ArrayLike, dt: float | None = None) -> np.ndarray:
        """Advance one sample under the force F_H held over ``dt``.

        Args:
            F_H: Human force in the world frame [N], Shape (3,).
            dt: Sample period [s]; the nominal period when omitted. A different value recomputes
                the coefficients (cached until the next change).

        Returns:
            v_adm after the sample [m/s], Shape (3,) (a new array).
        """
        v, a, b = self.arrays_for(self._dt if dt is None else dt)
        admittance_step(v, a, b, np.asarray(F_H, dtype=float))
        return v.copy()


def admittance_step(v: np.ndarray, a: np.ndarray, b: np.ndarray, f: np.ndarray) -> None:
    r"""One zero-order-hold sample, in place: :math:`v \leftarrow a\,v + b\,F` per axis.

    Args:
        v: The admittance velocity [m/s], Shape (3,).
        a, b: The coefficients :math:`e^{-D\,dt/M}` [-] and :math:`(1 - a)/D` [m/(N·s)].
        f: The force held over the sample [N], Shape (3,).
    """
    for i in range(3):
        v[i] = v[i] * a[i] + b[i] * f[i]
