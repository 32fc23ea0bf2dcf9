"""Rerun telemetry: recordings read back, switches, signals, loopback viewer, errors."""

from __future__ import annotations

import dataclasses
import itertools
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
import urllib.request
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from conftest import FastParams, drive_paper_path
from rerun.chunk import RrdReader

from cocarry.app.core import commands as cmd
from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN
from cocarry.app.paper.timing import paper_path_target
from cocarry.app.telemetry import blueprint as bp
from cocarry.app.telemetry.cost import measure_overhead
from cocarry.app.telemetry.outputs import new_stream
from cocarry.app.telemetry.params import TelemetryError, TelemetryParams
from cocarry.app.telemetry.recordings import recording_name
from cocarry.app.telemetry.signals import install_signal_flush
from cocarry.app.telemetry.stream import Telemetry
from cocarry.app.tools.wsclient import wait_until
from cocarry.scenes.objects import ObjectParams
from cocarry.scenes.world import World

REPO = Path(__file__).resolve().parents[1]
RUN_S = 3.0
TRACK = np.array([[2.05, 0.0, 1.0], [2.05, 0.0, 0.7], [2.05, 0.0, 1.0], [3.05, 0.0, 1.0]])


def _drive(session: Session, tel: Telemetry, seconds: float, t0_s: float = 0.0) -> None:
    """The paper's path (down-up first) as the human's hand target, telemetry headless."""
    drive_paper_path(session, seconds, t0_s, on_step=tel.on_step)


def _read(path: Path) -> dict[str, list[Any]]:
    """Temporal chunks' record batches by entity (static ones under ``'static:' + entity``)."""
    store = RrdReader(str(path)).stream().collect()
    out: dict[str, list[Any]] = {}
    for chunk in store.stream().to_chunks():
        key = ("static:" if chunk.is_static else "") + chunk.entity_path
        out.setdefault(key, []).append(chunk.to_record_batch())
    return out


def _column(batches: list[Any], name: str) -> list[Any]:
    values: list[Any] = []
    for b in batches:
        if name in b.schema.names:
            values += b.column(name).to_pylist()
    return values


def _scalars(data: dict[str, list[Any]], entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values (n, k)) of a scalar entity, sorted by step."""
    batches = data[entity]
    steps = np.array(_column(batches, bp.STEP_TIMELINE), dtype=np.int64)
    values = np.array(_column(batches, "Scalars:scalars"), dtype=float)
    order = np.argsort(steps, kind="stable")
    return steps[order], values[order].reshape(len(steps), -1)


def _events(data: dict[str, list[Any]]) -> list[str]:
    return [t for texts in _column(data.get(bp.EVENTS, []), "TextLog:text") for t in texts]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, fast_params: FastParams) -> dict[str, Any]:
    """A 3 s headless run of the paper's path (down move) recorded to a temporary .rrd."""
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    session = Session(fast_params())
    tel = Telemetry(session, TelemetryParams(), track_points=TRACK)
    assert tel.start_recording(path=path) == path
    seq0 = session.log.count
    _drive(session, tel, RUN_S)
    closed = tel.close()
    rows, _ = session.log.since(seq0)
    return {"path": closed, "rows": rows, "tel": tel, "session": session, "data": _read(path)}


