"""Pure control laws of cocarry (no I/O): wrench pipeline, admittance, reference generator, ACI,
whole-body QP and safety monitor. Derivations: ``docs/control.md``."""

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
    WholeBodyParams,
    WholeBodyResult,
    damping_factor,
    inverse_right_jacobian_so3,
)
from .wrench import (
    GRAVITY_M_S2,
    WrenchParams,
    WrenchPipeline,
    apply_deadband,
    lowpass_coefficient,
)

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
