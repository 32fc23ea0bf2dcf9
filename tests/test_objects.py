"""The object family: presets, deformability map, chain structure, beam statics, runtime knobs."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from cocarry.scenes.objects import (
    DEFORMABILITY_OF_PRESET,
    OBJECT_PRESETS,
    PRESET_NAMES,
    ObjectChain,
    ObjectParams,
    add_object,
    bending_from_deformability,
    joint_damping,
    joint_stiffness,
    object_preset,
    params_at_deformability,
)


def _cantilever(params: ObjectParams, gravity: bool = False) -> tuple[mujoco.MjModel, ObjectChain]:
    """The chain clamped at its robot end to a fixed mount (no human), standalone."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if not gravity:
        spec.option.gravity = [0.0, 0.0, 0.0]
    mount = spec.worldbody.add_body(name="mount", pos=[0.0, 0.0, 1.0])
    add_object(mount, params)
    model = spec.compile()
    return model, ObjectChain(model, params)


def test_presets_and_unknown_name() -> None:
    assert PRESET_NAMES == ("rigid", "partial", "rope")
    assert object_preset("partial") is OBJECT_PRESETS["partial"]
    with pytest.raises(ValueError, match="rigid, partial, rope"):
        object_preset("jelly")
    rigid = OBJECT_PRESETS["rigid"]
    assert rigid.length_m == pytest.approx(1.1) and rigid.mass_kg == pytest.approx(1.0)
    # The presets differ only in bending: switching is a runtime parameter change.
    for name in PRESET_NAMES:
        assert OBJECT_PRESETS[name].same_topology(rigid)
    partial = OBJECT_PRESETS["partial"]
    assert partial.ei_vertical_nm2 < partial.ei_lateral_nm2  # a flat strip
    assert OBJECT_PRESETS["rope"].ei_vertical_nm2 < 1e-2


@pytest.mark.parametrize(
    "field, value",
    [
        ("length_m", 0.0),
        ("mass_kg", -1.0),
        ("n_segments", 1),
        ("ei_vertical_nm2", 0.0),
        ("ei_lateral_nm2", float("inf")),
        ("damping_per_stiffness_s", 0.001),
        ("marker_inset_m", 0.6),
    ],
)
def test_params_validation(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(ObjectParams(), **{field: value})


def test_deformability_map() -> None:
    for name, d in DEFORMABILITY_OF_PRESET.items():
        p = OBJECT_PRESETS[name]
        ei_v, ei_l = bending_from_deformability(d)
        assert ei_v == pytest.approx(p.ei_vertical_nm2)
        assert ei_l == pytest.approx(p.ei_lateral_nm2)
    # log-linear: halfway between rigid (0) and partial (0.5) is the geometric mean.
    ei_v, ei_l = bending_from_deformability(0.25)
    assert ei_v == pytest.approx(np.sqrt(7000.0 * 0.7))
    assert ei_l == pytest.approx(np.sqrt(7000.0 * 120.0))
    ds = np.linspace(0, 1, 41)
    eis = np.array([bending_from_deformability(d) for d in ds])
    assert np.all(np.diff(eis, axis=0) <= 1e-12), "stiffness falls monotonically with d"
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        bending_from_deformability(1.5)
    p = params_at_deformability(1.0)
    assert p.ei_vertical_nm2 == pytest.approx(OBJECT_PRESETS["rope"].ei_vertical_nm2)


def test_joint_stiffness_and_damping_rule() -> None:
    p = OBJECT_PRESETS["partial"]
    k_v, k_l = joint_stiffness(p)
    assert k_v == pytest.approx(0.7 * 16 / 1.1)
    assert k_l == pytest.approx(120.0 * 16 / 1.1)
    assert joint_damping(p, k_l) == pytest.approx(0.01 * k_l)
    assert joint_damping(p, 1e-3) == pytest.approx(0.05)  # floor c_min


def test_chain_structure() -> None:
    p = OBJECT_PRESETS["partial"]
    model, chain = _cantilever(p)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    n = p.n_segments
    # Only hinges (no stretch, no twist): 2 per joint between segments.
    assert model.njnt == 2 * (n - 1)
    assert all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in range(model.njnt))
    seg_mass = [model.body(f"obj_seg{i}").mass[0] for i in range(n)]
    assert sum(seg_mass) == pytest.approx(p.mass_kg)
    root = data.site("obj_end_robot").xpos
    np.testing.assert_allclose(data.site("obj_end_human").xpos - root, [p.length_m, 0, 0])
    np.testing.assert_allclose(data.site("marker_robot").xpos - root, [0.05, 0, 0], atol=1e-12)
    np.testing.assert_allclose(
        data.site("marker_human").xpos - root, [p.length_m - 0.05, 0, 0], atol=1e-12
    )
    k_v, k_l = joint_stiffness(p)
    np.testing.assert_allclose(model.jnt_stiffness[chain.jnt_ids[: n - 1]], k_v)
    np.testing.assert_allclose(model.jnt_stiffness[chain.jnt_ids[n - 1 :]], k_l)


