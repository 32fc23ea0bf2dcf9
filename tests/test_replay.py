"""Replay (``cocarry replay``): a recorded session re-run from its journal, under its own or
another controller or object, with real physics.

Recordings are made the product's way: a headless session stepped on the paper's path, its
telemetry written to an ``.rrd`` file; the replay re-creates the run from the journal.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rerun as rr
from conftest import FastParams, drive_paper_path
from rerun.chunk import RrdReader

from cocarry.app.core import commands as cmd
from cocarry.app.core.inputs import InputError
from cocarry.app.core.journal import (
    CommandJournal,
    JournalEntry,
    command_to_json,
    params_to_json,
)
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN
from cocarry.app.experiment.files import METRIC_KEYS, TIMESERIES_COLUMNS, read_csv
from cocarry.app.experiment.replay import (
    RecordedPath,
    ReplayError,
    ReplayOverrides,
    ReplayPlan,
    replay,
    replay_metrics,
)
from cocarry.app.experiment.replay_recordings import load_path, load_plan
from cocarry.app.experiment.trial import INTERVAL_ENTITY, PATH_ENTITY
from cocarry.app.experiment.trial_command import Trial
from cocarry.app.paper.path import INTERVAL_NAMES, min_jerk
from cocarry.app.telemetry import blueprint as bp
from cocarry.app.telemetry.labels import label_runs, labels_at, log_json, log_step_labels
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.telemetry.stream import Telemetry
from cocarry.scenes.objects import object_preset

_C = COLUMN
_F = slice(_C["f_x"], _C["f_z"] + 1)
_EE = slice(_C["x_ee_x"], _C["x_ee_z"] + 1)
_HAND = slice(_C["hand_x"], _C["hand_z"] + 1)


# ------------------------------------------------------------------------ recordings
class _Journal:
    """The journal of a session from one moment on, as a recording carries it: the header
    (origin, settings, the entries since the origin so far) and the entries after."""

    def __init__(self, session: Session) -> None:
        run = session.journal.from_origin()
        assert run is not None
        origin, prefix = run
        self.session = session
        self.header: dict[str, Any] = {
            "format": "cocarry-replay",
            "version": 1,
            "params": params_to_json(session.params),
            "origin_step": origin.step,
            "settings": [command_to_json(c) for c in origin.settings],
            "prefix": [[step, command_to_json(c)] for step, c in prefix],
            "complete": True,
        }
        self.prefix = prefix
        self.start_step = session.step_count
        self._seq = session.journal.count

    def entries(self) -> list[JournalEntry]:
        """Every entry since the origin (the prefix, then those since this moment)."""
        entries, _, missed = self.session.journal.since(self._seq)
        assert missed == 0
        return [*self.prefix, *entries]

    def plan(self, overrides: ReplayOverrides | None = None) -> ReplayPlan:
        return ReplayPlan.from_journal(
            self.header, self.entries(), self.start_step, self.session.step_count, overrides
        )


def _path_drive(session: Session, seconds: float, t0_s: float, on_step: Any = None) -> None:
    """The paper's path (down-up first) as the hand target every 10 steps from ``t0_s``."""
    drive_paper_path(session, seconds, t0_s, on_step=None if on_step is None else lambda: on_step())


def _drag(session: Session, direction: tuple[float, float, float], length_m: float) -> None:
    """A minimum-jerk drag of the hand target by ``length_m`` [m] in 2 s, then 1 s held."""
    p0 = session.world.human_target.copy()
    u = np.asarray(direction, dtype=float)
    for k in range(1500):
        if k % 10 == 0:
            s = min_jerk(k * session.control_dt_s / 2.0)
            session.submit(cmd.SetHandTarget.of(p0 + length_m * s * u))
        session.step()


