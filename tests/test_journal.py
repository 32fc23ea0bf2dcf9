"""The session's command journal: commands and parameters as JSON and back, and the run's
origin, from which a fresh session re-creates the run bit for bit (what replay rests on)."""

from __future__ import annotations

import dataclasses
import json
import typing

import numpy as np
import pytest

from cocarry.app.core import commands as cmd
from cocarry.app.core.journal import (
    COMMAND_TYPES,
    CommandJournal,
    command_from_json,
    command_to_json,
    params_from_json,
    params_to_json,
)
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.controllers.aci import AdmittanceParams, ControllerParams
from cocarry.scenes.mocap import MocapParams
from cocarry.scenes.objects import object_preset
from tests.conftest import FastParams

ONE_OF_EACH: list[cmd.Command] = [
    cmd.SetHandTarget((0.1, -0.2, 1.0000000000000002)),
    cmd.SetObject("rope"),
    cmd.SetObject(dataclasses.replace(object_preset("rope"), n_segments=40, name="rope40")),
    cmd.SetDeformability(0.35),
    cmd.SetController("admittance"),
    cmd.SetAdmittance(8.0, 25.0),
    cmd.SetReference(0.3, 0.002),
    cmd.SetTrackingGain(2.0, 0.2),
    cmd.SetHumanArm(900.0, 60.0),
    cmd.SetMocap(120.0),
    cmd.SetPaused(True),
    cmd.NoteChange("simulation: speed", 1.0, 2.0, "\u00d7"),
    cmd.Reset(),
    cmd.Tare(),
]


def test_every_command_type_is_covered() -> None:
    assert {type(c).__name__ for c in ONE_OF_EACH} == set(COMMAND_TYPES)
    assert set(COMMAND_TYPES.values()) == set(typing.get_args(cmd.Command))


@pytest.mark.parametrize("command", ONE_OF_EACH, ids=lambda c: type(c).__name__)
def test_a_command_survives_json_exactly(command: cmd.Command) -> None:
    text = json.dumps(command_to_json(command))
    assert command_from_json(json.loads(text)) == command


