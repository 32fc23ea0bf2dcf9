"""``cocarry soak``: the whole demo, unattended, with random and bad input, checked at the end.

A soak starts the product's stack (:func:`web.demo.start_demo`: session, real-time runner,
viser server and UI) on a free **loopback** port, records it with rerun
(:mod:`app.telemetry`, one ``.rrd`` file per ``rotate_minutes``) and drives it like a crowd at
a booth for ``minutes`` of wall time:

* random drags of the hand's gizmo (start / updates at 20 Hz / end, minimum-jerk moves, now
  and then a wild one), sent by one of the connected websocket clients exactly as a browser
  sends them (or through :meth:`~core.session.Session.submit` when there is no client); a
  fraction of the updates are bad values (NaN, inf, 1e9, far outside the reachable space);
* every few seconds one event: object or controller switch (sometimes ten within a second),
  deformability, admittance, reference generator, tracking gain, human arm, MoCap rate
  (a quarter of them with invalid values: M = 0, D = 0, W_l = 0, eps <= 0, ...), reset,
  tare, pause and resume, simulation speed; through the GUI of a client when there is one;
* ``clients`` raw websocket clients (viser's wire protocol) connected throughout; one of
  them at a time leaves (politely or by dropping the socket, sometimes mid-drag) and a new
  one joins.

Before the memory baseline is taken, a warm-up visits every object and controller once and
soaks at random for ``warmup_fraction`` of the run (at most ``warmup_max_minutes``), and the
recording is rotated, so that first-use allocations are not counted as growth; the final RSS
is taken after the last recording is closed (an open rerun file holds memory that grows
with what was written to it). Every second the soak reads
the session's step log (each control step is checked for non-finite values), the process'
RSS and the runner's health. At the end it prints the figures (steps, exceptions, NaN
states, automatic resets, control deadline misses, peak and final RSS, recordings) and
checks: no exception anywhere (control loop, render loop, GUI callbacks, telemetry), no
non-finite state, memory growth below ``max_memory_growth`` after the warm-up, every
recording loads, the control loop alive, every listening socket on loopback. ``run``
returns 0 when every check passes, 1 otherwise.

Usage (the ``cocarry`` CLI wires it as ``cocarry soak``)::

    .venv/bin/python -m app.soak --minutes 30 --clients 4 --seed 1
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..core import commands as cmd
from ..core.session import SessionParams
from .wsclient import ViserClient, connect

__all__ = [
    "RecordingCheck",
    "Soak",
    "SoakReport",
    "listening_sockets",
    "main",
    "peak_rss_mb",
    "rss_mb",
    "verify_recording",
]

_LOG = logging.getLogger(__name__)

_LOOPBACK = ("127.0.0.1", "::1", "::ffff:127.0.0.1")

BAD_TARGETS: tuple[tuple[float, float, float], ...] = (
    (math.nan, 0.0, 1.0),
    (math.inf, 0.0, 0.0),
    (0.0, -math.inf, 1.0),
    (1e9, -1e9, 1e9),
    (-1e9, 0.0, 0.0),
    (40.0, 0.0, 1.0),
    (2.0, 0.0, -5.0),
)
"""Gizmo positions a broken or hostile client may send [m]."""


# ------------------------------------------------------------------------ process figures
def _status_kb(field: str) -> float:
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith(field + ":"):
                return float(line.split()[1])
    return math.nan  # pragma: no cover - not Linux


def rss_mb() -> float:
    """Resident set size of this process [MB] (``VmRSS``)."""
    return _status_kb("VmRSS") / 1024.0


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far [MB] (``VmHWM``)."""
    return _status_kb("VmHWM") / 1024.0


