"""Pure control laws of cocarry (no I/O): wrench pipeline, admittance, reference generator, ACI,
whole-body QP and safety monitor. Derivations: ``docs/control.md``.

The whole-body QP's names are re-exported lazily (PEP 562): ``cocarry.controllers.X`` imports
:mod:`.whole_body` (mink and its solvers) on first access, so the command line and the
parameters never load them. Everything else here needs only numpy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from .aci import (
    ACI,
    CONTROLLER_NAMES,
    AdmittanceOnly,
    CollaborativeController,
    ControllerParams,
    Reference,
    make_controller,
    switch_controller,
)
from .admittance import Admittance, AdmittanceParams
from .reference import (
    ReferenceGenerator,
    ReferenceParams,
    SlidingWindowIntegral,
    adaptive_index,
    quat_wxyz_to_matrix,
)
from .safety import (
    UR16E_MAX_JOINT_SPEED_RAD_S,
    SafetyMonitor,
    SafetyOutput,
    SafetyParams,
    SafetyState,
)
from .whole_body_params import WholeBodyParams
from .wrench import (
    GRAVITY_M_S2,
    WrenchParams,
    WrenchPipeline,
    apply_deadband,
    lowpass_coefficient,
)

if TYPE_CHECKING:
    from .whole_body import (
        PoseVelocityTask,
        WholeBodyController,
        WholeBodyResult,
        damping_factor,
        inverse_right_jacobian_so3,
    )

_LAZY_MODULE = "whole_body"
"""The one submodule imported on first access (its ``__all__`` are the lazy names)."""

__all__ = [
    "ACI",
    "CONTROLLER_NAMES",
    "GRAVITY_M_S2",
    "UR16E_MAX_JOINT_SPEED_RAD_S",
    "Admittance",
    "AdmittanceOnly",
    "AdmittanceParams",
    "CollaborativeController",
    "ControllerParams",
    "PoseVelocityTask",
    "Reference",
    "ReferenceGenerator",
    "ReferenceParams",
    "SafetyMonitor",
    "SafetyOutput",
    "SafetyParams",
    "SafetyState",
    "SlidingWindowIntegral",
    "WholeBodyController",
    "WholeBodyParams",
    "WholeBodyResult",
    "WrenchParams",
    "WrenchPipeline",
    "adaptive_index",
    "apply_deadband",
    "damping_factor",
    "inverse_right_jacobian_so3",
    "lowpass_coefficient",
    "make_controller",
    "quat_wxyz_to_matrix",
    "switch_controller",
]


def __getattr__(name: str) -> Any:
    """A name of :mod:`.whole_body`, the module imported on first access (then cached here)."""
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_LAZY_MODULE}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
