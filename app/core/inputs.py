"""Checks of command-line values: ports, host names, output folders and files, input folders.

The ``check_*`` functions look without touching anything (a dataclass's ``__post_init__``
calls them) and raise ValueError naming the flag and the value. What only trying can tell
(``/proc`` refuses a new folder even to root) is found by the ``prepare_*`` functions, which
a command calls before its long work: they create the folder, write a probe file and raise
:class:`InputError`, which ``cocarry``'s ``main`` prints as one line.
"""

from __future__ import annotations

import os
import socket
import tempfile
from pathlib import Path

__all__ = [
    "InputError",
    "check_bindable",
    "check_input_dir",
    "check_output_dir",
    "check_output_file",
    "check_port",
    "prepare_output_dir",
    "prepare_output_file",
]


class InputError(Exception):
    """A command-line value that turned out unusable when it was used; the message names the
    flag, the value and why."""


def check_port(port: int, flag: str = "--port") -> None:
    """Raise ValueError unless ``port`` is a TCP port number (0 = any free port)."""
    if not 0 <= port <= 65535:
        raise ValueError(f"{flag} must be in [0, 65535] (0: any free port), got {port}")


def check_bindable(host: str, flag: str = "--host") -> None:
    """Raise ValueError unless ``host`` is an address of this machine a server can bind."""
    if not host or host != host.strip():
        raise ValueError(f"{flag} must be a host name or address, got {host!r}")
    try:
        infos = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)
        family, _, _, _, address = infos[0]
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.bind(address)
    except (OSError, UnicodeError) as error:
        raise ValueError(f"{flag} {host!r} cannot be bound on this machine ({error})") from None


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (a path that is not there is relative to
    the working directory)."""
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output_dir(
    path: str | os.PathLike[str], flag: str, shown: str | os.PathLike[str] | None = None
) -> None:
    """Raise ValueError unless the folder ``path`` is, or can be created as, a writable folder
    (judged from what exists; :func:`prepare_output_dir` tries it). ``shown``: the value the
    message names (default ``path``)."""
    p = Path(path)
    what = str(p if shown is None else shown)
    if not str(path):
        raise ValueError(f"{flag} must name a folder, got ''")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise ValueError(f"{flag} {what!r}: {str(base)!r} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"{flag} {what!r}: {str(base)!r} is not writable")


def check_output_file(path: str | os.PathLike[str], flag: str, suffix: str | None = None) -> None:
    """Raise ValueError unless ``path`` can be written as a file: not a folder, ending in
    ``suffix`` (when given), its folder writable or creatable."""
    p = Path(path)
    if suffix is not None and p.suffix != suffix:
        raise ValueError(f"{flag} needs a {suffix} file, got {str(p)!r}")
    if p.is_dir():
        raise ValueError(f"{flag} {str(p)!r} is a folder, not a file")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{flag} {str(p)!r} is not writable")
    check_output_dir(p.parent, flag, shown=p)


def check_input_dir(path: str | os.PathLike[str], flag: str) -> None:
    """Raise ValueError unless ``path`` is an existing, readable folder."""
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{flag} {str(p)!r} does not exist")
    if not p.is_dir():
        raise ValueError(f"{flag} {str(p)!r} is not a folder")
    if not os.access(p, os.R_OK | os.X_OK):
        raise ValueError(f"{flag} {str(p)!r} is not readable")


def prepare_output_dir(
    path: str | os.PathLike[str], flag: str, shown: str | os.PathLike[str] | None = None
) -> Path:
    """Create the folder ``path`` (with its parents) and write and remove a probe file in it.
    ``shown``: the value the message names (default ``path``).

    Returns:
        The folder.

    Raises:
        InputError: The folder cannot be created or written (the OS's reason).
    """
    p = Path(path)
    what = str(p if shown is None else shown)
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=p, prefix=".cocarry-probe-"):
            pass
    except OSError as error:
        raise InputError(f"{flag} {what!r}: cannot write there ({_reason(error)})") from None
    return p


def prepare_output_file(path: str | os.PathLike[str], flag: str) -> Path:
    """Create the folder of the file ``path`` and check the file can be opened for writing
    (an existing file is left as it is; a new one is not left behind).

    Raises:
        InputError: The file cannot be written (the OS's reason).
    """
    p = Path(path)
    prepare_output_dir(p.parent, flag, shown=p)
    existed = p.exists()
    try:
        with p.open("ab"):
            pass
    except OSError as error:
        raise InputError(f"{flag} {str(p)!r}: cannot write it ({_reason(error)})") from None
    if not existed:
        p.unlink(missing_ok=True)
    return p


def _reason(error: OSError) -> str:
    """The OS's reason without the file name (the caller names it)."""
    return error.strerror or str(error)
