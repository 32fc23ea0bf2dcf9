"""Rerun telemetry cost next to the control loop, per output mode."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ...core.session import Session
from .config import BenchConfig
from .stats import median_of

__all__ = ["TELEMETRY_MODES", "bench_telemetry"]

TELEMETRY_MODES = {
    "record": ("off", True),
    "serve": ("serve", False),
    "serve_record": ("serve", True),
}
"""Telemetry outputs measured: mode -> (live mode, recording). ``serve`` is the demo's
default; the Record toggle adds the file."""


def bench_telemetry(session: Session, cfg: BenchConfig) -> dict[str, Any]:
    """Telemetry CPU next to the control loop for each of :data:`TELEMETRY_MODES`.

    Each mode runs ``cfg.telemetry_repeats`` times, the order of the modes alternating
    between repetitions (the load of a shared machine drifts); medians per mode. The keys of
    the record-only mode stay at the top level (``ms_per_sim_s``, ``ratio_to_control``, ...).
    """
    try:
        from ...telemetry.cost import measure_overhead
        from ...telemetry.params import TelemetryParams
    except ImportError as error:
        return {"error": f"cocarry.app.telemetry.cost.measure_overhead not available: {error}"}
    runs, errors = _run_modes(session, cfg, measure_overhead)
    modes: dict[str, Any] = {}
    for mode, costs in runs.items():
        modes[mode] = {"error": errors[mode]} if mode in errors else _mode_entry(costs)
    params = TelemetryParams()
    out: dict[str, Any] = dict(modes["record"]) if "error" not in modes["record"] else {}
    out.update(
        modes=modes,
        scalar_rate_hz=params.scalar_rate_hz,
        pose_rate_hz=params.pose_rate_hz,
        live_period_s=params.live_period_s,
        live_3d_period_s=params.live_3d_period_s,
        file_period_s=params.file_period_s,
    )
    return out


def _run_modes(
    session: Session, cfg: BenchConfig, measure_overhead: Callable[..., Any]
) -> tuple[dict[str, list[Any]], dict[str, str]]:
    """Every mode's costs (:func:`~cocarry.app.telemetry.cost.measure_overhead`), and the
    error of each mode that failed (the others go on: e.g. no rerun CLI for ``serve``)."""
    from ...telemetry.params import TelemetryParams

    runs: dict[str, list[Any]] = {mode: [] for mode in TELEMETRY_MODES}
    errors: dict[str, str] = {}
    names = list(TELEMETRY_MODES)
    for k in range(max(1, cfg.telemetry_repeats)):
        for mode in names if k % 2 == 0 else names[::-1]:
            if mode in errors:
                continue
            live, record = TELEMETRY_MODES[mode]
            try:
                cost = measure_overhead(
                    cfg.telemetry_sim_s,
                    session=session,
                    params=TelemetryParams(live=live),  # type: ignore[arg-type]
                    record=record,
                )
            except Exception as error:
                errors[mode] = f"{type(error).__name__}: {error}"
                continue
            runs[mode].append(cost)
    return runs, errors


def _mode_entry(costs: list[Any]) -> dict[str, Any]:
    """Medians of one mode's runs (``ratios``: every run's ratio to the control loop)."""
    return {
        "ms_per_sim_s": median_of([c.telemetry_ms_per_sim_s for c in costs]),
        "control_ms_per_sim_s": median_of([c.control_ms_per_sim_s for c in costs]),
        "ratio_to_control": median_of([c.ratio for c in costs]),
        "ratios": [c.ratio for c in costs],
        "file_bytes_per_sim_s": median_of([c.file_bytes / c.sim_s for c in costs]),
        "startup_ms": median_of([1e3 * c.startup_cpu_s for c in costs]),
        "close_ms": median_of([1e3 * c.close_cpu_s for c in costs]),
        "sim_s": costs[0].sim_s,
        "n": len(costs),
    }
