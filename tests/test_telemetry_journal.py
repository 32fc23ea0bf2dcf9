"""The command journal in every recording (``/session/replay``, ``/session/commands``): read
back with ``read_journal`` it equals the session's journal, and it re-creates the run."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr
from conftest import FastParams
from rerun.chunk import RrdReader

from cocarry.app.core import commands as cmd
from cocarry.app.core.journal import (
    CommandJournal,
    command_from_json,
    command_to_json,
    params_from_json,
    params_to_json,
)
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.telemetry import blueprint as bp
from cocarry.app.telemetry.journal_file import (
    COMMANDS,
    REPLAY,
    REPLAY_GAP,
    command_text,
    read_journal,
)
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.telemetry.stream import Telemetry


def _drag(session: Session, tel: Telemetry | None, steps: int, k0: int) -> None:
    """A sideways drag: a hand target every 4th step (as a browser's gizmo at ~125 Hz)."""
    p0 = np.array([1.95, 0.0, 1.0])
    for k in range(k0, k0 + steps):
        if k % 4 == 0:
            session.submit(cmd.SetHandTarget.of(p0 + np.array([0.0, 0.15 * np.sin(k / 120), 0.0])))
        session.step()
        if tel is not None:
            tel.on_step()


def _command_rows(path: Path) -> list[tuple[int, list[Any]]]:
    """``/session/commands`` rows as written: (step, JSON array), in the file's order."""
    rows = []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if chunk.entity_path == COMMANDS:
            batch = chunk.to_record_batch()
            steps = batch.column(bp.STEP_TIMELINE).to_pylist()
            texts = [t[0] for t in batch.column("TextDocument:text").to_pylist()]
            rows += [(s, json.loads(t)) for s, t in zip(steps, texts, strict=True)]
    return rows


@pytest.fixture(scope="module")
def mid_run(tmp_path_factory: pytest.TempPathFactory, fast_params: FastParams) -> dict[str, Any]:
    """A session is switched, reset, dragged; a file starts mid-run, sees more drags and a
    controller switch, and stops; the session goes on a little afterwards."""
    session = Session(fast_params(object="partial"))
    session.submit(cmd.SetAdmittance(8.0, 25.0))
    _drag(session, None, 40, 0)
    session.submit(cmd.Reset())  # the origin: its settings hold the admittance above
    _drag(session, None, 120, 40)
    seq0 = session.journal.count
    tel = Telemetry(session, TelemetryParams(file_period_s=0.1), track_points=np.zeros((0, 3)))
    path = tel.start_recording(path=tmp_path_factory.mktemp("journal") / "mid.rrd")
    _drag(session, tel, 100, 160)
    session.submit(cmd.SetController("admittance"))
    _drag(session, tel, 150, 260)
    tel.stop_recording()
    seq1 = session.journal.count
    _drag(session, tel, 20, 410)
    return {"session": session, "path": path, "seq0": seq0, "seq1": seq1}


def test_the_file_holds_the_journal_of_its_steps(mid_run: dict[str, Any]) -> None:
    session, path = mid_run["session"], mid_run["path"]
    journal = session.journal
    header, entries = read_journal(path)
    assert header["format"] == "cocarry-replay" and header["version"] == 1
    assert header["complete"] is True
    assert params_from_json(SessionParams, header["params"]) == session.params
    assert header["params"] == params_to_json(session.params)
    # The origin is the reset; its settings bring a fresh session to the re-tuned admittance.
    origin = journal.origin
    assert header["origin_step"] == origin.step == 40
    assert [command_from_json(c) for c in header["settings"]] == list(origin.settings)
    assert [type(command_from_json(c)).__name__ for c in header["settings"]] == ["SetAdmittance"]
    # The prefix: every entry since the reset before the file; the rows: the file's own.
    every, _, missed = journal.since(0)  # seq i at index i
    assert missed == 0
    after_reset = every.index((40, cmd.Reset())) + 1
    in_file = every[mid_run["seq0"] : mid_run["seq1"]]
    prefix = [(s, command_from_json(c)) for s, c in header["prefix"]]
    assert prefix == every[after_reset : mid_run["seq0"]]
    assert len(prefix) == 30 and all(40 <= s < 160 for s, _ in prefix)
    rows = _command_rows(path)
    assert [s for s, _ in rows] == sorted({s for s, _ in in_file})  # one row per step
    decoded = [(s, command_from_json(c)) for s, row in rows for c in row]
    assert decoded == in_file
    assert cmd.SetController("admittance") in [c for _, c in decoded]
    # read_journal: the prefix, then the rows: everything from the origin up to the file's end.
    assert entries == prefix + in_file
    run = journal.from_origin()
    assert run is not None and entries == run[1][: len(entries)]


def test_the_file_re_creates_the_run(mid_run: dict[str, Any]) -> None:
    """A fresh session from the file alone (params, settings, a reset, the entries at their
    steps) steps like the recorded one: its log rows equal, bit for bit."""
    header, entries = read_journal(mid_run["path"])
    first: Session = mid_run["session"]
    origin = header["origin_step"]
    second = Session(params_from_json(SessionParams, header["params"]))
    for c in (*(command_from_json(c) for c in header["settings"]), cmd.Reset()):
        second.submit(c)
    by_step: dict[int, list[cmd.Command]] = {}
    for step, c in entries:
        by_step.setdefault(step - origin, []).append(c)
    n = max(by_step) + 1
    for k in range(n):
        for c in by_step.get(k, []):
            second.submit(c)
        second.step()
    ours, _ = second.log.since(second.log.count - n)
    theirs, _ = first.log.since(0)
    theirs = theirs[(theirs[:, 0] > origin) & (theirs[:, 0] <= origin + n)]
    assert len(theirs) == n
    np.testing.assert_array_equal(ours[:, 1:], theirs[:, 1:])  # all but the step number


def test_lost_entries_mark_the_file_not_replayable(tmp_path: Path, fast_params: FastParams) -> None:
    session = Session(fast_params())
    session.journal = CommandJournal(capacity=4)  # a reader falls behind after 8 entries
    session.submit(cmd.Reset())
    session.step()
    tel = Telemetry(session, TelemetryParams(file_period_s=0.2), track_points=np.zeros((0, 3)))
    path = tel.start_recording(path=tmp_path / "gap.rrd")
    for k in range(20):  # 20 entries within one file period
        session.submit(cmd.SetHandTarget.of([1.95, 0.001 * k, 1.0]))
        session.step()
    _drag(session, tel, 200, 0)
    tel.close()
    with pytest.raises(ValueError, match=r"cannot be replayed: \d+ commands were lost"):
        read_journal(path)
    header, _ = read_journal(path, require_complete=False)
    assert header["complete"] is False and header["gap"]["missed"] > 0
    assert header["gap"]["after_step"] <= header["gap"]["before_step"]
    events = [
        t[0]
        for c in RrdReader(str(path)).stream().to_chunks()
        if c.entity_path == bp.EVENTS
        for t in c.to_record_batch().column("TextLog:text").to_pylist()
    ]
    assert any("commands lost" in e and "cannot be replayed" in e for e in events)
    assert any(c.entity_path == REPLAY_GAP for c in RrdReader(str(path)).stream().to_chunks())


def test_a_run_that_outgrew_its_journal_says_why(tmp_path: Path, fast_params: FastParams) -> None:
    session = Session(fast_params())
    session.journal = CommandJournal(max_run_entries=3)
    _drag(session, None, 40, 0)  # 10 targets: more than the run keeps
    tel = Telemetry(session, TelemetryParams(), track_points=np.zeros((0, 3)))
    path = tel.start_recording(path=tmp_path / "long.rrd")
    _drag(session, tel, 20, 40)
    tel.close()
    with pytest.raises(ValueError, match="cannot be replayed: the run since the last reset"):
        read_journal(path)
    header, _ = read_journal(path, require_complete=False)
    assert header["complete"] is False and header["prefix"] == []


def test_files_without_a_journal_get_one_line(tmp_path: Path, fast_params: FastParams) -> None:
    text = tmp_path / "notes.rrd"
    text.write_text("not a recording")
    with pytest.raises(ValueError, match="is not a rerun recording") as error:
        read_journal(text)
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match="no such recording"):
        read_journal(tmp_path / "missing.rrd")
    other = tmp_path / "other.rrd"
    rec = rr.RecordingStream("someone-else")
    rec.save(other)
    rec.log("/points", rr.Points3D([[0.0, 0.0, 0.0]]))
    rec.flush()
    rec.disconnect()
    with pytest.raises(ValueError, match="is not a cocarry recording"):
        read_journal(other)

    session = Session(fast_params())

    class NoJournal:  # a stand-in session (as a study's proxy may be): no params, no journal
        control_dt_s = session.control_dt_s
        log = session.log
        model = session.model
        submit = staticmethod(session.submit)
        latest = staticmethod(session.latest)

    tel = Telemetry(NoJournal(), TelemetryParams(), track_points=np.zeros((0, 3)))
    old = tel.start_recording(path=tmp_path / "old.rrd")
    _drag(session, tel, 20, 0)
    tel.close()
    with pytest.raises(ValueError, match=f"has no {REPLAY}: .*recorded before journals"):
        read_journal(old)


@pytest.mark.parametrize(
    "command",
    [
        cmd.SetHandTarget((1.95, 0.1, 1e-17)),
        cmd.SetHandTarget((np.float64(2.0), np.float64(-0.3), np.float64(1.0))),  # type: ignore[arg-type]
        cmd.SetHandTarget((float("nan"), 0.0, float("inf"))),
        cmd.SetController("admittance"),
        cmd.SetObject("rope"),
        cmd.Reset(),
    ],
)
def test_a_row_writes_each_command_as_its_codec_does(command: cmd.Command) -> None:
    text = command_text(command)
    assert text == json.dumps(command_to_json(command), separators=(",", ":"))
    assert command_from_json(json.loads(text)) == command or text.count("nan")
