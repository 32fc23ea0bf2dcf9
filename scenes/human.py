"""The human hand: a body that follows a target through an impedance standing for the arm.

Model
-----
``human_hand`` is a child of the world with three slide joints ``human_x``, ``human_y``,
``human_z`` along the world axes. Their ``ref`` equals the hand's build position, so
``qpos`` of the slides *is* the hand's world position [m] and the model's ``qpos0`` already
puts the hand there. Three ``<position>`` actuators of the same names stand for the
human arm: ``force = kp (ctrl - q) - kv q̇`` with ``ctrl`` = the target's world position,
kp = the arm stiffness (default 500 N/m) and kv = its damping (default 40 N·s/m); the hand
(effective endpoint mass 1 kg) is gravity-compensated (``gravcomp = 1``), so with no load it
rests on its target. A ball joint ``human_wrist`` with a rotational spring-damper (default
20 N·m/rad, 0.5 N·m·s/rad) stands for the wrist and grip, so the hand's hold on the object
is compliant in rotation too. The object is held at site ``human_grip`` (the hand's
origin; its orientation is given at build time so that at ``qpos0`` it matches the object's
end frame and the wrist spring is relaxed).

The mocap body ``human_target`` (translucent ghost, no collision) shows the target; the
app moves it together with the actuators' ctrl (:func:`set_human_target`). The hand's
actual motion (not the target's) is what the MoCap system measures as ``v_h``.

Stiffness and damping can be changed at runtime (:func:`set_human_impedance`: actuator
``gainprm``/``biasprm``).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

__all__ = [
    "HUMAN_ACTUATORS",
    "HUMAN_JOINTS",
    "HumanArmParams",
    "HumanIndex",
    "add_human",
    "set_human_impedance",
    "set_human_target",
]

HUMAN_JOINTS = ("human_x", "human_y", "human_z")
"""Slide joints of the hand along world x, y, z (qpos = world position [m])."""
HUMAN_ACTUATORS = HUMAN_JOINTS
"""Position actuators (the arm impedance), ctrl = target world position [m]."""


@dataclasses.dataclass(frozen=True)
class HumanArmParams:
    """The human arm as an impedance between the target and the hand."""

    stiffness_n_m: float = 500.0
    """Arm stiffness per world axis (actuator kp) [N/m]."""
    damping_ns_m: float = 40.0
    """Arm damping per world axis (actuator kv) [N·s/m] (damping ratio ≈ 0.9 with 1 kg)."""
    hand_mass_kg: float = 1.0
    """Effective endpoint mass of hand and forearm (gravity-compensated) [kg]."""
    wrist_stiffness_nm_rad: float = 20.0
    """Rotational stiffness of wrist and grip (ball joint spring) [N·m/rad]."""
    wrist_damping_nms_rad: float = 0.5
    """Rotational damping of wrist and grip [N·m·s/rad]."""
    max_force_n: float = 250.0
    """Force limit of each arm actuator [N] (what one human arm can push/pull)."""

    def __post_init__(self) -> None:
        for field in (
            "stiffness_n_m",
            "hand_mass_kg",
            "wrist_stiffness_nm_rad",
            "max_force_n",
        ):
            if not getattr(self, field) > 0:
                raise ValueError(f"{field} must be > 0, got {getattr(self, field)}")
        for field in ("damping_ns_m", "wrist_damping_nms_rad"):
            if not getattr(self, field) >= 0:
                raise ValueError(f"{field} must be >= 0, got {getattr(self, field)}")


def add_human(
    spec: mujoco.MjSpec,
    params: HumanArmParams,
    p_world_hand: np.ndarray | tuple[float, float, float],
    quat_world_grip: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjsBody:
    """Add the hand, its arm actuators and the target ghost to ``spec``.

    Args:
        spec: The world spec (modified in place).
        params: Arm impedance and hand parameters.
        p_world_hand: Build (and qpos0) position of the hand [m], Shape (3,).
        quat_world_grip: Orientation of site ``human_grip`` (wxyz), Shape (4,): the object
            end's orientation at qpos0, so that the wrist is relaxed there.

    Returns:
        The ``human_hand`` body.
    """
    p = np.asarray(p_world_hand, dtype=float)
    m = params.hand_mass_kg
    # Inertia of a 0.09 x 0.1 x 0.03 m box of mass m (a hand), about its centre = the grip.
    inertia = m / 12.0 * np.array([0.1**2 + 0.03**2, 0.09**2 + 0.03**2, 0.09**2 + 0.1**2])
    hand = spec.worldbody.add_body(name="human_hand", pos=p.tolist(), gravcomp=1.0)
    # Set after creation: passed to add_body, to_xml() drops the explicit inertial.
    hand.explicitinertial = True
    hand.mass = m
    hand.inertia = inertia.tolist()
    hand.ipos = [0.0, 0.0, 0.0]
    for name, axis, ref in zip(HUMAN_JOINTS, np.eye(3), p, strict=True):
        hand.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis.tolist(),
                       ref=float(ref))  # fmt: skip
    hand.add_joint(
        name="human_wrist", type=mujoco.mjtJoint.mjJNT_BALL,
        stiffness=[params.wrist_stiffness_nm_rad, 0.0, 0.0],
        damping=[params.wrist_damping_nms_rad, 0.0, 0.0],
    )  # fmt: skip
    skin = [0.93, 0.75, 0.62, 1.0]
    hand.add_geom(name="human_palm", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[0.045, 0.05, 0.015], pos=[0.0, 0.0, 0.03], rgba=skin, contype=0,
                  conaffinity=0, density=0, group=1)  # fmt: skip
    hand.add_geom(name="human_fingers", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  size=[0.018, 0.045, 0.0], pos=[0.0, 0.0, -0.005],
                  quat=[0.70710678, 0.70710678, 0.0, 0.0], rgba=skin, contype=0,
                  conaffinity=0, density=0, group=1)  # fmt: skip
    hand.add_geom(name="human_forearm", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  fromto=[0.06, 0.0, 0.035, 0.3, 0.0, 0.12], size=[0.03, 0.0, 0.0],
                  rgba=skin, contype=0, conaffinity=0, density=0, group=1)  # fmt: skip
    hand.add_site(name="human_grip", quat=list(quat_world_grip), size=[0.01, 0, 0], group=4)
    target = spec.worldbody.add_body(name="human_target", pos=p.tolist(), mocap=True)
    target.add_geom(name="human_target_ghost", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[0.035, 0, 0], rgba=[0.2, 0.6, 1.0, 0.3], contype=0, conaffinity=0,
                    density=0, group=1)  # fmt: skip
    for name in HUMAN_ACTUATORS:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=params.stiffness_n_m, kv=params.damping_ns_m)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-params.max_force_n, params.max_force_n]
    return hand


@dataclasses.dataclass(frozen=True)
class HumanIndex:
    """Ids of the human's elements in a compiled model."""

    hand_body: int
    target_body: int
    mocap_id: int
    grip_site: int
    actuators: np.ndarray
    """Actuator ids of human_x/y/z, Shape (3,)."""
    qpos_adr: np.ndarray
    """qpos addresses of the slides (= hand world position), Shape (3,)."""
    dof_adr: np.ndarray
    """dof addresses of the slides (= hand world velocity), Shape (3,)."""

    @staticmethod
    def from_model(model: mujoco.MjModel) -> HumanIndex:
        """Look the human's names up in ``model``."""

        def _id(obj: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, obj, name)
            if i < 0:
                raise ValueError(f"model has no {obj.name[6:].lower()} {name!r}")
            return i

        jids = [_id(mujoco.mjtObj.mjOBJ_JOINT, n) for n in HUMAN_JOINTS]
        target = _id(mujoco.mjtObj.mjOBJ_BODY, "human_target")
        return HumanIndex(
            hand_body=_id(mujoco.mjtObj.mjOBJ_BODY, "human_hand"),
            target_body=target,
            mocap_id=int(model.body_mocapid[target]),
            grip_site=_id(mujoco.mjtObj.mjOBJ_SITE, "human_grip"),
            actuators=np.array([_id(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in HUMAN_ACTUATORS]),
            qpos_adr=model.jnt_qposadr[jids].copy(),
            dof_adr=model.jnt_dofadr[jids].copy(),
        )


def set_human_target(
    model: mujoco.MjModel, data: mujoco.MjData, index: HumanIndex, p_world_target: np.ndarray
) -> None:
    """Move the hand's target (actuator ctrl and the ghost) to ``p_world_target`` [m]."""
    del model
    p = np.asarray(p_world_target, dtype=float)
    data.ctrl[index.actuators] = p
    data.mocap_pos[index.mocap_id] = p


def set_human_impedance(
    model: mujoco.MjModel, index: HumanIndex, stiffness_n_m: float, damping_ns_m: float
) -> None:
    """Change the arm stiffness [N/m] and damping [N·s/m] at runtime (all three axes)."""
    if not stiffness_n_m > 0 or not damping_ns_m >= 0:
        raise ValueError(
            f"need stiffness_n_m > 0 and damping_ns_m >= 0, got {stiffness_n_m}, {damping_ns_m}"
        )
    a = index.actuators
    model.actuator_gainprm[a, 0] = stiffness_n_m
    model.actuator_biasprm[a, 1] = -stiffness_n_m
    model.actuator_biasprm[a, 2] = -damping_ns_m
