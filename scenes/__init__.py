"""MuJoCo worlds for cocarry: the Kairos-like robot, the human hand and the carried objects.

Modules (``cocarry.scenes.*``): ``robot`` (robot MJCF, UR16e DH, servo interface), ``objects``
(the capsule-chain object family and its runtime deformability), ``human`` (the hand on an arm
impedance), ``world`` (MjSpec assembly, the ``World`` handle) and ``mocap`` (the MoCap
measurement of the hand). Parameter values and why: ``docs/calibration.md``.
"""

from .human import HumanArmParams
from .mocap import MocapParams, MocapSensor
from .objects import (
    DEFORMABILITY_OF_PRESET,
    OBJECT_PRESETS,
    PRESET_NAMES,
    ObjectChain,
    ObjectParams,
    bending_from_deformability,
    object_preset,
)
from .robot import (
    ARM_JOINTS,
    BASE_JOINTS,
    ROBOT_JOINTS,
    ROBOT_SCENE_XML,
    ROBOT_XML,
    UR16E_DH,
    ArmServo,
    home_qpos,
    load_robot_model,
    ur16e_dh_fk,
)
from .world import GripParams, World, WorldIds, build_world_spec, scene_xml_path

__all__ = [
    "ARM_JOINTS",
    "BASE_JOINTS",
    "DEFORMABILITY_OF_PRESET",
    "OBJECT_PRESETS",
    "PRESET_NAMES",
    "ROBOT_JOINTS",
    "ROBOT_SCENE_XML",
    "ROBOT_XML",
    "UR16E_DH",
    "ArmServo",
    "GripParams",
    "HumanArmParams",
    "MocapParams",
    "MocapSensor",
    "ObjectChain",
    "ObjectParams",
    "World",
    "WorldIds",
    "bending_from_deformability",
    "build_world_spec",
    "home_qpos",
    "load_robot_model",
    "object_preset",
    "scene_xml_path",
    "ur16e_dh_fk",
]
