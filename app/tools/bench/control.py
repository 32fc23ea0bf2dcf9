"""Per-step cost of each stage of the control cycle, measured on the same states, in blocks.

Each preset's session runs the scripted hand motion :data:`BLOCK` consecutive ``Session.step``
calls at a time (timed), saving each step's physics state and sensor readings (a small copy);
then ``mj_step``, the ACI update, the whole-body controller, its bare QP and the two mink peers
are each timed in their own tight loop over those states (a scratch ``MjData`` set to each
state, clones of the controllers). Each routine thus runs hot, as in a real loop: copying a
whole ``MjData`` between timed calls evicts the caches and adds ~40 % to everything. Blocks of
~0.1 s share the drifting load of a shared machine among all routines.
"""

from __future__ import annotations

import copy
import dataclasses
import time
from typing import Any

import daqp
import mujoco
import numpy as np

from ....controllers.whole_body import WholeBodyController
from ....controllers.whole_body_mink import PlainMinkWholeBody
from ....scenes.robot import ArmServo
from ...core.session import Session
from .config import BenchConfig
from .motion import drive
from .peer import MinkExamplePeer
from .stats import stats

__all__ = ["BLOCK", "KEYS", "bench_preset", "physics"]

BLOCK = 50
"""Control steps per measurement block."""

KEYS = (
    "full",
    "mj_step",
    "qp",
    "whole_body",
    "aci",
    "wrench",
    "peer",
    "peer_plain",
    "mj_step_in_peer",
)
"""The timed routines (see :func:`~.run.run_bench` for what each key measures)."""

_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
"""What a saved state holds: everything ``mj_step`` integrates."""

_Input = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""One step's readings: force at the F/T site [N] Shape (3,), ``R_world_ft`` Shape (9,),
the hand's measured velocity [m/s] Shape (3,), the robot's joint positions Shape (9,)."""


def physics(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
    """``n`` physics steps (one control period when ``n`` is the substep count)."""
    for _ in range(n):
        mujoco.mj_step(model, data)


@dataclasses.dataclass
class _Replay:
    """What replays a block's recorded states: clones of the session's control laws, the peers,
    the servo law, the hand's start [m] and the timing constants."""

    wbc: WholeBodyController
    plain: PlainMinkWholeBody
    peer: MinkExamplePeer
    wrench: Any
    controller: Any
    servo: ArmServo
    p0: np.ndarray
    dt: float
    """Control period [s]."""
    n_sub: int
    """Physics steps per control period."""
    qp_tol: float

    @staticmethod
    def of(session: Session) -> _Replay:
        robot = session.robot_model
        q_def = session.world.robot_qpos_home
        wb_params = session.params.whole_body
        dt = session.control_dt_s
        return _Replay(
            wbc=WholeBodyController(robot, q_def, wb_params, session.params.kernel),
            plain=PlainMinkWholeBody(robot, q_def, wb_params),
            peer=MinkExamplePeer(robot, q_def, wb_params),
            wrench=copy.deepcopy(session.wrench),
            controller=copy.deepcopy(session.controller),
            servo=ArmServo.from_model(session.model),
            p0=session.world.human_hand_pos(),
            dt=dt,
            n_sub=round(dt / session.model.opt.timestep),
            qp_tol=wb_params.qp_primal_tol,
        )


