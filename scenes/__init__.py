"""MuJoCo worlds for cocarry: the Kairos-like robot, the human hand and the carried objects.

Modules (``cocarry.scenes.*``): ``robot`` (robot MJCF, UR16e DH, servo interface), ``objects``
(the capsule-chain object family and its runtime deformability), ``human`` (the hand on an arm
impedance), ``world`` (MjSpec assembly, the ``World`` handle) and ``mocap`` (the MoCap
measurement of the hand). Parameter values and why: ``docs/calibration.md``.

The names below are re-exported lazily (PEP 562): ``cocarry.scenes.X`` imports X's module on
first access, so importing one module (e.g. :mod:`.objects`) does not load the others.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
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

_EXPORTS: dict[str, tuple[str, ...]] = {
    "human": ("HumanArmParams",),
    "mocap": ("MocapParams", "MocapSensor"),
    "objects": (
        "DEFORMABILITY_OF_PRESET",
        "OBJECT_PRESETS",
        "PRESET_NAMES",
        "ObjectChain",
        "ObjectParams",
        "bending_from_deformability",
        "object_preset",
    ),
    "robot": (
        "ARM_JOINTS",
        "BASE_JOINTS",
        "ROBOT_JOINTS",
        "ROBOT_SCENE_XML",
        "ROBOT_XML",
        "UR16E_DH",
        "ArmServo",
        "home_qpos",
        "load_robot_model",
        "ur16e_dh_fk",
    ),
    "world": ("GripParams", "World", "WorldIds", "build_world_spec", "scene_xml_path"),
}
"""Submodule -> the names this package re-exports from it."""

_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}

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