def _read_scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values Shape (n, k)) of a scalar entity of an ``.rrd`` file, by step."""
    steps: list[int] = []
    values: list[Any] = []
    for chunk in RrdReader(str(path)).stream().collect().stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        steps += batch.column(bp.STEP_TIMELINE).to_pylist()
        values += batch.column("Scalars:scalars").to_pylist()
    order = np.argsort(steps, kind="stable")
    v = np.array(values, dtype=float)[order]
    return np.array(steps, dtype=np.int64)[order], v.reshape(len(steps), -1)


# ------------------------------------------------------------------------ determinism
@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, fast_params: FastParams) -> dict[str, Any]:
    """A session dragged on the paper's path, re-tuned and reset; the file starts 0.3 s after
    the reset, a parameter changes while it is written (3.3 s of recording)."""
    path = tmp_path_factory.mktemp("replay") / "run.rrd"
    session = Session(fast_params())
    _path_drive(session, 0.6, 0.0)
    session.submit(cmd.SetAdmittance(8.0, 25.0))
    session.submit(cmd.SetController("admittance"))
    session.submit(cmd.Reset())
    _path_drive(session, 0.3, 0.0)
    journal = _Journal(session)
    tel = Telemetry(session, TelemetryParams())
    tel.start_recording(path=path)
    _path_drive(session, 1.5, 0.3, tel.on_step)
    session.submit(cmd.SetController("aci"))
    session.submit(cmd.SetReference(0.3, 0.003))
    _path_drive(session, 1.8, 1.8, tel.on_step)
    tel.close()
    return {"path": path, "journal": journal, "session": session}


def test_a_replay_reproduces_the_recorded_alpha_force_and_path(recorded: dict[str, Any]) -> None:
    """Replayed from its file under its own controller and object, the run's logged alpha,
    F_H and end-effector path come back to within 1e-6 at every logged step (in fact
    exactly)."""
    path: Path = recorded["path"]
    plan = load_plan(path)
    journal: _Journal = recorded["journal"]
    assert plan.entries == tuple(journal.entries())  # the file's journal is the session's
    assert plan.origin_step < plan.start_step  # the file starts after the reset
    assert plan.params.controller == "aci" and plan.settings  # admittance came from a setting
    result = replay(plan)
    rows = result.rows
    steps = rows[:, _C["step"]].astype(np.int64)
    assert np.array_equal(steps, np.arange(plan.start_step + 1, plan.last_step + 1))
    errors = {}
    for entity, cols in ((bp.ALPHA, [_C["alpha"]]), (bp.F_H, list(range(_F.start, _F.stop)))):
        logged_steps, logged = _read_scalars(path, entity)
        assert len(logged_steps) >= 300 and logged_steps[0] == steps[0]
        replayed = rows[np.searchsorted(steps, logged_steps)][:, cols]
        errors[entity] = float(np.abs(logged[:, : len(cols)] - replayed).max())
    logged_steps, logged = _read_scalars(path, bp.X_EE)
    replayed_ee = rows[np.searchsorted(steps, logged_steps)][:, _EE]
    errors[bp.X_EE] = float(np.abs(logged - replayed_ee).max())
    print(f"replay determinism, max abs error: {errors}")
    assert all(e <= 1e-6 for e in errors.values()), errors
    # The run is not trivial: the robot moved, alpha and F_H varied.
    assert np.ptp(rows[:, _C["alpha"]]) > 0.1 and np.abs(rows[:, _F]).max() > 1.0
    assert np.linalg.norm(np.ptp(rows[:, _EE], axis=0)) > 0.05
    # Whole rows agree bit for bit with the recorded session's own log.
    source: Session = recorded["session"]
    own, _ = source.log.since(source.log.count - (source.step_count - plan.start_step))
    assert np.array_equal(own[: len(rows)], rows)
    assert result.session.controller.name == "aci"


# ------------------------------------------------------------------------ overrides
def test_a_rope_dragged_under_aci_is_not_followed_under_admittance(fast_params: FastParams) -> None:
    """A rope carried sideways under ACI, replayed with admittance: the robot barely moves.

    Sideways, the slack rope transmits 2-6 % of a rigid object's force
    (tests/test_transmission.py); admittance moves the robot only on that force, ACI also on
    the hand's velocity (alpha ~ 1 for a rope). So ACI's end effector travels nearly with
    the hand (> 80 % of its 0.4 m) and admittance's far less: below 25 % of ACI's travel
    (measured 11 %: the hand 0.4 m sideways of a ~2 m rope tightens it a little).
    """
    session = Session(fast_params(object="rope"))
    journal = _Journal(session)
    _drag(session, (0.0, 1.0, 0.0), 0.4)
    aci = replay(journal.plan())
    adm = replay(journal.plan(ReplayOverrides(controller="admittance")))
    assert adm.session.controller.name == "admittance"
    assert adm.session.world.object_params.name == "rope"

    def travel_y(rows: np.ndarray, cols: slice) -> float:
        return float(rows[-1, cols][1] - rows[0, cols][1])

    hand_aci, hand_adm = travel_y(aci.rows, _HAND), travel_y(adm.rows, _HAND)
    ee_aci, ee_adm = travel_y(aci.rows, _EE), travel_y(adm.rows, _EE)
    assert hand_aci > 0.38 and hand_adm > 0.38  # the same human motion in both
    assert ee_aci > 0.8 * hand_aci, (ee_aci, hand_aci)
    assert abs(ee_adm) < 0.25 * ee_aci, (ee_adm, ee_aci)


def test_object_and_deformability_overrides_change_the_object_only(
    fast_params: FastParams,
) -> None:
    """--object and --deformability carry another object (kept through a recorded object
    switch); the controller stays the recorded one."""
    session = Session(fast_params(object="partial"))
    session.submit(cmd.SetController("admittance"))
    journal = _Journal(session)
    _drag(session, (1.0, 0.0, 0.0), 0.05)
    session.submit(cmd.SetObject("rigid"))
    session.submit(cmd.SetPaused(True))
    session.submit(cmd.SetPaused(False))
    _path_drive(session, 0.2, 0.0)

    plain = replay(journal.plan()).session.latest()
    assert (plain.object_name, plain.controller) == ("rigid", "admittance")
    rope = replay(journal.plan(ReplayOverrides(object="rope"))).session.latest()
    assert (rope.object_name, rope.controller, rope.deformability) == ("rope", "admittance", 1.0)
    soft_session = replay(journal.plan(ReplayOverrides(deformability=0.8))).session
    soft = soft_session.latest()
    assert (soft.controller, soft.deformability) == ("admittance", 0.8) and not soft.paused
    # The rigid profile (its mass and length) at deformability 0.8.
    rigid = object_preset("rigid")
    carried = soft_session.world.object_params
    assert (carried.mass_kg, carried.length_m) == (rigid.mass_kg, rigid.length_m)


def test_overrides_drop_the_commands_that_would_undo_them() -> None:
    params = SessionParams()
    settings = [cmd.SetObject("rope"), cmd.SetDeformability(0.9), cmd.SetController("admittance")]
    entries: list[JournalEntry] = [
        (10, cmd.SetHandTarget((2.0, 0.0, 1.0))),
        (20, cmd.SetController("aci")),
        (30, cmd.SetObject("rigid")),
        (40, cmd.SetDeformability(0.2)),
        (50, cmd.SetPaused(True)),
        (50, cmd.NoteChange("simulation: speed", 1.0, 2.0, "\u00d7")),
    ]
    p, s, e = ReplayOverrides().apply(params, settings, entries)
    assert p == params and s == tuple(settings) and e == tuple(entries[:4])
    p, s, e = ReplayOverrides(controller="admittance").apply(params, settings, entries)
    assert p.controller == "admittance" and cmd.SetController("admittance") not in s
    assert [type(c) for _, c in e] == [cmd.SetHandTarget, cmd.SetObject, cmd.SetDeformability]
    p, s, e = ReplayOverrides(object="rigid").apply(params, settings, entries)
    assert p.object == "rigid" and s == (cmd.SetController("admittance"),)
    assert [type(c) for _, c in e] == [cmd.SetHandTarget, cmd.SetController]
    p, s, e = ReplayOverrides(deformability=0.3).apply(params, settings, entries)
    assert s[-1] == cmd.SetDeformability(0.3) and cmd.SetDeformability(0.9) not in s
    assert e[2:] == ((30, cmd.SetObject("rigid")), (30, cmd.SetDeformability(0.3)))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": "pid"}, "valid controllers: aci, admittance"),
        ({"object": "glass"}, "valid objects: rigid, partial, rope"),
        ({"deformability": 1.5}, r"deformability must be in \[0, 1\], got 1.5"),
        ({"deformability": float("nan")}, r"deformability must be in \[0, 1\]"),
    ],
)
def test_bad_overrides_are_named(kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ReplayOverrides(**kwargs)


_TARGET = cmd.SetHandTarget((2.0, 0.0, 1.0))


def _header(**changes: Any) -> dict[str, Any]:
    header: dict[str, Any] = {
        "format": "cocarry-replay",
        "version": 1,
        "params": {},
        "origin_step": 0,
        "settings": [],
        "prefix": [],
        "complete": True,
    }
    return {**header, **changes}


@pytest.mark.parametrize(
    ("header", "entries", "message"),
    [
        (_header(format="other"), [], "no cocarry-replay journal header"),
        (_header(version=7), [], "journal header version 7 is not read"),
        (_header(complete=False, why="lost 3"), [], "the journal is marked incomplete: lost 3"),
        (_header(), [(3, cmd.Tare())], "no hand-target set-point"),
        (_header(), [(3, cmd.Tare()), (50, _TARGET)], "no hand-target set-point"),
        (_header(params={"object": "glass"}), [], "malformed: params: unknown object"),
        (_header(settings=[{"type": "Explode"}]), [], "malformed: not a command"),
        (_header(origin_step=-1), [], "origin_step must be an integer >= 0"),
        ({k: v for k, v in _header().items() if k != "settings"}, [], "has no 'settings'"),
        (_header(origin_step=50), [], "steps are out of order"),
        (_header(origin_step=5), [(4, _TARGET)], "commands before its origin"),
    ],
)
def test_a_journal_that_cannot_be_replayed_says_why(
    header: dict[str, Any], entries: list[JournalEntry], message: str
) -> None:
    with pytest.raises(ReplayError, match=message):
        ReplayPlan.from_journal(header, entries or [(5, _TARGET)], 10, 40)


def test_replay_metrics_have_the_trial_schema(fast_params: FastParams) -> None:
    from cocarry.app.experiment.files import PARAM_KEYS
    from cocarry.app.paper.metrics import INTERVAL_KEYS

    session = Session(fast_params())
    journal = _Journal(session)
    _path_drive(session, 0.5, 0.0)
    metrics = replay_metrics(replay(journal.plan()))
    assert set(METRIC_KEYS) <= set(metrics) and set(metrics["params"]) == set(PARAM_KEYS)
    (run,) = metrics["intervals"]
    assert set(run) == set(INTERVAL_KEYS) and run["name"] == "run"
    assert metrics["completion_time_s"] == pytest.approx(0.5)
    assert run["t_end_s"] - run["t_start_s"] == pytest.approx(0.5)


# ------------------------------------------------------------------------ the command line
def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cocarry.app.cli", "replay", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
        env=dict(os.environ, COLUMNS="300"),
    )


def test_cocarry_replay_writes_the_trial_files_and_a_replayable_recording(
    recorded: dict[str, Any], tmp_path: Path
) -> None:
    """``cocarry replay FILE --out DIR --record OUT.rrd``: metrics.json and timeseries.csv
    as ``cocarry trial`` writes them, one summary line; the new recording replays to the
    same rows again."""
    first = _cli([str(recorded["path"]), "--out", "a", "--record", "again.rrd"], tmp_path)
    assert first.returncode == 0, first.stderr
    assert first.stderr.strip().count("\n") == 0 and "as recorded" in first.stderr
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert tuple(metrics) == METRIC_KEYS
    assert (metrics["object"], metrics["controller"]) == ("partial", "aci")
    ts = read_csv(tmp_path / "a" / "timeseries.csv")
    assert tuple(ts) == TIMESERIES_COLUMNS
    plan = load_plan(recorded["path"])
    assert len(ts["t"]) == plan.last_step - plan.start_step
    assert metrics["completion_time_s"] == pytest.approx(len(ts["t"]) * 0.002)
    # No trial labels in a demo-like recording: whole-run figures, interval 0 on every row.
    assert [iv["name"] for iv in metrics["intervals"]] == ["run"]
    assert not ts["interval"].any() and "(whole run)" in first.stderr

    second = _cli(["again.rrd", "--out", "b"], tmp_path)
    assert second.returncode == 0, second.stderr
    again = read_csv(tmp_path / "b" / "timeseries.csv")
    # The replay's file is logged on its own steps (from its origin): it covers the same
    # run up to a few steps at either end; where both have a row they are equal.
    common, i, j = np.intersect1d(ts["t"], again["t"], return_indices=True)
    assert len(common) >= len(ts["t"]) - 10
    for column in TIMESERIES_COLUMNS:
        assert np.array_equal(ts[column][i], again[column][j]), column


def test_cocarry_replay_with_an_override(recorded: dict[str, Any], tmp_path: Path) -> None:
    out = _cli([str(recorded["path"]), "--out", "r", "--object", "rope"], tmp_path)
    assert out.returncode == 0, out.stderr
    assert "--object rope" in out.stderr
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert (metrics["object"], metrics["controller"]) == ("rope", "aci")


@pytest.fixture(scope="module")
def bad_recordings(
    tmp_path_factory: pytest.TempPathFactory, fast_params: FastParams
) -> dict[str, Path]:
    """Files replay must refuse: garbage, another program's recording, a cocarry one without
    a journal, one whose journal is incomplete, one without a hand-target set-point."""
    root = tmp_path_factory.mktemp("bad")
    (root / "garbage.rrd").write_bytes(bytes(range(256)) * 8)
    for name, app, entity in (("foreign", "other_app", "/x"), ("nojournal", "cocarry", bp.ALPHA)):
        rec = rr.RecordingStream(app)
        rec.save(root / f"{name}.rrd")
        rec.set_time(bp.STEP_TIMELINE, sequence=5)
        rec.log(entity, rr.Scalars(0.5))
        rec.disconnect()
    for name, journal in (("incomplete", CommandJournal(max_run_entries=3)), ("still", None)):
        session = Session(fast_params())
        if journal is not None:
            session.journal = journal  # a run that outgrew its journal, as a long one does
            for k in range(5):
                session.submit(cmd.SetHandTarget((2.0, 0.001 * k, 1.0)))
                session.step()
        tel = Telemetry(session, TelemetryParams())
        tel.start_recording(path=root / f"{name}.rrd")
        for _ in range(50):
            session.step()
            tel.on_step()
        tel.close()
    return {p.stem: p for p in root.iterdir()}


BAD_REPLAYS: list[tuple[str, str]] = [
    ("{garbage} --out o", "is not a rerun recording (.rrd)"),
    ("{foreign} --out o", "is not a cocarry recording"),
    ("{nojournal} --out o", "has no /session/replay"),
    ("{incomplete} --out o", "cannot be replayed: the run since the last reset outgrew"),
    ("{still} --out o", "no hand-target set-point (no SetHandTarget command)"),
    ("{still} --out o --controller pid", "--controller: unknown controller 'pid'; valid"),
    ("{still} --out o --object glass", "--object: unknown object 'glass'; valid objects"),
    ("{still} --out o --deformability 2", "--deformability: deformability must be in [0, 1]"),
    ("{still} --out o --record {still}", "is the recording replayed"),
    ("{still} --out o --record x.txt", "--record needs a .rrd file, got 'x.txt'"),
    ("{still} --out /dev/null/x", "--out '/dev/null/x': '/dev/null' is not a folder"),
]


@pytest.mark.parametrize(("args", "message"), BAD_REPLAYS, ids=[a for a, _ in BAD_REPLAYS])
def test_a_recording_replay_refuses_is_one_line_and_exit_2(
    args: str,
    message: str,
    bad_recordings: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Through the CLI's ``main`` in this process (a subprocess per row costs seconds of
    imports; tests/test_cli_input.py checks the same path in subprocesses)."""
    from cocarry.app import cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("COLUMNS", "300")
    argv = args.format(**{k: str(v) for k, v in bad_recordings.items()}).split()
    try:
        status = cli.main(["replay", *argv])
    except SystemExit as exit_:  # tyro's refusal of a flag
        status = exit_.code
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert status == 2, text
    flat = " ".join(text.translate(str.maketrans({c: " " for c in "│╭╮╰╯─"})).split())
    assert message in flat, text
    assert "cocarry replay:" in flat or "Error parsing" in flat, text
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------ trial recordings
@pytest.fixture(scope="module")
def trial_recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """``cocarry trial --record`` in this process (0.4 scale: 5730 steps): files, recording."""
    root = tmp_path_factory.mktemp("trial")
    trial = Trial(
        object="partial",
        controller="aci",
        subject=2,
        seed=0,
        out=root / "trial",
        record=root / "trial.rrd",
        scale=0.4,
    )
    assert trial.run() == 0
    return {"root": root, "rrd": root / "trial.rrd", "out": root / "trial"}


