"""Network exposure: the demo binds loopback by default and needs no token there; bound to all
interfaces it warns, requires a random token printed once in its URL, and the served rerun
viewer stays on loopback. Servers bind 0.0.0.0 on free ports; connections go to 127.0.0.1."""

from __future__ import annotations

import io
import os
import queue
import signal
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import FastParams
from websockets.exceptions import InvalidStatus

from cocarry.app.core.net import free_port
from cocarry.app.tools.soak.process import listening_sockets
from cocarry.app.tools.wsclient import ViserClient, connect, wait_until
from cocarry.app.web.demo import RunningDemo, start_demo

LOOPBACK = ("127.0.0.1", "::1")


def _status(url: str) -> int:
    """HTTP status of a GET (on 127.0.0.1)."""
    try:
        with urllib.request.urlopen(url, timeout=20) as response:
            return int(response.status)
    except urllib.error.HTTPError as error:
        return int(error.code)


def test_demo_binds_loopback_by_default(
    make_demo: Callable[..., RunningDemo],
    fast_params: FastParams,
    ws_connect: Callable[..., ViserClient],
) -> None:
    """The listening sockets of a started demo (from /proc/net/tcp): 127.0.0.1 only; no token:
    the page and a raw client without one get in."""
    before = set(listening_sockets())
    demo = make_demo(params=fast_params())  # no host: the default
    new = set(listening_sockets()) - before
    assert (("127.0.0.1", demo.port)) in new, new
    assert all(ip in LOOPBACK for ip, _ in new), new
    assert demo.token is None and demo.url == f"http://127.0.0.1:{demo.port}"
    assert _status(demo.url) == 200
    ws_connect(demo.server)
    assert len(demo.server.get_clients()) == 1


def test_a_token_given_on_loopback_is_required_there_too(
    make_demo: Callable[..., RunningDemo], fast_params: FastParams
) -> None:
    token = "given-on-loopback-42"
    demo = make_demo(host="127.0.0.1", params=fast_params(), token=token)
    assert demo.token == token and demo.url.endswith(f"/?token={token}")
    assert _status(f"http://127.0.0.1:{demo.port}/") == 403
    assert _status(demo.url) == 200
    with pytest.raises(InvalidStatus):
        ViserClient(demo.port)
    assert demo.server.get_clients() == {}
    connect(demo.server, token=token).close()


