"""The ``Soak`` command (``cocarry soak``) and one soak's phases: tour, warm-up, soak, finish.

Before the memory baseline is taken, a tour visits every object and controller once, the soak
runs at random for ``warmup_fraction`` of the run (at most ``warmup_max_minutes``) and the
recording is rotated, so first-use allocations do not count as growth. The final RSS is taken
after the last recording was closed: an open rerun file holds memory that grows with what was
written to it. Drags and GUI events go through a connected websocket client exactly as a
browser sends them, or to the session and the server when no client is connected.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import sys
import time
from typing import Any

import numpy as np

from ...core.inputs import check_output_dir, prepare_output_dir
from ...core.net import free_port
from ...core.params import SessionParams
from ...core.runner import check_speed
from .events import Events
from .monitor import Monitor
from .process import listening_sockets, peak_rss_mb, rss_mb
from .report import ErrorCounter, SoakReport
from .rotation import Recordings

__all__ = ["Soak", "main"]

_LOG = logging.getLogger(__name__)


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
    """Start a new recording file this often [min], > 0: an open file's sink holds the
    index of what it wrote until it closes, so a file's memory is bounded by its length."""
    event_every_s: float = 3.0
    """Mean time between two events (switches, parameters, resets, ...) [s], > 0."""
    bad_fraction: float = 0.03
    """Fraction of drag updates with a bad value (NaN, inf, 1e9, far away), in [0, 1]."""
    invalid_fraction: float = 0.25
    """Fraction of parameter events with an invalid value (M = 0, eps <= 0, ...), in [0, 1]."""
    max_memory_growth: float = 0.05
    """Largest allowed RSS growth from the end of the warm-up to the end [-]."""
    max_rotation_growth_mb: float = 1.0
    """Largest allowed RSS growth per recording rotation after the warm-up [MB], > 0,
    measured with no file open (:func:`~.report.growth_per_rotation_mb`; needs
    :data:`~.report.MIN_ROTATION_SAMPLES` rotations, the final close included)."""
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
        for name in ("max_memory_growth", "max_rotation_growth_mb"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        check_speed(self.speed)
        if self.recordings_dir:
            check_output_dir(self.recordings_dir, "--recordings-dir")
        if not (0.0 <= self.warmup_fraction < 1.0 and self.warmup_max_minutes >= 0.0):
            raise ValueError("warmup_fraction must be in [0, 1) and warmup_max_minutes >= 0")

    def run(self) -> int:
        """Run the soak, print the figures and the checks; 0 when all passed, else 1.

        Raises:
            InputError: ``recordings_dir`` cannot be written (checked before the soak).
        """
        if self.record and self.recordings_dir:
            prepare_output_dir(self.recordings_dir, "--recordings-dir")
        report = self.execute(out=sys.stdout)
        print(report.summary(), flush=True)
        return 0 if report.ok else 1

    def execute(self, out: Any = None) -> SoakReport:
        """Run the soak and return its report (nothing printed except progress to ``out``)."""
        return _SoakRun(self, out).run()


class _SoakRun:
    """One soak: owns the demo, the recordings, the clients and the random driver."""

    def __init__(self, soak: Soak, out: Any) -> None:
        self.soak = soak
        self.out = out
        self.rng = np.random.default_rng(soak.seed)
        self.report = SoakReport(soak.minutes, soak.seed, soak.clients)
        self.report.max_memory_growth = soak.max_memory_growth
        self.report.max_rotation_growth_mb = soak.max_rotation_growth_mb
        self.recordings = Recordings(self.report, self._say)
        self.t_start = time.monotonic()

    def _say(self, text: str) -> None:
        if self.out is not None:
            print(f"[soak {time.monotonic() - self.t_start:7.1f} s] {text}", file=self.out)
            self.out.flush()

    def run(self) -> SoakReport:
        """Start the demo, run every phase, clean up; returns the filled report."""
        r = self.report
        self.t_start = time.monotonic()
        r.rss_start_mb = rss_mb()
        counter = ErrorCounter(r)
        logging.getLogger().addHandler(counter)
        self._start_demo()
        try:
            soak = self.soak
            self.recordings.start(self.session, soak.record, soak.recordings_dir,
                                  soak.rotate_minutes)  # fmt: skip
            for _ in range(soak.clients):
                self.pool.connect()
            total_s = soak.minutes * 60.0
            warm_s = min(soak.warmup_max_minutes * 60.0, soak.warmup_fraction * total_s)
            self._tour()
            self._soak(warm_s)
            self.recordings.measuring = True  # from this rotation on: growth per rotation
            self.recordings.new_file()  # baseline and final both with a fresh (or no) file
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

    def _start_demo(self) -> None:
        """The demo on a free loopback port, and the drivers that act on it."""
        from ...web.demo import start_demo  # viser, the session, the QP: only when it runs
        from .clients import ClientPool
        from .gestures import Gestures

        soak = self.soak
        self.demo = start_demo(host="127.0.0.1", port=free_port(), params=soak.session,
                               speed=soak.speed)  # fmt: skip
        self.report.port = self.demo.port  # viser takes the next port if that one was taken
        self.session, self.ui, self.runner = self.demo.session, self.demo.ui, self.demo.runner
        self.monitor = Monitor(self.session, self.runner, self.report)
        self.pool = ClientPool(self.demo.server, self.rng, self.report)
        self.gestures = Gestures(
            self.session, self.rng, self.report, soak.bad_fraction, self.pool.pick
        )
        self.events = Events(
            self.session, self.ui, self.rng, self.report, soak.invalid_fraction, self.pool.set_gui
        )

    def _churn(self) -> None:
        """A client leaves (maybe the dragging one: its drag ends) and a new one joins."""
        dragging = self.gestures.client
        if self.pool.churn(dragging) is dragging and dragging is not None:
            self.gestures.cancel()

    # ------------------------------------------------------------------ phases
    def _tour(self) -> None:
        """Every object and controller once, a drag, a reset and a client replaced."""
        ui, set_gui = self.ui, self.pool.set_gui
        for name in ("rigid", "rope", "partial"):
            set_gui(ui.object_dropdown, name)
            self._tick_for(1.5)
        for name in ("admittance", "aci"):
            set_gui(ui.controller_dropdown, name)
            self._tick_for(0.5)
        set_gui(ui.reset_button, True)
        if self.pool.clients:
            self._churn()
        self._tick_for(1.0)

    def _tick_for(self, seconds: float) -> None:
        """Drag for ``seconds`` [s] of wall time at 20 Hz, then check."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.gestures.tick(time.monotonic())
            time.sleep(0.05)
        self.monitor.check()

    def _soak(self, seconds: float) -> None:
        """Random soaking for ``seconds`` [s] of wall time: drags at 20 Hz, events, client
        churn, a check each second, file rotation and a progress line each minute."""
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
            self.gestures.tick(now)
            if now >= next_event:
                self.events.fire()
                next_event = now + self.soak.event_every_s * rng.uniform(0.5, 1.5)
            if self.pool.clients and now >= next_churn:
                self._churn()
                next_churn = now + float(rng.uniform(2.0, 8.0))
            if now >= next_check:
                self.monitor.check()
                next_check = now + 1.0
            self.recordings.rotate_if_due(now)
            if now >= next_progress:
                self._progress(now)
                next_progress = now + 60.0
            next_tick += tick
            time.sleep(max(0.0, next_tick - time.monotonic()))
        if self.session.latest().paused:
            self.pool.set_gui(self.ui.pause_button, True)
            time.sleep(0.2)

    def _progress(self, now: float) -> None:
        """The minute's RSS into the trend, and a progress line."""
        snap = self.session.latest()
        self.report.rss_trend.append(((now - self.t_start) / 60.0, rss_mb()))
        self._say(
            f"step {snap.step}, RSS {rss_mb():.0f} MB, auto-resets {snap.auto_resets}, "
            f"errors {self.runner.errors}, NaN {self.report.nan_states}"
        )

    def _finish(self) -> None:
        """Final figures (RSS after the last file is closed), stop the demo, load the files."""
        r = self.report
        r.rss_final_open_mb = rss_mb()
        r.rss_peak_mb = max(r.rss_peak_mb, peak_rss_mb())
        r.listening = listening_sockets()
        r.loop_alive = r.loop_alive and self.runner.running
        self.recordings.close()  # while the demo still runs: the final RSS
        r.rss_final_mb = rss_mb()
        self.pool.close_all()
        self.demo.stop()
        with contextlib.suppress(Exception):
            self.monitor.check(final=True)  # the last rows, after the loop stopped
        self._final_counts()
        self.recordings.verify()

    def _final_counts(self) -> None:
        """The session's and the runner's totals."""
        r = self.report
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


def main(argv: list[str] | None = None) -> int:
    """``python -m cocarry.app.tools.soak --minutes N [--clients K] [--seed S]``."""
    import tyro

    logging.basicConfig(level=logging.WARNING)
    soak = tyro.cli(Soak, args=argv)
    return soak.run()