def bench_preset(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Per-step timings of one session on the scripted motion, in blocks of :data:`BLOCK`.

    Returns:
        A stats entry per :data:`KEYS` (the warm-up steps dropped) and ``state`` (``resets``,
        ``safety_state``, ``qp_ok``, ``nq`` at the end).
    """
    replay = _Replay.of(session)
    t: dict[str, list[float]] = {k: [] for k in KEYS}
    total = cfg.warmup_steps + cfg.cycle_steps
    k = 0
    while k < total:
        nb = min(BLOCK, total - k)
        times = _time_block(session, replay, k, nb)
        if times is not None:
            skip = max(0, cfg.warmup_steps - k)
            for key in KEYS:
                t[key].extend(times[key][skip:])
        k += nb
    out: dict[str, Any] = {key: stats(v) for key, v in t.items()}
    snap = session.latest()
    out["state"] = {
        "resets": snap.resets,
        "safety_state": snap.safety_state,
        "qp_ok": bool(snap.qp_ok),
        "nq": int(session.model.nq),
    }
    return out


@dataclasses.dataclass
class _Block:
    """One block of recorded steps and the durations measured on it [s], by :data:`KEYS`."""

    model: mujoco.MjModel
    ids: Any
    """The session's index tables (actuators, sensor addresses) for ``model``."""
    scratch: mujoco.MjData
    """Set to each recorded state before a timed routine."""
    states: np.ndarray
    """Physics state after each step, Shape (nb, mj_stateSize)."""
    inputs: list[_Input] = dataclasses.field(default_factory=list)
    refs: list[Any] = dataclasses.field(default_factory=list)
    """The ACI's reference after each step (from the clones)."""
    times: dict[str, list[float]] = dataclasses.field(
        default_factory=lambda: {key: [] for key in KEYS}
    )

    def set_state(self, j: int) -> None:
        """The scratch data to the state after step ``j``."""
        mujoco.mj_setState(self.model, self.scratch, self.states[j], _SPEC)


def _time_block(
    session: Session, replay: _Replay, k: int, nb: int
) -> dict[str, list[float]] | None:
    """Steps ``k .. k + nb - 1``, then each routine over their states; None when an automatic
    reset rebuilt the model within the block (the block is dropped)."""
    m = session.model
    block = _Block(m, session.ids, mujoco.MjData(m), np.zeros((nb, mujoco.mj_stateSize(m, _SPEC))))
    _record_steps(session, replay.p0, k, block)
    if len(block.inputs) < nb:
        return None
    _time_physics(replay, block)
    _time_aci(replay, block)
    _time_whole_body(replay, block)
    _time_mink_peer(replay, block)
    _time_plain_peer(replay, block)
    return block.times


def _record_steps(session: Session, p0: np.ndarray, k: int, block: _Block) -> None:
    """Run one timed ``Session.step`` per row of ``block.states``, saving each state and each
    step's readings; stops early if the model was rebuilt."""
    clock = time.perf_counter
    m, ids, full = block.model, block.ids, block.times["full"]
    for j in range(len(block.states)):
        drive(session, p0, k + j)
        t0 = clock()
        session.step()
        full.append(clock() - t0)
        d = session.data
        if session.model is not m:  # rebuilt by an automatic reset
            break
        mujoco.mj_getState(m, d, block.states[j], _SPEC)
        a = ids.ft_force_adr
        block.inputs.append(
            (
                d.sensordata[a : a + 3].copy(),
                d.site_xmat[ids.site_ft].copy(),
                np.array(session.mocap.v_measured),
                d.qpos[ids.robot_qpos_adr],
            )
        )


def _time_physics(replay: _Replay, block: _Block) -> None:
    """Physics alone: one control period of ``mj_step`` from each saved state."""
    clock = time.perf_counter
    m, scratch, out = block.model, block.scratch, block.times["mj_step"]
    for j in range(len(block.states)):
        block.set_state(j)
        t0 = clock()
        physics(m, scratch, replay.n_sub)
        out.append(clock() - t0)


def _time_aci(replay: _Replay, block: _Block) -> None:
    """The ACI update (wrench pipeline + collaborative controller) on clones fed with the
    recorded readings; keeps each step's reference."""
    clock = time.perf_counter
    b = block.times
    for f_site, R_world_ft, v_h, _ in block.inputs:
        t0 = clock()
        f_h = replay.wrench.update(f_site, R_world_ft)
        t1 = clock()
        block.refs.append(replay.controller.update(f_h, v_h, replay.dt))
        t2 = clock()
        b["wrench"].append(t1 - t0)
        b["aci"].append(t2 - t0)


def _time_whole_body(replay: _Replay, block: _Block) -> None:
    """The whole-body controller, and its bare QP solve with the same arguments as inside
    ``compute``."""
    clock = time.perf_counter
    wbc, dt, b = replay.wbc, replay.dt, block.times
    for (_, _, _, q), ref in zip(block.inputs, block.refs, strict=True):
        t0 = clock()
        wbc.compute(q, ref.p_world_d, ref.quat_wxyz_d, ref.twist_d, dt)
        b["whole_body"].append(clock() - t0)
        H, f, ub, lb = wbc._H.copy(), wbc._f.copy(), wbc._ub.copy(), wbc._lb.copy()
        sense = wbc._sense.copy()
        t0 = clock()
        daqp.solve(H, f, wbc._A, ub, lb, sense, primal_tol=replay.qp_tol)
        b["qp"].append(clock() - t0)


def _time_mink_peer(replay: _Replay, block: _Block) -> None:
    """Peer 1: mink's examples (``solve_ik``, integrate, set-points) + ``mj_step``."""
    clock = time.perf_counter
    m, scratch, act, b = block.model, block.scratch, block.ids.robot_actuators, block.times
    peer, dt = replay.peer, replay.dt
    for j, ((_, _, _, q), ref) in enumerate(zip(block.inputs, block.refs, strict=True)):
        block.set_state(j)
        t0 = clock()
        vel = peer.step(q, ref.p_world_d, ref.quat_wxyz_d, dt)
        scratch.ctrl[act[:3]] = vel[:3]
        scratch.ctrl[act[3:]] = peer.configuration.q[3:]
        t1 = clock()
        physics(m, scratch, replay.n_sub)
        t2 = clock()
        b["peer"].append(t2 - t0)
        b["mj_step_in_peer"].append(t2 - t1)


def _time_plain_peer(replay: _Replay, block: _Block) -> None:
    """Peer 2: the plain mink formulation of our controller + servo set-points + ``mj_step``."""
    clock = time.perf_counter
    m, scratch, act, out = block.model, block.scratch, block.ids.robot_actuators, block.times
    plain, servo, dt = replay.plain, replay.servo, replay.dt
    for j, ((_, _, _, q), ref) in enumerate(zip(block.inputs, block.refs, strict=True)):
        block.set_state(j)
        t0 = clock()
        result = plain.compute(q, ref.p_world_d, ref.quat_wxyz_d, ref.twist_d, dt)
        qd = result.qdot
        scratch.ctrl[act[:3]] = qd[:3]
        scratch.ctrl[act[3:]] = servo.ctrl(q[3:] + qd[3:] * dt, qd[3:])
        physics(m, scratch, replay.n_sub)
        out["peer_plain"].append(clock() - t0)