def test_recording_reads_back_alpha_forces_velocities(recorded: dict[str, Any]) -> None:
    data, rows, tel = recorded["data"], recorded["rows"], recorded["tel"]
    assert recorded["path"].is_file()
    n_steps = round(RUN_S / 0.002)
    assert len(rows) == n_steps
    every = round(1.0 / (tel.params.scalar_rate_hz * 0.002))  # 100 Hz -> every 5th step
    kept = rows[rows[:, COLUMN["step"]].astype(int) % every == 0]
    steps, alpha = _scalars(data, bp.ALPHA)
    assert len(steps) == len(kept) == n_steps // every
    assert np.all((alpha >= 0.0) & (alpha <= 1.0))
    # The recorded alpha is the session's alpha at the same control steps (exact: float64).
    np.testing.assert_array_equal(steps, kept[:, COLUMN["step"]].astype(np.int64))
    np.testing.assert_array_equal(alpha[:, 0], kept[:, COLUMN["alpha"]])
    assert np.ptp(alpha) > 0.0  # alpha moves while the hand moves down
    # sim_time is step * control_dt (duration, ns).
    sim_ns = np.concatenate(
        [b.column(bp.TIME_TIMELINE).cast(pa.int64()).to_numpy() for b in data[bp.ALPHA]]
    )
    np.testing.assert_array_equal(np.sort(sim_ns), steps * 2_000_000)
    # F_H (x, y, z, norm) and the three velocities (x, y, z): present, finite, same steps.
    f_steps, f_h = _scalars(data, bp.F_H)
    np.testing.assert_array_equal(f_steps, steps)
    assert f_h.shape == (len(steps), 4) and np.all(np.isfinite(f_h))
    np.testing.assert_allclose(f_h[:, :3], kept[:, COLUMN["f_x"] : COLUMN["f_z"] + 1])
    np.testing.assert_allclose(f_h[:, 3], np.linalg.norm(f_h[:, :3], axis=1))
    for name in bp.VELOCITIES:
        v_steps, v = _scalars(data, bp.velocity_entity(name))
        np.testing.assert_array_equal(v_steps, steps)
        assert v.shape == (len(steps), 3) and np.all(np.isfinite(v))
        np.testing.assert_array_equal(v, kept[:, COLUMN[f"{name}_x"] : COLUMN[f"{name}_z"] + 1])
    _, v_h = _scalars(data, bp.velocity_entity("v_h"))
    assert np.min(v_h[:, 2]) < -0.05  # the hand moved down
    # eq. 6 holds row by row in the recording: v_d = v_adm + alpha v_h.
    _, v_adm = _scalars(data, bp.velocity_entity("v_adm"))
    _, v_d = _scalars(data, bp.velocity_entity("v_d"))
    np.testing.assert_allclose(v_d, v_adm + alpha * v_h, atol=1e-9)
    for entity, k in ((bp.X_D, 3), (bp.X_EE, 3), (bp.BASE, 4), (bp.QDOT, 9), (bp.STATUS, 2)):
        _, values = _scalars(data, entity)
        assert values.shape == (len(steps), k) and np.all(np.isfinite(values)), entity
    # Series names are logged once, static.
    assert "static:" + bp.ALPHA in data and "static:" + bp.F_H in data


def test_recording_has_the_3d_scene(recorded: dict[str, Any]) -> None:
    data = recorded["data"]
    for entity in (
        "/mj/robot", "/mj/human", bp.OBJECT, bp.F_H_ARROW, bp.VELOCITY_ARROWS, bp.X_D_POINT,
    ):  # fmt: skip
        assert entity in data, entity
    for entity in ("/mj/robot", "/mj/human", f"{bp.TRACK}/path", f"{bp.TRACK}/centreline"):
        assert "static:" + entity in data, entity  # sizes and colours (and the track) once
    # 3D frames at ~30 Hz of simulated time.
    frames = _column(data[bp.OBJECT], bp.STEP_TIMELINE)
    assert abs(len(frames) - RUN_S * 30) <= 6
    # The robot's static shapes are the three primitives of its links, the poses per frame.
    static = {n for b in data["static:/mj/robot"] for n in b.schema.names}
    for name in ("Boxes3D:half_sizes", "Cylinders3D:lengths", "Capsules3D:radii"):
        assert name in static
    assert "Boxes3D:centers" in data["/mj/robot"][0].schema.names
    # The object: 16 capsules per frame forming one chain (each capsule's ends meet the next).
    starts = _column(data[bp.OBJECT], "Capsules3D:translations")[-1]
    quats = _column(data[bp.OBJECT], "Capsules3D:quaternions")[-1]
    lengths = _column(data[bp.OBJECT], "Capsules3D:lengths")[-1]
    assert len(starts) == len(quats) == len(lengths) == 16
    ends = []
    for p, q, length in zip(starts, quats, lengths, strict=True):
        x, y, z, w = q
        z_axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
        ends.append((np.array(p), np.array(p) + z_axis * length))
    for (a0, a1), (b0, b1) in itertools.pairwise(ends):
        gap = min(np.linalg.norm(u - v) for u in (a0, a1) for v in (b0, b1))
        assert gap < 0.005
    # The human hand holds the object's far end.
    hand = recorded["session"].world.human_hand_pos()
    far = min(min(np.linalg.norm(u - hand) for u in e) for e in ends)
    assert far < 0.15


