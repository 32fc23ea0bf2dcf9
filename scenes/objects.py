"""The carried object: one capsule-chain family whose deformability is a parameter.

A chain of ``n_segments`` capsules of length ``l = L / N`` along the object's local +x axis.
Neighbours are joined by a hinge pair: ``obj_jv<i>`` about the local y axis (vertical bending)
and ``obj_jl<i>`` about the local z axis (lateral bending). No stretch or twist DoF: the object
is inextensible, so a pull transmits like a rigid body whatever the bending stiffness. Each hinge
is a linear spring-damper with its own EI per axis (a flat strip is soft vertically, stiff
sideways):

    k = EI · N / L            [N·m/rad]   (discretised Euler-Bernoulli beam, EI in N·m²)
    c = max(c_min, r · k)     [N·m·s/rad]

``c >= k · dt`` keeps even the stiffest chain stable at dt = 2 ms (under ``implicitfast``; the
full world uses ``discrete``, see :mod:`cocarry.scenes.world`); the floor ``c_min`` keeps a soft
chain in compression from folding faster than the step resolves. Sag, buckling on push and a taut
rope on pull come from this physics, not from scripted forces (``tests/test_objects.py`` checks
a cantilever against the discrete beam ``P l³/EI Σ j²`` within 1 %). Presets ``rigid``,
``partial``, ``rope`` sit at deformability d = 0, 0.5, 1; ``log EI`` is linear in d between
them. :class:`ObjectChain` changes stiffness at runtime without recompiling (it writes
``model.jnt_stiffness``, ``dof_damping``) and without a force spike (on stiffening the rest shape
``qpos_spring`` is set to the current shape, then relaxes to straight). Values and why:
``docs/calibration.md``.

Names: bodies ``obj_seg<i>``, geoms ``obj_geom<i>``, joints ``obj_jv<i>`` / ``obj_jl<i>``
(i = 1 .. N-1), sites ``obj_end_robot`` (s = 0), ``obj_end_human`` (s = L), markers
``marker_robot`` (s = inset) and ``marker_human`` (s = L - inset). The object's frame is that of
``obj_seg0``: origin at the robot end, x along the object.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import mujoco
import numpy as np

__all__ = [
    "DEFORMABILITY_OF_PRESET",
    "OBJECT_PRESETS",
    "PRESET_NAMES",
    "ObjectChain",
    "ObjectParams",
    "add_object",
    "bending_from_deformability",
    "joint_damping",
    "joint_stiffness",
    "object_preset",
    "params_at_deformability",
]


@dataclasses.dataclass(frozen=True)
class ObjectParams:
    """Physical parameters of a capsule-chain object (see the module docstring)."""

    name: str = "partial"
    """Label (preset name, or ``"custom"``)."""
    length_m: float = 1.1
    """Length L between the two grasp points (the chain's ends) [m]."""
    mass_kg: float = 1.0
    """Total mass, spread evenly over the segments [kg]."""
    radius_m: float = 0.015
    """Capsule radius (visual and floor contact) [m]."""
    n_segments: int = 16
    """Number of capsules N (N - 1 hinge pairs). Changing it changes the topology."""
    ei_vertical_nm2: float = 0.7
    """Bending stiffness about the local y axis (sag, lift/lower, push buckling) [N·m²]."""
    ei_lateral_nm2: float = 120.0
    """Bending stiffness about the local z axis (sideways) [N·m²]."""
    damping_per_stiffness_s: float = 0.01
    """Joint damping per unit joint stiffness r in ``c = max(c_min, r k)`` [s]."""
    min_damping_nms_rad: float = 0.05
    """Lower bound c_min of the joint damping [N·m·s/rad]: internal friction of a soft chain.
    It bounds how fast a light chain in compression folds (zig-zag growth ≈ P l / (c + I/dt)
    per step); a tenth of it lets the rope fold faster than the 2 ms step resolves after a
    switch under load (``docs/calibration.md``, "The rope's hinge damping")."""
    marker_inset_m: float = 0.05
    """Distance of the marker sites in from each end [m]."""
    hold_slack_m: float = 0.0
    """How much closer than ``length_m`` a person holds the two ends at rest [m]: a rope is
    carried hanging, not stretched (a straight inextensible rope would be under several
    newtons of tension that the F/T tare hides and a push releases). 0 for stiff objects."""
    rgba: tuple[float, float, float, float] = (0.85, 0.45, 0.15, 1.0)
    """Colour of the capsules."""

    def __post_init__(self) -> None:
        if not self.length_m > 0:
            raise ValueError(f"length_m must be > 0, got {self.length_m}")
        if not self.mass_kg > 0:
            raise ValueError(f"mass_kg must be > 0, got {self.mass_kg}")
        if not 0 < self.radius_m < self.length_m / 2:
            raise ValueError(f"radius_m must be in (0, length_m / 2), got {self.radius_m}")
        if not (isinstance(self.n_segments, int) and 2 <= self.n_segments <= 200):
            raise ValueError(f"n_segments must be an int in [2, 200], got {self.n_segments}")
        for field in ("ei_vertical_nm2", "ei_lateral_nm2"):
            value = getattr(self, field)
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"{field} must be finite and > 0, got {value}")
        if not self.damping_per_stiffness_s >= 0.004:
            raise ValueError(
                "damping_per_stiffness_s must be >= 0.004 s (2 dt: implicitfast stability), "
                f"got {self.damping_per_stiffness_s}"
            )
        if not self.min_damping_nms_rad > 0:
            raise ValueError(f"min_damping_nms_rad must be > 0, got {self.min_damping_nms_rad}")
        if not 0 <= self.hold_slack_m < self.length_m / 2:
            raise ValueError(f"hold_slack_m must be in [0, length_m / 2), got {self.hold_slack_m}")
        if not 0 <= self.marker_inset_m < self.length_m / 2:
            raise ValueError(
                f"marker_inset_m must be in [0, length_m / 2), got {self.marker_inset_m}"
            )

    @property
    def segment_length_m(self) -> float:
        """Length of one capsule l = L / N [m]."""
        return self.length_m / self.n_segments

    def same_topology(self, other: ObjectParams) -> bool:
        """True when ``other`` differs only in what can change at runtime (bending, damping,
        mass, hold slack, colour, name)."""
        keep = ("length_m", "radius_m", "n_segments", "marker_inset_m")
        return all(getattr(self, f) == getattr(other, f) for f in keep)