def test_a_trial_recording_replays_to_the_trials_own_metrics_per_interval(
    trial_recorded: dict[str, Any],
) -> None:
    """Replayed under its own controller, a trial's recording gives the trial's metrics.json:
    the same five intervals with the same alpha and |F_H| (max abs difference 0.0; the
    tolerance 1e-9 is there only to print it), D_AM, effort and completion time. The
    replay's rows are the trial's from the file's first logged row (step 5) to its last;
    the first 4 are only re-created, all are outside the task (the pre-roll)."""
    out = trial_recorded["root"] / "replay"
    args = [str(trial_recorded["rrd"]), "--out", str(out), "--record", "again.rrd"]
    first = _cli(args, out.parent)
    assert first.returncode == 0, first.stderr
    assert "(per interval)" in first.stderr
    trial = json.loads((trial_recorded["out"] / "metrics.json").read_text())
    replayed = json.loads((out / "metrics.json").read_text())
    assert [iv["name"] for iv in replayed["intervals"]] == list(INTERVAL_NAMES)
    a, t = (
        np.array([[iv["alpha_mean"], iv["force_mean_n"]] for iv in m["intervals"]])
        for m in (replayed, trial)
    )
    diff = np.abs(a - t).max()
    print(f"trial vs its replay, per-interval alpha and |F_H|: max abs difference {diff}")
    assert diff <= 1e-9
    assert replayed == trial  # every key, subject and seed included
    # timeseries.csv: the trial's rows and labels on every step the file covers.
    ts, rs = read_csv(trial_recorded["out"] / "timeseries.csv"), read_csv(out / "timeseries.csv")
    common, i, j = np.intersect1d(ts["t"], rs["t"], return_indices=True)
    assert len(common) == len(rs["t"]) >= len(ts["t"]) - 8
    for column in TIMESERIES_COLUMNS:
        assert np.array_equal(ts[column][i], rs[column][j]), column
    assert set(np.unique(rs["interval"])) == {0, 1, 2, 3, 4, 5}
    # The replay's own recording carries the labels too: it replays per interval again.
    again = _cli(["again.rrd", "--out", "again"], out.parent)
    assert again.returncode == 0, again.stderr
    assert json.loads((out.parent / "again" / "metrics.json").read_text()) == trial


