"""``cocarry bench``: what the physics, the QP, the control laws and the whole loop cost here.

One run measures, on this machine and in one process (so ratios compare like with like on a
shared machine):

* ``mj_step`` alone per object preset, and for ropes of 10, 20 and 40 segments;
* the bare QP solve (the ``daqp.solve`` call of the whole-body controller, same arguments) and
  the whole-body controller call (:meth:`~controllers.whole_body.WholeBodyController.compute`);
* the ACI update: wrench pipeline + admittance + reference generator;
* the full control cycle, :meth:`core.session.Session.step` (commands, sensing, MoCap, ACI, QP,
  safety, servos, ``mj_step``, divergence check, step log), per preset;
* the peer pipeline on the same models: mink's plain ``solve_ik`` (``FrameTask`` +
  ``PostureTask``, ``ConfigurationLimit`` + ``VelocityLimit``, daqp) followed by ``mj_step``,
  as mink's examples run it; and the plain mink formulation of our own controller
  (:class:`~controllers.whole_body.PlainMinkWholeBody`) + ``mj_step``;
* the headless real-time factor at 500 Hz per preset (and the 40-segment rope);
* object and controller switch latency (the wall time of the step that applies the command);
* viser render cost per frame with 0, 1 and 3 raw websocket clients;
* rerun telemetry cost per simulated second (:func:`cocarry.app.telemetry.stream.measure_overhead`);
* (full run only) the interactive demo: real-time runner + 30 Hz render thread + one client +
  a rerun recording, for its real-time factor, render rate and process CPU.

Per-step costs are measured *on the same states, in blocks*: each preset runs a session on a
scripted hand motion, 50 consecutive ``Session.step`` calls at a time, saving each step's
physics state and sensor readings; then the physics step, the ACI update, the whole-body
controller, the bare QP and the peers are each timed in their own tight loop over those 50
states (a scratch ``MjData`` set to each state, clones of the controllers). Each routine runs
hot, as in a real loop (copying a whole ``MjData`` between timed calls evicted the caches and
added ~40 % to everything), and blocks of ~0.1 s share the drifting load of a shared machine.
Timings are medians and 95th percentiles after a warm-up. The JSON keys are documented in
:func:`run_bench`.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import daqp
import mink
import mujoco
import numpy as np

from ...controllers.whole_body import PlainMinkWholeBody, WholeBodyController, WholeBodyParams
from ...scenes.objects import PRESET_NAMES, ObjectParams, object_preset
from ...scenes.robot import ArmServo
from ...scenes.world import World
from ..core import commands as cmd
from ..core.session import Session, SessionParams

__all__ = ["Bench", "BenchConfig", "MinkExamplePeer", "format_report", "run_bench"]

SCHEMA_VERSION = 1

TARGETS = {
    "full_over_physics_qp": 2.0,
    "full_over_peer": 1.0,
    "rtf_rigid": 10.0,
    "rtf_partial": 10.0,
    "rtf_rope_n40": 4.0,
    "object_switch_ms": 200.0,
    "telemetry_ratio": 0.10,
}
"""The issue's targets: ratios are upper bounds, real-time factors lower bounds."""


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """Repetition counts of one run (see :meth:`full` and :meth:`quick`)."""

    settle_s: float
    """Settling before the tare of each session [s] (simulated)."""
    warmup_steps: int
    """Control steps run (and measured, then dropped) before the timed ones."""
    cycle_steps: int
    """Timed control steps per preset."""
    chain_steps: int
    """Timed ``mj_step`` calls per rope segment count."""
    rtf_sim_s: float
    """Simulated time of each headless real-time-factor run [s]."""
    switch_repeats: int
    """Repetitions of each switch."""
    render_frames: int
    """Rendered frames per client count (paced at 30 Hz)."""
    telemetry_sim_s: float
    """Simulated time of each telemetry-cost run [s]."""
    interactive_s: float
    """Wall time of the interactive demo run [s]; 0 skips it."""
    segment_counts: tuple[int, ...] = (10, 20, 40)
    """Rope segment counts of the ``mj_step`` scan."""
    telemetry_repeats: int = 1
    """Runs of each telemetry mode (alternating the order of the modes); medians reported."""
    label: str = "custom"
    """``full``, ``quick`` or ``custom`` (in the report's ``meta``)."""

    @staticmethod
    def full() -> BenchConfig:
        """The default run (< 2 min here)."""
        return BenchConfig(
            settle_s=2.0,
            warmup_steps=300,
            cycle_steps=2000,
            chain_steps=1500,
            rtf_sim_s=4.0,
            switch_repeats=5,
            render_frames=90,
            telemetry_sim_s=6.0,
            interactive_s=4.0,
            telemetry_repeats=3,
            label="full",
        )

    @staticmethod
    def quick() -> BenchConfig:
        """``--quick`` (< 20 s here): every section, few repetitions."""
        return BenchConfig(
            settle_s=0.4,
            warmup_steps=60,
            cycle_steps=250,
            chain_steps=200,
            rtf_sim_s=0.5,
            switch_repeats=2,
            render_frames=15,
            telemetry_sim_s=0.4,
            interactive_s=0.0,
            label="quick",
        )


