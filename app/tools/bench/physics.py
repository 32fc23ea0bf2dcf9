"""Headless figures: ``mj_step`` by rope segment count, real-time factors, switch latency."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import mujoco

from ....scenes.objects import PRESET_NAMES, ObjectParams, object_preset
from ....scenes.world import World
from ...core import commands as cmd
from ...core.session import Session
from .config import BenchConfig
from .motion import GIZMO_EVERY, drive, hand_target
from .stats import stats

__all__ = ["RTF_BLOCK", "bench_chain", "bench_switches", "real_time_factors", "rope"]


def rope(n_segments: int) -> ObjectParams:
    """The rope preset with ``n_segments`` segments."""
    return dataclasses.replace(object_preset("rope"), n_segments=n_segments)


RTF_BLOCK = 50
"""Control steps per turn when :func:`real_time_factors` steps several sessions."""


def real_time_factors(sessions: Sequence[Session], sim_s: float) -> list[tuple[float, float]]:
    """Headless real-time factor of each session over ``sim_s`` [s] of the scripted motion:
    simulated / wall time, and simulated / CPU time of this thread (what one free core would
    give).

    The sessions take turns, :data:`RTF_BLOCK` steps each, the order alternating: a shared
    machine's speed drifts by tens of percent within seconds, and sessions timed one after
    the other would compare the drift, not the sessions.
    """
    n = round(sim_s / sessions[0].control_dt_s)
    p0 = [s.world.human_hand_pos() for s in sessions]
    k0 = [s.step_count for s in sessions]
    wall = [0.0] * len(sessions)
    cpu = [0.0] * len(sessions)
    for turn, start in enumerate(range(0, n, RTF_BLOCK)):
        order = range(len(sessions)) if turn % 2 == 0 else reversed(range(len(sessions)))
        for i in order:
            session = sessions[i]
            t0, c0 = time.perf_counter(), time.thread_time()
            for k in range(start, min(start + RTF_BLOCK, n)):
                drive(session, p0[i], k0[i] + k)
                session.step()
            wall[i] += time.perf_counter() - t0
            cpu[i] += time.thread_time() - c0
    sim = n * sessions[0].control_dt_s
    return [(sim / w, sim / max(c, 1e-9)) for w, c in zip(wall, cpu, strict=True)]


def bench_chain(n_segments: int, steps: int, warmup: int) -> dict[str, float]:
    """Stats of ``mj_step`` of the world with a rope of ``n_segments`` (robot holding, hand
    moving), after ``warmup`` untimed steps."""
    world = World(rope(n_segments))
    m, d = world.model, world.data
    p0 = world.human_hand_pos()
    ts = []
    for k in range(warmup + steps):
        if k % GIZMO_EVERY == 0:
            world.set_human_target(hand_target(p0, k * m.opt.timestep))
        t0 = time.perf_counter()
        mujoco.mj_step(m, d)
        if k >= warmup:
            ts.append(time.perf_counter() - t0)
    return stats(ts)


def _step_wall(session: Session, command: cmd.Command) -> float:
    """Wall time of the step that applies ``command`` [s]."""
    session.submit(command)
    t0 = time.perf_counter()
    session.step()
    return time.perf_counter() - t0


def bench_switches(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Wall time of the step that applies a switch (includes any rebuild), per kind: object
    preset, controller, and a rope of another segment count (the model is rebuilt)."""
    p0 = session.world.human_hand_pos()
    preset_t, controller_t, rebuild_t = [], [], []
    cycle = [p for p in PRESET_NAMES if p != session.world.object_params.name]
    cycle.append(session.world.object_params.name)
    for _ in range(cfg.switch_repeats):
        for name in cycle:
            preset_t.append(_step_wall(session, cmd.SetObject(name)))
            for k in range(5):
                drive(session, p0, k)
                session.step()
        for name in ("admittance", "aci"):
            controller_t.append(_step_wall(session, cmd.SetController(name)))
            session.step()
    original = session.world.object_params
    for n_seg in (40, original.n_segments):
        params = rope(n_seg) if n_seg != original.n_segments else original
        # A topology change (segment count) is reached by SetObject with an ObjectParams.
        rebuild_t.append(_step_wall(session, cmd.SetObject(params)))
    return {
        "object_preset": stats(preset_t),
        "object_preset_max_us": float(max(preset_t) * 1e6),
        "controller": stats(controller_t),
        "object_rebuild": stats(rebuild_t),
    }
