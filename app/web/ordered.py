"""GUI callbacks that reach the session in the order their client sent them.

viser (checked against 1.1.1) runs a callback registered as a plain ``def`` in its 32-thread
pool, so the callbacks of two quick messages from one browser can run in either order. A
callback that :func:`inspect.iscoroutinefunction` accepts it awaits on its event loop instead,
one task per message, in arrival order. :func:`ordered_callback` wraps a plain callback into
such a callable whose work runs right at the call: on the event loop, in message order, for a
browser's message; in the assigning thread for a server-side ``handle.value = ...`` (viser
calls update callbacks synchronously there), as a plain ``def`` would. The work must not
block: a command submit (a queue put) is fine.

Work that may block (files, starting a viewer) must not run on the event loop:
:meth:`CommandLane.hand_off` gives it to a worker thread there; :meth:`CommandLane.run` runs
quick work at once unless earlier work is still pending, then behind it. With one lane per
server (:meth:`CommandLane.of`) every panel's commands keep the order the clients sent them
in.
"""

from __future__ import annotations

import asyncio
import collections
import inspect
import logging
import threading
import weakref
from collections.abc import Callable, Generator
from typing import Any

__all__ = ["CommandLane", "ordered_callback"]

_LOG = logging.getLogger(__name__)


async def _coroutine_stub(event: Any) -> None:
    """The code object that makes :class:`_OrderedCallback` a coroutine function to viser."""


class _Done:
    """An awaitable that is already complete (awaiting it never suspends the event loop)."""

    def __await__(self) -> Generator[None, None, None]:
        yield from ()


_DONE = _Done()


class _OrderedCallback:
    """``fn(event)`` run at the call, typed as a coroutine function (see the module docstring).

    :func:`inspect.iscoroutinefunction` takes an object with a function's attributes
    (``__code__`` with the coroutine flag, ``__defaults__``, ...) for a function, as it does
    for Cython's; from Python 3.12 :func:`inspect.markcoroutinefunction` marks it as well.
    Calling it returns an awaitable that is already done and that viser's synchronous path
    does not schedule (it is no :class:`~collections.abc.Coroutine`).
    """

    __defaults__ = None
    __kwdefaults__ = None

    def __init__(self, fn: Callable[[Any], None]) -> None:
        self._fn = fn
        self.__name__ = str(getattr(fn, "__name__", "callback"))
        self.__qualname__ = str(getattr(fn, "__qualname__", self.__name__))
        self.__code__ = _coroutine_stub.__code__
        self.__annotations__: dict[str, Any] = {}
        mark = getattr(inspect, "markcoroutinefunction", None)
        if mark is not None:  # Python >= 3.12
            mark(self)

    def __call__(self, event: Any) -> Any:
        try:
            self._fn(event)
        except Exception:  # never raise into viser: its handler task or the assigning thread
            _LOG.exception("GUI callback %s failed", self.__qualname__)
        return _DONE


def ordered_callback(fn: Callable[[Any], None]) -> Callable[[Any], Any]:
    """A viser callback for ``fn(event)``: a browser's messages run it on viser's event loop in
    the order they arrived; a server-side assignment runs it in the assigning thread.

    ``fn`` must not block (hand slow work to a :class:`CommandLane`); an exception it raises
    is logged.
    """
    return _OrderedCallback(fn)


_LANES: weakref.WeakKeyDictionary[Any, CommandLane] = weakref.WeakKeyDictionary()
_LANES_LOCK = threading.Lock()


class CommandLane:
    """Runs GUI work one job after the other, in the order it was given.

    A job given while earlier ones are pending waits behind them, in a worker thread that
    starts when needed and ends when the queue is empty. A job given while nothing is pending
    runs at once in the calling thread, unless that is viser's event loop and the job may
    block (:meth:`hand_off`): then the worker runs it. So a browser's slow command never
    stalls the event loop, and a server-side ``handle.value = ...`` still runs its callback's
    work right there (done when the assignment returns) when nothing else is pending.

    Args:
        name: The worker thread's name.
    """

    def __init__(self, name: str = "cocarry-gui-lane") -> None:
        self.name = name
        self._cond = threading.Condition()
        self._jobs: collections.deque[Callable[[], None]] = collections.deque()
        self._owner: threading.Thread | None = None  # the thread running a job; None: idle

    @classmethod
    def of(cls, server: Any) -> CommandLane:
        """The lane of ``server`` (one per server, created on first use)."""
        with _LANES_LOCK:
            lane = _LANES.get(server)
            if lane is None:
                lane = _LANES[server] = cls()
            return lane

    @property
    def pending(self) -> bool:
        """Whether a job is running or queued."""
        with self._cond:
            return self._owner is not None

    def run(self, job: Callable[[], None]) -> None:
        """Run a quick ``job`` (it must not block) now, or behind the pending ones."""
        self._give(job, here=True)

    def hand_off(self, job: Callable[[], None]) -> None:
        """Run ``job`` (it may block) behind the pending ones; never on an event loop."""
        self._give(job, here=not _on_event_loop())

    def wait_idle(self, timeout_s: float = 5.0) -> bool:
        """Wait until no job is pending [s]; False on timeout, or at once when called from a
        job (it would wait for itself)."""
        with self._cond:
            if self._owner is threading.current_thread():
                return False
            return self._cond.wait_for(lambda: self._owner is None, timeout_s)

    def _give(self, job: Callable[[], None], here: bool) -> None:
        with self._cond:
            if self._owner is not None:
                self._jobs.append(job)
                return
            if not here:
                self._jobs.append(job)
                self._start_worker()
                return
            self._owner = threading.current_thread()
        try:
            _call(job)
        finally:
            with self._cond:
                if self._jobs:  # given while it ran: the worker takes them
                    self._start_worker()
                else:
                    self._owner = None
                    self._cond.notify_all()

    def _start_worker(self) -> None:
        """Start the worker (call with the condition held)."""
        self._owner = threading.Thread(target=self._drain, name=self.name, daemon=True)
        self._owner.start()

    def _drain(self) -> None:
        while True:
            with self._cond:
                if not self._jobs:
                    self._owner = None
                    self._cond.notify_all()
                    return
                job = self._jobs.popleft()
            _call(job)


def _on_event_loop() -> bool:
    """Whether the calling thread is running an asyncio event loop (viser's, for a callback)."""
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True


def _call(job: Callable[[], None]) -> None:
    try:
        job()
    except Exception:  # one failed command must not stop the ones behind it
        _LOG.exception("GUI command failed")