# ---------------------------------------------------------------------------- statistics
def stats(samples_s: list[float] | np.ndarray) -> dict[str, float]:
    """``{"median_us", "p95_us", "n"}`` of durations given in seconds."""
    a = np.asarray(samples_s, dtype=float)
    if a.size == 0:
        return {"median_us": math.nan, "p95_us": math.nan, "n": 0}
    return {
        "median_us": float(np.median(a) * 1e6),
        "p95_us": float(np.percentile(a, 95) * 1e6),
        "n": int(a.size),
    }


def _median_of(values: list[float]) -> float:
    return float(np.median(values))


def _median(entry: dict[str, float] | None) -> float:
    return math.nan if entry is None else float(entry["median_us"])


# ---------------------------------------------------------------------------- scripted hand
def hand_target(p0: np.ndarray, t_s: float) -> np.ndarray:
    """A carrying motion for the benchmark [m], Shape (3,): pull/push 0.25 m at 0.25 Hz, sideways
    0.15 m at 0.125 Hz, lift/lower 0.05 m at 0.5 Hz around ``p0`` (peak ≈ 0.4 m/s)."""
    w = 2.0 * math.pi
    return p0 + np.array(
        [
            0.25 * math.sin(w * 0.25 * t_s),
            0.15 * math.sin(w * 0.125 * t_s),
            0.05 * math.sin(w * 0.5 * t_s),
        ]
    )


_GIZMO_EVERY = 25
"""Control steps between two hand-target commands (20 Hz, the viser gizmo's rate)."""


def _drive(session: Session, p0: np.ndarray, k: int) -> None:
    if k % _GIZMO_EVERY == 0:
        session.submit(cmd.SetHandTarget.of(hand_target(p0, k * session.control_dt_s)))


# ---------------------------------------------------------------------------- the peer
class MinkExamplePeer:
    """mink's examples' control step on the robot-only model: ``FrameTask`` on the ``ee`` site,
    ``PostureTask`` to the home posture, ``ConfigurationLimit`` + ``VelocityLimit``,
    ``mink.solve_ik(..., "daqp", damping=1e-3)``, ``Configuration.integrate_inplace``.

    Args:
        model: Robot-only model (the one the whole-body controller uses).
        q_def: Posture target [m, rad], Shape (9,).
        params: Supplies the velocity limits and the position-limit gain.
    """

    def __init__(
        self, model: mujoco.MjModel, q_def: np.ndarray, params: WholeBodyParams | None = None
    ) -> None:
        p = WholeBodyParams() if params is None else params
        self.configuration = mink.Configuration(model, q_def)
        self.ee_task = mink.FrameTask(
            "ee", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-6
        )
        self.posture_task = mink.PostureTask(model, cost=1e-2)
        self.posture_task.set_target(np.asarray(q_def, dtype=float))
        self.tasks = [self.ee_task, self.posture_task]
        self.limits = [
            mink.ConfigurationLimit(model, gain=p.position_limit_gain),
            mink.VelocityLimit(model, p.velocity_limits()),
        ]

    def step(
        self, q: np.ndarray, p_world_d: np.ndarray, quat_wxyz_d: np.ndarray, dt: float
    ) -> np.ndarray:
        """One step to the pose target; returns q̇ [m/s, rad/s], Shape (9,)."""
        cfg = self.configuration
        cfg.update(q)
        target = mink.SE3.from_rotation_and_translation(mink.SO3(quat_wxyz_d), p_world_d)
        self.ee_task.set_target(target)
        vel = mink.solve_ik(cfg, self.tasks, dt, "daqp", damping=1e-3, limits=self.limits)
        cfg.integrate_inplace(vel, dt)
        return vel


def _physics(model: mujoco.MjModel, data: mujoco.MjData, n: int) -> None:
    for _ in range(n):
        mujoco.mj_step(model, data)


# ---------------------------------------------------------------------------- per preset
_BLOCK = 50
"""Control steps per measurement block (see :func:`_bench_preset`)."""


