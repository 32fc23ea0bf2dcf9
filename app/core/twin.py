"""Twin mode: a second, independent world driven by the same hand target as the first.

:class:`TwinPair` steps a leader :class:`~.session.Session` (the one the gizmo drives) and,
when one is attached, a twin session that differs in one thing (:class:`TwinSpec`: the other
controller by default, or another object or deformability). Each step the twin's hand target
is the leader's *after* the leader's workspace clamp and rate limit
(:meth:`Session.follow_target`), so the two human arms get the same set-point, and its steps
are numbered like the leader's (one step timeline for both); everything else
(physics, arm impedance, wrench pipeline, MoCap model, controller, whole-body QP, safety,
watchdog) is each world's own. A failed step of the twin is recovered in the twin and never
stops the leader; a protective stop or a divergence stays in its world.

The pair is what the real-time runner steps (:class:`~.runner.SessionRunner` takes any
``Steppable``); the UI and telemetry read each session's snapshots and log as usual.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
from typing import TYPE_CHECKING, Literal

from ...controllers.aci import CONTROLLER_NAMES
from ...scenes.objects import PRESET_NAMES
from . import commands as cmd
from .params import SessionParams

if TYPE_CHECKING:  # built in TwinSpec.build only: the spec (a CLI flag) needs no session
    from .session import Session

__all__ = ["TwinKind", "TwinPair", "TwinSpec"]

_LOG = logging.getLogger(__name__)

TwinKind = Literal["controller", "object", "deformability"]


@dataclasses.dataclass(frozen=True)
class TwinSpec:
    """The one thing the twin world differs in.

    Attributes:
        kind: ``controller``, ``object`` or ``deformability``.
        value: The twin's controller name, object preset, or deformability in [0, 1].
    """

    kind: TwinKind
    value: str | float

    def __post_init__(self) -> None:
        if self.kind not in ("controller", "object", "deformability"):
            raise ValueError(
                f"twin kind must be controller, object or deformability, got {self.kind!r}"
            )
        if self.kind == "controller" and self.value not in CONTROLLER_NAMES:
            raise ValueError(f"twin controller must be one of {', '.join(CONTROLLER_NAMES)}")
        if self.kind == "object" and self.value not in PRESET_NAMES:
            raise ValueError(f"twin object must be one of {', '.join(PRESET_NAMES)}")
        if self.kind == "deformability":
            d = self.value
            if not (isinstance(d, (int, float)) and math.isfinite(d) and 0.0 <= d <= 1.0):
                raise ValueError(f"twin deformability must be in [0, 1], got {d!r}")

    @staticmethod
    def parse(text: str | None, leader: SessionParams) -> TwinSpec:
        """``--twin``'s value: empty or None (the other controller), a controller name, an
        object preset, or a number in [0, 1] (a deformability).

        Raises:
            ValueError: Anything else (the message lists the valid choices).
        """
        if text is None or not text.strip():
            other = [c for c in CONTROLLER_NAMES if c != leader.controller]
            return TwinSpec("controller", other[0])
        word = text.strip()
        if word in CONTROLLER_NAMES:
            return TwinSpec("controller", word)
        if word in PRESET_NAMES:
            return TwinSpec("object", word)
        try:
            d = float(word)
        except ValueError:
            d = math.nan
        if math.isfinite(d) and 0.0 <= d <= 1.0:
            return TwinSpec("deformability", d)
        raise ValueError(
            f"--twin takes a controller ({', '.join(CONTROLLER_NAMES)}), an object "
            f"({', '.join(PRESET_NAMES)}) or a deformability in [0, 1], got {text!r}"
        )

    @property
    def label(self) -> str:
        """How the UI names the twin world, e.g. ``admittance`` or ``d = 0.50``."""
        if self.kind == "deformability":
            return f"d = {float(self.value):.2f}"
        return str(self.value)

    def session_params(self, leader: SessionParams) -> SessionParams:
        """The twin session's parameters: the leader's with the one difference (a
        deformability is set by :meth:`build` once the session exists)."""
        if self.kind == "controller":
            return dataclasses.replace(leader, controller=str(self.value))
        if self.kind == "object":
            return dataclasses.replace(leader, object=str(self.value))
        return leader

    def build(self, leader: SessionParams) -> Session:
        """A new twin session (settled and tared; the deformability applied)."""
        from .session import Session

        twin = Session(self.session_params(leader))
        if self.kind == "deformability":
            twin.submit(cmd.SetDeformability(float(self.value)))
        return twin


class TwinPair:
    """A leader session and an optional twin stepped together (the runner's ``Steppable``).

    Args:
        leader: The session the gizmo drives.

    Thread safety: :meth:`attach` and :meth:`detach` may be called from any thread; the
    change happens at the next step boundary. :attr:`twin` is read by the UI and telemetry.
    """

    def __init__(self, leader: Session) -> None:
        self.leader = leader
        self.twin: Session | None = None
        self.spec: TwinSpec | None = None
        self.twin_errors = 0
        """Failed steps of the twin (each one recovered in the twin)."""
        self.last_twin_error = ""
        self._lock = threading.Lock()
        self._pending: tuple[Session | None, TwinSpec | None] | None = None
        self.version = 0
        """Incremented whenever a twin is attached or detached (readers rebuild then)."""

    @property
    def control_dt_s(self) -> float:
        """The control period [s] (both worlds share it)."""
        return self.leader.control_dt_s

    @property
    def paused(self) -> bool:
        """Whether the leader is paused (the twin pauses with it)."""
        return self.leader.paused

    def attach(self, twin: Session, spec: TwinSpec) -> None:
        """Step ``twin`` with the leader from the next step on (replacing any twin)."""
        if twin.control_dt_s != self.leader.control_dt_s:
            raise ValueError("the twin's control period must be the leader's")
        with self._lock:
            self._pending = (twin, spec)

    def detach(self) -> None:
        """Stop stepping the twin from the next step on."""
        with self._lock:
            self._pending = (None, None)

    def sessions(self) -> list[Session]:
        """The leader and, when attached, the twin."""
        twin = self.twin
        return [self.leader] if twin is None else [self.leader, twin]

    def step(self) -> None:
        """One control period of the leader, then of the twin on the leader's hand target."""
        if self._pending is not None:
            with self._lock:
                (self.twin, self.spec), self._pending = self._pending, None
                self.version += 1
        self.leader.step()
        twin = self.twin
        if twin is None or self.leader.paused:
            return
        twin.follow_target(self.leader.world.human_target, self.leader.step_count)
        try:
            twin.step()
        except Exception as error:  # the twin's fault stays in the twin
            self.twin_errors += 1
            self.last_twin_error = f"{type(error).__name__}: {error}"
            _LOG.exception("twin control step failed; resetting the twin")
            try:
                twin.recover(error)
            except Exception:
                _LOG.exception("twin recovery failed; the twin is detached")
                self.twin, self.spec = None, None
                self.version += 1

    def set_loop_stats(self, rtf: float, control_rate_hz: float) -> None:
        """The runner's measured real-time factor and control rate, for both worlds."""
        for session in self.sessions():
            session.set_loop_stats(rtf, control_rate_hz)

    def recover(self, error: BaseException) -> None:
        """After an exception in the leader's step: recover the leader."""
        self.leader.recover(error)
