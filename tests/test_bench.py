"""``cocarry bench`` structure (tiny repetition counts; no timing assertions: the benchmark is
the measurement). The optimised-vs-plain-mink equality of the whole-body controller is
``tests/test_whole_body.py::test_matches_plain_mink_formulation``."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cocarry.app.tools.bench.command import Bench
from cocarry.app.tools.bench.config import SCHEMA_VERSION, TARGETS, BenchConfig
from cocarry.app.tools.bench.interactive import (
    bench_interactive,
    bench_interactive_crowd,
    bench_interactive_twin,
)
from cocarry.app.tools.bench.peer import MinkExamplePeer
from cocarry.app.tools.bench.report import add_ratios_and_targets, format_report
from cocarry.app.tools.bench.run import run_bench
from cocarry.app.tools.bench.telemetry import TELEMETRY_MODES
from cocarry.scenes.objects import PRESET_NAMES
from cocarry.scenes.robot import home_qpos, load_robot_model

TINY = BenchConfig(
    settle_s=0.05,
    warmup_steps=2,
    cycle_steps=6,
    chain_steps=5,
    rtf_sim_s=0.01,
    switch_repeats=1,
    render_frames=2,
    telemetry_sim_s=0.02,
    interactive_s=0.0,
    startup_repeats=1,
)


@pytest.fixture(scope="module")
def report() -> dict:
    return run_bench(TINY)


def _is_stats(entry: object, n: int | None = None) -> bool:
    if not isinstance(entry, dict) or set(entry) - {"median_us", "p95_us", "n", "cpu_per_frame_us"}:
        return False
    ok = math.isfinite(entry["median_us"]) and entry["p95_us"] >= entry["median_us"] > 0.0
    return ok and (n is None or entry["n"] == n)


def test_every_section_is_present_and_well_formed(report: dict) -> None:
    assert report["schema"] == SCHEMA_VERSION
    for name in ("startup", "presets", "chain", "rtf", "switch", "render", "telemetry"):
        assert "error" not in report[name], (name, report[name])
    start = report["startup"]
    assert start["n"] == TINY.startup_repeats
    assert {len(v) for v in start["samples"].values()} == {TINY.startup_repeats}
    assert start["cli_help_s"] > 0.0 and start["trial_help_s"] > 0.0 and start["bare_import_s"] > 0
    assert start["cli_help_over_bare_import"] == pytest.approx(
        start["cli_help_s"] / start["bare_import_s"]
    )
    assert not {"interactive", "interactive_crowd", "interactive_twin"} & set(report)  # 0 s
    keys = ("full", "mj_step", "qp", "whole_body", "aci", "wrench", "peer", "peer_plain")
    keys += ("mj_step_in_peer",)
    assert set(report["presets"]) == set(PRESET_NAMES)
    for preset in PRESET_NAMES:
        entry = report["presets"][preset]
        for key in keys:
            assert _is_stats(entry[key], TINY.cycle_steps), (preset, key, entry[key])
        assert entry["state"]["resets"] == 0 and entry["state"]["qp_ok"]
        assert report["rtf"][preset] > 0.0 and report["rtf"]["cpu"][preset] > 0.0
    assert set(report["chain"]) == {f"rope_n{n}" for n in TINY.segment_counts}
    assert all(_is_stats(e, TINY.chain_steps) for e in report["chain"].values())
    assert report["rtf"]["rope_n40"] > 0.0 and report["rtf"]["rope_n40_nq"] > 0
    sw = report["switch"]
    assert _is_stats(sw["object_preset"], len(PRESET_NAMES) * TINY.switch_repeats)
    assert _is_stats(sw["controller"], 2 * TINY.switch_repeats)
    assert _is_stats(sw["object_rebuild"], 2)
    assert set(report["render"]) == {"clients_0", "clients_1", "clients_3"}
    for entry in report["render"].values():
        assert _is_stats(entry, TINY.render_frames) and entry["cpu_per_frame_us"] >= 0.0
    tel = report["telemetry"]
    assert tel["ms_per_sim_s"] >= 0.0 and tel["ratio_to_control"] >= 0.0  # record alone
    assert set(tel["modes"]) == set(TELEMETRY_MODES)
    for mode, entry in tel["modes"].items():
        assert "error" not in entry, (mode, entry)
        assert entry["n"] == TINY.telemetry_repeats == len(entry["ratios"])
        assert entry["ratio_to_control"] >= 0.0 and entry["startup_ms"] > 0.0
        assert (entry["file_bytes_per_sim_s"] > 0) == mode.endswith("record")
    assert tel["modes"]["record"]["ratio_to_control"] == tel["ratio_to_control"]


def test_ratios_and_targets_follow_from_the_medians(report: dict) -> None:
    for preset in PRESET_NAMES:
        r = report["presets"][preset]
        full = r["full"]["median_us"]
        expected = full / (r["mj_step"]["median_us"] + r["qp"]["median_us"])
        assert report["ratios"]["full_over_physics_qp"][preset] == pytest.approx(expected)
        assert report["ratios"]["full_over_peer"][preset] == pytest.approx(
            full / r["peer"]["median_us"]
        )
    names = {t["name"] for t in report["targets"]}
    assert {f"full_over_physics_qp.{p}" for p in PRESET_NAMES} <= names
    assert {"rtf.rigid", "rtf.partial", "rtf.rope_n40", "switch.object_preset_max_ms"} <= names
    assert {f"telemetry.{mode}" for mode in TELEMETRY_MODES} <= names
    assert "startup.cli_help_over_bare_import" in names
    for t in report["targets"]:
        passed = t["value"] <= t["limit"] if t["kind"] == "max" else t["value"] >= t["limit"]
        assert t["ok"] == passed


def test_report_is_json_and_the_table_names_every_row(report: dict, tmp_path: Path) -> None:
    path = tmp_path / "bench.json"
    path.write_text(json.dumps(report))
    assert json.loads(path.read_text())["presets"].keys() == report["presets"].keys()
    table = format_report(report)
    labels = "mj_step|bare QP|whole-body|ACI update|full cycle|peer: mink|headless RTF|switch"
    labels += "|viser render|rerun telemetry|start-up [s]|targets:"
    for label in labels.split("|"):
        assert label in table, label


def test_cli_writes_json_and_prints_the_table(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The --quick counts, made tiny so the test stays short (its timing is not asserted).
    quick = dataclasses.replace(TINY, label="quick")
    monkeypatch.setattr(BenchConfig, "quick", staticmethod(lambda: quick))
    out = tmp_path / "sub" / "bench.json"
    assert Bench(json=out, quick=True).run() == 0
    data = json.loads(out.read_text())
    assert data["meta"]["quick"] is True
    assert data["meta"]["config"] == json.loads(json.dumps(dataclasses.asdict(quick)))
    assert "full cycle (Session.step)" in capsys.readouterr().out


def test_mink_example_peer_tracks_a_pose() -> None:
    """The peer is a working controller: it moves the ee towards the target within the limits."""
    import mujoco

    model = load_robot_model()
    q = home_qpos(model)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    p0 = data.site("ee").xpos.copy()
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, data.site("ee").xmat)
    peer = MinkExamplePeer(model, q)
    goal = p0 + np.array([0.05, 0.0, 0.0])
    for _ in range(500):
        vel = peer.step(q, goal, quat, 0.002)
        q = q + vel * 0.002
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    assert np.linalg.norm(data.site("ee").xpos - goal) < 0.01


def test_load_clients_read_frames_without_decoding() -> None:
    """The render section's clients (``decode=False``) count frame bytes, keep no messages."""
    import contextlib
    import io

    import viser

    from cocarry.app.tools.bench.clients import raw_clients
    from cocarry.app.tools.wsclient import ViserClient, wait_until

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        server.scene.add_frame("/load", show_axes=True)
        client = ViserClient(int(server.get_port()), keep=0, decode=False)
        try:
            wait_until(lambda: client.bytes > 0, 30.0, "the first frame")
            assert client.count == 0 and not client.snapshot() and client.decode_errors == 0
        finally:
            client.close()
        wait_until(lambda: not server.get_clients(), 30.0, "the client to leave")
        with raw_clients(server, 2):
            assert len(server.get_clients()) == 2
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def test_a_failed_presets_section_is_reported_not_raised() -> None:
    """A section that failed as a whole holds its error; the derived figures stay empty."""
    report: dict = {"presets": {"error": "RuntimeError: boom"}}
    add_ratios_and_targets(report)
    assert report["presets"] == {"error": "RuntimeError: boom"}
    assert all(not v for v in report["ratios"].values())
    assert not any(t["name"].startswith("full") for t in report["targets"])


