r"""The collaborative controllers a user chooses between: the ACI and the admittance baseline.

Both share one interface (:class:`CollaborativeController`), the same admittance
(:math:`M \dot v_{adm} + D v_{adm} = F_H`, eq. 3) and the same reference integration (eq. 6,
orientation held at the grasp). They differ only in the weight of the human's hand velocity:
:math:`v_d = v_{adm} + \alpha v_h` with :math:`\alpha = \hat\alpha` (ACI, eqs. 4–5 with the rest
rule) or :math:`\alpha = 0` (the baseline). Both compute :math:`\hat\alpha`: the baseline
reports it as ``Reference.alpha_est`` for display and so that a switch to the ACI starts from
full windows.

Switching at runtime (:meth:`CollaborativeController.take_over`, :func:`switch_controller`)
copies the reference pose, the admittance velocity and both windows, so :math:`x_d` and
:math:`v_{adm}` are continuous, and blends alpha linearly from the old controller's last value
over ``switch_blend_s`` (about one admittance time constant M/D), so :math:`v_d` changes by at
most :math:`|v_h|\,dt / T_{blend}` per step. Details: ``docs/control.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import numpy as np
import numpy.typing as npt

from .admittance import Admittance, AdmittanceParams
from .reference import ReferenceGenerator, ReferenceParams

__all__ = [
    "ACI",
    "CONTROLLER_NAMES",
    "AdmittanceOnly",
    "CollaborativeController",
    "ControllerParams",
    "Reference",
    "make_controller",
    "switch_controller",
]


class Reference(NamedTuple):
    """What a collaborative controller sends to the whole-body controller each step.

    All arrays are new arrays owned by the caller, except ``quat_wxyz_d`` (read-only, shared).

    Attributes:
        alpha: Weight of v_h actually used in v_d [-] in [0, 1] (0 for the baseline).
        alpha_est: Adaptive index estimated from the windows [-] in [0, 1] (for display).
        v_adm: Admittance velocity [m/s], Shape (3,).
        v_h: Human hand velocity used [m/s], Shape (3,).
        v_d: Reference velocity v_adm + alpha v_h [m/s], Shape (3,).
        p_world_d: Reference position [m], Shape (3,).
        quat_wxyz_d: Reference orientation (held at the grasp), wxyz, Shape (4,).
        twist_d: Reference twist [v_d, 0, 0, 0] ([m/s], [rad/s]), Shape (6,).
    """

    alpha: float
    alpha_est: float
    v_adm: np.ndarray
    v_h: np.ndarray
    v_d: np.ndarray
    p_world_d: np.ndarray
    quat_wxyz_d: np.ndarray
    twist_d: np.ndarray


@dataclass(frozen=True)
class ControllerParams:
    """Parameters shared by the collaborative controllers.

    Attributes:
        admittance: Virtual mass and damping (paper: diag 6 kg, diag 30 N·s/m for both).
        reference: Window, epsilon and rest rule of the alpha estimate.
        switch_blend_s: Blend time of alpha after a controller switch [s], in [0, 5]; 0 switches
            at once (v_d then jumps by the change of alpha times v_h). Default 0.2 s.
    """

    admittance: AdmittanceParams = field(default_factory=AdmittanceParams)
    reference: ReferenceParams = field(default_factory=ReferenceParams)
    switch_blend_s: float = 0.2

    def __post_init__(self) -> None:
        if not isinstance(self.admittance, AdmittanceParams):
            raise ValueError(f"admittance must be AdmittanceParams, got {self.admittance!r}")
        if not isinstance(self.reference, ReferenceParams):
            raise ValueError(f"reference must be ReferenceParams, got {self.reference!r}")
        b = self.switch_blend_s
        if not (math.isfinite(b) and 0.0 <= b <= 5.0):
            raise ValueError(f"switch_blend_s must be in [0, 5] [s], got {b}")


class CollaborativeController:
    """Base of the collaborative controllers: admittance + alpha estimate + reference pose.

    Subclasses only choose the weight of v_h from the estimate (:meth:`_alpha_target`).

    Args:
        params: Shared parameters.
        dt: Nominal control period [s], > 0 (0.002 at 500 Hz).
    """

    name: ClassVar[str] = ""

    def __init__(self, params: ControllerParams | None = None, dt: float = 0.002) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be finite and in (0, inf) [s], got {dt}")
        self._params = ControllerParams() if params is None else params
        self._dt = float(dt)
        self._adm = Admittance(self._params.admittance, self._dt)
        self._gen = ReferenceGenerator(self._params.reference, self._dt)
        self._ready = False
        self._alpha = 0.0
        self._blend_from = 0.0
        self._blend_elapsed = 0.0
        self._blending = False

    def _alpha_target(self, alpha_est: float) -> float:
        """Weight of v_h this controller wants, given the estimate [-]."""
        raise NotImplementedError

    # ------------------------------------------------------------------ properties
    @property
    def params(self) -> ControllerParams:
        """Current parameters."""
        return self._params

    @property
    def dt(self) -> float:
        """Nominal control period [s]."""
        return self._dt

    @property
    def is_ready(self) -> bool:
        """Whether :meth:`reset` (or a take-over) has set the reference pose."""
        return self._ready

    @property
    def alpha(self) -> float:
        """Weight of v_h used in the last step [-]."""
        return self._alpha

    @property
    def is_blending(self) -> bool:
        """Whether alpha is still being blended after a switch."""
        return self._blending

    @property
    def admittance(self) -> Admittance:
        """The admittance (read it; change parameters through :meth:`set_params`)."""
        return self._adm

    @property
    def reference_generator(self) -> ReferenceGenerator:
        """The alpha estimator and pose integrator (read it)."""
        return self._gen

    @property
    def p_world_d(self) -> np.ndarray:
        """Reference position [m], Shape (3,) (a new array)."""
        return self._gen.p_world_d

    @property
    def quat_wxyz_d(self) -> np.ndarray:
        """Reference orientation, wxyz, Shape (4,) (read-only)."""
        return self._gen.quat_wxyz_d

    # ------------------------------------------------------------------ configuration
    def set_params(self, params: ControllerParams) -> None:
        """Change parameters at runtime without a jump in v_adm or x_d.

        M and D only change the admittance coefficients (its state is v_adm); a new window
        length resizes the windows as :meth:`ReferenceGenerator.set_params` documents (shorter:
        at once, exact; longer: fills up as at start-up).

        Args:
            params: New parameters.
        """
        self._params = params
        self._adm.set_params(params.admittance)
        self._gen.set_params(params.reference)

    def tune(
        self,
        *,
        mass_kg: float | tuple[float, float, float] | None = None,
        damping_ns_m: float | tuple[float, float, float] | None = None,
        window_s: float | None = None,
        eps_m: float | None = None,
        rest_threshold_m: float | None = None,
        rest_ramp_m: float | None = None,
        switch_blend_s: float | None = None,
    ) -> ControllerParams:
        """Change individual parameters (the others are kept); see :meth:`set_params`.

        Args:
            mass_kg: Virtual mass [kg], scalar or Shape (3,).
            damping_ns_m: Virtual damping [N·s/m], scalar or Shape (3,).
            window_s: Window length W_l [s].
            eps_m: Epsilon of eq. 4 [m].
            rest_threshold_m: Rest rule threshold [m] (0 = bare formula).
            rest_ramp_m: Ramp of alpha above the threshold [m].
            switch_blend_s: Blend time after a switch [s].

        Returns:
            The new parameters.

        Raises:
            ValueError: If a value is out of range (nothing is changed then).
        """

        def pick(**kw: object) -> dict[str, object]:
            return {k: v for k, v in kw.items() if v is not None}

        p = self._params
        adm = dataclasses.replace(p.admittance, **pick(mass_kg=mass_kg, damping_ns_m=damping_ns_m))
        ref = dataclasses.replace(
            p.reference,
            **pick(
                window_s=window_s,
                eps_m=eps_m,
                rest_threshold_m=rest_threshold_m,
                rest_ramp_m=rest_ramp_m,
            ),
        )
        new = dataclasses.replace(
            p, admittance=adm, reference=ref, **pick(switch_blend_s=switch_blend_s)
        )
        self.set_params(new)
        return new

    # ------------------------------------------------------------------ lifecycle
    def reset(self, p_world_ee: npt.ArrayLike, quat_wxyz_ee: npt.ArrayLike) -> None:
        """Grasp established: x_d := the current EE pose (orientation held), v_adm := 0.

        Also clears the windows (alpha starts at 0) and any switch blend.

        Args:
            p_world_ee: Current end-effector position [m], Shape (3,).
            quat_wxyz_ee: Current end-effector orientation, wxyz, Shape (4,).
        """
        self._gen.reset(p_world_ee, quat_wxyz_ee)
        self._adm.reset()
        self._alpha = 0.0
        self._blending = False
        self._ready = True

    def take_over(self, other: CollaborativeController) -> None:
        """Continue from another controller's state (runtime switch without a jump).

        Copies the reference pose, v_adm and both windows (this controller keeps its own
        parameters) and blends alpha from ``other``'s last value over ``switch_blend_s``.

        Args:
            other: The controller that was running until now.
        """
        self._gen.copy_state_from(other._gen)
        self._adm.reset(other._adm.v)
        self._ready = other._ready
        self._alpha = other._alpha
        self._blend_from = other._alpha
        self._blend_elapsed = 0.0
        self._blending = self._params.switch_blend_s > 0.0

    # ------------------------------------------------------------------ per step
    def update(self, F_H: npt.ArrayLike, v_h: npt.ArrayLike, dt: float | None = None) -> Reference:
        """One control step: admittance, alpha, v_d and x_d.

        Args:
            F_H: Human force in the world frame [N], Shape (3,) (:class:`WrenchPipeline`).
            v_h: Human hand velocity in the world frame [m/s], Shape (3,) (MoCap).
            dt: Control period [s]; the nominal one when omitted.

        Returns:
            The reference for the whole-body controller.

        Raises:
            RuntimeError: Before :meth:`reset` (the reference pose would be undefined).
        """
        if not self._ready:
            raise RuntimeError("call reset(p_world_ee, quat_wxyz_ee) once the grasp is established")
        dt_k = self._dt if dt is None else float(dt)
        f = F_H.tolist() if type(F_H) is np.ndarray else np.asarray(F_H, dtype=float).tolist()
        va = self._adm.update_list(f, dt_k)
        vh = v_h.tolist() if type(v_h) is np.ndarray else np.asarray(v_h, dtype=float).tolist()
        gen = self._gen
        alpha_est = gen.estimate_alpha(va, vh, dt_k)
        alpha = self._alpha_target(alpha_est)
        if self._blending:
            self._blend_elapsed += dt_k
            w = self._blend_elapsed / self._params.switch_blend_s
            if w >= 1.0:
                self._blending = False
            else:
                alpha = self._blend_from + w * (alpha - self._blend_from)
        self._alpha = alpha
        v_d = [va[0] + alpha * vh[0], va[1] + alpha * vh[1], va[2] + alpha * vh[2]]
        gen.integrate(v_d, dt_k)
        return Reference(
            alpha,
            alpha_est,
            np.array(va),
            np.array(vh),
            np.array(v_d),
            gen.p_world_d,
            gen.quat_wxyz_d,
            np.array([*v_d, 0.0, 0.0, 0.0]),
        )


class ACI(CollaborativeController):
    r"""Adaptive Collaborative Interface: :math:`v_d = v_{adm} + \hat\alpha v_h` (eqs. 3–6)."""

    name: ClassVar[str] = "aci"

    def _alpha_target(self, alpha_est: float) -> float:
        return alpha_est


class AdmittanceOnly(CollaborativeController):
    r"""The paper's baseline: :math:`v_d = v_{adm}` with the same M and D.

    The alpha estimate still runs (``Reference.alpha_est``, for display and so a switch to the
    ACI starts from full windows); ``Reference.alpha`` is 0 (after a switch blend).
    """

    name: ClassVar[str] = "admittance"

    def _alpha_target(self, alpha_est: float) -> float:
        return 0.0


_CONTROLLERS: dict[str, type[CollaborativeController]] = {
    ACI.name: ACI,
    AdmittanceOnly.name: AdmittanceOnly,
}

CONTROLLER_NAMES: tuple[str, ...] = tuple(_CONTROLLERS)
"""Names accepted by :func:`make_controller`: ``("aci", "admittance")``."""


def make_controller(
    name: str, params: ControllerParams | None = None, dt: float = 0.002
) -> CollaborativeController:
    """Build a controller by name.

    Args:
        name: One of :data:`CONTROLLER_NAMES` (``"aci"``, ``"admittance"``).
        params: Shared parameters (paper defaults when omitted).
        dt: Nominal control period [s].

    Returns:
        A new controller; call :meth:`CollaborativeController.reset` before ``update``.

    Raises:
        ValueError: For an unknown name (the message lists the valid ones).
    """
    try:
        cls = _CONTROLLERS[name]
    except (KeyError, TypeError):
        valid = ", ".join(repr(n) for n in CONTROLLER_NAMES)
        raise ValueError(f"unknown controller {name!r}; valid names: {valid}") from None
    return cls(params, dt)


def switch_controller(
    current: CollaborativeController, name: str, params: ControllerParams | None = None
) -> CollaborativeController:
    """Replace a running controller by another one that takes over its state.

    Args:
        current: The running controller.
        name: Name of the new controller (see :func:`make_controller`).
        params: Its parameters; ``current.params`` when omitted.

    Returns:
        The new controller (``current`` is left untouched).
    """
    new = make_controller(name, current.params if params is None else params, current.dt)
    new.take_over(current)
    return new
