"""The ``.rrd`` file writer: a child process between rerun's file sink and the disk.

rerun 0.41's file sink learns of a failed write (ENOSPC) only at close, and once its writer
thread died of one, its ``flush``, ``disconnect`` and the atexit ``shutdown`` wait forever for
it. So rerun never writes to the disk: :class:`FileWriter` hands rerun's ``save`` the write end
of a pipe (:attr:`FileWriter.sink_path`), and a small child process (this file, run as a
script, standard library only) copies the bytes to the file. rerun's writer therefore never
fails: the child reads until rerun closes the pipe, also after a fault.

The child reports a failed write (disk full) or a vanished file (deleted, its directory
removed: polled every :data:`POLL_S`) at once, one line on its stdout, and then discards what
follows. It cuts the file back to the last complete rrd message, so what was written before
the fault stays readable (without the footer). :meth:`FileWriter.poll` reads those reports
without blocking. The child ignores Ctrl-C and runs in its own session: the terminal's signals
reach only the parent, which closes the pipe; it ends at end of input or when killed.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

__all__ = ["POLL_S", "FileWriter", "WriterFault"]

POLL_S = 0.25
"""Time between two checks that the file still exists [s, wall]."""

_HEADER = b"RRF2"
_HEADER_BYTES = 12
"""Stream header: magic, version, options."""
_MESSAGE_HEADER = struct.Struct("<QQ")
"""Per message: kind (0: end of stream, the footer follows) and payload length [bytes]."""


class WriterFault:
    """A failure of the file writer: when (``CLOCK_MONOTONIC`` [s]), what, and whether the
    file is still there (False: it was deleted or replaced)."""

    def __init__(self, at_s: float, message: str, file_kept: bool = True) -> None:
        self.at_s = at_s
        self.message = message
        self.file_kept = file_kept


class _Boundaries:
    """Where the complete rrd messages of a byte stream end (:attr:`committed`)."""

    def __init__(self) -> None:
        self.committed = 0
        """Stream offset up to which every message is complete [bytes]."""
        self._offset = 0
        self._head = bytearray()
        self._want = _HEADER_BYTES
        self._skip = 0
        self._done = False

    def feed(self, data: bytes) -> None:
        """Account for ``data``, the next bytes of the stream."""
        pos, n = 0, len(data)
        while pos < n and not self._done:
            if self._skip:  # a message's payload
                k = min(self._skip, n - pos)
                self._skip -= k
                pos += k
                if not self._skip:
                    self.committed = self._offset + pos
                continue
            k = min(self._want - len(self._head), n - pos)
            self._head += data[pos : pos + k]
            pos += k
            if len(self._head) < self._want:
                continue
            self._parse(self._offset + pos)
        self._offset += n

    def _parse(self, at: int) -> None:
        """A complete stream or message header ends at stream offset ``at``."""
        head, self._head = bytes(self._head), bytearray()
        if self._want == _HEADER_BYTES and not self.committed:
            self._done = not head.startswith(_HEADER)  # not rrd: no boundary to keep
            self.committed, self._want = at, _MESSAGE_HEADER.size
            return
        kind, length = _MESSAGE_HEADER.unpack(head)
        if kind == 0:  # end of stream: the footer follows, complete at the end of input
            self._done = True
        elif length:
            self._skip = length
        else:
            self.committed = at


def _check_gone(path: str, ident: tuple[int, int]) -> str | None:
    """Why ``path`` is no longer the file being written (None: it still is)."""
    try:
        st = os.stat(path)
    except OSError as error:
        return f"the file or its directory was removed ({error.strerror or error})"
    if (st.st_dev, st.st_ino) != ident:
        return "the file was replaced by another one"
    return None


def _report(kind: str, message: str) -> None:
    line = f"{kind}\t{time.monotonic():.6f}\t{' '.join(message.split())}\n"
    with contextlib.suppress(OSError):
        os.write(1, line.encode())


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _child(path: str) -> int:
    """Copy stdin to ``path`` until end of input; report a fault once, then discard."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    failed = False
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644)
        st = os.fstat(fd)
        ident = (st.st_dev, st.st_ino)
    except OSError as error:
        _report("error", f"cannot open the recording {path}: {error.strerror or error}")
        fd, ident, failed = -1, (0, 0), True
    marks = _Boundaries()
    next_check = time.monotonic() + POLL_S
    while True:
        ready, _, _ = select.select([0], [], [], POLL_S)
        if ready:
            data = os.read(0, 1 << 16)
            if not data:
                break
            if not failed:
                try:
                    _write_all(fd, data)
                    marks.feed(data)
                except OSError as error:
                    failed = True
                    with contextlib.suppress(OSError):
                        os.ftruncate(fd, marks.committed)  # only complete messages stay
                    _report("error", f"write failed: {error.strerror or error}")
        if not failed and time.monotonic() >= next_check:
            next_check = time.monotonic() + POLL_S
            gone = _check_gone(path, ident)
            if gone is not None:
                failed = True
                _report("gone", gone)
    if fd >= 0:
        try:
            os.close(fd)
        except OSError as error:
            if not failed:
                _report("error", f"closing the file failed: {error.strerror or error}")
    _report("done", "")
    return 0