def _bench_preset(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Per-step timings of one session on the scripted motion, in blocks.

    Each block runs ``_BLOCK`` consecutive ``Session.step`` calls (timed; the physics state,
    sensor readings and MoCap output are saved after each, a small copy), then replays those
    states through each measured routine in its own tight loop: ``mj_step`` on a scratch
    ``MjData`` set to each state, the ACI clones, the whole-body controller and its bare QP,
    and the two peers. Every routine thus runs hot, as in a real loop, and blocks of ~0.1 s
    keep a drifting machine load common to all of them.
    """
    dt = session.control_dt_s
    n_sub = round(dt / session.model.opt.timestep)
    robot = session.robot_model
    q_def = session.world.robot_qpos_home
    wb_params = session.params.whole_body
    wbc = WholeBodyController(robot, q_def, wb_params)
    plain = PlainMinkWholeBody(robot, q_def, wb_params)
    peer = MinkExamplePeer(robot, q_def, wb_params)
    wrench = copy.deepcopy(session.wrench)
    controller = copy.deepcopy(session.controller)
    p0 = session.world.human_hand_pos()
    servo = ArmServo.from_model(session.model)
    keys = (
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
    t: dict[str, list[float]] = {k: [] for k in keys}
    clock = time.perf_counter
    qp_tol = wb_params.qp_primal_tol
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    total = cfg.warmup_steps + cfg.cycle_steps
    k = 0
    while k < total:
        nb = min(_BLOCK, total - k)
        m = session.model
        ids = session.ids
        scratch = mujoco.MjData(m)
        states = np.zeros((nb, mujoco.mj_stateSize(m, spec)))
        inputs = []
        b: dict[str, list[float]] = {key: [] for key in keys}
        for j in range(nb):
            _drive(session, p0, k + j)
            t0 = clock()
            session.step()
            b["full"].append(clock() - t0)
            d = session.data
            if session.model is not m:  # rebuilt by an automatic reset: drop this block
                break
            mujoco.mj_getState(m, d, states[j], spec)
            a = ids.ft_force_adr
            inputs.append(
                (
                    d.sensordata[a : a + 3].copy(),
                    d.site_xmat[ids.site_ft].copy(),
                    np.array(session.mocap.v_measured),
                    d.qpos[ids.robot_qpos_adr],
                )
            )
        if len(inputs) < nb:
            k += nb
            continue
        # Physics alone.
        for j in range(nb):
            mujoco.mj_setState(m, scratch, states[j], spec)
            t0 = clock()
            _physics(m, scratch, n_sub)
            b["mj_step"].append(clock() - t0)
        # ACI update on clones fed with the recorded readings.
        refs = []
        for f_site, R_world_ft, v_h, _ in inputs:
            t0 = clock()
            f_h = wrench.update(f_site, R_world_ft)
            t1 = clock()
            refs.append(controller.update(f_h, v_h, dt))
            t2 = clock()
            b["wrench"].append(t1 - t0)
            b["aci"].append(t2 - t0)
        # Whole-body controller and its bare QP solve (the same arguments as inside compute).
        for (_, _, _, q), ref in zip(inputs, refs, strict=True):
            t0 = clock()
            wbc.compute(q, ref.p_world_d, ref.quat_wxyz_d, ref.twist_d, dt)
            b["whole_body"].append(clock() - t0)
            H, f, ub, lb = wbc._H.copy(), wbc._f.copy(), wbc._ub.copy(), wbc._lb.copy()
            sense = wbc._sense.copy()
            t0 = clock()
            daqp.solve(H, f, wbc._A, ub, lb, sense, primal_tol=qp_tol)
            b["qp"].append(clock() - t0)
        # Peer 1: mink's examples (solve_ik, integrate, set-points) + mj_step.
        for j, ((_, _, _, q), ref) in enumerate(zip(inputs, refs, strict=True)):
            mujoco.mj_setState(m, scratch, states[j], spec)
            t0 = clock()
            vel = peer.step(q, ref.p_world_d, ref.quat_wxyz_d, dt)
            scratch.ctrl[ids.robot_actuators[:3]] = vel[:3]
            scratch.ctrl[ids.robot_actuators[3:]] = peer.configuration.q[3:]
            t1 = clock()
            _physics(m, scratch, n_sub)
            t2 = clock()
            b["peer"].append(t2 - t0)
            b["mj_step_in_peer"].append(t2 - t1)
        # Peer 2: the plain mink formulation of our controller + servo set-points + mj_step.
        for j, ((_, _, _, q), ref) in enumerate(zip(inputs, refs, strict=True)):
            mujoco.mj_setState(m, scratch, states[j], spec)
            t0 = clock()
            out = plain.compute(q, ref.p_world_d, ref.quat_wxyz_d, ref.twist_d, dt)
            qd = out.qdot
            scratch.ctrl[ids.robot_actuators[:3]] = qd[:3]
            scratch.ctrl[ids.robot_actuators[3:]] = servo.ctrl(q[3:] + qd[3:] * dt, qd[3:])
            _physics(m, scratch, n_sub)
            b["peer_plain"].append(clock() - t0)
        skip = max(0, cfg.warmup_steps - k)
        for key in keys:
            t[key].extend(b[key][skip:])
        k += nb
    out_stats: dict[str, Any] = {key: stats(v) for key, v in t.items()}
    snap = session.latest()
    out_stats["state"] = {
        "resets": snap.resets,
        "safety_state": snap.safety_state,
        "qp_ok": bool(snap.qp_ok),
        "nq": int(session.model.nq),
    }
    return out_stats


def _rtf(session: Session, sim_s: float) -> tuple[float, float]:
    """Headless real-time factor over ``sim_s`` of the scripted motion: simulated / wall time,
    and simulated / CPU time of this thread (what one free core would give)."""
    p0 = session.world.human_hand_pos()
    n = round(sim_s / session.control_dt_s)
    k0 = session.step_count
    t0, c0 = time.perf_counter(), time.thread_time()
    for k in range(n):
        _drive(session, p0, k0 + k)
        session.step()
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    sim = n * session.control_dt_s
    return sim / wall, sim / max(cpu, 1e-9)


def _rope(n_segments: int) -> ObjectParams:
    return dataclasses.replace(object_preset("rope"), n_segments=n_segments)


def _bench_chain(n_segments: int, steps: int, warmup: int) -> dict[str, float]:
    """``mj_step`` of the world with a rope of ``n_segments`` (robot holding, hand moving)."""
    world = World(_rope(n_segments))
    m, d = world.model, world.data
    p0 = world.human_hand_pos()
    ts = []
    for k in range(warmup + steps):
        if k % _GIZMO_EVERY == 0:
            world.set_human_target(hand_target(p0, k * m.opt.timestep))
        t0 = time.perf_counter()
        mujoco.mj_step(m, d)
        if k >= warmup:
            ts.append(time.perf_counter() - t0)
    return stats(ts)


def _step_wall(session: Session, command: cmd.Command) -> float:
    session.submit(command)
    t0 = time.perf_counter()
    session.step()
    return time.perf_counter() - t0


def _bench_switches(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Wall time of the step that applies a switch (includes any rebuild), per kind."""
    p0 = session.world.human_hand_pos()
    preset_t, controller_t, rebuild_t = [], [], []
    cycle = [p for p in PRESET_NAMES if p != session.world.object_params.name]
    cycle.append(session.world.object_params.name)
    for r in range(cfg.switch_repeats):
        for name in cycle:
            preset_t.append(_step_wall(session, cmd.SetObject(name)))
            for k in range(5):
                _drive(session, p0, k)
                session.step()
        for name in ("admittance", "aci"):
            controller_t.append(_step_wall(session, cmd.SetController(name)))
            session.step()
        del r
    original = session.world.object_params
    for n_seg in (40, original.n_segments):
        params = _rope(n_seg) if n_seg != original.n_segments else original
        # A topology change (segment count) is reached by SetObject with an ObjectParams.
        rebuild_t.append(_step_wall(session, cmd.SetObject(params)))
    return {
        "object_preset": stats(preset_t),
        "object_preset_max_us": float(max(preset_t) * 1e6),
        "controller": stats(controller_t),
        "object_rebuild": stats(rebuild_t),
    }


# ---------------------------------------------------------------------------- viser
_CLIENT_CODE = r"""
import sys, threading
import msgspec
from websockets.sync.client import connect
port, n, proto = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
camera = msgspec.msgpack.encode({
    "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.0, -3.0, 2.0],
    "fov": 0.9, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
    "look_at": [1.5, 0.0, 0.8], "up_direction": [0.0, 0.0, 1.0]})
conns = []
for _ in range(n):
    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[proto], max_size=None, open_timeout=20)
    ws.send(camera)
    conns.append(ws)
def drain(ws):
    try:
        for _ in ws:
            pass
    except Exception:
        pass
for ws in conns:
    threading.Thread(target=drain, args=(ws,), daemon=True).start()
print("ready", flush=True)
sys.stdin.read()
for ws in conns:
    ws.close()
"""


@contextlib.contextmanager
def raw_clients(server: Any, n: int, timeout_s: float = 30.0) -> Iterator[None]:
    """``n`` raw websocket clients in a subprocess (subprotocol ``viser-v<version>``) that
    report a camera, as a browser does, and read every frame; closed on exit."""
    if n == 0:
        yield
        return
    import viser

    n_before = len(server.get_clients())
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            _CLIENT_CODE,
            str(int(server.get_port())),
            str(n),
            f"viser-v{viser.__version__}",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + timeout_s
        while len(server.get_clients()) < n_before + n:
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError(f"{n} raw websocket clients did not connect")
            time.sleep(0.02)
        time.sleep(0.3)  # the initial scene goes out to the new clients
        yield
    finally:
        with contextlib.suppress(Exception):
            assert proc.stdin is not None
            proc.stdin.close()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def _bench_render(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Per-frame cost of :meth:`web.panel.DemoUI.render_once` with 0, 1 and 3 clients."""
    try:
        import viser

        from ..web.panel import DemoUI
    except ImportError as error:  # pragma: no cover - the UI is part of the app
        return {"error": f"viser UI not importable: {error}"}
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner even if not verbose
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    result: dict[str, Any] = {}
    try:
        ui = DemoUI(server, session)
        p0 = session.world.human_hand_pos()
        period = 1.0 / ui.render_hz
        steps_per_frame = max(1, round(period / session.control_dt_s))
        k = session.step_count
        for n_clients in (0, 1, 3):
            with raw_clients(server, n_clients):
                walls: list[float] = []
                step_cpu = 0.0
                cpu0 = time.process_time()
                next_t = time.perf_counter()
                for _ in range(cfg.render_frames):
                    c0 = time.thread_time()
                    for _ in range(steps_per_frame):
                        _drive(session, p0, k)
                        session.step()
                        k += 1
                    step_cpu += time.thread_time() - c0
                    t0 = time.perf_counter()
                    ui.render_once()
                    walls.append(time.perf_counter() - t0)
                    next_t += period
                    time.sleep(max(0.0, next_t - time.perf_counter()))
                cpu = time.process_time() - cpu0 - step_cpu
            entry = stats(walls)
            entry["cpu_per_frame_us"] = float(1e6 * cpu / cfg.render_frames)
            result[f"clients_{n_clients}"] = entry
        ui.close()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    return result


# ---------------------------------------------------------------------------- rerun
TELEMETRY_MODES = {
    "record": ("off", True),
    "serve": ("serve", False),
    "serve_record": ("serve", True),
}
"""Telemetry outputs measured: mode -> (live mode, recording). ``serve`` is the demo's
default; the Record toggle adds the file."""


def _bench_telemetry(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Telemetry CPU next to the control loop for each of :data:`TELEMETRY_MODES`.

    Each mode runs ``cfg.telemetry_repeats`` times, the order of the modes alternating
    between repetitions (the load of a shared machine drifts); medians per mode. The keys of
    the record-only mode stay at the top level (``ms_per_sim_s``, ``ratio_to_control``, ...).
    """
    try:
        from ..telemetry.stream import TelemetryParams, measure_overhead
    except ImportError as error:
        return {"error": f"cocarry.app.telemetry.stream.measure_overhead not available: {error}"}
    runs: dict[str, list[Any]] = {mode: [] for mode in TELEMETRY_MODES}
    errors: dict[str, str] = {}
    names = list(TELEMETRY_MODES)
    for k in range(max(1, cfg.telemetry_repeats)):
        for mode in names if k % 2 == 0 else names[::-1]:
            if mode in errors:
                continue
            live, record = TELEMETRY_MODES[mode]
            try:
                cost = measure_overhead(
                    cfg.telemetry_sim_s,
                    session=session,
                    params=TelemetryParams(live=live),  # type: ignore[arg-type]
                    record=record,
                )
            except Exception as error:  # e.g. no rerun CLI for serve: the other modes go on
                errors[mode] = f"{type(error).__name__}: {error}"
                continue
            runs[mode].append(cost)
    modes: dict[str, Any] = {}
    for mode, costs in runs.items():
        if mode in errors:
            modes[mode] = {"error": errors[mode]}
            continue
        modes[mode] = {
            "ms_per_sim_s": _median_of([c.telemetry_ms_per_sim_s for c in costs]),
            "control_ms_per_sim_s": _median_of([c.control_ms_per_sim_s for c in costs]),
            "ratio_to_control": _median_of([c.ratio for c in costs]),
            "ratios": [c.ratio for c in costs],
            "file_bytes_per_sim_s": _median_of([c.file_bytes / c.sim_s for c in costs]),
            "startup_ms": _median_of([1e3 * c.startup_cpu_s for c in costs]),
            "close_ms": _median_of([1e3 * c.close_cpu_s for c in costs]),
            "sim_s": costs[0].sim_s,
            "n": len(costs),
        }
    params = TelemetryParams()
    out: dict[str, Any] = dict(modes["record"]) if "error" not in modes["record"] else {}
    out.update(
        modes=modes,
        scalar_rate_hz=params.scalar_rate_hz,
        pose_rate_hz=params.pose_rate_hz,
        live_period_s=params.live_period_s,
        live_3d_period_s=params.live_3d_period_s,
        file_period_s=params.file_period_s,
    )
    return out


# ---------------------------------------------------------------------------- interactive
def _bench_interactive(cfg: BenchConfig) -> dict[str, Any]:
    """The demo as a user runs it: real-time runner, 30 Hz render thread, one websocket client
    and a rerun recording (telemetry thread), for ``cfg.interactive_s`` of wall time."""
    import tempfile

    from ..telemetry.stream import Telemetry
    from ..web.demo import start_demo

    with contextlib.redirect_stdout(io.StringIO()):
        demo = start_demo(port=0, params=SessionParams(settle_s=cfg.settle_s))
    tmp = tempfile.TemporaryDirectory(prefix="cocarry-bench-")
    try:
        tel = Telemetry(demo.session, track_points=np.zeros((0, 3)))
        tel.start_recording(path=Path(tmp.name) / "bench.rrd")
        tel.start()
        with raw_clients(demo.server, 1):
            p0 = demo.session.latest().p_world_target
            frames0 = demo.ui.render_stats()["frames"]
            t_sim0, wall0, cpu0 = (
                demo.session.latest().t_s,
                time.perf_counter(),
                time.process_time(),
            )
            misses0 = demo.runner.deadline_misses
            while (wall := time.perf_counter() - wall0) < cfg.interactive_s:
                target = hand_target(p0, wall)
                demo.session.submit(cmd.SetHandTarget.of(target))
                time.sleep(0.05)  # the gizmo's 20 Hz
            wall = time.perf_counter() - wall0
            cpu = time.process_time() - cpu0
            sim = demo.session.latest().t_s - t_sim0
            frames = demo.ui.render_stats()["frames"] - frames0
            misses = demo.runner.deadline_misses - misses0
        tel.close()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            demo.stop()
        tmp.cleanup()
    return {
        "wall_s": wall,
        "rtf": sim / wall,
        "render_hz": frames / wall,
        "cpu_cores": cpu / wall,
        "deadline_misses": int(misses),
    }


# ---------------------------------------------------------------------------- the run
def _session(preset: str, cfg: BenchConfig) -> Session:
    return Session(SessionParams(object=preset, settle_s=cfg.settle_s))


def _section(report: dict[str, Any], name: str, fn: Callable[[], Any]) -> None:
    t0 = time.perf_counter()
    try:
        report[name] = fn()
    except Exception as error:  # one failing section must not lose the others
        report[name] = {"error": f"{type(error).__name__}: {error}"}
    report["meta"]["section_s"][name] = round(time.perf_counter() - t0, 2)


def _ratios_and_targets(report: dict[str, Any]) -> None:
    presets = report.get("presets", {})
    ratios: dict[str, dict[str, float]] = {
        "full_over_physics_qp": {},
        "full_over_peer": {},
        "full_over_peer_plain": {},
    }
    for name, r in presets.items():
        if "error" in r:
            continue
        full = _median(r["full"])
        ratios["full_over_physics_qp"][name] = full / (_median(r["mj_step"]) + _median(r["qp"]))
        ratios["full_over_peer"][name] = full / _median(r["peer"])
        ratios["full_over_peer_plain"][name] = full / _median(r["peer_plain"])
    report["ratios"] = ratios
    report["breakdown"] = {
        name: {
            "physics_us": _median(r["mj_step"]),
            "whole_body_us": _median(r["whole_body"]),
            "qp_us": _median(r["qp"]),
            "aci_us": _median(r["aci"]),
            "rest_us": _median(r["full"])
            - _median(r["mj_step"])
            - _median(r["whole_body"])
            - _median(r["aci"]),
        }
        for name, r in presets.items()
        if "error" not in r
    }
    targets = []

    def add(name: str, value: float, limit: float, upper: bool) -> None:
        ok = value <= limit if upper else value >= limit
        targets.append(
            {
                "name": name,
                "value": value,
                "limit": limit,
                "kind": "max" if upper else "min",
                "ok": bool(ok and math.isfinite(value)),
            }
        )

    for name, value in ratios["full_over_physics_qp"].items():
        add(f"full_over_physics_qp.{name}", value, TARGETS["full_over_physics_qp"], True)
    for name, value in ratios["full_over_peer"].items():
        add(f"full_over_peer.{name}", value, TARGETS["full_over_peer"], True)
    rtf = report.get("rtf", {})
    for key in ("rigid", "partial", "rope_n40"):
        if isinstance(rtf.get(key), float):
            add(f"rtf.{key}", rtf[key], TARGETS[f"rtf_{key}"], False)
    for key in ("rigid", "partial", "rope_n40"):
        if isinstance(rtf.get("cpu", {}).get(key), float):
            add(f"rtf_cpu.{key}", rtf["cpu"][key], TARGETS[f"rtf_{key}"], False)
    sw = report.get("switch", {})
    if "object_preset_max_us" in sw:
        add("switch.object_preset_max_ms", sw["object_preset_max_us"] / 1e3,
            TARGETS["object_switch_ms"], True)  # fmt: skip
    if "object_rebuild" in sw:
        add("switch.object_rebuild_median_ms", sw["object_rebuild"]["median_us"] / 1e3,
            TARGETS["object_switch_ms"], True)  # fmt: skip
    for mode, entry in report.get("telemetry", {}).get("modes", {}).items():
        if "ratio_to_control" in entry:
            add(f"telemetry.{mode}", entry["ratio_to_control"], TARGETS["telemetry_ratio"], True)
    report["targets"] = targets


def run_bench(cfg: BenchConfig | None = None, log: Callable[[str], None] | None = None) -> dict:
    """Run every section; returns the report (the JSON written by ``--json``).

    Keys (durations in microseconds; ``{median_us, p95_us, n}`` is a *stats* entry):

    * ``schema``: 1. ``meta``: ``quick``, ``config`` (:class:`BenchConfig`), ``machine``
      (``cpus``, ``load_avg`` before and after, ``python``, versions of mujoco, mink, daqp,
      numpy, viser, rerun), ``wall_s`` and ``section_s`` (seconds per section).
    * ``presets.<preset>`` for rigid, partial, rope: stats entries ``full``
      (``Session.step``), ``mj_step`` (physics of one control period on a copy of the state),
      ``qp`` (the bare ``daqp.solve`` call), ``whole_body`` (``WholeBodyController.compute``),
      ``aci`` (wrench pipeline + collaborative controller update), ``wrench`` (its wrench
      part), ``peer`` (mink's examples: ``solve_ik`` + set-points + ``mj_step``),
      ``mj_step_in_peer`` (the physics part of ``peer``: ``mj_step`` right after Python
      control code, with colder caches than in the ``mj_step`` loop),
      ``peer_plain`` (``PlainMinkWholeBody.compute`` + set-points + ``mj_step``); ``state``
      (``resets``, ``safety_state``, ``qp_ok``, ``nq`` at the end: the run was a normal one).
    * ``chain.rope_n<N>``: stats of ``mj_step`` with a rope of N = 10, 20, 40 segments.
    * ``rtf.<preset>`` and ``rtf.rope_n40``: headless real-time factor at 500 Hz [-]
      (simulated / wall time); ``rtf.cpu.<same keys>``: simulated / CPU time of the stepping
      thread (the wall figure on a free core; on a loaded machine the wall one is lower);
      ``rtf.rope_n40_nq``.
    * ``switch``: stats ``object_preset`` (rigid/partial/rope, a runtime parameter change),
      ``object_preset_max_us``, ``controller`` (aci <-> admittance), ``object_rebuild``
      (a rope of another segment count: the model is rebuilt).
    * ``render.clients_<0|1|3>``: stats of ``DemoUI.render_once`` plus ``cpu_per_frame_us``
      (process CPU of all threads per frame, the session's steps subtracted).
    * ``telemetry``: ``modes.<record|serve|serve_record>`` (recording alone, the served web
      viewer alone, both), each with medians over ``telemetry_repeats`` runs:
      ``ms_per_sim_s`` (steady-state telemetry CPU per simulated second, rerun's threads
      included), ``control_ms_per_sim_s``, ``ratio_to_control`` (``ratios``: every run),
      ``file_bytes_per_sim_s``, ``startup_ms`` and ``close_ms`` (one-off CPU of opening and of
      closing the outputs, all threads), ``sim_s``, ``n``; the record-only entry's keys also
      at the top level (as before); the rates and periods used (``scalar_rate_hz``,
      ``pose_rate_hz``, ``live_period_s``, ``live_3d_period_s``, ``file_period_s``).
    * ``interactive`` (full run only): ``rtf``, ``render_hz``, ``cpu_cores``,
      ``deadline_misses``, ``wall_s``.
    * ``ratios``: ``full_over_physics_qp``, ``full_over_peer``, ``full_over_peer_plain``,
      each per preset (medians of the same run).
    * ``breakdown.<preset>``: medians ``physics_us``, ``whole_body_us`` (QP included),
      ``qp_us``, ``aci_us`` and ``rest_us`` = full - physics - whole body - ACI (MoCap,
      safety, set-points, divergence check, step log, commands).
    * ``targets``: list of ``{name, value, limit, kind ("max"|"min"), ok}``.

    A section that fails holds ``{"error": "..."}`` instead.
    """
    cfg = BenchConfig.full() if cfg is None else cfg
    say = log if log is not None else (lambda _text: None)
    t_start = time.perf_counter()
    report: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "meta": {
            "quick": cfg.label == "quick",
            "config": dataclasses.asdict(cfg),
            "machine": _machine(),
            "section_s": {},
        },
    }
    sessions: dict[str, Session] = {}

    def presets() -> dict[str, Any]:
        out = {}
        for preset in PRESET_NAMES:
            say(f"control cycle: {preset}")
            sessions[preset] = _session(preset, cfg)
            out[preset] = _bench_preset(sessions[preset], cfg)
        return out

    def chains() -> dict[str, Any]:
        out = {}
        for n in cfg.segment_counts:
            say(f"mj_step: rope with {n} segments")
            out[f"rope_n{n}"] = _bench_chain(n, cfg.chain_steps, max(50, cfg.chain_steps // 5))
        return out

    def rtfs() -> dict[str, Any]:
        out: dict[str, Any] = {"cpu": {}}
        for preset in PRESET_NAMES:
            say(f"real-time factor: {preset}")
            session = sessions.get(preset) or _session(preset, cfg)
            out[preset], out["cpu"][preset] = _rtf(session, cfg.rtf_sim_s)
        say("real-time factor: rope with 40 segments")
        rope40 = sessions.get("rope") or _session("rope", cfg)
        rope40.submit(cmd.SetObject(_rope(40)))
        rope40.step()
        out["rope_n40"], out["cpu"]["rope_n40"] = _rtf(rope40, cfg.rtf_sim_s)
        out["rope_n40_nq"] = int(rope40.model.nq)
        return out

    def switches() -> dict[str, Any]:
        say("switch latency")
        return _bench_switches(sessions.get("partial") or _session("partial", cfg), cfg)

    def render() -> dict[str, Any]:
        say("viser render cost")
        return _bench_render(sessions.get("rigid") or _session("rigid", cfg), cfg)

    def telemetry() -> dict[str, Any]:
        say("rerun telemetry cost")
        return _bench_telemetry(sessions.get("rigid") or _session("rigid", cfg), cfg)

    _section(report, "presets", presets)
    _section(report, "chain", chains)
    _section(report, "rtf", rtfs)
    _section(report, "switch", switches)
    _section(report, "render", render)
    _section(report, "telemetry", telemetry)
    if cfg.interactive_s > 0:
        say("interactive demo")
        _section(report, "interactive", lambda: _bench_interactive(cfg))
    _ratios_and_targets(report)
    report["meta"]["machine"]["load_avg_after"] = list(os.getloadavg())
    report["meta"]["wall_s"] = round(time.perf_counter() - t_start, 2)
    return report


def _machine() -> dict[str, Any]:
    from importlib import metadata

    versions = {}
    for dist in ("mujoco", "mink", "daqp", "numpy", "viser", "rerun-sdk"):
        try:
            versions[dist.removesuffix("-sdk")] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist.removesuffix("-sdk")] = "missing"
    return {
        "cpus": os.cpu_count(),
        "load_avg": list(os.getloadavg()),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
    }


# ---------------------------------------------------------------------------- the table
def _cell(entry: Any, scale: float = 1.0) -> str:
    if not isinstance(entry, dict) or "median_us" not in entry:
        return "-"
    return f"{entry['median_us'] * scale:.1f} / {entry['p95_us'] * scale:.1f}"


def format_report(report: dict[str, Any]) -> str:
    """The human-readable table of a :func:`run_bench` report."""
    meta = report["meta"]
    mach = meta["machine"]
    v = mach["versions"]
    lines = [
        f"cocarry bench{' --quick' if meta['quick'] else ''}: {mach['cpus']} CPUs, load "
        f"{mach['load_avg'][0]:.1f} -> {mach.get('load_avg_after', [math.nan])[0]:.1f}, "
        f"python {mach['python']}, mujoco {v['mujoco']}, mink {v['mink']}, daqp {v['daqp']}",
        "",
        "per control step, median / p95 [us]  (same states, blocks of 50 steps)",
    ]
    presets = report.get("presets", {})
    names = [n for n in PRESET_NAMES if n in presets and "error" not in presets[n]]
    rows = [
        ("mj_step (physics)", "mj_step"),
        ("  mj_step after solve_ik (peer)", "mj_step_in_peer"),
        ("bare QP (daqp.solve)", "qp"),
        ("whole-body compute", "whole_body"),
        ("ACI update (wrench+adm+ref)", "aci"),
        ("full cycle (Session.step)", "full"),
        ("peer: mink solve_ik + mj_step", "peer"),
        ("peer: plain-mink WBC + mj_step", "peer_plain"),
    ]
    w0 = 32
    lines.append(" " * w0 + "".join(f"{n:>18s}" for n in names))
    for label, key in rows:
        lines.append(f"{label:<{w0}s}" + "".join(f"{_cell(presets[n][key]):>18s}" for n in names))
    if "error" in presets:
        lines.append(f"  presets: {presets['error']}")
    ratios = report.get("ratios", {})
    for key, label in (
        ("full_over_physics_qp", "full / (mj_step + QP)  [<= 2.0]"),
        ("full_over_peer", "full / peer  [<= 1.0]"),
        ("full_over_peer_plain", "full / plain-mink peer"),
    ):
        vals = ratios.get(key, {})
        lines.append(f"{label:<{w0}s}" + "".join(f"{vals.get(n, math.nan):>18.2f}" for n in names))
    breakdown = report.get("breakdown", {})
    lines.append(
        f"{'rest = full - mj - WBC - ACI':<{w0}s}"
        + "".join(f"{breakdown.get(n, {}).get('rest_us', math.nan):>18.1f}" for n in names)
    )
    rtf = report.get("rtf", {})
    rtf_cpu = rtf.get("cpu", {})
    lines.append(
        f"{'headless RTF @ 500 Hz (wall)':<{w0}s}"
        + "".join(f"{rtf.get(n, math.nan):>18.1f}" for n in names)
        + (f"   rope N=40: {rtf['rope_n40']:.1f}" if isinstance(rtf.get("rope_n40"), float) else "")
    )
    lines.append(
        f"{'headless RTF (sim / CPU time)':<{w0}s}"
        + "".join(f"{rtf_cpu.get(n, math.nan):>18.1f}" for n in names)
        + (f"   rope N=40: {rtf_cpu['rope_n40']:.1f}" if "rope_n40" in rtf_cpu else "")
    )
    lines.append("")
    chain = report.get("chain", {})
    if chain and "error" not in chain:
        lines.append(
            "mj_step, rope by segment count [us]: "
            + ", ".join(f"N={k[6:]} {_cell(e)}" for k, e in chain.items())
        )
    sw = report.get("switch", {})
    if "object_preset" in sw:
        lines.append(
            f"switch latency [ms] (median / p95): object preset {_cell(sw['object_preset'], 1e-3)}"
            f" (max {sw['object_preset_max_us'] / 1e3:.1f}), controller "
            f"{_cell(sw['controller'], 1e-3)}, object rebuild {_cell(sw['object_rebuild'], 1e-3)}"
        )
    render = report.get("render", {})
    if "clients_0" in render:
        lines.append(
            "viser render per frame [us] (render_once median / p95; CPU all threads): "
            + ", ".join(
                f"{k[8:]} clients {_cell(e)}; {e['cpu_per_frame_us']:.0f}"
                for k, e in render.items()
            )
        )
    tel = report.get("telemetry", {})
    for mode, entry in tel.get("modes", {}).items():
        if "ms_per_sim_s" in entry:
            lines.append(
                f"rerun telemetry ({mode}): {entry['ms_per_sim_s']:.1f} ms CPU per simulated s "
                f"({100 * entry['ratio_to_control']:.1f} % of the control loop, median of "
                f"{entry['n']}), {entry['file_bytes_per_sim_s'] / 1e3:.0f} kB/s of recording; "
                f"once: start-up {entry['startup_ms']:.0f} ms, close {entry['close_ms']:.0f} ms"
            )
        else:
            lines.append(f"rerun telemetry ({mode}): {entry.get('error', '?')}")
    inter = report.get("interactive", {})
    if "rtf" in inter:
        lines.append(
            f"interactive demo (runner + 30 Hz render + 1 client + rerun recording): RTF "
            f"{inter['rtf']:.2f}, render {inter['render_hz']:.1f} Hz, CPU "
            f"{inter['cpu_cores']:.2f} cores, {inter['deadline_misses']} deadline misses"
        )
    for name in ("chain", "rtf", "switch", "render", "telemetry", "interactive"):
        entry = report.get(name)
        if isinstance(entry, dict) and "error" in entry:
            lines.append(f"{name}: {entry['error']}")
    lines.append("")
    lines.append("targets:")
    for t in report.get("targets", []):
        rel = "<=" if t["kind"] == "max" else ">="
        lines.append(
            f"  {'ok  ' if t['ok'] else 'MISS'} {t['name']:<36s} {t['value']:9.2f} {rel} "
            f"{t['limit']:g}"
        )
    lines.append(f"({meta.get('wall_s', math.nan):.1f} s)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- the command
@dataclasses.dataclass(frozen=True)
class Bench:
    """Measure the cost of physics, QP, ACI and the full control cycle (``cocarry bench``)."""

    json: Path | None = None
    """Also write the report as JSON to this file."""
    quick: bool = False
    """Few repetitions (< 20 s): a smoke run, not a measurement to quote."""

    def run(self) -> int:
        """Run, print the table (and write the JSON); returns the exit status (0)."""
        cfg = BenchConfig.quick() if self.quick else BenchConfig.full()
        report = run_bench(cfg, log=lambda text: print(f"... {text}", file=sys.stderr, flush=True))
        print(format_report(report), flush=True)
        if self.json is not None:
            path = Path(self.json)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(_finite(report), indent=2, allow_nan=False) + "\n")
        return 0


def _finite(value: Any) -> Any:
    """``value`` with NaN/inf floats as None (strict JSON)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def main(argv: list[str] | None = None) -> int:
    """``python -m app.bench [--json FILE] [--quick]``."""
    import tyro

    return tyro.cli(Bench, args=argv).run()


if __name__ == "__main__":
    sys.exit(main())