@pytest.mark.parametrize("axis, force_n", [("vertical", 0.01), ("lateral", 5.0)])
def test_cantilever_tip_deflection_matches_beam_model(axis: str, force_n: float) -> None:
    """A tip load P bends the clamped chain by the discrete beam's P l³/EI Σ j² (≈ P L³/3EI).

    The anisotropy is physical: the partial strip is ≈ 430x stiffer sideways.
    """
    p = OBJECT_PRESETS["partial"]
    model, chain = _cantilever(p)
    # Statics do not depend on damping: overdamp the slow fundamental so it settles fast.
    model.dof_damping[chain.dof_adr] = 1.0 * model.jnt_stiffness[chain.jnt_ids]
    data = mujoco.MjData(model)
    last = model.body(f"obj_seg{p.n_segments - 1}").id
    direction = np.array([0.0, 0.0, -1.0]) if axis == "vertical" else np.array([0.0, 1.0, 0.0])
    ei = p.ei_vertical_nm2 if axis == "vertical" else p.ei_lateral_nm2
    for _ in range(3000):  # 6 s
        # Tip force at the object's end: xfrc_applied acts at the COM, add the moment.
        tip = data.site("obj_end_human").xpos - data.xipos[last]
        data.xfrc_applied[last, :3] = force_n * direction
        data.xfrc_applied[last, 3:] = np.cross(tip, force_n * direction)
        mujoco.mj_step(model, data)
    deflection = float(
        (data.site("obj_end_human").xpos - np.array([p.length_m, 0, 1.0])) @ direction
    )
    seg = p.segment_length_m
    discrete = force_n * seg**3 / ei * sum(j**2 for j in range(1, p.n_segments))
    continuous = force_n * p.length_m**3 / (3 * ei)
    assert deflection == pytest.approx(discrete, rel=0.01)
    assert deflection == pytest.approx(continuous, rel=0.15)
    assert 0.002 < deflection < 0.03  # small-deflection regime


def test_runtime_stiffening_sets_and_relaxes_rest_shape() -> None:
    p = OBJECT_PRESETS["rope"]
    model, chain = _cantilever(p, gravity=True)
    data = mujoco.MjData(model)
    for _ in range(500):  # the rope hangs down from the clamp: strongly bent
        mujoco.mj_step(model, data)
    bent = chain.bending_angles(data)
    assert np.abs(bent).max() > 0.5
    chain.set_deformability(model, data, 0.0)
    assert chain.relaxing
    np.testing.assert_allclose(model.qpos_spring[chain.qpos_adr], bent)
    k_v, k_l = joint_stiffness(OBJECT_PRESETS["rigid"])
    assert k_v == k_l  # the rigid profile is isotropic
    np.testing.assert_allclose(model.jnt_stiffness[chain.jnt_ids], k_v)
    np.testing.assert_allclose(model.dof_damping[chain.dof_adr], 0.01 * k_v)
    # The rest shape returns to straight over relax_s (2 s) with a smoothstep.
    dt = model.opt.timestep
    for _ in range(round(1.0 / dt)):
        chain.step(model, dt)
    np.testing.assert_allclose(model.qpos_spring[chain.qpos_adr], 0.5 * bent, atol=1e-9)
    for _ in range(round(1.0 / dt) + 1):
        chain.step(model, dt)
    assert not chain.relaxing
    np.testing.assert_allclose(model.qpos_spring[chain.qpos_adr], 0.0, atol=1e-12)
    # Softening leaves the rest shape alone.
    data.qpos[chain.qpos_adr] = bent
    chain.set_deformability(model, data, 1.0)
    assert not chain.relaxing
    np.testing.assert_allclose(model.qpos_spring[chain.qpos_adr], 0.0)


def test_runtime_change_rejects_other_topology() -> None:
    p = OBJECT_PRESETS["partial"]
    model, chain = _cantilever(p)
    data = mujoco.MjData(model)
    with pytest.raises(ValueError, match="topology"):
        chain.set_params(model, data, dataclasses.replace(p, n_segments=20))
