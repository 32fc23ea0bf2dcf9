"""Twin mode in rerun: a leader (ACI) and a twin (admittance) on the rope, stepped by TwinPair,
streamed and recorded into one recording under ``/`` and ``/twin``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FastParams, drive_paper_path
from rerun.chunk import RrdReader

from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN
from cocarry.app.core.twin import TwinPair, TwinSpec
from cocarry.app.telemetry import blueprint as bp
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.telemetry.stream import Telemetry
from cocarry.app.telemetry.twin import TWIN_ROOT, StepAlignment

LEAD_S = 0.3
"""The leader runs alone first, so the twin's own step numbers differ from the leader's [s]."""
TWIN_S = 2.0
"""Both worlds, the hand moving down (the paper's path starts with a 0.3 m descent) [s]."""
AFTER_S = 0.4
"""After the twin was detached (in the second file) [s]."""
TRACK = np.array([[2.05, 0.0, 1.0], [2.05, 0.0, 0.7], [2.05, 0.0, 1.0]])


def _drive(pair: TwinPair, tel: Telemetry, seconds: float, t0_s: float) -> None:
    """The paper's path as the leader's hand target; telemetry after every pair step."""
    drive_paper_path(pair.leader, seconds, t0_s, on_step=tel.on_step, step=pair.step)


def _read(path: Path) -> dict[str, list[Any]]:
    """Record batches by entity (static ones under ``'static:' + entity``)."""
    out: dict[str, list[Any]] = {}
    for chunk in RrdReader(str(path)).stream().collect().stream().to_chunks():
        key = ("static:" if chunk.is_static else "") + chunk.entity_path
        out.setdefault(key, []).append(chunk.to_record_batch())
    return out


def _column(batches: list[Any], name: str) -> list[Any]:
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def _scalars(data: dict[str, list[Any]], entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values (n, k)) of a scalar entity, sorted by step."""
    steps = np.array(_column(data[entity], bp.STEP_TIMELINE), dtype=np.int64)
    values = np.array(_column(data[entity], "Scalars:scalars"), dtype=float)
    order = np.argsort(steps, kind="stable")
    return steps[order], values[order].reshape(len(steps), -1)


def _events(data: dict[str, list[Any]]) -> list[str]:
    return [t for texts in _column(data.get(bp.EVENTS, []), "TextLog:text") for t in texts]


@pytest.fixture(scope="module")
def twin_run(tmp_path_factory: pytest.TempPathFactory, fast_params: FastParams) -> dict[str, Any]:
    """Leader alone, then a twin attached (file 1), a second file started while attached, the
    twin detached in it and the leader going on."""
    folder = tmp_path_factory.mktemp("twin")
    leader = Session(fast_params(object="rope", controller="aci"))
    pair = TwinPair(leader)
    tel = Telemetry(leader, TelemetryParams(file_period_s=0.5), track_points=TRACK)
    first = tel.start_recording(path=folder / "first.rrd")
    _drive(pair, tel, LEAD_S, 0.0)
    spec = TwinSpec.parse("admittance", leader.params)
    twin = spec.build(leader.params)
    pair.attach(twin, spec)
    tel.set_twin(twin, spec.label)
    attached_at = leader.step_count
    _drive(pair, tel, TWIN_S, LEAD_S)
    offset = leader.step_count - twin.step_count  # both stepped together since
    tel.stop_recording()
    second = tel.start_recording(path=folder / "second.rrd")
    _drive(pair, tel, 0.2, LEAD_S + TWIN_S)
    tel.set_twin(None)
    pair.detach()
    detached_at = leader.step_count
    _drive(pair, tel, AFTER_S, LEAD_S + TWIN_S + 0.2)
    tel.close()
    return {
        "first": _read(first), "second": _read(second), "first_path": first, "leader": leader,
        "twin": twin, "attached_at": attached_at, "detached_at": detached_at, "offset": offset,
    }  # fmt: skip


def test_both_worlds_alpha_and_force_on_the_same_steps(twin_run: dict[str, Any]) -> None:
    data, attached = twin_run["first"], twin_run["attached_at"]
    assert twin_run["twin"].step_count != twin_run["leader"].step_count  # own step numbers
    steps, alpha = _scalars(data, bp.ALPHA)
    t_steps, t_alpha = _scalars(data, TWIN_ROOT + bp.ALPHA)
    # The twin's rows sit on the leader's step numbers: the same steps from its attachment on.
    both = steps > attached
    np.testing.assert_array_equal(t_steps, steps[both])
    assert len(t_steps) == round(TWIN_S / 0.002) // 5
    # ACI on a rope while the hand moves down: alpha rises; the admittance twin has none.
    assert np.max(alpha[both]) > 0.5
    assert np.all(t_alpha == 0.0)
    f_steps, f_h = _scalars(data, bp.F_H)
    tf_steps, t_f_h = _scalars(data, TWIN_ROOT + bp.F_H)
    np.testing.assert_array_equal(tf_steps, t_steps)
    assert t_f_h.shape == (len(t_steps), 4) and np.all(np.isfinite(t_f_h))
    np.testing.assert_allclose(t_f_h[:, 3], np.linalg.norm(t_f_h[:, :3], axis=1))
    lead_norm = f_h[np.isin(f_steps, tf_steps), 3]
    # The two controllers make the rope pull differently on the same hand target.
    assert np.mean(np.abs(lead_norm - t_f_h[:, 3])) > 0.1
    # Each value is the twin's own row of the same pair step: its step + the step offset.
    offset = twin_run["offset"]
    rows, _ = twin_run["twin"].log.since(0)
    by_step = {int(r[COLUMN["step"]]): r for r in rows}
    for s, f, a in zip(t_steps, t_f_h, t_alpha[:, 0], strict=True):
        row = by_step[int(s) - offset]
        assert f[0] == row[COLUMN["f_x"]] and f[2] == row[COLUMN["f_z"]]
        assert a == row[COLUMN["alpha"]]


def test_the_twin_has_its_3d_frames_static_shapes_and_events(twin_run: dict[str, Any]) -> None:
    data = twin_run["first"]
    for entity in ("/mj/robot", "/mj/human", bp.OBJECT, bp.F_H_ARROW, bp.X_D_POINT):
        assert TWIN_ROOT + entity in data, entity
        assert entity in data, entity  # the leader keeps its paths
    for entity in ("/mj/robot", "/mj/human"):
        static = {n for b in data["static:" + TWIN_ROOT + entity] for n in b.schema.names}
        assert any(n.endswith(":half_sizes") or n.endswith(":radii") for n in static), static
    lead_frames = set(_column(data[bp.OBJECT], bp.STEP_TIMELINE))
    twin_frames = _column(data[TWIN_ROOT + bp.OBJECT], bp.STEP_TIMELINE)
    assert abs(len(twin_frames) - TWIN_S * 30) <= 6
    assert set(twin_frames) <= lead_frames  # captured together, on the leader's steps
    # The twin's object follows its own alpha (0: rigid blue), the leader's turns orange.
    colours = _column(data[TWIN_ROOT + bp.OBJECT], "Capsules3D:colors")
    assert {c for row in colours for c in (row if isinstance(row, list) else [row])} == {
        (40 << 24) | (110 << 16) | (230 << 8) | 255
    }
    names = _column(data["static:" + TWIN_ROOT + bp.ALPHA], "SeriesLines:names")
    assert names == [["alpha (twin admittance)"]]
    events = _events(data)
    assert "twin world attached: admittance" in events


def test_a_file_started_while_attached_has_the_twin_and_detaching_stops_it(
    twin_run: dict[str, Any],
) -> None:
    data, detached = twin_run["second"], twin_run["detached_at"]
    for entity in ("/mj/robot", "/mj/human", bp.ALPHA, bp.F_H):
        assert "static:" + TWIN_ROOT + entity in data, entity
    t_steps, _ = _scalars(data, TWIN_ROOT + bp.ALPHA)
    steps, _ = _scalars(data, bp.ALPHA)
    assert len(t_steps) >= 0.15 / 0.002 / 5
    assert t_steps[-1] <= detached < steps[-1]  # the twin's rows stop, the leader's go on
    assert np.sum(steps > detached) >= AFTER_S / 0.002 / 5 - 1
    assert max(_column(data[TWIN_ROOT + bp.OBJECT], bp.STEP_TIMELINE)) <= detached
    assert "twin world detached: admittance" in _events(data)


def _view_contents(path: Path) -> dict[str, list[str]]:
    """Each view's name and its contents query, as written in the file's blueprint."""
    reader = RrdReader(str(path))
    store = reader.stream(store=reader.blueprints()[0]).collect()
    names: dict[str, str] = {}
    queries: dict[str, list[str]] = {}
    for chunk in store.stream().to_chunks():
        batch = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in batch.schema.names:
            names[chunk.entity_path] = batch.column("ViewBlueprint:display_name").to_pylist()[-1][0]
        if "ViewContents:query" in batch.schema.names:
            view = chunk.entity_path.removesuffix("/ViewContents")
            queries[view] = batch.column("ViewContents:query").to_pylist()[-1]
    return {names[v]: q for v, q in queries.items() if v in names}


def test_the_recorded_blueprint_overlays_both_roots(twin_run: dict[str, Any]) -> None:
    """The layout in the file: the alpha and F_H views hold the leader's and the twin's paths
    (without a twin they show the leader's alone), the leader's scene stays its own."""
    views = _view_contents(twin_run["first_path"])
    assert views["alpha"] == [bp.ALPHA, TWIN_ROOT + bp.ALPHA]
    assert views["F_H [N]"] == [bp.F_H, TWIN_ROOT + bp.F_H]
    assert f"{TWIN_ROOT}{bp.MJ}/**" in views["twin scene"]
    assert views["scene"] == [f"{bp.MJ}/**", f"{bp.ARROWS}/**", f"{bp.TRACK}/**"]


def test_step_alignment_takes_the_smallest_sample_after_the_twin_stepped() -> None:
    align = StepAlignment(twin_step0=10)
    align.sample(10, 500)  # not stepping yet: its count stands still while the leader's runs
    align.sample(10, 520)
    assert align.offset is None
    align.sample(12, 531)  # read mid pair step: the leader one ahead
    assert align.offset == 519
    align.sample(20, 538)  # read between pair steps: exact
    align.sample(30, 549)
    assert align.offset == 518
    for k in range(40):  # the twin lost a step: the new offset within a window
        align.sample(40 + k, 559 + k)
    assert align.offset == 519


def test_the_live_output_streams_both_worlds(tmp_path: Path, fast_params: FastParams) -> None:
    """Live (a memory sink in place of a viewer): the twin's alpha arrives at the live cadence,
    its 3D with the slow tier; a twin with another control period is refused in one line."""
    leader = Session(fast_params(object="rope"))
    pair = TwinPair(leader)
    tel = Telemetry(leader, TelemetryParams(live_period_s=0.2), track_points=TRACK)
    sinks: list[Any] = []

    def to_memory(rec: Any, mode: str, url: str | None) -> None:
        del mode, url
        sinks.append(rec.memory_recording())

    tel._connect_live = to_memory  # type: ignore[method-assign]
    spec = TwinSpec.parse(None, leader.params)
    twin = spec.build(leader.params)
    pair.attach(twin, spec)
    tel.set_live("connect")
    tel.set_twin(twin, spec.label)
    _drive(pair, tel, 1.0, 0.0)
    tel.wait_sent()
    data = sinks[0].storage.concat_as_bytes()
    tel.close()
    path = tmp_path / "live.rrd"
    path.write_bytes(data)
    live = _read(path)
    t_steps, t_alpha = _scalars(live, TWIN_ROOT + bp.ALPHA)
    steps, _ = _scalars(live, bp.ALPHA)
    np.testing.assert_array_equal(t_steps, steps[steps > 0][: len(t_steps)])
    assert len(t_steps) >= 0.9 * 1.0 / 0.002 / 5 and np.all(t_alpha == 0.0)
    assert TWIN_ROOT + bp.OBJECT in live and "static:" + TWIN_ROOT + "/mj/robot" in live
    other = Session(fast_params(control_dt_s=0.004))
    with pytest.raises(ValueError, match="control period"):
        tel.set_twin(other)
