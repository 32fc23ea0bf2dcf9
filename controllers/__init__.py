"""Pure control laws of cocarry (no I/O): wrench pipeline, admittance, reference generator, ACI,
whole-body QP and safety monitor. Derivations: ``docs/control.md``.

The names below are re-exported lazily (PEP 562): ``cocarry.controllers.X`` imports X's module
on first access, so importing one light module (e.g. :mod:`.aci` for the CLI's parameters)
never loads the whole-body QP's mink and solvers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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
    from .whole_body import (
        PlainMinkWholeBody,
        PoseVelocityTask,
        WholeBodyController,
        WholeBodyResult,
        damping_factor,
        inverse_right_jacobian_so3,
    )
    from .whole_body_params import WholeBodyParams
    from .wrench import (
        GRAVITY_M_S2,
        WrenchParams,
        WrenchPipeline,
        apply_deadband,
        lowpass_coefficient,
    )

_EXPORTS: dict[str, tuple[str, ...]] = {
    "aci": (
        "ACI",
        "CONTROLLER_NAMES",
        "AdmittanceOnly",
        "CollaborativeController",
        "ControllerParams",
        "Reference",
        "make_controller",
        "switch_controller",
    ),
    "admittance": ("Admittance", "AdmittanceParams"),
    "reference": (
        "ReferenceGenerator",
        "ReferenceParams",
        "SlidingWindowIntegral",
        "adaptive_index",
        "quat_wxyz_to_matrix",
    ),
    "safety": (
        "UR16E_MAX_JOINT_SPEED_RAD_S",
        "SafetyMonitor",
        "SafetyOutput",
        "SafetyParams",
        "SafetyState",
    ),
    "whole_body": (
        "PlainMinkWholeBody",
        "PoseVelocityTask",
        "WholeBodyController",
        "WholeBodyResult",
        "damping_factor",
        "inverse_right_jacobian_so3",
    ),
    "whole_body_params": ("WholeBodyParams",),
    "wrench": (
        "GRAVITY_M_S2",
        "WrenchParams",
        "WrenchPipeline",
        "apply_deadband",
        "lowpass_coefficient",
    ),
}
"""Submodule -> the names this package re-exports from it."""

_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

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
    "PlainMinkWholeBody",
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
    """A re-exported name, its submodule imported on first access (then cached here)."""
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_MODULE_OF})
