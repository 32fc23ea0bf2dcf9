"""The ``cocarry`` command line: subcommands, flags from dataclasses, clear errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from cocarry.app.cli import Demo


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cocarry.app.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_help_lists_the_subcommands() -> None:
    out = _cli("--help")
    assert out.returncode == 0
    for sub in ("demo", "trial", "study", "bench"):
        assert sub in out.stdout


def test_demo_flags_come_from_the_session_dataclasses() -> None:
    out = _cli("demo", "--help")
    assert out.returncode == 0
    for flag in ("--host", "--port", "--object", "--controller", "mass-kg", "window-s"):
        assert flag in out.stdout


@pytest.mark.parametrize(
    ("flag", "value", "valid"),
    [("--object", "banana", "rigid, partial, rope"), ("--controller", "pid", "aci, admittance")],
)
def test_unknown_names_list_the_valid_ones(flag: str, value: str, valid: str) -> None:
    out = _cli("demo", flag, value)
    assert out.returncode != 0
    assert valid in " ".join((out.stdout + out.stderr).split())


def test_demo_defaults_bind_loopback() -> None:
    assert Demo().host == "127.0.0.1"