def test_a_trial_replayed_under_admittance_has_alpha_0_in_every_interval(
    trial_recorded: dict[str, Any],
) -> None:
    """The same recorded hand targets under admittance: alpha is 0 in every interval (the
    baseline has no v_h term), the intervals are the trial's (same labels, same steps), and
    sideways on the partial strip (47 % transmission) the human pulls harder without ACI."""
    rrd = trial_recorded["rrd"]
    path = load_path(rrd)
    assert path is not None and (path.subject, path.seed) == (2, 0)
    plan = load_plan(rrd, ReplayOverrides(controller="admittance"))
    adm = replay_metrics(replay(plan, path=path))
    trial = json.loads((trial_recorded["out"] / "metrics.json").read_text())
    assert adm["controller"] == "admittance"
    assert [iv["alpha_mean"] for iv in adm["intervals"]] == [0.0] * len(INTERVAL_NAMES)
    span = ("name", "t_start_s", "t_end_s")
    for a, t in zip(adm["intervals"], trial["intervals"], strict=True):
        assert [a[k] for k in span] == [t[k] for k in span]
    assert min(iv["alpha_mean"] for iv in trial["intervals"]) > 0.0  # ACI's was not
    force = {iv["name"]: iv["force_mean_n"] for iv in adm["intervals"]}
    aci = {iv["name"]: iv["force_mean_n"] for iv in trial["intervals"]}
    print(f"mean |F_H| per interval, admittance {force}, aci {aci}")
    assert force["right"] > 2 * aci["right"] and force["left"] > 2 * aci["left"]