class FileWriter:
    """The child process writing one ``.rrd`` file, and the pipe rerun's sink writes into.

    Args:
        path: The file to write (created or truncated by the child).

    Raises:
        OSError: The child could not be started.

    Use: ``bindings.save(path=writer.sink_path, ...)``, then :meth:`attached`; :meth:`poll`
    while recording; after rerun's stream was disconnected (which closes the pipe),
    :meth:`close`.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fault: WriterFault | None = None
        """The first fault the child reported (None: none so far)."""
        read_fd, self._write_fd = os.pipe()
        self._read_fd: int | None = read_fd
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-S", __file__, str(path)],
                stdin=read_fd,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        except BaseException:
            os.close(read_fd)
            os.close(self._write_fd)
            raise
        assert self._proc.stdout is not None
        self._reports = self._proc.stdout
        os.set_blocking(self._reports.fileno(), False)
        self._partial = b""
        self._done = False
        self._drain: threading.Thread | None = None

    @property
    def sink_path(self) -> str:
        """A path that opens the pipe's write end (for rerun's file sink)."""
        return f"/dev/fd/{self._write_fd}"

    @property
    def pid(self) -> int:
        """Process id of the child."""
        return self._proc.pid

    def cpu_s(self) -> float:
        """CPU time the child used so far [s] (Linux ``/proc``; 0 where unavailable)."""
        try:
            fields = Path(f"/proc/{self._proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return 0.0
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def attached(self) -> None:
        """rerun opened :attr:`sink_path` (its own descriptor): close ours, so the child sees
        the end of input when rerun closes the file."""
        if self._write_fd >= 0:
            os.close(self._write_fd)
            self._write_fd = -1

    def poll(self) -> WriterFault | None:
        """The child's new fault, once (None: nothing new); never blocks.

        A child that died (killed) is a fault too; its pipe is drained here from then on, so
        rerun's writer never sees a broken pipe.
        """
        before = self.fault
        self._read_reports()
        if self.fault is None and not self._done and self._proc.poll() is not None:
            self._read_reports()
            if not self._done:
                self.fault = WriterFault(
                    time.monotonic(), f"the file writer process ended ({self._proc.returncode})"
                )
                self._start_drain()
        return self.fault if self.fault is not before else None

    def close(self, timeout_s: float = 2.0) -> WriterFault | None:
        """Wait for the child to finish (rerun closed the pipe), at most ``timeout_s`` [s],
        then kill it; returns a fault not yet returned by :meth:`poll`."""
        self.attached()
        before = self.fault
        try:
            self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(1.0)
            if self.fault is None:
                self.fault = WriterFault(
                    time.monotonic(), f"the file writer did not finish in {timeout_s:g} s; killed"
                )
        self._read_reports()
        self._reports.close()
        if self._read_fd is not None and self._drain is None:
            os.close(self._read_fd)
            self._read_fd = None
        return self.fault if self.fault is not before else None

    def _read_reports(self) -> None:
        while True:
            try:
                chunk = os.read(self._reports.fileno(), 4096)
            except (BlockingIOError, ValueError, OSError):
                return
            if not chunk:
                return
            *lines, self._partial = (self._partial + chunk).split(b"\n")
            for line in lines:
                kind, _, rest = line.decode(errors="replace").partition("\t")
                at, _, message = rest.partition("\t")
                if kind == "done":
                    self._done = True
                elif kind in ("error", "gone") and self.fault is None:
                    self.fault = WriterFault(float(at), message, kind == "error")

    def _start_drain(self) -> None:
        """Read the pipe to nowhere (the child is gone) until rerun closes it."""
        fd, self._read_fd = self._read_fd, None
        if fd is None:
            return

        def drain() -> None:
            with contextlib.suppress(OSError):
                while os.read(fd, 1 << 16):
                    pass
            with contextlib.suppress(OSError):
                os.close(fd)

        self._drain = threading.Thread(target=drain, name="cocarry-rrd-drain", daemon=True)
        self._drain.start()


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1]))