def test_session_params_survive_json_exactly() -> None:
    params = SessionParams(
        object="rope",
        controller="admittance",
        controllers=ControllerParams(admittance=AdmittanceParams(mass_kg=(5.0, 6.0, 7.0))),
        mocap=MocapParams(rate_hz=100.0, noise_m=0.001, seed=7),
        divergence_speed=float(np.float64(900.0) / 3.0),
    )
    text = json.dumps(params_to_json(params))
    assert params_from_json(SessionParams, json.loads(text)) == params
    assert params_from_json(SessionParams, {}) == SessionParams()


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"object": "glass"}, "unknown object 'glass'"),
        ({"colour": "red"}, "unknown field(s) colour"),
        ({"settle_s": "long"}, "SessionParams.settle_s: expected a number"),
        ({"mocap": {"rate_hz": [1, 2]}}, "SessionParams.mocap.rate_hz"),
    ],
)
def test_bad_params_are_named(data: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        params_from_json(SessionParams, data)


@pytest.mark.parametrize("data", [None, {}, {"type": "Explode"}, {"type": "SetMocap"}, []])
def test_a_non_command_is_refused(data: object) -> None:
    with pytest.raises(ValueError):
        command_from_json(data)


def test_since_reads_in_order_and_counts_what_fell_out() -> None:
    journal = CommandJournal(capacity=4)
    for k in range(11):
        journal.add(k, cmd.SetMocap(60.0 + k))
    entries, seq, missed = journal.since(0)
    assert missed == 11 - len(entries) > 0 and seq == 11
    assert [s for s, _ in entries] == list(range(11 - len(entries), 11))
    entries, seq, missed = journal.since(9)
    assert [s for s, _ in entries] == [9, 10] and missed == 0
    assert journal.since(11) == ([], 11, 0)


def test_the_run_keeps_targets_compactly_in_order() -> None:
    journal = CommandJournal()
    sent = [cmd.SetHandTarget((0.001 * k, 0.0, 1.0)) if k % 3 else cmd.Tare() for k in range(3000)]
    for k, c in enumerate(sent):
        journal.add(k // 2, c)
    run = journal.from_origin()
    assert run is not None and run[1] == [(k // 2, c) for k, c in enumerate(sent)]
    journal.rebase(1500, [cmd.SetController("admittance")])
    journal.add(1500, cmd.Tare())
    origin, entries = journal.from_origin() or (None, None)
    assert origin is not None and origin.step == 1500 and entries == [(1500, cmd.Tare())]


def test_a_run_too_long_is_marked_incomplete() -> None:
    journal = CommandJournal(max_run_entries=5)
    for k in range(6):
        journal.add(k, cmd.Tare())
    assert journal.from_origin() is None and not journal.complete
    journal.rebase(6, [])
    assert journal.from_origin() is not None


def _drive(session: Session, steps: int, k0: int, commands: dict[int, list[cmd.Command]]) -> None:
    """``steps`` control steps with a sideways drag (and ``commands`` at their boundary)."""
    p0 = np.array([1.95, 0.0, 1.0])
    for k in range(k0, k0 + steps):
        if k % 8 == 0:
            offset = np.array([0.2 * np.sin(k / 300), 0.0005 * k, 0.0])
            session.submit(cmd.SetHandTarget.of(p0 + offset))
        for c in commands.get(k, []):
            session.submit(c)
        session.step()


def _rows(session: Session, n: int) -> np.ndarray:
    rows, _ = session.log.since(session.log.count - n)
    out = rows.copy()
    out[:, 0] = 0  # the step column counts from each session's start
    return out


@pytest.mark.parametrize("noise_m", [0.0, 0.002], ids=["ideal-mocap", "noisy-mocap"])
def test_a_fresh_session_recreates_a_run_from_its_origin(
    fast_params: FastParams, noise_m: float
) -> None:
    """A session drags, is re-tuned, switched and reset; a fresh one given the origin's
    settings and a reset, then the same commands, steps bit for bit like it (the MoCap
    noise included: a reset restarts its generator)."""
    params = fast_params(mocap=MocapParams(noise_m=noise_m, latency_s=0.01))
    first = Session(params)
    tuning = {
        40: [cmd.SetAdmittance(8.0, 25.0), cmd.SetController("admittance")],
        80: [cmd.SetDeformability(0.6), cmd.SetHumanArm(700.0, 50.0)],
        120: [cmd.SetMocap(100.0), cmd.SetTrackingGain(1.5, 0.2), cmd.SetReference(0.3, 0.003)],
        160: [cmd.Reset()],
    }
    _drive(first, 200, 0, tuning)
    origin = first.journal.origin
    assert origin.step == 160
    kinds = [type(c).__name__ for c in origin.settings]
    assert kinds == [
        "SetObject", "SetDeformability", "SetController", "SetAdmittance", "SetReference",
        "SetTrackingGain", "SetHumanArm", "SetMocap",
    ]  # fmt: skip
    run = first.journal.from_origin()
    assert run is not None
    _, entries = run

    second = Session(params)
    for c in (*origin.settings, cmd.Reset()):
        second.submit(c)
    by_step: dict[int, list[cmd.Command]] = {}
    for step, c in entries:
        by_step.setdefault(step - origin.step, []).append(c)
    for k in range(first.step_count - origin.step):
        for c in by_step.get(k, []):
            second.submit(c)
        second.step()
    n = first.step_count - origin.step
    assert np.array_equal(_rows(first, n), _rows(second, n))
    assert second.controller.name == "admittance" and second.world.deformability == 0.6


def test_a_reset_of_a_fresh_session_changes_nothing(fast_params: FastParams) -> None:
    params = fast_params(object="rope")
    plain, reset = Session(params), Session(params)
    reset.submit(cmd.Reset())
    _drive(plain, 150, 0, {})
    _drive(reset, 150, 0, {})
    assert np.array_equal(_rows(plain, 150), _rows(reset, 150))