def test_step_labels_round_trip_through_their_run_boundaries() -> None:
    rng = np.random.default_rng(3)
    labels = np.repeat(rng.integers(0, 6, 40), rng.integers(1, 30, 40))
    steps = np.arange(7, 7 + len(labels))
    at, values = label_runs(steps, labels)
    assert len(at) < len(labels) and np.array_equal(labels_at(at, values, steps), labels)
    outside = np.array([0, 6, steps[-1] + 1, steps[-1] + 100])
    assert np.array_equal(labels_at(at, values, outside, outside=-1), [-1, -1, -1, -1])
    assert np.array_equal(labels_at(*label_runs(steps[:1], labels[:1]), steps[:1]), labels[:1])
    with pytest.raises(ValueError, match="strictly increasing"):
        label_runs(np.array([1, 1]), np.array([0, 0]))
    with pytest.raises(ValueError, match="labels must be integers"):
        label_runs(np.array([1, 2]), np.array([0.5, 0]))


_PATH_HEADER: dict[str, Any] = {"format": "cocarry-path", "version": 1, "subject": 1, "seed": 0}


@pytest.mark.parametrize(
    ("header", "steps", "labels", "message"),
    [
        ({**_PATH_HEADER, "format": "x"}, [1], [0], "/paper/path is not a cocarry-path header"),
        ({**_PATH_HEADER, "version": 2}, [1], [0], "/paper/path version 2 is not read"),
        (_PATH_HEADER, [], [], "/paper/interval holds no interval label"),
        (_PATH_HEADER, [1, 5], [0, 6], "holds 6, no interval .0 outside the task, 1..5: lower"),
        (_PATH_HEADER, [1, 5], [0, -1], "holds -1, no interval"),
        (_PATH_HEADER, [5, 1], [0, 1], "its steps are not increasing"),
        ({**_PATH_HEADER, "seed": "a"}, [1], [0], "seed must be an integer, got 'a'"),
    ],
)
def test_damaged_path_labels_are_named(
    header: dict[str, Any], steps: list[int], labels: list[int], message: str
) -> None:
    with pytest.raises(ReplayError, match=message):
        RecordedPath(header, np.array(steps, dtype=np.int64), np.array(labels, dtype=np.int64))


def test_path_labels_in_a_file_are_read_or_refused_in_one_line(
    tmp_path: Path, fast_params: FastParams
) -> None:
    """A file with the header but no labels (a trial cut before its end) replays whole-run
    (None); labels that are no interval are refused with a line naming them."""
    session = Session(fast_params())
    files = {}
    for name, labels in (("cut", None), ("bad", np.array([0, 0, 7, 7, 0]))):
        files[name] = tmp_path / f"{name}.rrd"
        tel = Telemetry(session, TelemetryParams())
        tel.start_recording(path=files[name])
        assert log_json(tel, PATH_ENTITY, _PATH_HEADER)
        if labels is not None:
            assert log_step_labels(tel, INTERVAL_ENTITY, np.arange(1, 6), labels)
        for _ in range(10):
            session.step()
            tel.on_step()
        tel.close()
        assert not log_json(tel, PATH_ENTITY, _PATH_HEADER)  # no file open any more
    assert load_path(files["cut"]) is None
    with pytest.raises(InputError, match=r"bad.rrd': /paper/interval holds 7, no interval"):
        load_path(files["bad"])