OBJECT_PRESETS: Mapping[str, ObjectParams] = {
    "rigid": ObjectParams(
        name="rigid", ei_vertical_nm2=7000.0, ei_lateral_nm2=7000.0, rgba=(0.75, 0.77, 0.8, 1.0)
    ),
    "partial": ObjectParams(name="partial", ei_vertical_nm2=0.7, ei_lateral_nm2=120.0),
    "rope": ObjectParams(
        name="rope",
        mass_kg=0.25,
        ei_vertical_nm2=1e-3,
        ei_lateral_nm2=1e-3,
        hold_slack_m=0.2,
        rgba=(0.9, 0.8, 0.35, 1.0),
    ),
}
"""The three presets of the paper (rigid aluminium profile, the partial strip, rope)."""

PRESET_NAMES: tuple[str, ...] = tuple(OBJECT_PRESETS)
"""Valid preset names, from rigid to rope."""

DEFORMABILITY_OF_PRESET: Mapping[str, float] = {"rigid": 0.0, "partial": 0.5, "rope": 1.0}
"""Where each preset sits on the continuous deformability axis d in [0, 1]."""


def object_preset(name: str) -> ObjectParams:
    """The preset called ``name``.

    Raises:
        ValueError: ``name`` is not one of :data:`PRESET_NAMES`.
    """
    try:
        return OBJECT_PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown object preset {name!r}; valid presets: {', '.join(PRESET_NAMES)}"
        ) from None


def bending_from_deformability(d: float) -> tuple[float, float]:
    """Bending stiffness (EI vertical, EI lateral) [N·m²] at deformability ``d`` in [0, 1].

    ``log EI`` is piecewise linear in ``d`` through the presets (rigid at 0, partial at 0.5,
    rope at 1), per axis.

    Raises:
        ValueError: ``d`` outside [0, 1].
    """
    if not (0.0 <= d <= 1.0):
        raise ValueError(f"deformability d must be in [0, 1], got {d}")
    anchors = sorted((DEFORMABILITY_OF_PRESET[n], OBJECT_PRESETS[n]) for n in PRESET_NAMES)
    ds = np.array([a[0] for a in anchors])
    log_v = np.log([a[1].ei_vertical_nm2 for a in anchors])
    log_l = np.log([a[1].ei_lateral_nm2 for a in anchors])
    return float(np.exp(np.interp(d, ds, log_v))), float(np.exp(np.interp(d, ds, log_l)))


def params_at_deformability(d: float, base: ObjectParams | None = None) -> ObjectParams:
    """``base`` (default: the partial preset) with the bending stiffness of deformability d."""
    base = OBJECT_PRESETS["partial"] if base is None else base
    ei_v, ei_l = bending_from_deformability(d)
    return dataclasses.replace(base, name="custom", ei_vertical_nm2=ei_v, ei_lateral_nm2=ei_l)


