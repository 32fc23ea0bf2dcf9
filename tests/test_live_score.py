"""The live scoreboard's figures (app/paper/live_score.py) on synthetic step-log rows, and its
reader (app/web/scoreboard.py) on a real StepLog: window, reference row, resets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cocarry.app.core.steplog import CHANNELS, COLUMN, StepLog
from cocarry.app.paper.live_score import live_score, robot_lag_m, window_rows
from cocarry.app.paper.metrics import alignment_dam
from cocarry.app.web.scoreboard import ScoreWindow

DT = 0.002


def _rows(n: int, t0: float = DT) -> np.ndarray:
    """``n`` rows at 500 Hz from ``t0`` [s]: hand at x = 1.5 m, EE at x = 0.5 m, markers at
    the two ends, nothing moving, no force."""
    rows = np.zeros((n, len(CHANNELS)))
    rows[:, COLUMN["t"]] = t0 + DT * np.arange(n)
    rows[:, COLUMN["step"]] = np.arange(n)
    rows[:, COLUMN["hand_x"]] = 1.5
    rows[:, COLUMN["x_ee_x"]] = 0.5
    rows[:, COLUMN["marker_human_x"]] = 1.4
    rows[:, COLUMN["marker_robot_x"]] = 0.6
    rows[:, COLUMN["hand_z"]] = rows[:, COLUMN["x_ee_z"]] = 1.0
    return rows


def _xyz(name: str) -> slice:
    return slice(COLUMN[f"{name}_x"], COLUMN[f"{name}_z"] + 1)


def test_a_robot_rigidly_following_the_hand_has_no_lag_and_no_misalignment() -> None:
    rows = _rows(2000)
    motion = np.stack([0.3 * np.sin(np.linspace(0, 6, 2000)), np.linspace(0, 0.2, 2000)], 1)
    for name in ("hand", "x_ee", "marker_human", "marker_robot"):
        rows[:, _xyz(name)][:, :2] += motion
    score = live_score(rows, rows[0])
    assert score.lag_m == pytest.approx(0.0, abs=1e-12)
    assert score.alignment_m == pytest.approx(0.0, abs=1e-12)
    assert score.force_mean_n == 0.0
    assert score.duration_s == pytest.approx(2000 * DT)


def test_a_robot_that_stays_put_lags_by_the_hands_displacement() -> None:
    """The hand moves 0.3 m sideways and stays; the robot does not move: the lag is the mean
    of the hand's displacement, the markers' misalignment follows the human marker."""
    rows = _rows(1000)
    ramp = np.minimum(1.0, np.arange(1000) / 500.0) * 0.3  # 0 -> 0.3 m in 1 s, then held
    rows[:, COLUMN["hand_y"]] += ramp
    rows[:, COLUMN["marker_human_y"]] += ramp
    score = live_score(rows, rows[0])
    assert score.lag_m == pytest.approx(float(ramp.mean()), rel=1e-12)
    assert score.alignment_m == pytest.approx(float(ramp.mean()), rel=1e-12)
    # the same number as the paper's D_AM (eq. 7), which it reuses
    expected = alignment_dam(
        rows[:, _xyz("marker_robot")],
        rows[:, _xyz("marker_human")],
        rows[0, _xyz("marker_robot")],
        rows[0, _xyz("marker_human")],
    )
    assert score.alignment_m == expected


def test_mean_force_is_the_mean_of_the_norm() -> None:
    rows = _rows(4)
    rows[:, _xyz("f")] = [[3.0, 4.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [6.0, 8.0, 0.0]]
    assert live_score(rows, rows[0]).force_mean_n == pytest.approx((5 + 1 + 0 + 10) / 4)


def test_the_window_keeps_only_the_last_seconds() -> None:
    rows = _rows(10_000)  # 20 s
    rows[:5000, _xyz("f")] = [100.0, 0.0, 0.0]  # the first 10 s push hard, the last 10 s not
    last = window_rows(rows, 10.0)
    assert len(last) == 5000 and last[0, COLUMN["t"]] > rows[-1, COLUMN["t"]] - 10.0
    assert live_score(rows, rows[0], window_s=10.0).force_mean_n == 0.0
    assert live_score(rows, rows[0], window_s=20.0).force_mean_n == pytest.approx(50.0)


def test_no_rows_give_unknown_figures_and_bad_input_a_message() -> None:
    score = live_score(np.zeros((0, len(CHANNELS))), np.zeros(len(CHANNELS)))
    assert math.isnan(score.force_mean_n) and math.isnan(score.lag_m)
    assert "?" in score.text()
    with pytest.raises(ValueError, match="Shape"):
        robot_lag_m(np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="window_s"):
        window_rows(_rows(3), 0.0)


def test_the_reader_takes_the_first_row_of_the_run_as_reference_and_restarts_on_a_reset() -> None:
    log = StepLog(capacity=20_000)
    reader = ScoreWindow(window_s=10.0)

    def write(rows: np.ndarray) -> None:
        for row in rows:
            log.row[:] = row
            log.commit()

    first = _rows(500)
    write(first)
    assert reader.update(log).lag_m == pytest.approx(0.0, abs=1e-12)
    assert reader.reference is not None and reader.reference[COLUMN["t"]] == DT
    moved = _rows(500, t0=first[-1, COLUMN["t"]] + DT)
    moved[:, COLUMN["hand_x"]] += 0.1  # the hand 0.1 m further, the robot did not follow
    write(moved)
    score = reader.update(log)
    assert score.lag_m == pytest.approx(0.05)  # half of the window lags by 0.1 m
    assert score.duration_s == pytest.approx(1000 * DT)
    # a reset: time starts over, and the new run's first row is the new reference
    after_reset = _rows(200)
    after_reset[:, COLUMN["hand_x"]] += 0.1
    after_reset[:, COLUMN["x_ee_x"]] += 0.1
    write(after_reset)
    score = reader.update(log)
    assert score.duration_s == pytest.approx(200 * DT)
    assert score.lag_m == pytest.approx(0.0, abs=1e-12)
    assert reader.reference is not None and reader.reference[COLUMN["hand_x"]] == 1.6
    # another world's log: the reader starts over on it
    other = StepLog()
    assert math.isnan(reader.update(other).lag_m)