def test_recording_file_verifies_and_has_events(recorded: dict[str, Any]) -> None:
    events = _events(recorded["data"])
    assert any(e.startswith("recording started") for e in events)
    assert events[-1] == "recording stopped"
    rerun = Path(sys.executable).parent / "rerun"
    if rerun.exists():
        out = subprocess.run(
            [str(rerun), "rrd", "verify", str(recorded["path"])],
            capture_output=True, text=True, timeout=60, check=False,
        )  # fmt: skip
        assert out.returncode == 0, out.stderr


def test_switching_object_and_controller_keeps_one_file(
    tmp_path: Path, fast_params: FastParams
) -> None:
    session = Session(fast_params(object="partial"))
    tel = Telemetry(session, TelemetryParams(recordings_dir=str(tmp_path / "rec")))
    path = tel.start_recording()
    assert path.parent == tmp_path / "rec" and path.name.endswith("_partial_aci.rrd")
    _drive(session, tel, 0.5)
    session.submit(cmd.SetObject("rope"))
    session.submit(cmd.SetController("admittance"))
    _drive(session, tel, 0.5, t0_s=0.5)
    assert tel.stop_recording() == path
    assert not tel.recording and tel.recording_path is None
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == [path.name]
    data = _read(path)
    events = _events(data)
    assert "object: rope" in events and "controller: admittance" in events
    steps, _ = _scalars(data, bp.ALPHA)
    assert len(steps) == round(1.0 / 0.002) // 5
    assert np.all(np.diff(steps) == 5)  # one continuous timeline across the switch
    tel.close()


