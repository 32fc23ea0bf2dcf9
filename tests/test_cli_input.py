"""Bad command-line input through the real ``cocarry`` CLI: one line naming the flag and the
value, exit status 2, never a traceback, and nothing simulated before the check.

Every row of :data:`BAD_INPUTS` runs ``python -m cocarry.app.cli ARGS`` in a subprocess.
``{dir}`` in an argument is replaced by a prepared folder (:func:`_study_dirs`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

# (arguments, what the message must contain)
BAD_INPUTS: list[tuple[str, str]] = [
    # demo
    ("demo --port 99999", "--port must be in [0, 65535]"),
    ("demo --port -1", "--port must be in [0, 65535]"),
    ("demo --port abc", "--port"),  # tyro's own parse error
    ("demo --host no-such-host.invalid", "--host 'no-such-host.invalid' cannot be bound"),
    ("demo --speed 100", "--speed must be in (0, 8]"),
    ("demo --speed nan", "--speed must be in (0, 8]"),
    ("demo --render-hz 0", "--render-hz must be in [1, 120] Hz"),
    ("demo --record run.txt", "--record needs a .rrd file, got 'run.txt'"),
    ("demo --record /dev/null/x.rrd", "--record '/dev/null/x.rrd': '/dev/null' is not a folder"),
    ("demo --recordings-dir /dev/null", "--recordings-dir '/dev/null': '/dev/null' is not a"),
    ("demo --study /dev/null/s", "--study '/dev/null/s': '/dev/null' is not a folder"),
    ("demo --study {dir}/other_columns", "has other columns than this version writes"),
    ("demo --rerun connect --rerun-url http://x", "rerun+http://HOST:PORT/proxy"),
    ("demo --object banana", "valid objects: rigid, partial, rope"),
    ("demo --twin banana", "--twin takes other (the other controller), a controller (aci,"),
    ("demo --twin 1.5", "or a deformability in [0, 1], got '1.5'"),
    ("demo --twin nan", "or a deformability in [0, 1], got 'nan'"),
    ("demo --twin rope --study {dir}/empty", "--twin cannot be combined with --study"),
    # trial
    ("trial --out /dev/null/x", "--out '/dev/null/x': '/dev/null' is not a folder"),
    ("trial --out /proc/forbidden", "--out '/proc/forbidden'"),
    ("trial --record /proc/x.rrd", "--record '/proc/x.rrd'"),
    ("trial --record {dir}", "--record needs a .rrd file"),
    ("trial --subject 0", "--subject must be >= 1, got 0"),
    ("trial --seed -1", "--seed must be >= 0, got -1"),
    ("trial --population-seed -3", "--population-seed must be >= 0, got -3"),
    ("trial --scale 0", "--scale must be in (0, 3], got 0.0"),
    ("trial --controller pid", "valid controllers: aci, admittance"),
    # study (virtual humans)
    ("study --out /dev/null/x", "--out '/dev/null/x': '/dev/null' is not a folder"),
    ("study --out /proc/forbidden --subjects 1 --reps 1", "--out '/proc/forbidden'"),
    ("study --subjects 0", "--subjects must be >= 1, got 0"),
    ("study --workers -1", "--workers must be >= 0, got -1"),
    ("study --population-seed -1", "--population-seed must be >= 0, got -1"),
    ("study --backend slurm", "unknown backend 'slurm'; valid: local, ray"),
    # study-report
    ("study-report /nonexistent/study", "DIRECTORY '/nonexistent/study' does not exist"),
    ("study-report /dev/null", "DIRECTORY '/dev/null' is not a folder"),
    ("study-report {dir}/empty", "no trials.csv in"),
    ("study-report {dir}/binary", "are not CSV text"),
    ("study-report {dir}/other_columns", "has other columns than this version writes"),
    ("study-report {dir}/trials_is_a_folder", "Is a directory"),
    ("study-report {dir}/empty --out /dev/null/x", "--out '/dev/null/x': '/dev/null' is not a"),
    # bench
    ("bench --json /dev/null/x.json", "--json '/dev/null/x.json': '/dev/null' is not a folder"),
    ("bench --json {dir}", "is a folder, not a file"),
    ("bench --json /proc/bench.json", "--json '/proc/bench.json'"),
    # soak
    ("soak --minutes 0", "minutes must be in (0, 1440]"),
    ("soak --clients 100", "clients must be in [0, 32]"),
    ("soak --speed 100", "speed must be in (0, 8]"),
    ("soak --recordings-dir /dev/null", "--recordings-dir '/dev/null': '/dev/null' is not a"),
    ("soak --recordings-dir /proc/soak", "--recordings-dir '/proc/soak'"),
    ("soak --max-rotation-growth-mb 0", "max_rotation_growth_mb must be > 0"),
    # replay (recordings replay refuses: tests/test_replay.py)
    ("replay /nonexistent/run.rrd --out o", "FILE '/nonexistent/run.rrd' does not exist"),
    ("replay {dir} --out o", "is not a file"),
    ("replay {dir}/binary/trials.csv --out o", "FILE needs a rerun .rrd recording, got"),
]

_BOX = str.maketrans({c: " " for c in "│╭╮╰╯─"})


def _study_dirs(root: Path) -> Path:
    """Folders for the ``{dir}`` rows: an empty one, one whose trials.csv is binary, one with
    another version's columns, one whose trials.csv is a folder."""
    (root / "empty").mkdir(parents=True)
    (root / "binary").mkdir()
    (root / "binary" / "trials.csv").write_bytes(bytes(range(128, 256)) * 8)
    (root / "other_columns").mkdir()
    (root / "other_columns" / "trials.csv").write_text("participant,when\nP01,now\n")
    (root / "trials_is_a_folder" / "trials.csv").mkdir(parents=True)
    return root


