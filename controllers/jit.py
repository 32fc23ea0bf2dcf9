"""How cocarry compiles a control law's per-step functions with numba (imported only by the
compiled kernels: numba loads LLVM).

A kernel is composed of plain functions that the Python path runs as they are
(:func:`leaf` compiles one of them for use inside a kernel) and is cached on disk
(:func:`cached`). numba's cache checks only the file that defines a function, not the files of
the functions it calls, so :func:`cached` names the compiled function after a digest of its
own and its leaves' source: an edited leaf compiles afresh instead of loading stale code.
"""

from __future__ import annotations

import hashlib
import inspect
import types
from collections.abc import Callable, Sequence
from typing import Any

from numba import njit

__all__ = ["cached", "leaf", "source_digest"]

_OPTIONS: dict[str, Any] = {"nogil": True, "error_model": "numpy"}
"""Every compiled function: releases the GIL; divisions follow IEEE as numpy's do."""


def leaf(fn: Callable[..., Any]) -> Any:
    """``fn`` compiled for use inside a kernel (no cache of its own: it is compiled into the
    kernel that calls it)."""
    return njit(**_OPTIONS)(fn)


def source_digest(functions: Sequence[Callable[..., Any]]) -> str:
    """A digest of the functions' source text."""
    h = hashlib.sha256()
    for fn in functions:
        h.update(inspect.getsource(fn).encode())
    return h.hexdigest()[:12]


def cached(fn: Callable[..., Any], leaves: Sequence[Callable[..., Any]] = ()) -> Any:
    """``fn`` compiled and cached on disk under ``<name>_<digest of fn and leaves>`` (a copy of
    ``fn`` carries the name: ``fn`` itself, maybe the Python path's, is left as it is)."""
    name = f"{fn.__name__.lstrip('_')}_{source_digest([*leaves, fn])}"
    named = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    named.__qualname__ = name
    named.__module__ = fn.__module__
    named.__doc__ = fn.__doc__
    return njit(cache=True, **_OPTIONS)(named)
