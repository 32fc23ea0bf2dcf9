"""Close a :class:`~cocarry.app.telemetry.stream.Telemetry` properly on Ctrl-C, SIGTERM and exit.

Files are flushed and get their footer; the previous handler still runs afterwards. The app
calls :func:`install_signal_flush`; importing this module installs nothing.
"""

from __future__ import annotations

import atexit
import logging
import os
import signal
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .stream import Telemetry

__all__ = ["install_signal_flush"]

_LOG = logging.getLogger(__name__)


def install_signal_flush(
    telemetry: Telemetry, signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
) -> None:
    """Close ``telemetry`` (files flushed, footers written) on Ctrl-C/SIGTERM and at exit.

    Call from the main thread of the app (signal handlers can only be set there). The handler
    closes the outputs without touching the session (the interrupted main thread may be in
    the middle of a step, holding its locks: rows of the last ``1 / pose_rate_hz`` are not
    sent), then runs the previous handler: Ctrl-C still raises ``KeyboardInterrupt``; a
    default SIGTERM still terminates the process with that signal. At a normal exit the
    telemetry is closed with a last read of the session.
    """
    ref = weakref.ref(telemetry)

    def _close(read_session: bool) -> None:
        tel = ref()
        if tel is not None:
            try:
                tel.close(read_session=read_session)
            except Exception:
                _LOG.exception("telemetry: close failed")

    atexit.register(_close, True)
    for signum in signals:
        previous = signal.getsignal(signum)

        def handler(num: int, frame: Any, previous: Any = previous) -> None:
            _close(False)
            if callable(previous):
                previous(num, frame)
            elif previous == signal.SIG_IGN:
                return
            else:  # default action: die of the same signal, as the caller expects
                signal.signal(num, signal.SIG_DFL)
                os.kill(os.getpid(), num)

        signal.signal(signum, handler)
