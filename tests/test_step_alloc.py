"""The control step allocates nothing that outlives it: over hundreds of steps with the hand
moving, the count of Python memory blocks and the memory held by allocation sites stay flat
(the step works in preallocated buffers and live views of ``MjData``)."""

from __future__ import annotations

import fnmatch
import gc
import math
import re
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from conftest import FastParams

from cocarry.app.core import commands as cmd
from cocarry.app.core import journal
from cocarry.app.core.session import Session
from cocarry.controllers.safety import SafetyMonitor, SafetyParams

GIZMO_EVERY = 25
"""Control steps between two hand-target commands (the viser gizmo's 20 Hz)."""


def _hand_target(p0: np.ndarray, t_s: float) -> np.ndarray:
    """A carrying motion around ``p0`` [m], Shape (3,): ±0.15 m pull/push, ±0.08 m sideways,
    ±0.03 m lift (peak ≈ 0.5 m/s), so the MoCap, the ACI, the QP and the arm all work."""
    w = 2.0 * math.pi * t_s
    return p0 + np.array([0.15 * math.sin(0.5 * w), 0.08 * math.sin(0.25 * w), 0.03 * math.sin(w)])


def _drive(s: Session, p0: np.ndarray, k0: int, n: int, via: str) -> int:
    """``n`` control steps from step ``k0`` with the hand moving: ``via`` ``"follow"`` sets
    the target every step (:meth:`Session.follow_target`, as a twin), ``"commands"`` sends a
    ``SetHandTarget`` every :data:`GIZMO_EVERY` steps (the session's clamp and rate limit)."""
    dt = s.control_dt_s
    for k in range(k0, k0 + n):
        if via == "follow":
            s.follow_target(_hand_target(p0, k * dt))
        elif k % GIZMO_EVERY == 0:
            s.submit(cmd.SetHandTarget.of(_hand_target(p0, k * dt)))
        s.step()
    return k0 + n


def _moving_session(fast_params: FastParams, via: str) -> tuple[Session, np.ndarray, int]:
    """A partial-strip session after 300 warm-up steps of the motion (lazy caches filled)."""
    s = Session(fast_params(object="partial"))
    p0 = s.world.human_target.copy()
    k = _drive(s, p0, 0, 300, via)
    return s, p0, k


@pytest.mark.parametrize("via", ["follow", "commands"])
def test_the_step_does_not_grow_the_count_of_memory_blocks(
    fast_params: FastParams, via: str
) -> None:
    """``sys.getallocatedblocks`` before and after 500 steps (three times): a small constant
    at most (plus what the journal keeps of each command), never a block per step (+500)."""
    s, p0, k = _moving_session(fast_params, via)
    counts = []
    for _ in range(3):
        gc.collect()
        counts.append(sys.getallocatedblocks())
        k = _drive(s, p0, k, 500, via)
    gc.collect()
    counts.append(sys.getallocatedblocks())
    growth = np.diff(counts)
    # The journal keeps every command (replay): ≈ 8 blocks each (the command, its tuple and
    # floats, the ring's entry), 20 commands per 500 steps.
    allowed = 12 + (10 * 500 // GIZMO_EVERY if via == "commands" else 0)
    assert np.all(growth <= allowed), f"blocks after each 500 steps: {counts}"
    snap = s.latest()
    assert snap.auto_resets == 0 and snap.safety_state in ("ok", "clamped")
    assert float(np.linalg.norm(snap.v_h)) > 0.01, "the hand did not move"


@pytest.mark.parametrize("via", ["follow", "commands"])
def test_no_allocation_site_of_the_step_holds_memory_after_200_steps(
    fast_params: FastParams, via: str
) -> None:
    """tracemalloc over 200 steps: the memory held by the allocation sites grows by less than
    4 kB in all (a float kept per step: 6.4 kB, a 3-vector: 25 kB; the reference generator's
    0.25 s window holds a varying number of samples, ≈ 1.4 kB). The test's own targets and
    commands and the command journal (which keeps every command) are left out."""
    s, p0, k = _moving_session(fast_params, via)
    left_out = (
        tracemalloc.Filter(False, __file__),
        tracemalloc.Filter(False, str(Path(journal.__file__))),
        tracemalloc.Filter(False, tracemalloc.__file__),
        tracemalloc.Filter(False, fnmatch.__file__),  # the filters' compiled patterns
        tracemalloc.Filter(False, str(Path(re.__file__).parent / "*")),
    )
    tracemalloc.start(1)
    try:
        k = _drive(s, p0, k, 20, via)
        gc.collect()
        before = tracemalloc.take_snapshot().filter_traces(left_out)
        _drive(s, p0, k, 200, via)
        gc.collect()
        after = tracemalloc.take_snapshot().filter_traces(left_out)
    finally:
        tracemalloc.stop()
    stats = after.compare_to(before, "lineno")
    held = sum(max(0, st.size_diff) for st in stats)
    top = [str(st) for st in stats[:5]]
    assert held < 4096, f"{held} B more held after 200 steps; top sites:\n" + "\n".join(top)


def test_filter_into_is_filter_in_a_buffer() -> None:
    """:meth:`SafetyMonitor.filter_into` gives :meth:`SafetyMonitor.filter`'s command, state
    and reason step by step through clamps, force stops, QP failures and recoveries."""
    params = SafetyParams(release_hold_s=0.02)
    a, b = SafetyMonitor(params), SafetyMonitor(params)
    rng = np.random.default_rng(7)
    out = np.full(9, np.nan)
    states = set()
    for k in range(3000):
        qdot = rng.normal(scale=1.5, size=9) * (k % 7 != 0)
        force = 200.0 if 1000 <= k % 1500 < 1010 else float(rng.uniform(0.0, 60.0))
        qp_ok = not (2000 <= k < 2005)
        expected = a.filter(qdot, force, qp_ok, 0.002)
        state = b.filter_into(qdot, force, qp_ok, 0.002, out)
        assert state == expected.state and b.reason == expected.reason
        assert out.tobytes() == expected.qdot.tobytes()
        states.add(state)
    assert states == {"ok", "clamped", "protective_stop", "qp_failed", "recovering"}