def test_binding_all_interfaces_prints_a_warning(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--host 0.0.0.0`` warns that anyone on the network with the URL can drive the
    simulation and that the token is required. (Checked without opening the port: the session
    build is stubbed to stop right after the warning.)"""
    import cocarry.app.cli
    import cocarry.app.web.demo

    class _StopError(Exception):
        pass

    def no_session(*_a: Any, **_k: Any) -> Any:
        raise _StopError

    monkeypatch.setattr(cocarry.app.web.demo, "Session", no_session)
    out = io.StringIO()
    with pytest.raises(_StopError):
        start_demo(host="0.0.0.0", port=free_port(), out=out)
    text = " ".join(out.getvalue().split())
    assert "WARNING: binding '0.0.0.0'" in text and "drive the simulation" in text
    assert "require the access token" in text
    out = io.StringIO()
    with pytest.raises(_StopError):
        start_demo(host="127.0.0.1", port=free_port(), out=out)
    assert out.getvalue() == ""
    # The CLI flag: ``cocarry demo --host 0.0.0.0`` (stopped at the same place).
    with pytest.raises(_StopError):
        cocarry.app.cli.main(["demo", "--host", "0.0.0.0", "--port", str(free_port())])
    err = " ".join(capsys.readouterr().err.split())
    assert "WARNING: binding" in err and "0.0.0.0" in err and "drive the simulation" in err


@pytest.mark.parametrize("token", ["short", "has space 123", "semi;colon;token"])
def test_a_bad_token_is_one_line_and_exit_2(token: str, capsys: pytest.CaptureFixture[str]) -> None:
    import cocarry.app.cli

    assert cocarry.app.cli.main(["demo", "--token", token, "--port", str(free_port())]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert lines == [f"cocarry demo: --token: token must be 8 to 256 characters from "
                     f"A-Z a-z 0-9 . _ ~ -, got {len(token)} characters"], captured  # fmt: skip
    assert "Traceback" not in captured.err + captured.out


def test_the_served_rerun_viewer_stays_on_loopback_when_the_demo_does_not(
    make_demo: Callable[..., RunningDemo], fast_params: FastParams
) -> None:
    from cocarry.app.telemetry.params import TelemetryError, TelemetryParams
    from cocarry.app.web.rerun_panel import attach_telemetry

    demo = make_demo(host="0.0.0.0", port=free_port(), params=fast_params())
    assert ("0.0.0.0", demo.port) in listening_sockets()
    try:
        panel = attach_telemetry(demo, TelemetryParams(live="serve"))
    except TelemetryError as error:  # pragma: no cover - a machine without the viewer binary
        pytest.skip(str(error))
    try:
        tel = panel.telemetry
        assert tel.viewer_url is not None and tel.viewer_url.startswith("http://127.0.0.1:")
        assert tel.served_pid is not None
        sockets = listening_sockets(tel.served_pid)
        assert len(sockets) >= 2 and all(ip in LOOPBACK for ip, _ in sockets), sockets
    finally:
        panel.telemetry.close()


def test_the_cli_prints_the_url_with_its_token_once(tmp_path: Path) -> None:
    """``cocarry demo --host 0.0.0.0``: one warning, the URL with a fresh token printed once;
    that URL opens the page, the bare one gets 403; Ctrl-C ends it with status 0."""
    port = free_port("0.0.0.0")
    cli = Path(sys.executable).parent / "cocarry"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    args = ["--host", "0.0.0.0", "--port", str(port), "--rerun", "off", "--session.settle-s", "0.2"]
    proc = subprocess.Popen(
        [str(cli), "demo", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    lines: queue.Queue[str] = queue.Queue()
    seen: list[str] = []
    stdout = proc.stdout
    assert stdout is not None
    reader = threading.Thread(target=lambda: [lines.put(x) for x in stdout], daemon=True)
    reader.start()

    def opened() -> bool:
        while not lines.empty():
            seen.append(lines.get())
        return any("open http" in line for line in seen) or proc.poll() is not None

    try:
        wait_until(opened, 120.0, "the demo to print its URL")
        url_line = next(line for line in seen if "open http" in line)
        url = url_line.split("open ", 1)[1].split()[0]
        token = url.split("?token=", 1)[1]
        port = int(url.split(":")[2].split("/")[0])  # viser moves on if the port was taken
        assert url == f"http://127.0.0.1:{port}/?token={token}" and len(token) >= 32
        assert sum(token in line for line in seen) == 1, seen
        assert sum("WARNING" in line for line in seen) == 1, seen
        assert _status(url) == 200
        assert _status(f"http://127.0.0.1:{port}/") == 403
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=10)
    output = "".join(seen) + "".join(list(lines.queue))
    assert "Traceback" not in output, output


def test_the_study_demo_passes_the_host_and_token_on(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """``cocarry demo --study DIR --host 0.0.0.0 --token T``: the study demo starts the demo
    with both (and so requires the token; stopped right there)."""
    import cocarry.app.cli
    import cocarry.app.study.panel

    class _StopError(Exception):
        pass

    started: list[dict[str, Any]] = []

    def fake_start(**kwargs: Any) -> Any:
        started.append(kwargs)
        raise _StopError

    monkeypatch.setattr(cocarry.app.study.panel, "start_demo", fake_start)
    token = "study-token-0123"
    with pytest.raises(_StopError):
        cocarry.app.cli.main(
            ["demo", "--study", str(tmp_path), "--host", "0.0.0.0", "--token", token]
        )
    with pytest.raises(_StopError):
        cocarry.app.study.panel.run_study_demo(tmp_path, host="0.0.0.0")
    assert [(s["host"], s["token"]) for s in started] == [("0.0.0.0", token), ("0.0.0.0", None)]