def _run_cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, COLUMNS="300")  # tyro's boxes unwrapped: one line per message
    return subprocess.run(
        [sys.executable, "-m", "cocarry.app.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,  # every check comes before any simulation (seconds, not minutes)
        cwd=cwd,
        env=env,
    )


@pytest.mark.parametrize(("args", "message"), BAD_INPUTS, ids=[a for a, _ in BAD_INPUTS])
def test_bad_input_is_one_line_and_exit_2(args: str, message: str, tmp_path: Path) -> None:
    dirs = _study_dirs(tmp_path / "dirs")
    argv = [a.replace("{dir}", str(dirs)) for a in args.split()]
    out = _run_cli(argv, cwd=tmp_path)
    text = out.stdout + out.stderr
    assert "Traceback" not in text, text
    assert out.returncode == 2, text
    flat = " ".join(text.translate(_BOX).split())
    assert message.replace("{dir}", str(dirs)) in flat, text
    sub = args.split()[0]
    assert f"cocarry {sub}:" in flat or "Error parsing" in flat or "Invalid" in flat, text
    assert not (tmp_path / "trial").exists() and not (tmp_path / "study").exists(), text


def test_good_paths_are_accepted_and_created_before_the_run(tmp_path: Path) -> None:
    """The checks accept what they should: a folder to create, a file in a folder to create."""
    from cocarry.app.core.inputs import (
        check_output_dir,
        check_output_file,
        prepare_output_dir,
        prepare_output_file,
    )

    check_output_dir(tmp_path / "a" / "b", "--out")
    assert prepare_output_dir(tmp_path / "a" / "b", "--out").is_dir()
    assert list((tmp_path / "a" / "b").iterdir()) == []  # the probe file is gone
    check_output_file(tmp_path / "c" / "run.rrd", "--record", suffix=".rrd")
    prepare_output_file(tmp_path / "c" / "run.rrd", "--record")
    assert (tmp_path / "c").is_dir() and not (tmp_path / "c" / "run.rrd").exists()
    kept = tmp_path / "kept.json"
    kept.write_text("{}")
    prepare_output_file(kept, "--json")
    assert kept.read_text() == "{}"


def test_a_programming_error_keeps_its_traceback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Only bad input is turned into one line: a bug inside a command still raises."""
    from cocarry.app import cli
    from cocarry.app.tools.bench.command import Bench

    def broken(self: Bench) -> int:
        raise KeyError("a bug")

    monkeypatch.setattr(Bench, "run", broken)
    with pytest.raises(KeyError, match="a bug"):
        cli.main(["bench", "--quick"])


def test_an_os_error_at_run_time_is_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """What the checks could not foresee (the disk filled up while writing) is one line."""
    from cocarry.app import cli
    from cocarry.app.tools.bench.command import Bench

    def disk_full(self: Bench) -> int:
        raise OSError(28, "No space left on device", "/data/bench.json")

    monkeypatch.setattr(Bench, "run", disk_full)
    assert cli.main(["bench", "--quick"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [
        "cocarry bench: [Errno 28] No space left on device: '/data/bench.json'"
    ]
