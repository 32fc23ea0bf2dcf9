"""The runtime re-tare's state machine: its phases, transitions and the samples it averages;
and in a session: a Tare holds the robot, re-tares and lets it go, a reset cancels it."""

from __future__ import annotations

import numpy as np
import pytest

from cocarry.app.core import commands as cmd
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.core.tare import RuntimeTare, TarePhase

DT = 0.002
_F = np.array([1.0, 2.0, 3.0])
_R = np.eye(3).ravel()


class _Sink:
    """Records what a tare asks of the wrench pipeline."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.samples = 0

    def tare_begin(self) -> None:
        self.calls.append("begin")
        self.samples = 0

    def add_tare_sample(self, f_site: np.ndarray, R_world_site: np.ndarray) -> None:
        assert f_site is _F and R_world_site is _R
        self.samples += 1

    def tare_end(self) -> int:
        self.calls.append("end")
        return self.samples


def _advance(tare: RuntimeTare, sink: _Sink, t0: float, t1: float) -> list[float]:
    """Advance once per control period on [t0, t1] [s]; the times at which a tare finished."""
    done = []
    for k in range(round((t1 - t0) / DT) + 1):
        t = t0 + k * DT
        if tare.holding and tare.advance(t, sink, _F, _R):
            done.append(t)
    return done


def test_a_new_tare_is_idle_and_does_not_hold() -> None:
    tare = RuntimeTare(settle_s=0.3, average_s=0.5)
    assert tare.phase is TarePhase.IDLE and not tare.holding


def test_request_settles_then_averages_then_ends_idle() -> None:
    tare, sink = RuntimeTare(settle_s=0.3, average_s=0.5), _Sink()
    tare.request(1.0)
    assert tare.phase is TarePhase.SETTLING and tare.holding
    assert _advance(tare, sink, 1.0, 1.298) == [] and sink.calls == []
    assert tare.phase is TarePhase.SETTLING
    assert _advance(tare, sink, 1.3, 1.3) == []
    assert tare.phase is TarePhase.AVERAGING and sink.calls == ["begin"] and sink.samples == 1
    done = _advance(tare, sink, 1.302, 2.0)
    assert done == [pytest.approx(1.8)] and sink.calls == ["begin", "end"]
    assert sink.samples == 251  # every period of [1.3, 1.8] s
    assert tare.phase is TarePhase.IDLE and not tare.holding


def test_zero_settling_averages_from_the_request() -> None:
    tare, sink = RuntimeTare(settle_s=0.0, average_s=0.01), _Sink()
    tare.request(0.0)
    assert _advance(tare, sink, 0.0, 0.02) == [pytest.approx(0.01)] and sink.samples == 6


def test_a_request_while_averaging_starts_over_without_the_old_samples() -> None:
    tare, sink = RuntimeTare(settle_s=0.3, average_s=0.5), _Sink()
    tare.request(0.0)
    _advance(tare, sink, 0.0, 0.5)
    assert tare.phase is TarePhase.AVERAGING and sink.samples > 0
    tare.request(0.5)
    assert tare.phase is TarePhase.SETTLING
    samples = sink.samples
    assert _advance(tare, sink, 0.502, 0.798) == [] and sink.samples == samples
    assert _advance(tare, sink, 0.8, 2.0) == [pytest.approx(1.3)]
    assert sink.calls == ["begin", "begin", "end"] and sink.samples == 251


@pytest.mark.parametrize("until_s", [0.1, 0.5])  # settling, averaging
def test_cancel_forgets_the_tare_in_any_phase(until_s: float) -> None:
    tare, sink = RuntimeTare(settle_s=0.3, average_s=0.5), _Sink()
    tare.request(0.0)
    _advance(tare, sink, 0.0, until_s)
    tare.cancel()
    assert tare.phase is TarePhase.IDLE and not tare.holding
    calls = list(sink.calls)
    assert not tare.advance(3.0, sink, _F, _R) and sink.calls == calls


def test_a_session_holds_still_while_taring_and_a_reset_cancels_a_pending_tare() -> None:
    s = Session(SessionParams(settle_s=0.5, tare_average_s=0.1, retare_settle_s=0.1))
    s.run(0.1)
    n0 = s.notice_count
    s.submit(cmd.Tare())
    s.run(0.1)
    snap = s.latest()
    assert not np.any(snap.qdot_cmd)  # held
    assert snap.notices[-1] == "taring the F/T sensor: the robot holds still for a moment"
    s.run(0.15)
    snap = s.latest()
    assert snap.notices[-1] == "F/T sensor tared" and snap.notice_count == n0 + 2
    s.submit(cmd.Tare())
    s.step()
    s.submit(cmd.Reset())
    s.run(0.4)
    snap = s.latest()
    assert snap.notices[-1] == "reset" and snap.notice_count == n0 + 4  # no second "tared"
