"""What one benchmark run repeats, and the targets its figures are checked against."""

from __future__ import annotations

import dataclasses

__all__ = ["SCHEMA_VERSION", "TARGETS", "BenchConfig"]

SCHEMA_VERSION = 1
"""Version of the report's JSON layout (:func:`~.run.run_bench`)."""

TARGETS = {
    "full_over_physics_qp": 2.0,
    "full_over_peer": 0.5,
    "rtf_rigid": 15.0,
    "rtf_partial": 15.0,
    "rtf_rope_n40": 6.0,
    "object_switch_ms": 200.0,
    "telemetry_ratio": 0.10,
    "twin_cpu_cores": 1.5,
    "twin_rtf": 0.95,
    "crowd_cpu_cores": 1.0,
    "crowd_rtf": 0.95,
    "cli_help_over_bare_import": 2.5,
}
"""The issues' targets: ratios and cores are upper bounds, real-time factors lower bounds
(the speed issue: a step at most twice physics + QP and half mink's pipeline, RTF >= 15,
>= 6 for a 40-segment rope; twin mode: both worlds in real time at 500 Hz, 1 client, rerun
recording, <= 1.5 cores; the demo with three clients and rerun serving and recording in real
time on <= 1 core; ``cocarry --help`` at most 2.5 times a bare ``import mujoco,
numpy``)."""


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """Repetition counts of one run (see :meth:`full` and :meth:`quick`)."""

    settle_s: float
    """Settling before the tare of each session [s] (simulated)."""
    warmup_steps: int
    """Control steps run (and measured, then dropped) before the timed ones."""
    cycle_steps: int
    """Timed control steps per preset."""
    chain_steps: int
    """Timed ``mj_step`` calls per rope segment count."""
    rtf_sim_s: float
    """Simulated time of each headless real-time-factor run [s]."""
    switch_repeats: int
    """Repetitions of each switch."""
    render_frames: int
    """Rendered frames per client count (paced at 30 Hz)."""
    telemetry_sim_s: float
    """Simulated time of each telemetry-cost run [s]."""
    interactive_s: float
    """Wall time of each interactive demo run (one world, twin mode) [s]; 0 skips them."""
    segment_counts: tuple[int, ...] = (10, 20, 40)
    """Rope segment counts of the ``mj_step`` scan."""
    telemetry_repeats: int = 1
    """Runs of each telemetry mode (alternating the order of the modes); medians reported."""
    startup_repeats: int = 5
    """Runs of each start-up command (``cocarry --help``, ``cocarry trial --help``, the bare
    import), in turn; medians reported."""
    label: str = "custom"
    """``full``, ``quick`` or ``custom`` (in the report's ``meta``)."""

    @staticmethod
    def full() -> BenchConfig:
        """The default run (< 2 min here)."""
        return BenchConfig(
            settle_s=2.0,
            warmup_steps=300,
            cycle_steps=2000,
            chain_steps=1500,
            rtf_sim_s=4.0,
            switch_repeats=5,
            render_frames=90,
            telemetry_sim_s=6.0,
            interactive_s=4.0,
            telemetry_repeats=3,
            label="full",
        )

    @staticmethod
    def quick() -> BenchConfig:
        """``--quick`` (< 20 s here): every section, few repetitions."""
        return BenchConfig(
            settle_s=0.4,
            warmup_steps=60,
            cycle_steps=250,
            chain_steps=200,
            rtf_sim_s=0.5,
            switch_repeats=2,
            render_frames=15,
            telemetry_sim_s=0.4,
            interactive_s=0.0,
            startup_repeats=2,
            label="quick",
        )
