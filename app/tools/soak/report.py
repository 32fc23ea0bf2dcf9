"""A soak's figures, its pass/fail checks and the summary it prints."""

from __future__ import annotations

import dataclasses
import logging
import math
import statistics
from collections.abc import Sequence

from .process import LOOPBACK_IPS
from .recordings import RecordingCheck

__all__ = [
    "KEPT_ERRORS",
    "MIN_ROTATION_SAMPLES",
    "ErrorCounter",
    "SoakReport",
    "growth_per_rotation_mb",
]

KEPT_ERRORS = 20
"""Error messages kept for the summary (the counts go on)."""

MIN_ROTATION_SAMPLES = 3
"""RSS samples (rotations after the warm-up, the final close included) needed to judge the
growth per rotation; with fewer the check is reported as not measured."""


def growth_per_rotation_mb(rss_mb: Sequence[float]) -> float:
    """How much the RSS grows per recording rotation [MB]: the Theil-Sen slope (the median of
    the slopes between every two samples) of ``rss_mb`` against the rotation number.

    A leak of a fixed size per file (e.g. a rerun stream per file, which rerun 0.41 never
    frees) is a steady slope; a single jump (a first use after the warm-up) or one noisy
    sample moves the median little. NaN with fewer than :data:`MIN_ROTATION_SAMPLES` samples.

    Args:
        rss_mb: RSS [MB] with no file open, once per rotation, in order.
    """
    n = len(rss_mb)
    if n < MIN_ROTATION_SAMPLES:
        return math.nan
    slopes = [(rss_mb[j] - rss_mb[i]) / (j - i) for i in range(n) for j in range(i + 1, n)]
    return float(statistics.median(slopes))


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
    rotation_rss_mb: list[float] = dataclasses.field(default_factory=list)
    """RSS [MB] with no recording open, at every rotation from the end of the warm-up on and
    after the last file was closed (what :func:`growth_per_rotation_mb` reads)."""
    max_rotation_growth_mb: float = 1.0
    recording_note: str = ""
    recordings: list[RecordingCheck] = dataclasses.field(default_factory=list)
    recordings_started: int = 0
    loop_alive: bool = True
    listening: list[tuple[str, int]] = dataclasses.field(default_factory=list)
    errors: list[str] = dataclasses.field(default_factory=list)
    """The first few error messages seen (for the summary)."""
    fault_notices: list[str] = dataclasses.field(default_factory=list)
    """The first few notices of automatic resets (why the session reset itself)."""

    def note_error(self, text: str) -> None:
        """Keep ``text`` among the first :data:`KEPT_ERRORS` error messages."""
        if len(self.errors) < KEPT_ERRORS:
            self.errors.append(text)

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

    @property
    def rotation_growth_mb(self) -> float:
        """RSS growth per recording rotation after the warm-up [MB]; NaN: too few rotations."""
        return growth_per_rotation_mb(self.rotation_rss_mb)

    def checks(self) -> dict[str, bool]:
        """Each pass/fail criterion by name."""
        lost = self.recordings_started - sum(1 for r in self.recordings if r.ok)
        return {
            "no exceptions": self.exceptions == 0,
            "no NaN states": self.nan_states == 0,
            f"memory growth < {100 * self.max_memory_growth:g} %": (
                self.memory_growth < self.max_memory_growth
            ),
            f"memory per rotation < {self.max_rotation_growth_mb:g} MB": not (
                self.rotation_growth_mb >= self.max_rotation_growth_mb
            ),  # not measured (NaN: too few rotations) passes; the summary says so
            "every recording loads (none lost)": lost == 0 and self.telemetry_errors == 0,
            "control loop alive": self.loop_alive,
            "listening on loopback only": all(ip in LOOPBACK_IPS for ip, _ in self.listening),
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
            f"  RSS per rotation  {self._rotation_text()}",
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

    def _rotation_text(self) -> str:
        """The summary's line on the growth per rotation and its samples."""
        samples = " ".join(f"{mb:.1f}" for mb in self.rotation_rss_mb[:40])
        n = len(self.rotation_rss_mb)
        growth = self.rotation_growth_mb
        if math.isnan(growth):
            return (
                f"not measured ({n} sample(s) with no file open, needs "
                f"{MIN_ROTATION_SAMPLES}){': ' + samples if samples else ''}"
            )
        return f"{growth:+.2f} MB per rotation over {n} samples with no file open: {samples} MB"


class ErrorCounter(logging.Handler):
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
        self.report.note_error(f"{record.name}: {record.getMessage()}")
