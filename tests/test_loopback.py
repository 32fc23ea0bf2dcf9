"""Network exposure: the demo binds loopback by default, and binding all interfaces warns."""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

import pytest
from conftest import FastParams

from cocarry.app.core.net import free_port
from cocarry.app.tools.soak.process import listening_sockets
from cocarry.app.web.demo import RunningDemo, start_demo


def test_demo_binds_loopback_by_default(
    make_demo: Callable[..., RunningDemo], fast_params: FastParams
) -> None:
    """The listening sockets of a started demo (from /proc/net/tcp): 127.0.0.1 only."""
    before = set(listening_sockets())
    demo = make_demo(params=fast_params())  # no host: the default
    new = set(listening_sockets()) - before
    assert (("127.0.0.1", demo.port)) in new, new
    assert all(ip in ("127.0.0.1", "::1") for ip, _ in new), new
    assert demo.url.startswith("http://127.0.0.1:")


def test_binding_all_interfaces_prints_a_warning(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--host 0.0.0.0`` warns that anyone on the network can drive the simulation. (Checked
    without opening the port: the session build is stubbed to stop right after the warning.)"""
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
    out = io.StringIO()
    with pytest.raises(_StopError):
        start_demo(host="127.0.0.1", port=free_port(), out=out)
    assert out.getvalue() == ""
    # The CLI flag: ``cocarry demo --host 0.0.0.0`` (stopped at the same place).
    with pytest.raises(_StopError):
        cocarry.app.cli.main(["demo", "--host", "0.0.0.0", "--port", str(free_port())])
    err = " ".join(capsys.readouterr().err.split())
    assert "WARNING: binding" in err and "0.0.0.0" in err and "drive the simulation" in err