def joint_stiffness(params: ObjectParams) -> tuple[float, float]:
    """Hinge stiffness (vertical, lateral) ``k = EI N / L`` [N·m/rad]."""
    scale = params.n_segments / params.length_m
    return params.ei_vertical_nm2 * scale, params.ei_lateral_nm2 * scale


def joint_damping(params: ObjectParams, stiffness_nm_rad: float) -> float:
    """Hinge damping ``c = max(c_min, r k)`` [N·m·s/rad] for a hinge of stiffness k."""
    return max(params.min_damping_nms_rad, params.damping_per_stiffness_s * stiffness_nm_rad)


def add_object(
    parent: mujoco.MjsBody,
    params: ObjectParams,
    *,
    pos: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    quat: np.ndarray | tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjsBody:
    """Add the chain under ``parent`` with its robot end at ``pos``/``quat`` (parent frame).

    The chain is straight along the root's +x axis at qpos = 0. The root body ``obj_seg0``
    gets no joint here: the caller decides how the robot end is held (e.g. a compliant
    grip joint, or a free joint for a standalone test).

    Args:
        parent: Body to hang the chain from.
        params: Object parameters.
        pos: Position of the robot end in the parent frame [m], Shape (3,).
        quat: Orientation of the object frame in the parent frame (wxyz), Shape (4,).

    Returns:
        The root body ``obj_seg0``.
    """
    n, seg = params.n_segments, params.segment_length_m
    k_v, k_l = joint_stiffness(params)
    c_v, c_l = joint_damping(params, k_v), joint_damping(params, k_l)
    marker_s = {"marker_robot": params.marker_inset_m,
                "marker_human": params.length_m - params.marker_inset_m}  # fmt: skip
    root = body = parent
    for i in range(n):
        body = body.add_body(
            name=f"obj_seg{i}",
            pos=list(pos) if i == 0 else [seg, 0.0, 0.0],
            quat=list(quat) if i == 0 else [1.0, 0.0, 0.0, 0.0],
        )
        if i == 0:
            root = body
        else:
            body.add_joint(
                name=f"obj_jv{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0],
                stiffness=[k_v, 0.0, 0.0], damping=[c_v, 0.0, 0.0],
            )  # fmt: skip
            body.add_joint(
                name=f"obj_jl{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 0.0, 1.0],
                stiffness=[k_l, 0.0, 0.0], damping=[c_l, 0.0, 0.0],
            )  # fmt: skip
        # Collides with the floor only (contype 4 matches no robot/object conaffinity).
        body.add_geom(
            name=f"obj_geom{i}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0.0, 0.0, 0.0, seg, 0.0, 0.0], size=[params.radius_m, 0.0, 0.0],
            mass=params.mass_kg / n, rgba=list(params.rgba), contype=4, conaffinity=1,
            condim=3, group=1,
        )  # fmt: skip
        if i == 0:
            body.add_site(name="obj_end_robot", pos=[0.0, 0.0, 0.0], size=[0.008, 0, 0],
                          group=4)  # fmt: skip
        if i == n - 1:
            body.add_site(name="obj_end_human", pos=[seg, 0.0, 0.0], size=[0.008, 0, 0],
                          group=4)  # fmt: skip
        for name, s in marker_s.items():
            j = min(int(s // seg), n - 1)
            if j == i:
                body.add_site(
                    name=name, pos=[s - i * seg, 0.0, 0.0], size=[params.radius_m * 1.4, 0, 0],
                    type=mujoco.mjtGeom.mjGEOM_SPHERE, rgba=[0.1, 0.8, 0.3, 1.0], group=2,
                )  # fmt: skip
    return root


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


class ObjectChain:
    """Runtime handle on a compiled chain: indices, bending stiffness and rest-shape ramp.

    Args:
        model: A compiled model containing the chain built by :func:`add_object`.
        params: The parameters it was built with.
        relax_s: Time over which a rest shape set by a stiffening is ramped back to
            straight [s].
    """

    def __init__(self, model: mujoco.MjModel, params: ObjectParams, relax_s: float = 2.0):
        if not relax_s > 0:
            raise ValueError(f"relax_s must be > 0, got {relax_s}")
        self.params = params
        self.relax_s = relax_s
        n = params.n_segments
        names_v = [f"obj_jv{i}" for i in range(1, n)]
        names_l = [f"obj_jl{i}" for i in range(1, n)]
        ids = []
        for name in names_v + names_l:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ValueError(f"model has no joint {name!r}: not built from {params}")
            ids.append(jid)
        self.jnt_ids = np.array(ids, dtype=int)
        """Joint ids, vertical joints first then lateral, Shape (2 (N-1),)."""
        self.n_vertical = n - 1
        self.qpos_adr = model.jnt_qposadr[self.jnt_ids].copy()
        self.dof_adr = model.jnt_dofadr[self.jnt_ids].copy()
        self.body_ids = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"obj_seg{i}") for i in range(n)]
        )
        self.geom_ids = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obj_geom{i}") for i in range(n)]
        )
        self._ramp_from: np.ndarray | None = None
        self._ramp_t = 0.0

    @property
    def ei_nm2(self) -> tuple[float, float]:
        """Current (EI vertical, EI lateral) [N·m²]."""
        return self.params.ei_vertical_nm2, self.params.ei_lateral_nm2

    @property
    def relaxing(self) -> bool:
        """True while the rest shape is still being ramped back to straight."""
        return self._ramp_from is not None

    def bending_angles(self, data: mujoco.MjData) -> np.ndarray:
        """Current hinge angles [rad], vertical then lateral, Shape (2 (N-1),)."""
        return data.qpos[self.qpos_adr].copy()

    def set_params(self, model: mujoco.MjModel, data: mujoco.MjData, params: ObjectParams) -> None:
        """Apply ``params``' bending stiffness and damping at runtime (no recompile, no spike).

        When any hinge gets stiffer, the rest shape is first set to the current shape and
        then ramped back to straight over ``relax_s`` by :meth:`step`.

        Raises:
            ValueError: ``params`` has another topology (see :meth:`ObjectParams.same_topology`).

        A different mass is applied at once (the F/T bias changes: re-tare afterwards).
        """
        if not params.same_topology(self.params):
            raise ValueError(
                "params change the chain's topology (length, radius, n_segments, ...): "
                "rebuild the model instead"
            )
        k_v, k_l = joint_stiffness(params)
        nv = self.n_vertical
        k = np.concatenate([np.full(nv, k_v), np.full(nv, k_l)])
        c = np.array([joint_damping(params, ki) for ki in k])
        if np.any(k > model.jnt_stiffness[self.jnt_ids] * (1 + 1e-9)):
            self.adopt_current_shape(model, data)
        model.jnt_stiffness[self.jnt_ids] = k
        model.dof_damping[self.dof_adr] = c
        model.geom_rgba[self.geom_ids] = params.rgba
        if params.mass_kg != self.params.mass_kg:
            self._set_mass(model, params.mass_kg)
        self.params = params

    def _set_mass(self, model: mujoco.MjModel, mass_kg: float) -> None:
        """Spread ``mass_kg`` over the segments at runtime (inertia scaled with it)."""
        scale = mass_kg / float(model.body_mass[self.body_ids].sum())
        model.body_mass[self.body_ids] *= scale
        model.body_inertia[self.body_ids] *= scale
        # Derived constants (subtree masses, ...) on a scratch MjData: mj_setConst moves
        # the data it is given to qpos0.
        mujoco.mj_setConst(model, mujoco.MjData(model))

    def adopt_current_shape(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Make the current shape the rest shape, then ramp it back to straight (``relax_s``)."""
        self._ramp_from = data.qpos[self.qpos_adr].copy()
        self._ramp_t = 0.0
        model.qpos_spring[self.qpos_adr] = self._ramp_from

    def set_bending(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        ei_vertical_nm2: float,
        ei_lateral_nm2: float,
    ) -> None:
        """Change only the bending stiffness [N·m²] at runtime (see :meth:`set_params`)."""
        self.set_params(
            model,
            data,
            dataclasses.replace(
                self.params,
                name="custom",
                ei_vertical_nm2=ei_vertical_nm2,
                ei_lateral_nm2=ei_lateral_nm2,
            ),
        )

    def set_deformability(self, model: mujoco.MjModel, data: mujoco.MjData, d: float) -> None:
        """Set the bending stiffness of deformability ``d`` in [0, 1] (see the module doc)."""
        self.set_bending(model, data, *bending_from_deformability(d))

    def step(self, model: mujoco.MjModel, dt: float) -> None:
        """Advance the rest-shape ramp by ``dt`` [s]; call once per physics step."""
        if self._ramp_from is None:
            return
        self._ramp_t += dt
        w = 1.0 - _smoothstep(self._ramp_t / self.relax_s)
        model.qpos_spring[self.qpos_adr] = w * self._ramp_from
        if self._ramp_t >= self.relax_s:
            self._ramp_from = None

    def reset_rest_shape(self, model: mujoco.MjModel) -> None:
        """Make the rest shape straight at once and stop any ramp."""
        model.qpos_spring[self.qpos_adr] = 0.0
        self._ramp_from = None