@pytest.mark.parametrize("kind", ["one_world", "crowd", "twin"])
def test_interactive_demo_steps_every_world_and_reports_its_cost(report: dict, kind: str) -> None:
    """The interactive sections on a real demo (runner, render, clients, a recording; rerun
    serving too for the crowd) for a short wall time: every key is there, each world stepped
    every control step, and the crowd's and the twin's figures reach the targets and the
    table."""
    cfg = dataclasses.replace(TINY, interactive_s=1.0)
    run = {"one_world": bench_interactive, "crowd": bench_interactive_crowd}
    entry = run.get(kind, bench_interactive_twin)(cfg)
    keys = {"wall_s", "steps", "rtf", "control_rate_hz", "render_hz", "cpu_cores"}
    keys |= {"writer_cpu_cores", "deadline_misses", "clients", "serve"}
    twin = kind == "twin"
    assert keys | ({"twin", "twin_steps", "twin_errors"} if twin else set()) == set(entry)
    assert (entry["clients"], entry["serve"]) == ((3, True) if kind == "crowd" else (1, False))
    assert entry["wall_s"] >= cfg.interactive_s and entry["steps"] > 0
    assert entry["rtf"] == pytest.approx(entry["steps"] * 0.002 / entry["wall_s"])
    assert entry["control_rate_hz"] == pytest.approx(entry["steps"] / entry["wall_s"])
    assert entry["render_hz"] > 0.0 and entry["cpu_cores"] >= entry["writer_cpu_cores"] >= 0.0
    if kind == "one_world":
        return
    key = "interactive_twin" if twin else "interactive_crowd"
    full: dict = {**report, key: entry}
    add_ratios_and_targets(full)
    targets = {t["name"]: t for t in full["targets"]}
    limit = TARGETS["twin_cpu_cores" if twin else "crowd_cpu_cores"]
    assert targets[f"{key}.cpu_cores"]["value"] == entry["cpu_cores"]
    assert targets[f"{key}.cpu_cores"]["limit"] == limit
    assert targets[f"{key}.rtf"]["kind"] == "min"
    if twin:
        assert entry["twin"] == "admittance"  # --twin's default: the other controller
        assert entry["twin_steps"] == entry["steps"] and entry["twin_errors"] == 0
        assert f"twin admittance stepped {entry['steps']} of {entry['steps']}" in format_report(
            full
        )
    else:
        assert "interactive demo, 3 clients, rerun serving and recording: RTF" in format_report(
            full
        )


def test_real_time_factors_step_the_sessions_in_alternating_turns(monkeypatch) -> None:
    """Every session runs the whole motion, ``RTF_BLOCK`` steps per turn, the order of the
    turns reversed each round (so a drifting machine speed hits all sessions alike)."""
    from cocarry.app.tools.bench import physics
    from cocarry.app.tools.bench.motion import new_session

    monkeypatch.setattr(physics, "RTF_BLOCK", 3)
    sessions = [new_session("rigid", 0.05), new_session("rigid", 0.05)]
    turns: list[int] = []
    for i, s in enumerate(sessions):
        step = s.step

        def counted(step=step, i=i) -> None:
            turns.append(i)
            step()

        monkeypatch.setattr(s, "step", counted)
    start = [s.step_count for s in sessions]
    rtfs = physics.real_time_factors(sessions, 8 * 0.002)
    assert [s.step_count - k for s, k in zip(sessions, start, strict=True)] == [8, 8]
    assert turns == [0, 0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 1, 1]
    assert all(wall > 0.0 and cpu > 0.0 for wall, cpu in rtfs)