def _hex_ip(text: str) -> str:
    raw = bytes.fromhex(text)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1])
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def listening_sockets(pid: int | None = None) -> list[tuple[str, int]]:
    """TCP sockets in LISTEN state owned by process ``pid`` (default: this one).

    Read from ``/proc/net/tcp``/``tcp6`` and the process' open file descriptors.

    Returns:
        ``(ip, port)`` for each listening socket, e.g. ``("127.0.0.1", 8080)``.
    """
    pid = os.getpid() if pid is None else pid
    inodes: set[str] = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out: list[tuple[str, int]] = []
    for table in ("tcp", "tcp6"):
        path = Path(f"/proc/{pid}/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            if len(fields) < 10 or fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            ip_hex, port_hex = fields[1].split(":")
            out.append((_hex_ip(ip_hex), int(port_hex, 16)))
    return out


# ------------------------------------------------------------------------ recordings
@dataclasses.dataclass(frozen=True)
class RecordingCheck:
    """Whether a ``.rrd`` file loads, and what it holds."""

    path: str
    ok: bool
    size_bytes: int = 0
    chunks: int = 0
    entities: int = 0
    steps: int = 0
    """Distinct control steps with an alpha sample."""
    error: str = ""


def verify_recording(path: str | os.PathLike[str]) -> RecordingCheck:
    """Load a recording completely (every chunk) and check that it has the alpha series.

    Args:
        path: The ``.rrd`` file.

    Returns:
        The check; ``ok`` is False with ``error`` set when it does not load.
    """
    import warnings

    from rerun.chunk import RrdReader

    from ..telemetry import blueprint as bp

    p = Path(path)
    size = p.stat().st_size if p.exists() else 0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "no footer" warns for files cut short
            store = RrdReader(str(p)).stream().collect()
        chunks = list(store.stream().to_chunks())
        entities = {c.entity_path for c in chunks}
        steps: set[int] = set()
        for c in chunks:
            if c.entity_path == bp.ALPHA and not c.is_static:
                batch = c.to_record_batch()
                if bp.STEP_TIMELINE in batch.schema.names:
                    steps.update(batch.column(bp.STEP_TIMELINE).to_pylist())
    except Exception as error:
        return RecordingCheck(str(p), False, size, error=f"{type(error).__name__}: {error}")
    ok = bool(chunks) and bool(steps)
    return RecordingCheck(
        str(p),
        ok,
        size,
        len(chunks),
        len(entities),
        len(steps),
        "" if ok else "no alpha samples in the file",
    )


# ------------------------------------------------------------------------ the report
@dataclasses.dataclass
class SoakReport:
    """Figures of a soak and the pass/fail checks (:meth:`checks`)."""

    minutes: float
    seed: int
    clients: int
    port: int = 0
    wall_s: float = 0.0
    steps: int = 0
    sim_s: float = 0.0
    rows_checked: int = 0
    rows_missed: int = 0
    control_exceptions: int = 0
    render_exceptions: int = 0
    logged_errors: int = 0
    telemetry_errors: int = 0
    driver_errors: int = 0
    nan_states: int = 0
    auto_resets: int = 0
    resets: int = 0
    deadline_misses: int = 0
    notices: int = 0
    rejected: int = 0
    clamped: int = 0
    protective_stops: int = 0
    drags: int = 0
    bad_drags: int = 0
    events: int = 0
    invalid_events: int = 0
    connects: int = 0
    disconnects: int = 0
    mid_drag_disconnects: int = 0
    warmup_s: float = 0.0
    """Random soaking before the memory baseline [s] (after the scripted tour)."""
    rss_trend: list[tuple[float, float]] = dataclasses.field(default_factory=list)
    """(minutes since start, RSS [MB]) once a minute."""
    rss_start_mb: float = 0.0
    rss_baseline_mb: float = 0.0
    rss_peak_mb: float = 0.0
    rss_final_mb: float = 0.0
    """After the last recording was closed (the demo still running)."""
    rss_final_open_mb: float = 0.0
    """At the end, before the last recording was closed."""
    max_memory_growth: float = 0.05
    recording_note: str = ""
    recordings: list[RecordingCheck] = dataclasses.field(default_factory=list)
    recordings_started: int = 0
    loop_alive: bool = True
    listening: list[tuple[str, int]] = dataclasses.field(default_factory=list)
    errors: list[str] = dataclasses.field(default_factory=list)
    """The first few error messages seen (for the summary)."""
    fault_notices: list[str] = dataclasses.field(default_factory=list)
    """The first few notices of automatic resets (why the session reset itself)."""

    @property
    def exceptions(self) -> int:
        """Exceptions anywhere: control loop, render loop, logged errors, driver."""
        return (
            self.control_exceptions + self.render_exceptions + self.logged_errors
            + self.driver_errors
        )  # fmt: skip

    @property
    def memory_growth(self) -> float:
        """Final RSS over the RSS after the warm-up, minus 1 [-]."""
        if self.rss_baseline_mb <= 0:
            return 0.0
        return self.rss_final_mb / self.rss_baseline_mb - 1.0

    def checks(self) -> dict[str, bool]:
        """Each pass/fail criterion by name."""
        lost = self.recordings_started - sum(1 for r in self.recordings if r.ok)
        return {
            "no exceptions": self.exceptions == 0,
            "no NaN states": self.nan_states == 0,
            f"memory growth < {100 * self.max_memory_growth:g} %": (
                self.memory_growth < self.max_memory_growth
            ),
            "every recording loads (none lost)": lost == 0 and self.telemetry_errors == 0,
            "control loop alive": self.loop_alive,
            "listening on loopback only": all(ip in _LOOPBACK for ip, _ in self.listening),
        }

    @property
    def ok(self) -> bool:
        """Whether every check passed."""
        return all(self.checks().values())

    def summary(self) -> str:
        """The figures and checks as text."""
        rtf = self.sim_s / self.wall_s if self.wall_s > 0 else 0.0
        miss = 100.0 * self.deadline_misses / max(1, self.steps)
        size_mb = sum(r.size_bytes for r in self.recordings) / 1e6
        loaded = sum(1 for r in self.recordings if r.ok)
        lines = [
            f"cocarry soak: {self.minutes:g} min, seed {self.seed}, {self.clients} client(s), "
            f"loopback port {self.port}",
            f"  steps             {self.steps} ({self.sim_s:.1f} s simulated, RTF {rtf:.2f}; "
            f"{self.rows_checked} checked, {self.rows_missed} missed)",
            f"  exceptions        {self.exceptions} (control {self.control_exceptions}, render "
            f"{self.render_exceptions}, logged {self.logged_errors}, driver {self.driver_errors})",
            f"  NaN states        {self.nan_states}",
            f"  auto-resets       {self.auto_resets} (all resets {self.resets})",
            f"  deadline misses   {self.deadline_misses} ({miss:.2f} % of control steps)",
            f"  notices           {self.notices} (rejected {self.rejected}, clamped "
            f"{self.clamped}, protective stops {self.protective_stops})",
            f"  input             {self.drags} drag updates ({self.bad_drags} bad), "
            f"{self.events} events ({self.invalid_events} invalid)",
            f"  clients           {self.connects} connected, {self.disconnects} left "
            f"({self.mid_drag_disconnects} mid-drag)",
            f"  RSS               start {self.rss_start_mb:.0f} MB, after warm-up "
            f"{self.rss_baseline_mb:.0f} MB, peak {self.rss_peak_mb:.0f} MB, final "
            f"{self.rss_final_mb:.0f} MB (growth {100 * self.memory_growth:+.1f} %; "
            f"{self.rss_final_open_mb:.0f} MB before the last file was closed)",
            "  RSS trend         "
            + " ".join(f"{m:.0f}:{mb:.0f}" for m, mb in self.rss_trend[:40])
            + f" (min:MB; baseline after a {self.warmup_s:.0f} s warm-up)",
            f"  recordings        {self.recordings_started} started, {loaded} load "
            f"({size_mb:.1f} MB){'; ' + self.recording_note if self.recording_note else ''}",
            f"  listening         {', '.join(f'{ip}:{port}' for ip, port in self.listening)}",
        ]
        for r in self.recordings:
            if not r.ok:
                lines.append(f"    NOT LOADED {r.path}: {r.error}")
        for e in self.errors[:10]:
            lines.append(f"  error: {e}")
        for n in self.fault_notices[:10]:
            lines.append(f"  auto-reset: {n}")
        lines.append(
            "checks: "
            + ", ".join(f"{name} {'OK' if ok else 'FAILED'}" for name, ok in self.checks().items())
        )
        return "\n".join(lines)


class _ErrorCounter(logging.Handler):
    """Counts ERROR records (exceptions logged by GUI callbacks, telemetry, libraries).

    The control loop's and the render loop's own failures are counted by the runner and the
    UI (``errors``, ``frame_errors``), so their records are not counted twice.
    """

    def __init__(self, report: SoakReport) -> None:
        super().__init__(logging.ERROR)
        self.report = report

    def emit(self, record: logging.LogRecord) -> None:
        if record.name == "cocarry.app.core.runner" or record.getMessage().startswith(
            "render frame failed"
        ):
            return
        self.report.logged_errors += 1
        if len(self.report.errors) < 20:
            self.report.errors.append(f"{record.name}: {record.getMessage()}")


# ------------------------------------------------------------------------ the soak
def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


@dataclasses.dataclass
class _Gesture:
    start: np.ndarray
    goal: np.ndarray
    t0: float
    duration_s: float
    client: ViserClient | None
    started: bool = False


@dataclasses.dataclass(frozen=True)
class Soak:
    """Soak test: the demo on loopback, driven at random (with bad input), checked at the end.

    ``run`` prints the figures and returns 0 when every check passed, 1 otherwise.
    """

    minutes: float = 1.0
    """Wall-clock duration of the random soak [min] (its warm-up included), in (0, 1440]."""
    clients: int = 0
    """Websocket clients connected throughout (one of them is replaced every few s), [0, 32]."""
    seed: int = 0
    """Seed of every random choice (drags, events, clients)."""
    record: bool = True
    """Record with rerun (a new .rrd every ``rotate_minutes``) and check every file loads."""
    recordings_dir: str = ""
    """Where the recordings go; '' = a temporary directory, removed after the check."""
    rotate_minutes: float = 10.0
    """Start a new recording file this often [min], > 0. Measured with rerun 0.41: an open
    file holds memory that grows with what was written to it (≈ 3.4 MB per simulated
    minute, all released when it is closed), while every recording started with a default
    blueprint keeps ≈ 2.3 MB for good (0.5 MB without one); rotating every 2 min made a
    30-min soak grow 13 %."""
    event_every_s: float = 3.0
    """Mean time between two events (switches, parameters, resets, ...) [s], > 0."""
    bad_fraction: float = 0.03
    """Fraction of drag updates with a bad value (NaN, inf, 1e9, far away), in [0, 1]."""
    invalid_fraction: float = 0.25
    """Fraction of parameter events with an invalid value (M = 0, eps <= 0, ...), in [0, 1]."""
    max_memory_growth: float = 0.05
    """Largest allowed RSS growth from the end of the warm-up to the end [-]."""
    warmup_fraction: float = 0.2
    """Share of ``minutes`` spent soaking before the memory baseline is taken [-], in [0, 1)
    (first-use allocations are not growth), at most ``warmup_max_minutes``."""
    warmup_max_minutes: float = 3.0
    """Upper bound of the warm-up [min]."""
    speed: float = 1.0
    """Simulation speed (simulated s per wall s) between speed events."""
    session: SessionParams = dataclasses.field(default_factory=SessionParams)
    """Object, controller and every control-law parameter at start."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.minutes) and 0 < self.minutes <= 1440):
            raise ValueError(f"minutes must be in (0, 1440], got {self.minutes}")
        if not (0 <= self.clients <= 32):
            raise ValueError(f"clients must be in [0, 32], got {self.clients}")
        if not (self.rotate_minutes > 0 and self.event_every_s > 0):
            raise ValueError("rotate_minutes and event_every_s must be > 0")
        for name in ("bad_fraction", "invalid_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not self.max_memory_growth > 0:
            raise ValueError(f"max_memory_growth must be > 0, got {self.max_memory_growth}")
        if not (0.0 <= self.warmup_fraction < 1.0 and self.warmup_max_minutes >= 0.0):
            raise ValueError("warmup_fraction must be in [0, 1) and warmup_max_minutes >= 0")

    def run(self) -> int:
        """Run the soak, print the figures and the checks; 0 when all passed, else 1."""
        report = self.execute(out=sys.stdout)
        print(report.summary(), flush=True)
        return 0 if report.ok else 1

    def execute(self, out: Any = None) -> SoakReport:
        """Run the soak and return its report (nothing printed except progress to ``out``)."""
        return _SoakRun(self, out).run()


class _SoakRun:
    """One soak: owns the demo, the telemetry, the clients and the random driver."""

    def __init__(self, soak: Soak, out: Any) -> None:
        self.soak = soak
        self.out = out
        self.rng = np.random.default_rng(soak.seed)
        self.report = SoakReport(soak.minutes, soak.seed, soak.clients)
        self.report.max_memory_growth = soak.max_memory_growth
        self.clients: list[ViserClient] = []
        self.gesture: _Gesture | None = None
        self.telemetry: Any = None
        self.tmp_dir: str | None = None
        self.recording_paths: list[Path] = []
        self.next_rotation = math.inf
        self.t_start = time.monotonic()
        self._seq = 0
        self._notice_seen = 0

    # ------------------------------------------------------------------ set-up
    def _say(self, text: str) -> None:
        if self.out is not None:
            print(f"[soak {time.monotonic() - self.t_start:7.1f} s] {text}", file=self.out)
            self.out.flush()

    def run(self) -> SoakReport:
        from ..web.demo import start_demo
        from .screenshot import free_port

        r = self.report
        self.t_start = time.monotonic()
        r.rss_start_mb = rss_mb()
        counter = _ErrorCounter(r)
        logging.getLogger().addHandler(counter)
        self.demo = start_demo(host="127.0.0.1", port=free_port(), params=self.soak.session,
                               speed=self.soak.speed)  # fmt: skip
        r.port = self.demo.port  # viser takes the next port if that one was taken meanwhile
        self.session, self.ui, self.runner = self.demo.session, self.demo.ui, self.demo.runner
        self._seq = 0  # every control step since the session started is checked
        self._notice_seen = self.session.notice_count
        try:
            self._start_telemetry()
            for _ in range(self.soak.clients):
                self._connect()
            total_s = self.soak.minutes * 60.0
            warm_s = min(self.soak.warmup_max_minutes * 60.0, self.soak.warmup_fraction * total_s)
            self._warm_up()
            self._soak(warm_s)
            if self.telemetry is not None:
                self._new_recording()  # baseline and final both with a fresh (or no) file
            r.rss_baseline_mb = rss_mb()
            r.warmup_s = warm_s
            self._say(f"warm-up done, RSS {r.rss_baseline_mb:.0f} MB; soaking")
            self._soak(total_s - warm_s)
        except Exception as error:  # the driver itself failed: report it, still clean up
            r.driver_errors += 1
            r.errors.append(f"soak driver: {type(error).__name__}: {error}")
            _LOG.debug("soak driver failed", exc_info=True)
        finally:
            self._finish()
            logging.getLogger().removeHandler(counter)
        return r

    def _start_telemetry(self) -> None:
        r = self.report
        if not self.soak.record:
            r.recording_note = "not recording (--no-record)"
            return
        try:
            from ..telemetry.stream import Telemetry, TelemetryParams
        except ImportError as error:  # pragma: no cover - telemetry is part of the app
            r.recording_note = f"telemetry not available ({error}): not recording"
            return
        folder = self.soak.recordings_dir
        if not folder:
            self.tmp_dir = tempfile.mkdtemp(prefix="cocarry-soak-")
            folder = self.tmp_dir
        self.telemetry = Telemetry(
            self.session, TelemetryParams(recordings_dir=folder), on_error=self._telemetry_error
        )
        self._new_recording()
        self.telemetry.start()
        self.next_rotation = time.monotonic() + 60.0 * self.soak.rotate_minutes

    def _telemetry_error(self, text: str) -> None:
        self.report.telemetry_errors += 1
        if len(self.report.errors) < 20:
            self.report.errors.append(f"telemetry: {text}")

    def _new_recording(self) -> None:
        tel = self.telemetry
        if tel is None:
            return
        path = tel.stop_recording()
        if path is not None:
            self.recording_paths.append(Path(path))
        new = tel.start_recording()
        self.report.recordings_started += 1
        self._say(f"recording {new}")

    # ------------------------------------------------------------------ clients
    def _connect(self) -> None:
        """A new client, once viser registered it (its GUI messages count only then)."""
        try:
            client = connect(self.demo.server, keep=2000, timeout_s=20.0)
        except TimeoutError as error:  # a loopback server that cannot take a client
            self.report.driver_errors += 1
            if len(self.report.errors) < 20:
                self.report.errors.append(f"soak client: {error}")
            return
        self.clients.append(client)
        self.report.connects += 1

    def _disconnect(self, client: ViserClient) -> None:
        r = self.report
        if self.gesture is not None and self.gesture.client is client:
            r.mid_drag_disconnects += 1
            self.gesture = None
        self.clients.remove(client)
        if self.rng.random() < 0.5:
            client.close()
        else:
            client.drop()
        r.disconnects += 1

    def _churn(self) -> None:
        if not self.clients:
            return
        dragging = self.gesture.client if self.gesture is not None else None
        if dragging is not None and self.rng.random() < 0.5:
            victim = dragging  # leave mid-drag
        else:
            victim = self.clients[int(self.rng.integers(len(self.clients)))]
        self._disconnect(victim)
        self._connect()

    def _client(self) -> ViserClient | None:
        alive = [c for c in self.clients if not c.closed.is_set()]
        return alive[int(self.rng.integers(len(alive)))] if alive else None

    # ------------------------------------------------------------------ input
    def _home(self) -> np.ndarray:
        return np.asarray(self.session.world.rest_target(), dtype=float)

    def _drag_to(self, p: Any, client: ViserClient | None, phase: str = "update") -> None:
        if client is not None and not client.closed.is_set():
            client.drag(p, phase)
        elif phase == "update":
            self.session.submit(cmd.SetHandTarget.of(p))

    def _new_gesture(self, now: float) -> None:
        rng = self.rng
        start = np.asarray(self.session.latest().p_world_target, dtype=float)
        if not np.all(np.isfinite(start)):
            start = self._home()
        wild = rng.random() < 0.1
        span = np.array([1.5, 1.5, 1.0]) if wild else np.array([0.6, 0.6, 0.35])
        goal = self._home() + rng.uniform(-span, span) + np.array([0.2, 0.0, 0.0])
        duration = float(rng.uniform(0.3, 1.0) if wild else rng.uniform(1.0, 4.0))
        self.gesture = _Gesture(start, goal, now, duration, self._client())

    def _drive(self, now: float) -> None:
        """One 20 Hz tick of the current gesture (or a pause between two)."""
        g = self.gesture
        if g is None:
            if self.rng.random() < 0.08:
                self._new_gesture(now)
            return
        if g.client is not None and g.client.closed.is_set():
            self.gesture = None
            return
        if not g.started:
            self._drag_to(None, g.client, "start")
            g.started = True
        u = (now - g.t0) / g.duration_s
        p = g.start + _min_jerk(u) * (g.goal - g.start)
        r = self.report
        if self.rng.random() < self.soak.bad_fraction:
            p = np.array(BAD_TARGETS[int(self.rng.integers(len(BAD_TARGETS)))])
            r.bad_drags += 1
        self._drag_to(p, g.client)
        r.drags += 1
        if u >= 1.0:
            self._drag_to(None, g.client, "end")
            self.gesture = None

    def _gui(self, handle: Any, value: Any) -> None:
        """Set a GUI value through a client (as a browser would) or on the server."""
        client = self._client()
        if client is not None:
            client.set_gui(handle, value)
        else:
            handle.value = value

    def _event(self) -> None:
        """One random event: a switch, a parameter (maybe invalid), a reset, ..."""
        rng, ui, r = self.rng, self.ui, self.report
        bad = rng.random() < self.soak.invalid_fraction
        kinds = (
            "object", "object", "controller", "deformability", "admittance", "reference",
            "tracking", "human", "mocap", "reset", "tare", "pause", "burst", "speed",
        )  # fmt: skip
        kind = kinds[int(rng.integers(len(kinds)))]
        if self.session.latest().paused:  # resume first: a paused soak tests nothing
            kind = "pause"
        r.events += 1

        def pick(valid: Callable[[], float], invalid: tuple[float, ...]) -> float:
            if bad:
                r.invalid_events += 1
                return float(invalid[int(rng.integers(len(invalid)))])
            return float(valid())

        if kind == "object":
            names = ("rigid", "partial", "rope", "banana") if bad else ("rigid", "partial", "rope")
            name = names[int(rng.integers(len(names)))]
            if name == "banana":
                r.invalid_events += 1
            self._gui(ui.object_dropdown, name)
        elif kind == "controller":
            name = ("aci", "admittance")[int(rng.integers(2))]
            self._gui(ui.controller_dropdown, name if not bad else "pid")
            r.invalid_events += int(bad)
        elif kind == "deformability":
            self._gui(ui.deformability_slider, pick(rng.random, (1.5, -0.2, math.nan)))
        elif kind == "admittance":
            self._gui(ui.mass_slider, pick(lambda: rng.uniform(0.5, 30.0), (0.0, -6.0, math.nan)))
            self._gui(ui.damping_slider, float(rng.uniform(5.0, 150.0)))
            if bad:  # leave valid values behind, as a user who reads the notice would
                self._gui(ui.mass_slider, 6.0)
        elif kind == "reference":
            self._gui(ui.window_slider, pick(lambda: rng.uniform(0.05, 2.0), (0.0, 1e-9, -1.0)))
            self._gui(ui.eps_number, float(10 ** rng.uniform(-6, -2)))
            if bad:
                self._gui(ui.window_slider, 0.25)
        elif kind == "tracking":
            self._gui(ui.k_trans_slider, pick(lambda: rng.uniform(0.1, 5.0), (0.0, 1e6, math.inf)))
            if bad:
                self._gui(ui.k_trans_slider, 1.0)
        elif kind == "human":
            k = pick(lambda: rng.uniform(50.0, 3000.0), (0.0, -500.0, math.nan))
            self._gui(ui.arm_stiffness_slider, k)
            if bad:
                self._gui(ui.arm_stiffness_slider, 500.0)
        elif kind == "mocap":
            self._gui(ui.mocap_slider, pick(lambda: rng.uniform(10.0, 500.0), (0.0, 1e9)))
            if bad:
                self._gui(ui.mocap_slider, 60.0)
        elif kind == "reset":
            self._gui(ui.reset_button, True)
        elif kind == "tare":
            self._gui(ui.tare_button, True)
        elif kind == "pause":
            self._gui(ui.pause_button, True)
        elif kind == "burst":  # ten switches within a second
            for k in range(10):
                if k % 2:
                    self._gui(ui.controller_dropdown, ("aci", "admittance")[k % 4 // 2])
                else:
                    self._gui(ui.object_dropdown, ("rigid", "partial", "rope")[k % 3])
                time.sleep(0.1)
        elif kind == "speed":
            from ..web.panel import SPEED_OPTIONS

            labels = [k for k, v in SPEED_OPTIONS.items() if v >= 0.5]
            self._gui(ui.speed_dropdown, labels[int(rng.integers(len(labels)))])

    # ------------------------------------------------------------------ monitoring
    def _check(self, final: bool = False) -> None:
        """Read the step log (every step checked), the notices and the process figures."""
        r, s = self.report, self.session
        rows, self._seq = s.log.since(self._seq)
        r.rows_checked += len(rows)
        if len(rows):
            bad = ~np.isfinite(rows).all(axis=1)
            n_bad = int(bad.sum())
            if n_bad and r.nan_states == 0 and len(r.errors) < 20:
                r.errors.append(f"non-finite step log row at step {rows[bad][0, 0]:.0f}")
            r.nan_states += n_bad
        snap = s.latest()
        for name in ("qpos", "f_h", "p_world_ee", "p_world_hand", "p_world_target", "qdot_cmd"):
            if not np.all(np.isfinite(getattr(snap, name))):
                r.nan_states += 1
                if len(r.errors) < 20:
                    r.errors.append(f"non-finite snapshot {name} at step {snap.step}")
        fresh = snap.notice_count - self._notice_seen
        for text in snap.notices[-fresh:] if fresh > 0 else ():
            r.rejected += text.startswith("rejected")
            r.clamped += "clamped" in text
            r.protective_stops += text.startswith("protective stop:")
            if ("diverged" in text or "step failed" in text) and len(r.fault_notices) < 20:
                r.fault_notices.append(f"t={snap.t_s:.2f} s: {text}")
        r.notices += max(0, fresh)
        self._notice_seen = snap.notice_count
        r.rss_peak_mb = max(r.rss_peak_mb, rss_mb())
        if not final and not self.runner.running:
            r.loop_alive = False

    # ------------------------------------------------------------------ phases
    def _warm_up(self) -> None:
        """Every object and controller once, a drag, a reset and a client replaced."""
        ui = self.ui
        for name in ("rigid", "rope", "partial"):
            self._gui(ui.object_dropdown, name)
            self._tick_for(1.5)
        for name in ("admittance", "aci"):
            self._gui(ui.controller_dropdown, name)
            self._tick_for(0.5)
        self._gui(ui.reset_button, True)
        if self.clients:
            self._churn()
        self._tick_for(1.0)

    def _tick_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._drive(time.monotonic())
            time.sleep(0.05)
        self._check()

    def _soak(self, seconds: float) -> None:
        rng = self.rng
        t0 = time.monotonic()
        end = t0 + seconds
        next_event = t0 + self.soak.event_every_s * rng.uniform(0.5, 1.5)
        next_churn = t0 + float(rng.uniform(2.0, 8.0))
        next_check = t0 + 1.0
        next_progress = t0 + 60.0
        tick = 0.05  # 20 Hz, the browser's drag rate
        next_tick = t0
        while True:
            now = time.monotonic()
            if now >= end:
                break
            self._drive(now)
            if now >= next_event:
                self._event()
                next_event = now + self.soak.event_every_s * rng.uniform(0.5, 1.5)
            if self.clients and now >= next_churn:
                self._churn()
                next_churn = now + float(rng.uniform(2.0, 8.0))
            if now >= next_check:
                self._check()
                next_check = now + 1.0
            if self.telemetry is not None and now >= self.next_rotation:
                self._new_recording()
                self.next_rotation = now + 60.0 * self.soak.rotate_minutes
            if now >= next_progress:
                snap = self.session.latest()
                self.report.rss_trend.append(((now - self.t_start) / 60.0, rss_mb()))
                self._say(
                    f"step {snap.step}, RSS {rss_mb():.0f} MB, auto-resets {snap.auto_resets}, "
                    f"errors {self.runner.errors}, NaN {self.report.nan_states}"
                )
                next_progress = now + 60.0
            next_tick += tick
            time.sleep(max(0.0, next_tick - time.monotonic()))
        if self.session.latest().paused:
            self._gui(self.ui.pause_button, True)
            time.sleep(0.2)

    def _finish(self) -> None:
        r = self.report
        r.rss_final_open_mb = rss_mb()
        r.rss_peak_mb = max(r.rss_peak_mb, peak_rss_mb())
        r.listening = listening_sockets()
        r.loop_alive = r.loop_alive and self.runner.running
        if self.telemetry is not None:  # closed while the demo still runs: the final RSS
            try:
                path = self.telemetry.close()
                if path is not None:
                    self.recording_paths.append(Path(path))
            except Exception as error:
                self._telemetry_error(f"close failed: {error}")
        r.rss_final_mb = rss_mb()
        for client in list(self.clients):
            client.close()
        self.clients.clear()
        self.demo.stop()
        with contextlib.suppress(Exception):
            self._check(final=True)  # the last rows, after the loop stopped
        snap = self.session.latest()
        r.wall_s = time.monotonic() - self.t_start
        r.steps = snap.step
        r.sim_s = snap.step * self.session.control_dt_s
        r.control_exceptions = self.runner.errors
        if self.runner.errors:
            r.errors.append(f"control loop: {self.runner.errors} failed step(s), last: "
                            f"{self.runner.last_error}")  # fmt: skip
        r.render_exceptions = self.ui.frame_errors
        r.deadline_misses = self.runner.deadline_misses
        r.auto_resets = snap.auto_resets
        r.resets = snap.resets
        # Rows overwritten in the ring buffer before the soak read them (should be 0).
        r.rows_missed = max(0, snap.step - r.rows_checked)  # (paused steps log no row)
        r.recordings = [verify_recording(p) for p in self.recording_paths]
        if self.tmp_dir is not None and all(c.ok for c in r.recordings):
            shutil.rmtree(self.tmp_dir, ignore_errors=True)
        elif self.tmp_dir is not None:
            r.recording_note = f"kept for inspection in {self.tmp_dir}"


def main(argv: list[str] | None = None) -> int:
    """``python -m app.soak --minutes N [--clients K] [--seed S]``."""
    import tyro

    logging.basicConfig(level=logging.WARNING)
    soak = tyro.cli(Soak, args=argv)
    return soak.run()


if __name__ == "__main__":
    sys.exit(main())
