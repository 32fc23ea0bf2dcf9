"""The headless closed loop: one :class:`Session` owns the world and every control law.

Each :meth:`Session.step` is one control period (2 ms, 500 Hz by default):

1. apply the commands queued by the UI (thread-safe, at the step boundary);
2. read the wrist F/T sensor -> :class:`~controllers.wrench.WrenchPipeline` -> ``F_H``;
3. measure the human hand with the MoCap model (60 Hz) -> ``v_h``;
4. the collaborative controller (ACI or admittance) -> ``v_adm``, alpha, ``v_d``, ``x_d``;
5. the whole-body QP -> ``q̇_d`` (base + arm);
6. the safety monitor (speed clamps, protective stop);
7. actuators: base velocity set-points, arm servo set-points (``ArmServo``);
8. ``mj_step`` (``control_dt_s / timestep`` physics steps), divergence check;
9. one row in the :class:`~cocarry.app.core.steplog.StepLog`.

Every accepted parameter change gives a notice with the old and new values and their units
(``admittance: M 6 → 8 kg``); while a slider is dragged, at most one per parameter per
:data:`CHANGE_NOTICE_WINDOW_S` of simulated time, the last one with the final value.

The controllers never know which object is carried: they see the F/T reading, the MoCap
measurement and the robot's joint state only. Readers get :meth:`Session.latest` snapshots
and :attr:`Session.log` rows; they never touch ``model``/``data`` of a running session.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import queue
import threading
from collections.abc import Callable
from typing import Annotated, Any

import mujoco
import numpy as np
import tyro

from ...controllers.aci import (
    CONTROLLER_NAMES,
    CollaborativeController,
    ControllerParams,
    make_controller,
    switch_controller,
)
from ...controllers.safety import SafetyMonitor, SafetyParams
from ...controllers.whole_body import WholeBodyController, WholeBodyParams
from ...controllers.wrench import WrenchParams, WrenchPipeline
from ...scenes.human import HumanArmParams
from ...scenes.mocap import MocapParams, MocapSensor
from ...scenes.objects import PRESET_NAMES
from ...scenes.robot import ArmServo, load_robot_model
from ...scenes.world import World
from . import commands as cmd
from .snapshot import Snapshot
from .steplog import COLUMN, StepLog

__all__ = ["CHANGE_NOTICE_WINDOW_S", "Session", "SessionParams", "WorkspaceBox"]

_SAFETY_CODE = {"ok": 0.0, "clamped": 1.0, "protective_stop": 2.0, "qp_failed": 3.0}
_STOP_STATES = ("protective_stop", "qp_failed")


_ZERO9 = np.zeros(9)
_RECORD_LAYOUT = (
    ("step", 1), ("t", 1), ("alpha", 1), ("f_x", 3), ("v_adm_x", 3), ("v_h_x", 3), ("v_d_x", 3),
    ("x_d_x", 3), ("x_ee_x", 3), ("base_x", 3), ("hand_x", 3), ("target_x", 3),
    ("human_f_x", 3), ("marker_robot_x", 3), ("marker_human_x", 3), ("qp_ok", 1),
    ("safety", 1), ("qdot_0", 9),
)  # fmt: skip
"""The order in which :meth:`Session._record` concatenates a row (first channel, size)."""


def _check_record_layout() -> None:
    offset = 0
    for name, size in _RECORD_LAYOUT:
        if COLUMN[name] != offset:
            raise RuntimeError(f"Session._record writes {name!r} at {offset}, the log has it at "
                               f"{COLUMN[name]}: update _RECORD_LAYOUT and _record")  # fmt: skip
        offset += size
    if offset != len(COLUMN):
        raise RuntimeError(f"Session._record writes {offset} channels, the log has {len(COLUMN)}")


_check_record_layout()

CHANGE_NOTICE_WINDOW_S = 0.5
"""At most one notice per parameter per this much simulated time [s]: a slider drag sends
tens of updates per second; the notices say where it went, not every step on the way."""


def _format_value(value: Any, digits: int) -> str:
    """A parameter value for a notice: ``6``, ``0.25``, ``(6, 6, 8)`` for unequal axes."""
    if isinstance(value, (tuple, list, np.ndarray)):
        values = [float(v) for v in value]
        if values and all(v == values[0] for v in values):
            return f"{values[0]:.{digits}g}"
        return "(" + ", ".join(f"{v:.{digits}g}" for v in values) + ")"
    return f"{float(value):.{digits}g}"


def _change_text(label: str, old: Any, new: Any, unit: str) -> str:
    """``"<label> <old> → <new> <unit>"``, with enough digits that old and new differ."""
    for digits in (4, 6, 9, 17):
        a, b = _format_value(old, digits), _format_value(new, digits)
        if a != b:
            break
    if unit.startswith("\u00d7"):  # a factor (multiplication sign): 1x -> 0.5x, no spaces
        return f"{label} {a}{unit} → {b}{unit}"
    return f"{label} {a} → {b} {unit}".rstrip()


class _ChangeNotices:
    """Coalesces the notices of parameter changes (see :data:`CHANGE_NOTICE_WINDOW_S`).

    The first change of a parameter is noticed at once. Changes within the window after a
    notice wait; when the window has passed, one notice says where they went (from the
    value before the first of them to the last). Time is counted in control periods
    (:meth:`Session.step` calls, paused ones included: a paused session's time stands
    still, but its commands are still applied and noticed).

    Args:
        notice: Records a message (:meth:`Session.notice`).
        window_ticks: The window in control periods, >= 1.
    """

    def __init__(self, notice: Callable[[str], None], window_ticks: int) -> None:
        self._notice = notice
        self._window = max(1, int(window_ticks))
        self._last: dict[str, int] = {}
        """label -> tick of its last notice."""
        self.pending: dict[str, tuple[Any, Any, str]] = {}
        """label -> (value before the first waiting change, latest value, unit)."""

    def changed(self, label: str, old: Any, new: Any, unit: str, tick: int) -> None:
        """``label`` went from ``old`` to ``new`` [``unit``] at control period ``tick``."""
        if _same(old, new):
            return
        waiting = self.pending.get(label)
        if waiting is not None:
            self.pending[label] = (waiting[0], new, unit)
        elif tick - self._last.get(label, -(10**12)) >= self._window:
            self._last[label] = tick
            self._notice(_change_text(label, old, new, unit))
        else:
            self.pending[label] = (old, new, unit)

    def flush(self, tick: int, force: bool = False) -> None:
        """Notice the waiting changes whose window has passed (every one if ``force``)."""
        for label, (old, new, unit) in list(self.pending.items()):
            if force or tick - self._last.get(label, -(10**12)) >= self._window:
                del self.pending[label]
                if not _same(old, new):  # a drag that came back where it started says nothing
                    self._last[label] = tick
                    self._notice(_change_text(label, old, new, unit))

    def clear(self) -> None:
        """Forget waiting changes (the settings were restored from the start parameters)."""
        self.pending.clear()
        self._last.clear()


def _same(a: Any, b: Any) -> bool:
    return bool(np.array_equal(np.asarray(a, dtype=float), np.asarray(b, dtype=float)))


def _index(adr: np.ndarray) -> slice | np.ndarray:
    """``adr`` as a slice when it is a contiguous ascending run (a slice gives a view and
    indexes ≈ 5x faster than the index array), else the array itself."""
    a = np.asarray(adr, dtype=int)
    if a.size and np.array_equal(a, np.arange(a[0], a[0] + a.size)):
        return slice(int(a[0]), int(a[0]) + a.size)
    return a


def _view(base: np.ndarray, adr: np.ndarray, what: str) -> np.ndarray:
    """A live view ``base[adr]``; ``adr`` must be a contiguous run (fancy indexing copies)."""
    index = _index(adr)
    if not isinstance(index, slice):
        raise ValueError(f"{what} must be contiguous in the world model, got {list(adr)}")
    return base[index]


@dataclasses.dataclass(frozen=True)
class WorkspaceBox:
    """Where the human hand target may go (world frame) [m]; targets outside are clamped."""

    lower: tuple[float, float, float] = (-6.0, -6.0, 0.2)
    upper: tuple[float, float, float] = (10.0, 6.0, 2.0)
    max_step_m: float = 0.6
    """Largest distance of a new target from the current hand position [m]: a human arm
    cannot be dragged further in one gizmo update, so further targets are pulled in."""
    max_speed_m_s: float = 3.0
    """Fastest the target moves to a new set-point [m/s] (a hand is not faster): a gizmo
    update further away is reached at this speed, not in one step. Jumps of up to 0.6 m at
    20 Hz made the rope diverge 6 times in 10 s here; at 3 m/s it did not (default arm)."""

    def __post_init__(self) -> None:
        if not all(lo < hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise ValueError(f"workspace lower {self.lower} must be below upper {self.upper}")
        if not self.max_step_m > 0:
            raise ValueError(f"max_step_m must be > 0, got {self.max_step_m}")
        if not (math.isfinite(self.max_speed_m_s) and self.max_speed_m_s > 0):
            raise ValueError(f"max_speed_m_s must be in (0, inf) [m/s], got {self.max_speed_m_s}")


@dataclasses.dataclass(frozen=True)
class SessionParams:
    """Everything a session is built from (the CLI's flags).

    Attributes:
        object: Object preset at start: one of ``rigid``, ``partial``, ``rope``.
        controller: ``aci`` or ``admittance``.
        control_dt_s: Control period [s]; a multiple of the physics step (2 ms).
        settle_s: Simulated time the object settles before the F/T sensor is tared [s].
        tare_average_s: Length of the averaged tare at the end of the settling [s].
        retare_settle_s: Settling before a tare asked for at runtime [s].
        controllers: Admittance and reference-generator parameters (paper defaults).
        wrench: F/T preprocessing parameters.
        whole_body: Whole-body QP parameters (paper defaults).
        safety: Safety monitor parameters.
        human: Human arm impedance.
        mocap: MoCap measurement of the human hand.
        workspace: Allowed region for the hand target.
        divergence_speed: Bound on every joint speed ``|qvel|`` [m/s, rad/s] above which the
            physics counts as diverged (reset). Wild drags reach ≈ 31 rad/s on the rope's
            hinges and ≈ 5 m/s elsewhere, a stiff (3000 N/m) barely damped arm up to 270 rad/s
            on the partial strip (finite, no MuJoCo warning); a huge force (1e6 N on the
            hand) gives ≈ 4800 rad/s in one step, long before MuJoCo's own warning.
    """

    object: Annotated[str, tyro.conf.arg(prefix_name=False, metavar="{rigid,partial,rope}")] = (
        "partial"
    )
    controller: Annotated[str, tyro.conf.arg(prefix_name=False, metavar="{aci,admittance}")] = "aci"
    control_dt_s: float = 0.002
    settle_s: float = 5.0
    tare_average_s: float = 0.5
    retare_settle_s: float = 0.3
    controllers: ControllerParams = dataclasses.field(default_factory=ControllerParams)
    wrench: WrenchParams = dataclasses.field(default_factory=WrenchParams)
    whole_body: WholeBodyParams = dataclasses.field(default_factory=WholeBodyParams)
    safety: SafetyParams = dataclasses.field(default_factory=SafetyParams)
    human: HumanArmParams = dataclasses.field(default_factory=HumanArmParams)
    mocap: MocapParams = dataclasses.field(default_factory=MocapParams)
    workspace: WorkspaceBox = dataclasses.field(default_factory=WorkspaceBox)
    divergence_speed: float = 1000.0

    def __post_init__(self) -> None:
        if self.object not in PRESET_NAMES:
            raise ValueError(
                f"unknown object {self.object!r}; valid objects: {', '.join(PRESET_NAMES)}"
            )
        if self.controller not in CONTROLLER_NAMES:
            raise ValueError(
                f"unknown controller {self.controller!r}; "
                f"valid controllers: {', '.join(CONTROLLER_NAMES)}"
            )
        if not (0.0005 <= self.control_dt_s <= 0.02):
            raise ValueError(f"control_dt_s must be in [0.0005, 0.02] s, got {self.control_dt_s}")
        if not (self.settle_s >= 0 and self.tare_average_s > 0 and self.retare_settle_s >= 0):
            raise ValueError("settle_s, retare_settle_s must be >= 0 and tare_average_s > 0")
        if not (math.isfinite(self.divergence_speed) and self.divergence_speed > 0):
            raise ValueError(
                f"divergence_speed must be in (0, inf) [m/s, rad/s], got {self.divergence_speed}"
            )


class Session:
    """The closed loop of the co-carrying simulation (headless; the UI is a separate shell).

    Args:
        params: Session parameters.

    Thread safety: :meth:`submit` and :meth:`latest` may be called from any thread while
    another thread calls :meth:`step`. Everything else belongs to the stepping thread.
    """

    def __init__(self, params: SessionParams | None = None) -> None:
        self.params = SessionParams() if params is None else params
        p = self.params
        self.world = World(p.object, human=p.human)
        timestep = self.world.model.opt.timestep
        n_sub = p.control_dt_s / timestep
        if abs(n_sub - round(n_sub)) > 1e-9 or round(n_sub) < 1:
            raise ValueError(
                f"control_dt_s {p.control_dt_s} s is not a multiple of the physics step "
                f"{timestep} s"
            )
        self._n_substeps = round(n_sub)
        self.control_dt_s = p.control_dt_s
        self.robot_model = load_robot_model()
        self._q_def = self.world.robot_qpos_home
        self._build_control()
        self.log = StepLog()
        self._queue: queue.SimpleQueue[cmd.Command] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._notices: collections.deque[str] = collections.deque(maxlen=20)
        self.notice_count = 0
        self._tick = 0
        """Control periods since the start, paused ones included (the notices' clock)."""
        self._changes = _ChangeNotices(
            self.notice, round(CHANGE_NOTICE_WINDOW_S / self.control_dt_s)
        )
        self.model_version = 0
        self.step_count = 0
        self.resets = 0
        self.auto_resets = 0
        """Resets the session did by itself (divergence, a failed step); also in :attr:`resets`."""
        self._last_auto_reset_step = -(10**9)
        self._paused = False
        self._rtf = 0.0
        self._rate_hz = 0.0
        self._t0 = 0.0
        self._hold_until_t = -1.0
        self._tare_from_t = -1.0
        self._clamp_notice_t = -math.inf
        self._goal: np.ndarray | None = None
        """Where the hand target is heading (None: there already), see ``max_speed_m_s``."""
        self._bind_world()
        self.reset(count=False)

    # ------------------------------------------------------------------ set-up
    def _build_control(self) -> None:
        """The control laws with the start parameters (constructor, :meth:`_restore_start`)."""
        p = self.params
        self.wbc = WholeBodyController(self.robot_model, self._q_def, p.whole_body)
        self.safety = SafetyMonitor(p.safety)
        self.mocap = MocapSensor(p.mocap)
        self.controller: CollaborativeController = make_controller(
            p.controller, p.controllers, p.control_dt_s
        )
        self.wrench = WrenchPipeline(p.wrench, p.control_dt_s)

    def _restore_start(self) -> None:
        """Rebuild the world and the control laws from :attr:`params` (the last resort when a
        reset alone does not help: a fault that persists in the model or a setting)."""
        p = self.params
        self.world = World(p.object, human=p.human)
        self._bind_world()
        self.model_version += 1
        self._build_control()
        self._paused = False
        self._changes.clear()  # the tuned values are gone: their waiting notices would lie

    def _bind_world(self) -> None:
        """(Re)read ids and servo gains after the world's model was (re)built."""
        w = self.world
        self.model, self.data, self.ids = w.model, w.data, w.ids
        self.servo = ArmServo.from_model(self.model)
        self._arm_qadr = self.ids.robot_qpos_adr[3:]
        self._robot_qadr = self.ids.robot_qpos_adr
        self._robot_act = self.ids.robot_actuators
        arm_joints = [
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, self.robot_model.joint(i).name)
            for i in range(3, 9)
        ]
        self._arm_range = self.model.jnt_range[arm_joints].copy()
        # A live int32 view of every warning counter: iterating ``data.warning`` builds
        # wrappers (≈ 250 µs per step here), each ``data.warning[i].number`` costs ≈ 1.5 µs.
        self._warn_number = self.data.warning.number
        self._warn0 = self._warning_counts()
        self._bind_step_views()

    def _bind_step_views(self) -> None:
        """Views into ``data`` and index slices for the per-step code (rebuilt with the world).

        ``data.qpos`` & co. build a new array per access and fancy indexing copies, each
        ≈ 0.2-1 µs; the step reads a dozen of them, so it keeps views of the data's memory.
        """
        d, ids, human = self.data, self.ids, self.world.human
        self._v_qpos, self._v_qvel, self._v_ctrl = d.qpos, d.qvel, d.ctrl
        self._v_robot_q = _view(d.qpos, ids.robot_qpos_adr, "the robot's qpos")
        self._v_base_q = self._v_robot_q[:3]
        self._v_arm_q = self._v_robot_q[3:]
        self._i_base_act = _index(self._robot_act[:3])
        self._i_arm_act = _index(self._robot_act[3:])
        a = ids.ft_force_adr
        self._v_ft_force = d.sensordata[a : a + 3]
        self._v_R_world_ft = d.site_xmat[ids.site_ft]
        self._v_hand = _view(d.qpos, human.qpos_adr, "the human hand's qpos")
        self._v_target = _view(d.ctrl, human.actuators, "the human arm's actuators")
        self._v_arm_force = _view(d.actuator_force, human.actuators, "the human arm's actuators")
        self._v_x_ee = d.site_xpos[ids.site_ee]
        self._v_marker_robot = d.site_xpos[ids.site_marker_robot]
        self._v_marker_human = d.site_xpos[ids.site_marker_human]
        self._arm_lo = self._arm_range[:, 0].copy()
        self._arm_hi = self._arm_range[:, 1].copy()
        self._servo_kv_kp = self.servo.kv / self.servo.kp
        self._abs_qvel = np.zeros(self.model.nv)

    def reset(self, count: bool = True) -> None:
        """Home state, object re-grasped, settled and tared; controllers restarted.

        Should the world diverge while settling (the fault is in the model, e.g. an absurd
        stiffness), it is rebuilt from the start parameters and settled again.

        Raises:
            RuntimeError: Even the rebuilt world diverges (nothing left to try).
        """
        self._reset_once()
        if not self._physics_ok():
            self.notice(
                "the world diverged while settling: rebuilt with the start settings "
                f"(object {self.params.object}, controller {self.params.controller})"
            )
            self._restore_start()
            self._reset_once()
            if not self._physics_ok():
                raise RuntimeError("the world diverges even when rebuilt from the start settings")
        self._warn0 = self._warning_counts()
        if count:
            self.resets += 1

    def _physics_ok(self) -> bool:
        """Finite, within the speed bound and no new MuJoCo warning since ``_warn0``."""
        d = self.data
        vmax = float(np.abs(d.qvel).max()) if d.qvel.size else 0.0
        return (
            math.isfinite(d.qpos.sum())
            and vmax <= self.params.divergence_speed
            and not any(n > n0 for n, n0 in zip(self._warning_counts(), self._warn0, strict=True))
        )

    def _reset_once(self) -> None:
        w = self.world
        w.reset()
        self._warn0 = self._warning_counts()
        self._q_des = self.data.qpos[self._arm_qadr].copy()
        self._settle_and_tare(self.params.settle_s)
        self.data.time = 0.0
        self._t0 = 0.0
        self._restart_controllers()
        # The reset tared the sensor itself: a runtime tare still pending (e.g. from an object
        # switch just before) would otherwise hold the robot until its old deadline.
        self._cancel_retare()
        self._goal = None  # the settled target is the one to hold

    def _hold_robot(self) -> None:
        """Zero base velocity; arm servos hold ``q_des``."""
        d = self.data
        d.ctrl[self._robot_act[:3]] = 0.0
        d.ctrl[self._robot_act[3:]] = self._q_des

    def _settle_and_tare(self, settle_s: float) -> None:
        """Hold the robot, let the object settle, then average the F/T reading into the tare."""
        w = self.world
        n_settle = round(settle_s / self.model.opt.timestep)
        n_tare = max(1, round(self.params.tare_average_s / self.model.opt.timestep))
        self._hold_robot()
        w.settle(n_settle * self.model.opt.timestep)
        self.wrench.tare_begin()
        for _ in range(n_tare):
            w.step(1)
            self.wrench.add_tare_sample(self._ft_force(), self._R_world_ft())
        self.wrench.tare_end()

    def _restart_controllers(self) -> None:
        d = self.data
        self._q_des = d.qpos[self._arm_qadr].copy()
        p_ee, quat_ee = self._ee_pose()
        self.controller.reset(p_ee, quat_ee)
        self.mocap.reset(self.world.human_hand_pos(), d.time)
        self.safety.reset()
        self._qdot = np.zeros(9)
        self._ref = None
        self._qp_ok = True
        self._safety_state = "ok"
        self._safety_reason = ""

    # ------------------------------------------------------------------ sensing
    def _ft_force(self) -> np.ndarray:
        a = self.ids.ft_force_adr
        return self.data.sensordata[a : a + 3]

    def _R_world_ft(self) -> np.ndarray:  # noqa: N802
        return self.data.site_xmat[self.ids.site_ft].reshape(3, 3)

    def _ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        sid = self.ids.site_ee
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[sid])
        return self.data.site_xpos[sid].copy(), quat

    # ------------------------------------------------------------------ commands
    def submit(self, command: cmd.Command) -> None:
        """Queue a command; it is applied at the next step boundary (any thread)."""
        self._queue.put(command)

    def notice(self, text: str) -> None:
        """Record a message for the user (shown by the UI, logged by telemetry).

        Call it with the session's lock held (as :meth:`step` and :meth:`recover` do) or while
        no thread steps; readers get the notices in snapshots.
        """
        self._notices.append(text)
        self.notice_count += 1

    def flush_notices(self) -> None:
        """Notice the parameter changes still waiting for their coalescing window now (e.g.
        before a recording is closed); any thread."""
        with self._lock:
            self._changes.flush(self._tick, force=True)

    def _changed(self, label: str, old: Any, new: Any, unit: str) -> None:
        """An accepted parameter change: a notice, coalesced per ``label``."""
        self._changes.changed(label, old, new, unit, self._tick)

    def _apply_commands(self) -> None:
        q = self._queue
        # (Most steps have no command: empty() costs 0.1 µs, a raised queue.Empty 1.6 µs.)
        while not q.empty():
            try:
                c = q.get_nowait()
            except queue.Empty:
                return
            try:
                self._apply(c)
            except (ValueError, TypeError) as error:
                self.notice(f"rejected {type(c).__name__}: {error}")

    def _apply(self, c: cmd.Command) -> None:
        if isinstance(c, cmd.SetHandTarget):
            self._set_target(np.asarray(c.p_world, dtype=float))
        elif isinstance(c, cmd.SetObject):
            params = c.object_params()  # a bad name or type: the message lists the presets
            mass_before = self.world.object_params.mass_kg
            rebuilt = self.world.set_preset(params)
            if rebuilt:
                self._bind_world()
                self.model_version += 1
            self.notice(f"object: {c.label}")
            if self.world.object_params.mass_kg != mass_before:
                # The F/T bias holds the object's weight: a lighter or heavier object would
                # read as a human force, so re-tare (the robot holds still meanwhile).
                self._begin_retare()
        elif isinstance(c, cmd.SetDeformability):
            d = float(c.value)
            if not (math.isfinite(d) and 0.0 <= d <= 1.0):
                raise ValueError(f"deformability must be in [0, 1], got {c.value!r}")
            before = self.world.deformability
            self.world.set_deformability(d)
            if before is not None:
                self._changed("object: deformability", before, d, "")
        elif isinstance(c, cmd.SetController):
            if c.name != self.controller.name:
                self.controller = switch_controller(self.controller, c.name)
                self.notice(f"controller: {c.name}")
        elif isinstance(c, cmd.SetAdmittance):
            adm0 = self.controller.params.admittance
            adm = self.controller.tune(mass_kg=c.mass_kg, damping_ns_m=c.damping_ns_m).admittance
            self._changed("admittance: M", adm0.mass_kg, adm.mass_kg, "kg")
            self._changed("admittance: D", adm0.damping_ns_m, adm.damping_ns_m, "N·s/m")
        elif isinstance(c, cmd.SetReference):
            min_window_s = 2 * self.control_dt_s
            if not float(c.window_s) >= min_window_s:  # also NaN
                # (0, 2 dt) passes ReferenceParams, but a window of < 2 samples has no integral.
                raise ValueError(
                    f"window_s must be in [{min_window_s:g}, 10] [s] (2 control periods or "
                    f"more), got {c.window_s}"
                )
            ref0 = self.controller.params.reference
            ref = self.controller.tune(window_s=c.window_s, eps_m=c.eps_m).reference
            self._changed("reference: W_l", ref0.window_s, ref.window_s, "s")
            self._changed("reference: eps", ref0.eps_m, ref.eps_m, "m")
        elif isinstance(c, cmd.SetTrackingGain):
            k_max = 1.0 / self.control_dt_s
            if not (float(c.k_translation) <= k_max and float(c.k_rotation) <= k_max):
                # K dt > 1 overshoots the reference within one control period.
                raise ValueError(
                    f"tracking gains must be in (0, {k_max:g}] [1/s] (1 / control period), got "
                    f"{c.k_translation}, {c.k_rotation}"
                )
            k0 = np.asarray(self.wbc.params.task_gain, dtype=float)  # Shape (6,)
            self.wbc.set_tracking_gain(c.k_translation, c.k_rotation)
            k = np.asarray(self.wbc.params.task_gain, dtype=float)
            self._changed("tracking: K translation", k0[:3], k[:3], "1/s")
            self._changed("tracking: K rotation", k0[3:], k[3:], "1/s")
        elif isinstance(c, cmd.SetHumanArm):
            HumanArmParams(stiffness_n_m=c.stiffness_n_m, damping_ns_m=c.damping_ns_m)
            arm0 = self.world.human_params
            self.world.set_human_impedance(c.stiffness_n_m, c.damping_ns_m)
            arm = self.world.human_params
            self._changed("human arm: stiffness", arm0.stiffness_n_m, arm.stiffness_n_m, "N/m")
            self._changed("human arm: damping", arm0.damping_ns_m, arm.damping_ns_m, "N·s/m")
        elif isinstance(c, cmd.SetMocap):
            rate0 = self.mocap.params.rate_hz
            self.mocap.set_params(dataclasses.replace(self.mocap.params, rate_hz=c.rate_hz))
            self._changed("MoCap: rate", rate0, self.mocap.params.rate_hz, "Hz")
        elif isinstance(c, cmd.SetPaused):
            if not isinstance(c.paused, (bool, np.bool_)):
                raise TypeError(f"paused must be True or False, got {c.paused!r}")
            self._paused = bool(c.paused)
        elif isinstance(c, cmd.NoteChange):
            c.check()
            self._changed(c.label, float(c.old), float(c.new), str(c.unit))
        elif isinstance(c, cmd.Reset):
            self.reset()
            self.notice("reset")
        elif isinstance(c, cmd.Tare):
            self._begin_retare()
        else:
            raise TypeError(f"unknown command {c!r}")

    def _set_target(self, p: np.ndarray) -> None:
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"hand target must be 3 finite numbers [m], got {p.tolist()}")
        ws = self.params.workspace
        q = np.clip(p, ws.lower, ws.upper)
        hand = self.world.human_hand_pos()
        offset = q - hand
        dist = float(np.linalg.norm(offset))
        if dist > ws.max_step_m:
            q = hand + offset * (ws.max_step_m / dist)
        if not np.allclose(q, p, atol=1e-9):
            t = float(self.data.time)
            if not (0.0 <= t - self._clamp_notice_t < 1.0):  # one notice per second of a drag
                self._clamp_notice_t = t
                self.notice(
                    "hand target clamped to the workspace: "
                    f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) -> "
                    f"({q[0]:.2f}, {q[1]:.2f}, {q[2]:.2f}) m"
                )
        self._goal = q

    def _track_goal(self) -> None:
        """Move the hand target towards ``_goal`` by at most ``max_speed_m_s`` per second."""
        goal = self._goal
        if goal is None:
            return
        current = self.world.human_target
        offset = goal - current
        dist = math.sqrt(float(offset @ offset))
        step = self.params.workspace.max_speed_m_s * self.control_dt_s
        if dist <= step:
            self.world.set_human_target(goal)
            self._goal = None
        else:
            self.world.set_human_target(current + offset * (step / dist))

    def _cancel_retare(self) -> None:
        """Forget a pending runtime tare (its hold and any samples collected so far)."""
        self._hold_until_t = -1.0
        self._tare_from_t = -1.0
        if hasattr(self, "_tare_open"):
            del self._tare_open

    def _begin_retare(self) -> None:
        """Hold the robot for ``retare_settle_s`` + ``tare_average_s`` while taring.

        A tare already collecting (another switch within its window) starts over: its samples
        were taken with the previous object and would bias the new tare.
        """
        if hasattr(self, "_tare_open"):
            del self._tare_open
        t = self.data.time
        self._tare_from_t = t + self.params.retare_settle_s
        self._hold_until_t = self._tare_from_t + self.params.tare_average_s
        self.notice("taring the F/T sensor: the robot holds still for a moment")

    # ------------------------------------------------------------------ the loop
    @property
    def paused(self) -> bool:
        """Whether the simulation is paused (commands are still applied)."""
        return self._paused

    def set_loop_stats(self, rtf: float, control_rate_hz: float) -> None:
        """Called by the runner with the measured real-time factor and control rate."""
        self._rtf, self._rate_hz = rtf, control_rate_hz

    def recover(self, error: BaseException) -> None:
        """After an exception in :meth:`step`: reset to a safe state and say why (any thread).

        A reset that fails too, or a second failure within 1 s after an automatic reset,
        rebuilds the world and the control laws from the start parameters.
        """
        with self._lock:
            self._auto_reset(f"control step failed ({type(error).__name__}: {error})")

    def _auto_reset(self, why: str) -> None:
        """Reset after a fault, counted in :attr:`auto_resets`; escalates when it repeats."""
        self.auto_resets += 1
        repeated = self.step_count - self._last_auto_reset_step <= round(1.0 / self.control_dt_s)
        self._last_auto_reset_step = self.step_count
        if repeated:
            self.notice(f"{why}; again within 1 s of a reset: back to the start settings")
            self._restore_start()
        else:
            self.notice(f"{why}; reset to home")
        try:
            self.reset()
        except Exception as error:
            if repeated:
                raise
            self.notice(
                f"reset failed ({type(error).__name__}: {error}): back to the start settings"
            )
            self._restore_start()
            self.reset()

    def step(self) -> None:
        """Advance one control period (see the module docstring)."""
        with self._lock:
            self._tick += 1
            self._apply_commands()
            if self._changes.pending:
                self._changes.flush(self._tick)
            if self._paused:
                return
            self._track_goal()
            self._control()
            self.world.step(self._n_substeps)
            self.step_count += 1
            self._check_divergence()
            self._record()

    def _control(self) -> None:
        d = self.data
        dt = self.control_dt_s
        t = d.time
        f_h = self.wrench.update(self._v_ft_force, self._v_R_world_ft)
        _, v_h = self.mocap.update(t, self._v_hand)
        self._f_h = f_h
        if self._hold_until_t >= 0.0:
            # Runtime tare: hold still, collect samples, then restart from the held pose.
            self._qdot = np.zeros(9)
            self._hold_robot()
            if t >= self._tare_from_t and not hasattr(self, "_tare_open"):
                self.wrench.tare_begin()
                self._tare_open = True
            if hasattr(self, "_tare_open"):
                self.wrench.add_tare_sample(self._ft_force(), self._R_world_ft())
            if t >= self._hold_until_t:
                self.wrench.tare_end()
                del self._tare_open
                self._hold_until_t = -1.0
                self._restart_controllers()
                self.notice("F/T sensor tared")
            return
        ref = self.controller.update(f_h, v_h, dt)
        self._ref = ref
        q = self._v_robot_q
        result = self.wbc.compute(q, ref.p_world_d, ref.quat_wxyz_d, ref.twist_d, dt)
        self._qp_ok = bool(result.ok)
        out = self.safety.filter(result.qdot, math.hypot(*f_h.tolist()), self._qp_ok, dt)
        self._qdot = out.qdot
        state = str(out.state)
        if state != self._safety_state and state in _STOP_STATES:
            self.notice(f"protective stop: {out.reason}")
        elif state not in _STOP_STATES and self._safety_state in _STOP_STATES:
            sp = self.safety.params
            self.notice(
                f"protective stop released (|F_H| below {sp.release_force_n:g} N for "
                f"{sp.release_hold_s:g} s); the robot moves again"
            )
        self._safety_state, self._safety_reason = state, out.reason
        if state in ("protective_stop", "qp_failed"):
            # The robot stops: keep the reference on the robot so nothing winds up.
            p_ee, quat_ee = self._ee_pose()
            self.controller.reset(p_ee, self.controller.quat_wxyz_d)
            del quat_ee
        qdot = self._qdot
        ctrl = self._v_ctrl
        ctrl[self._i_base_act] = qdot[:3]
        q_arm = self._v_arm_q
        qdot_arm = qdot[3:]
        q_des = self._q_des + qdot_arm * dt
        # Anti wind-up: the set-point never runs away from the joint by more than 0.1 rad.
        # (np.clip(x, lo, hi) = min(max(x, lo), hi), as ufuncs: np.clip's wrapper costs 4x.)
        np.maximum(q_des, q_arm - 0.1, out=q_des)
        np.minimum(q_des, q_arm + 0.1, out=q_des)
        np.maximum(q_des, self._arm_lo, out=q_des)
        np.minimum(q_des, self._arm_hi, out=q_des)
        self._q_des = q_des
        # ArmServo.ctrl: q_des + (kv / kp) q̇_des.
        ctrl[self._i_arm_act] = q_des + self._servo_kv_kp * qdot_arm

    def _warning_counts(self) -> list[int]:
        """MuJoCo's warning counters (``data.warning[i].number``), one per warning type."""
        return self._warn_number.tolist()

    def _check_divergence(self) -> None:
        warn = self._warn_number.tolist()
        # q·q is finite iff every element is (barring |q| > 1e154, diverged anyway), and
        # q̇·q̇ <= v² bounds every |q̇_i| by v (one BLAS dot each, ≈ 2x cheaper than a ufunc
        # reduction); only above that is the largest |q̇_i| computed. NaN fails every test.
        lim = self.params.divergence_speed
        qvel = self._v_qvel
        v2 = qvel.dot(qvel)
        if v2 <= lim * lim:
            vmax = math.sqrt(v2)  # an upper bound of max |q̇_i|, within the limit
        else:
            vmax = float(np.maximum.reduce(np.abs(qvel, out=self._abs_qvel)))
        finite = math.isfinite(self._v_qpos.dot(self._v_qpos))
        bad = not (finite and vmax <= lim)
        new_warning = warn != self._warn0 and any(
            n > n0 for n, n0 in zip(warn, self._warn0, strict=True)
        )
        if bad or new_warning:
            new = np.array(warn) - np.array(self._warn0)
            names = [mujoco.mjtWarning(i).name for i in np.flatnonzero(new > 0)]
            if not (finite and math.isfinite(vmax)):
                names.append("non-finite state")
            elif vmax > self.params.divergence_speed:
                names.append(f"joint speed {vmax:.3g} > {self.params.divergence_speed:g}")
            self._auto_reset(f"physics diverged ({', '.join(names)})")

    def _record(self) -> None:
        # One concatenate into the row, in CHANNELS order (checked by _RECORD_LAYOUT at
        # import): a slice assignment per channel group cost ≈ 20 µs per step.
        ref = self._ref
        if ref is not None:
            head = [self.step_count, self.data.time, ref.alpha]
            parts: tuple[Any, ...] = (head, self._f_h, ref.v_adm, ref.v_h, ref.v_d, ref.p_world_d)
        else:
            head = [self.step_count, self.data.time, 0.0]
            parts = (head, self._f_h, _ZERO9, self._v_x_ee)
        np.concatenate(
            (
                *parts,
                self._v_x_ee,
                self._v_base_q,
                self._v_hand,
                self._v_target,
                self._v_arm_force,
                self._v_marker_robot,
                self._v_marker_human,
                [float(self._qp_ok), _SAFETY_CODE.get(self._safety_state, 0.0)],
                self._qdot,
            ),
            out=self.log.row,
        )
        self.log.commit()

    # ------------------------------------------------------------------ readers
    def latest(self) -> Snapshot:
        """A consistent snapshot of the current state (any thread; waits for a running step)."""
        with self._lock:
            return self._snapshot()

    def _snapshot(self) -> Snapshot:
        d, ids, w = self.data, self.ids, self.world
        ref = self._ref
        zero = np.zeros(3)
        return Snapshot(
            t_s=float(d.time),
            step=self.step_count,
            model_version=self.model_version,
            qpos=d.qpos.copy(),
            mocap_pos=d.mocap_pos.copy(),
            alpha=float(ref.alpha) if ref is not None else 0.0,
            f_h=np.array(getattr(self, "_f_h", zero)),
            v_h=ref.v_h.copy() if ref is not None else zero,
            v_adm=ref.v_adm.copy() if ref is not None else zero,
            v_d=ref.v_d.copy() if ref is not None else zero,
            p_world_d=ref.p_world_d.copy() if ref is not None else d.site_xpos[ids.site_ee].copy(),
            p_world_ee=d.site_xpos[ids.site_ee].copy(),
            p_world_hand=w.human_hand_pos(),
            p_world_target=w.human_target,
            base_pose=d.qpos[self._robot_qadr[:3]].copy(),
            qdot_cmd=self._qdot.copy(),
            human_force_n=w.human_arm_force(),
            object_name=w.object_params.name,
            deformability=float(w.deformability) if w.deformability is not None else -1.0,
            controller=self.controller.name,
            qp_ok=self._qp_ok,
            safety_state=self._safety_state,
            safety_reason=self._safety_reason,
            paused=self._paused,
            rtf=self._rtf,
            control_rate_hz=self._rate_hz,
            resets=self.resets,
            auto_resets=self.auto_resets,
            notices=tuple(self._notices),
            notice_count=self.notice_count,
        )

    def run(self, seconds: float, on_step: Any = None) -> None:
        """Step headless for ``seconds`` of simulated time (tests, trials, benchmarks)."""
        for _ in range(round(seconds / self.control_dt_s)):
            self.step()
            if on_step is not None:
                on_step(self)
