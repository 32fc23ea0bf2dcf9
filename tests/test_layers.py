"""The architecture holds: layers import only downward, no import cycles, every package installs.

The layer order is written once, in :data:`LAYERS` (bottom first); CONTRIBUTING.md explains it.
Every import of every module counts, also those inside functions and under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FOLDERS = {
    "app": "cocarry.app",
    "controllers": "cocarry.controllers",
    "scenes": "cocarry.scenes",
    "static": "cocarry.static",
}

LAYERS: tuple[tuple[str, ...], ...] = (
    ("cocarry.controllers", "cocarry.scenes", "cocarry.static"),
    ("cocarry.app.core",),
    ("cocarry.app.paper",),
    ("cocarry.app.telemetry",),
    ("cocarry.app.experiment",),
    ("cocarry.app.web",),
    ("cocarry.app.study",),
    ("cocarry.app.tools",),
    ("cocarry.app.cli",),
)
"""Bottom first. A module may import its own layer's and lower layers' modules, nothing above.
Packages in one tuple are siblings and may not import each other."""

FORBIDDEN: dict[str, tuple[str, ...]] = {
    "cocarry.controllers": ("viser", "rerun", "mjviser", "cocarry.scenes", "cocarry.app"),
    "cocarry.scenes": ("viser", "rerun", "mjviser", "cocarry.controllers", "cocarry.app"),
    "cocarry.app.core": ("viser", "rerun", "mjviser", "matplotlib"),
    "cocarry.app.paper": ("viser", "rerun", "mjviser", "matplotlib"),
    "cocarry.app.telemetry": ("viser", "mjviser"),
    "cocarry.app.experiment": ("viser", "mjviser"),
}
"""Third-party (or sibling) packages a layer must never import: the pure bottom stays pure,
the headless core stays headless, telemetry and the experiment never need the browser."""


def module_files() -> dict[str, Path]:
    """Every module of the installed package, by its ``cocarry.*`` name."""
    out = {}
    for folder, package in FOLDERS.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            parts = list(path.relative_to(REPO / folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([package, *parts])] = path
    return out


def _is_package(name: str, files: dict[str, Path]) -> bool:
    return files[name].name == "__init__.py"


def imports_of(name: str, files: dict[str, Path]) -> set[str]:
    """Absolute names of everything module ``name`` imports, anywhere in its body."""
    tree = ast.parse(files[name].read_text(encoding="utf-8"))
    package = name if _is_package(name, files) else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join([*base, node.module] if node.module else base)
            else:
                stem = node.module or ""
            out.add(stem)
            for alias in node.names:  # `from pkg import module` imports the module
                if f"{stem}.{alias.name}" in files:
                    out.add(f"{stem}.{alias.name}")
    return out


def layer_of(name: str) -> int | None:
    for rank, layer in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in layer):
            return rank
    return None


def sibling_of(name: str) -> str | None:
    for layer in LAYERS:
        for p in layer:
            if name == p or name.startswith(p + "."):
                return p
    return None


def internal_graph() -> dict[str, set[str]]:
    files = module_files()
    graph = {}
    for name in files:
        graph[name] = {
            target for target in imports_of(name, files) if target in files and target != name
        }
    return graph


def test_every_module_belongs_to_a_layer() -> None:
    orphans = [
        n for n in module_files() if layer_of(n) is None and n not in ("cocarry.app", "cocarry")
    ]
    assert not orphans, f"modules outside every layer (add them to LAYERS): {orphans}"


def test_imports_only_go_down() -> None:
    files = module_files()
    upward = []
    for name in files:
        mine = layer_of(name)
        if mine is None:
            continue
        for target in imports_of(name, files):
            theirs = layer_of(target)
            if theirs is None:
                continue
            if theirs > mine or (theirs == mine and sibling_of(target) != sibling_of(name)):
                upward.append(f"{name} imports {target} ({LAYERS[theirs][0]} is above)")
    assert not upward, "imports that go up:\n" + "\n".join(upward)


def test_no_forbidden_packages() -> None:
    files = module_files()
    bad = []
    for name in files:
        for owner, banned in FORBIDDEN.items():
            if name == owner or name.startswith(owner + "."):
                for target in imports_of(name, files):
                    if any(target == b or target.startswith(b + ".") for b in banned):
                        bad.append(f"{name} imports {target}")
    assert not bad, "imports a layer must not make:\n" + "\n".join(bad)


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a list of names (first == last), or None."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*stack[stack.index(nxt) :], nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_no_import_cycle() -> None:
    graph = internal_graph()
    # A package's __init__ is imported by its own modules implicitly; only real edges count.
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_cycle_finder_finds_cycles() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_every_package_is_installed() -> None:
    """pyproject lists every package folder (a wheel would miss an unlisted one)."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    listed = set(config["tool"]["setuptools"]["packages"])
    files = module_files()
    packages = {n for n in files if _is_package(n, files)}
    assert packages == listed, (
        f"missing in pyproject: {sorted(packages - listed)}; "
        f"listed but absent: {sorted(listed - packages)}"
    )
    mapping = config["tool"]["setuptools"]["package-dir"]
    assert mapping == {pkg: folder for folder, pkg in FOLDERS.items()}


@pytest.mark.parametrize("name", ["app", "controllers", "scenes", "static"])
def test_no_generic_top_level_name_is_installed(name: str, tmp_path: Path) -> None:
    """Outside the checkout only ``cocarry`` is importable, not ``app`` or ``scenes``."""
    import subprocess
    import sys

    code = f"import importlib.util, sys; sys.exit(importlib.util.find_spec({name!r}) is not None)"
    assert subprocess.run([sys.executable, "-c", code], cwd=tmp_path).returncode == 0
    code = f"import cocarry.{name}"
    assert subprocess.run([sys.executable, "-c", code], cwd=tmp_path).returncode == 0


def test_no_app_module_is_too_long_to_hold_in_mind() -> None:
    """A module that needs a second job gets a sibling (CONTRIBUTING.md): at most 700 lines."""
    long = {
        name: n
        for name, path in module_files().items()
        if name.startswith("cocarry.app") and (n := len(path.read_text().splitlines())) > 700
    }
    assert not long, f"modules over 700 lines (split them by job): {long}"
