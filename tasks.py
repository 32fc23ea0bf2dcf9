#!/usr/bin/env python3
"""Developer entry point: ``python3 tasks.py demo`` and ``python3 tasks.py test``.

Needs only Python 3.11+ and access to the package registry. It creates ``.venv/`` at the
repository root (reused when present), installs the project with its test extras (again only
when ``pyproject.toml`` changed), and then runs

* ``demo [ARGS...]``: ``cocarry demo ARGS...`` (the browser demo; prints its URL);
* ``test [PYTEST ARGS...]``: ruff (lint + format check), pyright and the whole pytest suite;
* ``run ARGS...``: any ``cocarry`` subcommand.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
PY = BIN / ("python.exe" if os.name == "nt" else "python")
STAMP = VENV / ".cocarry-install-stamp"


def _digest() -> str:
    return hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()


def _run(cmd: list[str | Path], **kwargs) -> int:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    return subprocess.call([str(c) for c in cmd], cwd=ROOT, **kwargs)


def ensure_venv() -> None:
    """Create ``.venv`` and install the project into it unless it is up to date."""
    if sys.version_info < (3, 11):  # noqa: UP036 (tasks.py runs on any python3)
        version = sys.version.split()[0]
        sys.exit(f"cocarry needs Python >= 3.11 (as mujoco 4 and rerun-sdk 0.41 do), not {version}")
    if not PY.exists():
        print(f"creating {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    digest = _digest()
    if STAMP.exists() and STAMP.read_text().strip() == digest:
        return
    pip = [PY, "-m", "pip", "install", "--disable-pip-version-check", "-q"]
    if _run([*pip, "--upgrade", "pip"]) != 0:
        sys.exit("pip upgrade failed")
    if _run([*pip, "-e", f"{ROOT}[test]"]) != 0:
        sys.exit("installing cocarry into .venv failed (see pip's message above)")
    STAMP.write_text(digest)


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in {"demo", "test", "run"}:
        print(__doc__)
        return 2
    ensure_venv()
    cmd, rest = argv[0], argv[1:]
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    if cmd == "demo":
        return _run([BIN / "cocarry", "demo", *rest], env=env)
    if cmd == "run":
        return _run([BIN / "cocarry", *rest], env=env)
    # test
    for step in (
        [BIN / "ruff", "check", "."],
        [BIN / "ruff", "format", "--check", "."],
        [BIN / "pyright"],
    ):
        if _run(step, env=env) != 0:
            print(f"FAILED: {' '.join(str(s) for s in step)}", flush=True)
            return 1
    return _run([PY, "-m", "pytest", *rest], env=env)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