def test_model_rebuild_changes_the_object_in_the_same_file(
    tmp_path: Path, fast_params: FastParams
) -> None:
    """A topology switch (new MjModel, model_version + 1): the capsules follow the new count."""
    session = Session(fast_params())
    other = World(ObjectParams(name="custom", n_segments=10))

    class Swapped:  # the session, but its model is replaced after a while
        control_dt_s = session.control_dt_s
        log = session.log
        swapped = False

        @property
        def model(self) -> Any:
            return other.model if self.swapped else session.model

        def submit(self, command: Any) -> None:
            session.submit(command)

        def latest(self) -> Any:
            snap = session.latest()
            if not self.swapped:
                return snap
            return dataclasses.replace(
                snap, model_version=snap.model_version + 1, qpos=other.data.qpos.copy(),
                mocap_pos=other.data.mocap_pos.copy(),
            )  # fmt: skip

    proxy = Swapped()
    tel = Telemetry(proxy, TelemetryParams(file_period_s=0.1), track_points=TRACK)
    path = tel.start_recording(path=tmp_path / "swap.rrd")
    _drive(session, tel, 0.3)
    proxy.swapped = True
    _drive(session, tel, 0.3, t0_s=0.3)
    tel.close()
    counts = [len(c) for c in _column(_read(path)[bp.OBJECT], "Capsules3D:lengths")]
    assert counts[0] == 16 and counts[-1] == 10 and set(counts) == {16, 10}


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
def test_killed_process_leaves_a_loadable_file(tmp_path: Path, signum: int) -> None:
    """SIGTERM: the handler closes the file (footer, last event). SIGKILL: what was written
    (every ``file_period_s``) still loads, without the footer."""
    path = tmp_path / "killed.rrd"
    script = textwrap.dedent(
        f"""
        import numpy as np
        from cocarry.app.core.session import Session
        from cocarry.app.core.params import SessionParams
        from cocarry.app.telemetry.params import TelemetryParams
        from cocarry.app.telemetry.signals import install_signal_flush
        from cocarry.app.telemetry.stream import Telemetry
        s = Session(SessionParams(settle_s=0.3, tare_average_s=0.1))
        tel = Telemetry(s, TelemetryParams(file_period_s=0.2), track_points=np.zeros((0, 3)))
        install_signal_flush(tel)
        tel.start_recording(path={str(path)!r})
        k = 0
        while True:
            s.step()
            tel.on_step()
            k += 1
            if k == 500:
                print("RUNNING", flush=True)
        """
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-c", script], cwd=REPO, env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # blocks until the child has run 1 s of simulation
        assert line.strip() == "RUNNING"
        time.sleep(0.5)  # the scenario: killed at some point while it goes on recording
        proc.send_signal(signum)
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == -signum  # still dies of that signal (SIGTERM: after closing the file)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SIGKILL: "RRD file has no footer"
        data = _read(path)
    steps, alpha = _scalars(data, bp.ALPHA)
    assert len(steps) >= (100 if signum == signal.SIGTERM else 20)
    assert np.all((alpha >= 0) & (alpha <= 1)) and np.all(np.diff(steps) == 5)
    if signum == signal.SIGTERM:
        assert _events(data)[-1] == "recording stopped"  # closed by the handler


def _listening(pid: int) -> list[tuple[str, int]]:
    """(ip, port) of the TCP sockets process ``pid`` listens on."""
    try:
        import psutil
    except ImportError:  # /proc fallback: inodes of the process' sockets, then /proc/net/tcp*
        inodes = set()
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
        out = []
        for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
            for line in Path(table).read_text().splitlines()[1:]:
                f = line.split()
                if f[3] == "0A" and f[9] in inodes:  # 0A: LISTEN
                    hex_ip, hex_port = f[1].split(":")
                    if width == 8:
                        ip = ".".join(str(int(hex_ip[i : i + 2], 16)) for i in (6, 4, 2, 0))
                    else:
                        ip = "::1" if hex_ip == "0" * 24 + "01000000" else hex_ip
                    out.append((ip, int(hex_port, 16)))
        return out
    conns = psutil.Process(pid).net_connections(kind="inet")
    return [(c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]


def test_served_web_viewer_listens_on_loopback_only(fast_params: FastParams) -> None:
    session = Session(fast_params())
    try:
        tel = Telemetry(session, TelemetryParams(live="serve"))
    except TelemetryError as error:  # pragma: no cover - a machine without the viewer binary
        pytest.skip(str(error))
    try:
        assert tel.live_mode == "serve" and tel.viewer_url is not None and tel.grpc_url
        assert tel.viewer_url.startswith("http://127.0.0.1:")
        assert tel.served_pid is not None
        sockets = _listening(tel.served_pid)
        assert len(sockets) >= 2  # web viewer (HTTP) and gRPC proxy
        assert all(ip in ("127.0.0.1", "::1") for ip, _ in sockets), sockets
        with urllib.request.urlopen(tel.viewer_url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(4096).lower()
        _drive(session, tel, 0.5)  # streaming to it works and raises nothing
        assert tel.stats.sends > 0 and not tel.errors
        pid = tel.served_pid
    finally:
        tel.close()
    assert tel.live_mode == "off" and tel.viewer_url is None
    with pytest.raises(OSError):
        os.kill(pid, 0)  # the viewer process is gone


def test_connect_streams_to_a_running_viewer_and_switches_live_modes(
    fast_params: FastParams,
) -> None:
    session = Session(fast_params())
    try:
        server = Telemetry(session, TelemetryParams(live="serve"), track_points=TRACK)
    except TelemetryError as error:  # pragma: no cover
        pytest.skip(str(error))
    try:
        assert server.grpc_url is not None
        client = Telemetry(session, TelemetryParams(live="connect", connect_url=server.grpc_url))
        assert client.live_mode == "connect" and client.viewer_url is None
        _drive(session, client, 0.5)
        assert client.stats.chunks > 0 and not client.errors
        assert client.set_live("off") is None and client.live_mode == "off"
        client.close()
    finally:
        server.close()


def test_unwritable_paths_give_clear_errors_and_the_session_runs(
    tmp_path: Path, fast_params: FastParams
) -> None:
    session = Session(fast_params())
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    tel = Telemetry(session, TelemetryParams(recordings_dir=str(blocker / "rec")))
    with pytest.raises(TelemetryError, match="cannot create the recordings directory"):
        tel.start_recording()
    with pytest.raises(TelemetryError, match=r"must end in \.rrd"):
        tel.start_recording(path=tmp_path / "x.txt")
    with pytest.raises(TelemetryError, match="cannot create the recordings directory"):
        tel.start_recording(path=blocker / "x.rrd")
    (tmp_path / "a_dir.rrd").mkdir()
    with pytest.raises(TelemetryError, match="cannot write the recording"):
        tel.start_recording(path=tmp_path / "a_dir.rrd")
    full = Telemetry(session, TelemetryParams(min_free_mb=1e15))
    with pytest.raises(TelemetryError, match="disk almost full"):
        full.start_recording(directory=tmp_path)
    assert not tel.recording and not full.recording
    _drive(session, tel, 0.1)  # the simulation goes on

    # The disk fills up while recording: the file is closed (and loads), the run goes on.
    errors: list[str] = []
    tel = Telemetry(session, TelemetryParams(file_period_s=0.1), on_error=errors.append)
    path = tel.start_recording(path=tmp_path / "full.rrd")
    _drive(session, tel, 0.3)
    tel._next_space_check = 0.0  # check now
    tel.params = dataclasses.replace(tel.params, min_free_mb=1e15)
    _drive(session, tel, 0.3)
    assert not tel.recording
    assert errors and "disk almost full" in errors[0] and str(path) in errors[0]
    assert tel.errors == errors
    data = _read(path)
    steps, _ = _scalars(data, bp.ALPHA)
    assert len(steps) >= 30  # everything up to the failure was written
    assert any("disk almost full" in e for e in _events(data))
    tel.close()


def test_recording_names_are_generated_never_user_paths() -> None:
    import datetime

    when = datetime.datetime(2026, 3, 4, 5, 6, 7, tzinfo=datetime.UTC)
    assert recording_name("partial", "aci", when) == "20260304T050607Z_partial_aci.rrd"
    weird = recording_name("../../etc/passwd", "a c/i\\x", when)
    assert "/" not in weird and "\\" not in weird and ".." not in weird
    assert weird.endswith(".rrd") and weird.startswith("20260304T050607Z_")


def test_params_are_validated(fast_params: FastParams) -> None:
    with pytest.raises(ValueError, match="valid: off, spawn, serve, connect"):
        TelemetryParams(live="web")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"scalar_rate_hz must be in \[100, 2000\] Hz"):
        TelemetryParams(scalar_rate_hz=50.0)
    with pytest.raises(ValueError, match=r"rerun\+http://HOST:PORT/proxy"):
        TelemetryParams(connect_url="http://localhost:9876")
    with pytest.raises(ValueError, match="live_period_s"):
        TelemetryParams(live_period_s=0.0)
    tel = Telemetry(Session(fast_params()), TelemetryParams())
    with pytest.raises(ValueError, match="valid: off, spawn, serve, connect"):
        tel.set_live("browser")
    assert tel.set_live("off") is None


def test_background_thread_with_the_real_time_runner(
    tmp_path: Path, fast_params: FastParams
) -> None:
    from cocarry.app.core.runner import SessionRunner

    session = Session(fast_params())
    tel = Telemetry(session, TelemetryParams(file_period_s=0.1), track_points=TRACK)
    path = tel.start_recording(path=tmp_path / "live.rrd")
    runner = SessionRunner(session, speed=1.0)
    runner.start()
    tel.start()
    try:
        wait_until(lambda: session.latest().step >= 300, 30.0, "the loop to run")
        resets0, events0 = session.latest().resets, tel.stats.events
        session.submit(cmd.Reset())
        # The reset applied, and seen by the telemetry thread (it turns the session's "reset"
        # notice into an event on its next capture).
        wait_until(
            lambda: session.latest().resets > resets0 and tel.stats.events > events0,
            30.0,
            "the reset to be applied and recorded",
        )
    finally:
        runner.stop()
        tel.close()
    data = _read(path)
    steps, _ = _scalars(data, bp.ALPHA)
    assert len(steps) > 20 and np.all(np.diff(steps) > 0)
    assert bp.OBJECT in data
    assert "reset" in _events(data)


def test_measure_overhead_splits_the_cpu_time(fast_params: FastParams) -> None:
    cost = measure_overhead(0.5, Session(fast_params()))
    assert cost.sim_s == pytest.approx(0.5)
    assert cost.control_cpu_s > 0 and cost.telemetry_cpu_s >= 0 and cost.file_bytes > 0
    assert cost.startup_cpu_s > 0 and cost.close_cpu_s > 0  # one-off costs, reported apart
    assert "ms per simulated s" in cost.summary() and "start-up" in cost.summary()


def _chunk_steps(path: Path, entity: str) -> list[np.ndarray]:
    """Steps of each chunk of ``entity`` as written (no compaction), in the order of the file."""
    return [
        np.array(c.to_record_batch().column(bp.STEP_TIMELINE).to_pylist())
        for c in RrdReader(str(path)).stream().to_chunks()
        if c.entity_path == entity and not c.is_static
    ]


def test_live_tiers_and_shared_rows_and_poses(tmp_path: Path, fast_params: FastParams) -> None:
    """The live output sends the always visible plots every ``live_period_s`` and the other
    plots with the 3D every ``live_3d_period_s``; both outputs get every row and frame once,
    with forward kinematics run once per frame. (The live stream writes to a file here, so
    that its chunks can be read back; the cadence is the live output's own.)"""
    session = Session(fast_params())
    params = TelemetryParams(live_period_s=0.2, live_3d_period_s=1.0, file_period_s=2.0)
    tel = Telemetry(session, params, track_points=TRACK)
    live_path = tmp_path / "live.rrd"
    rec = new_stream(params.application_id)
    rec.save(live_path)
    tel._send_static(rec)
    tel._live = tel._live_output(rec)
    tel._live_mode = "connect"
    file_path = tel.start_recording(path=tmp_path / "file.rrd")
    _drive(session, tel, 2.6)
    tel.close()
    live, file = _read(live_path), _read(file_path)
    frame_s = 1.0 / params.pose_rate_hz  # sends happen on the 3D frames' clock
    per_s = params.scalar_rate_hz
    fast = _chunk_steps(live_path, bp.ALPHA)
    slow = _chunk_steps(live_path, bp.X_EE)
    dt = session.control_dt_s
    # Fast tier: a chunk every 0.2 s (the last one at close may be shorter).
    assert len(fast) >= 12
    assert all(len(c) <= (0.2 + frame_s) * per_s + 1 for c in fast)
    # The other plots and the 3D: a chunk every second.
    assert 2 <= len(slow) <= 4 and max(len(c) for c in slow) >= 0.9 * per_s
    obj = _chunk_steps(live_path, bp.OBJECT)
    assert 2 <= len(obj) <= 4 and max(len(c) for c in obj) >= 0.9 * params.pose_rate_hz
    # The file: one chunk per entity every 2 s.
    assert len(_chunk_steps(file_path, bp.ALPHA)) <= 3
    for entity in (bp.ALPHA, bp.F_H, bp.X_EE, bp.QDOT, bp.RTF):
        s_live, v_live = _scalars(live, entity)
        s_file, v_file = _scalars(file, entity)
        assert len(np.unique(s_live)) == len(s_live) > 0  # no row twice
        np.testing.assert_array_equal(s_live, s_file)
        np.testing.assert_array_equal(v_live, v_file)
    steps = np.concatenate(fast)
    assert np.all(np.diff(np.sort(steps)) == round(1.0 / (per_s * dt)))  # no row lost
    key = "Capsules3D:translations"
    assert _column(live[bp.OBJECT], key) == _column(file[bp.OBJECT], key)
    assert tel.stats.poses == tel.stats.frames > 60  # one forward kinematics per frame


def test_paper_path_target_follows_the_experiment_path() -> None:
    from cocarry.app.paper.path import path_waypoints

    p0 = np.array([2.0, 0.1, 1.0])
    corners = path_waypoints(p0)
    ends = np.cumsum([2.0, 2.0 + 1.5, 3.5 + 1.5, 3.5 + 1.5, 3.5 + 1.5, 3.5 + 1.5])
    for i, t in enumerate(ends):
        np.testing.assert_allclose(paper_path_target(p0, t - 1e-9), corners[i + 1], atol=1e-6)
    np.testing.assert_allclose(paper_path_target(p0, -1.0), p0)
    np.testing.assert_allclose(paper_path_target(p0, 29.0), p0, atol=1e-12)


def test_signal_handler_chains_to_the_previous_one(tmp_path: Path, fast_params: FastParams) -> None:
    """Ctrl-C: the recording is closed first, then KeyboardInterrupt goes on as usual."""
    session = Session(fast_params())
    tel = Telemetry(session, TelemetryParams())
    path = tel.start_recording(path=tmp_path / "int.rrd")
    previous = signal.getsignal(signal.SIGINT)
    # Python's own Ctrl-C handler is the one to chain to (a runner started in the background
    # inherits SIGINT ignored, and an ignored signal has nothing to chain to).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        install_signal_flush(tel, signals=(signal.SIGINT,))
        _drive(session, tel, 0.2)
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)  # ended early by the handler's KeyboardInterrupt; 1 s is the bound
    finally:
        signal.signal(signal.SIGINT, previous)
    assert not tel.recording
    assert _events(_read(path))[-1] == "recording stopped"


def _rrd_print(path: Path) -> str:
    """What rerun's own ``rerun rrd print`` says of an .rrd."""
    rerun = Path(sys.executable).parent / "rerun"
    assert rerun.exists(), f"rerun CLI missing at {rerun}"
    out = subprocess.run(
        [str(rerun), "rrd", "print", str(path)],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    return out.stdout


def _blueprint_entities(path: Path) -> list[str]:
    """Entity paths of the blueprint chunks in an .rrd, as rerun's own ``rrd print`` reads it."""
    text = _rrd_print(path)
    assert "make_default: true" in text, "no default-blueprint activation in the file"
    return sorted(
        line.split(" - ")[1].strip()
        for line in text.splitlines()
        if line.startswith("Chunk(") and "Blueprint:" in line
    )


def test_every_rotated_recording_carries_the_whole_blueprint(
    tmp_path: Path, fast_params: FastParams
) -> None:
    """One telemetry, three files in a row (as the soak and the Record toggle rotate them): the
    single blueprint stream is re-logged into each, so every file opens with the same layout."""
    session = Session(fast_params())
    tel = Telemetry(session, TelemetryParams(recordings_dir=str(tmp_path)))
    paths = []
    try:
        for k in range(3):
            paths.append(tel.start_recording())
            _drive(session, tel, 0.1, t0_s=0.1 * k)
            assert tel.stop_recording() == paths[-1]
    finally:
        tel.close()
    entities = [_blueprint_entities(p) for p in paths]
    assert "/viewport" in entities[0] and "/time_panel" in entities[0]
    assert sum(e.startswith("/view/") for e in entities[0]) >= 5, entities[0]
    assert entities[1] == entities[0] and entities[2] == entities[0]


def _recording_ids(path: Path) -> set[str]:
    """The recording ids (not blueprint ids) in an .rrd, as rerun's own ``rrd print`` reads it."""
    return set(re.findall(r'StoreId\(\s*Recording,\s*"[^"]*",\s*"([^"]+)"', _rrd_print(path)))


def test_rotated_recordings_are_parts_of_one_recording(
    tmp_path: Path, fast_params: FastParams
) -> None:
    """Every file of one telemetry comes from its one file stream (a stream per file costs
    native memory for good): one recording id, and each file holds its own steps, in order."""
    session = Session(fast_params())
    tel = Telemetry(session, TelemetryParams(recordings_dir=str(tmp_path)))
    paths = []
    try:
        for k in range(3):
            paths.append(tel.start_recording())
            _drive(session, tel, 0.1, t0_s=0.1 * k)
            tel.stop_recording()
    finally:
        tel.close()
    ids = [_recording_ids(p) for p in paths]
    assert len(ids[0]) == 1 and ids[1] == ids[0] and ids[2] == ids[0], ids
    steps = [_scalars(_read(p), "/aci/alpha")[0] for p in paths]
    assert all(len(s) >= 5 for s in steps), [len(s) for s in steps]
    assert steps[0][-1] < steps[1][0] and steps[1][-1] < steps[2][0]
