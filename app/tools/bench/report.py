"""The report's derived figures (ratios, breakdown, targets) and its human-readable table."""

from __future__ import annotations

import math
from typing import Any

from ....scenes.objects import PRESET_NAMES
from .config import TARGETS
from .stats import median

__all__ = ["add_ratios_and_targets", "format_report"]

_W0 = 32
"""Width of the table's label column [characters]."""

_STEP_ROWS = (
    ("mj_step (physics)", "mj_step"),
    ("  mj_step after solve_ik (peer)", "mj_step_in_peer"),
    ("bare QP (daqp.solve)", "qp"),
    ("whole-body compute", "whole_body"),
    ("ACI update (wrench+adm+ref)", "aci"),
    ("full cycle (Session.step)", "full"),
    ("peer: mink solve_ik + mj_step", "peer"),
    ("peer: plain-mink WBC + mj_step", "peer_plain"),
)
"""Label and key of each per-step row of the table."""


# ---------------------------------------------------------------------------- derived figures
def add_ratios_and_targets(report: dict[str, Any]) -> None:
    """Add ``ratios``, ``breakdown`` and ``targets`` to ``report`` (from its medians)."""
    section = report.get("presets", {})
    if not isinstance(section, dict) or "error" in section:
        section = {}  # the whole section failed: its error is reported, nothing to derive
    presets = {name: r for name, r in section.items() if isinstance(r, dict) and "error" not in r}
    ratios: dict[str, dict[str, float]] = {
        "full_over_physics_qp": {},
        "full_over_peer": {},
        "full_over_peer_plain": {},
    }
    for name, r in presets.items():
        full = median(r["full"])
        ratios["full_over_physics_qp"][name] = full / (median(r["mj_step"]) + median(r["qp"]))
        ratios["full_over_peer"][name] = full / median(r["peer"])
        ratios["full_over_peer_plain"][name] = full / median(r["peer_plain"])
    report["ratios"] = ratios
    report["breakdown"] = {
        name: {
            "physics_us": median(r["mj_step"]),
            "whole_body_us": median(r["whole_body"]),
            "qp_us": median(r["qp"]),
            "aci_us": median(r["aci"]),
            "rest_us": median(r["full"])
            - median(r["mj_step"])
            - median(r["whole_body"])
            - median(r["aci"]),
        }
        for name, r in presets.items()
    }
    report["targets"] = _targets(report, ratios)


def _targets(report: dict[str, Any], ratios: dict[str, dict[str, float]]) -> list[dict[str, Any]]:
    """Each figure with a target: ``{name, value, limit, kind ("max"|"min"), ok}``."""
    targets = []

    def add(name: str, value: float, limit: float, upper: bool) -> None:
        ok = value <= limit if upper else value >= limit
        targets.append(
            {
                "name": name,
                "value": value,
                "limit": limit,
                "kind": "max" if upper else "min",
                "ok": bool(ok and math.isfinite(value)),
            }
        )

    for name, value in ratios["full_over_physics_qp"].items():
        add(f"full_over_physics_qp.{name}", value, TARGETS["full_over_physics_qp"], True)
    for name, value in ratios["full_over_peer"].items():
        add(f"full_over_peer.{name}", value, TARGETS["full_over_peer"], True)
    rtf = report.get("rtf", {})
    for key in ("rigid", "partial", "rope_n40"):
        if isinstance(rtf.get(key), float):
            add(f"rtf.{key}", rtf[key], TARGETS[f"rtf_{key}"], False)
    for key in ("rigid", "partial", "rope_n40"):
        if isinstance(rtf.get("cpu", {}).get(key), float):
            add(f"rtf_cpu.{key}", rtf["cpu"][key], TARGETS[f"rtf_{key}"], False)
    sw = report.get("switch", {})
    if "object_preset_max_us" in sw:
        add("switch.object_preset_max_ms", sw["object_preset_max_us"] / 1e3,
            TARGETS["object_switch_ms"], True)  # fmt: skip
    if "object_rebuild" in sw:
        add("switch.object_rebuild_median_ms", sw["object_rebuild"]["median_us"] / 1e3,
            TARGETS["object_switch_ms"], True)  # fmt: skip
    for mode, entry in report.get("telemetry", {}).get("modes", {}).items():
        if "ratio_to_control" in entry:
            add(f"telemetry.{mode}", entry["ratio_to_control"], TARGETS["telemetry_ratio"], True)
    startup = report.get("startup", {})
    if "cli_help_over_bare_import" in startup:
        add("startup.cli_help_over_bare_import", startup["cli_help_over_bare_import"],
            TARGETS["cli_help_over_bare_import"], True)  # fmt: skip
    crowd = report.get("interactive_crowd", {})
    if "cpu_cores" in crowd:
        add("interactive_crowd.cpu_cores", crowd["cpu_cores"], TARGETS["crowd_cpu_cores"], True)
        add("interactive_crowd.rtf", crowd["rtf"], TARGETS["crowd_rtf"], False)
    twin = report.get("interactive_twin", {})
    if "cpu_cores" in twin:
        add("interactive_twin.cpu_cores", twin["cpu_cores"], TARGETS["twin_cpu_cores"], True)
        add("interactive_twin.rtf", twin["rtf"], TARGETS["twin_rtf"], False)
    return targets


# ---------------------------------------------------------------------------- the table
def _cell(entry: Any, scale: float = 1.0) -> str:
    """``median / p95`` of a stats entry (times ``scale``), ``-`` for none."""
    if not isinstance(entry, dict) or "median_us" not in entry:
        return "-"
    return f"{entry['median_us'] * scale:.1f} / {entry['p95_us'] * scale:.1f}"


def format_report(report: dict[str, Any]) -> str:
    """The human-readable table of a :func:`~.run.run_bench` report."""
    meta = report["meta"]
    lines = _header(meta)
    lines += _per_step_table(report)
    lines.append("")
    lines += _section_lines(report)
    lines.append("")
    lines.append("targets:")
    for t in report.get("targets", []):
        rel = "<=" if t["kind"] == "max" else ">="
        lines.append(
            f"  {'ok  ' if t['ok'] else 'MISS'} {t['name']:<36s} {t['value']:9.2f} {rel} "
            f"{t['limit']:g}"
        )
    lines.append(f"({meta.get('wall_s', math.nan):.1f} s)")
    return "\n".join(lines)


def _header(meta: dict[str, Any]) -> list[str]:
    """The machine line and the per-step table's title."""
    mach = meta["machine"]
    v = mach["versions"]
    return [
        f"cocarry bench{' --quick' if meta['quick'] else ''}: {mach['cpus']} CPUs, load "
        f"{mach['load_avg'][0]:.1f} -> {mach.get('load_avg_after', [math.nan])[0]:.1f}, "
        f"python {mach['python']}, mujoco {v['mujoco']}, mink {v['mink']}, daqp {v['daqp']}",
        "",
        "per control step, median / p95 [us]  (same states, blocks of 50 steps)",
    ]


def _per_step_table(report: dict[str, Any]) -> list[str]:
    """One column per preset: the per-step rows, the ratios, the rest, the real-time factors."""
    presets = report.get("presets", {})
    names = [n for n in PRESET_NAMES if n in presets and "error" not in presets[n]]
    lines = [" " * _W0 + "".join(f"{n:>18s}" for n in names)]
    for label, key in _STEP_ROWS:
        lines.append(f"{label:<{_W0}s}" + "".join(f"{_cell(presets[n][key]):>18s}" for n in names))
    if "error" in presets:
        lines.append(f"  presets: {presets['error']}")
    ratios = report.get("ratios", {})
    for key, label in (
        ("full_over_physics_qp", f"full / (mj_step + QP)  [<= {TARGETS['full_over_physics_qp']}]"),
        ("full_over_peer", f"full / peer  [<= {TARGETS['full_over_peer']}]"),
        ("full_over_peer_plain", "full / plain-mink peer"),
    ):
        vals = ratios.get(key, {})
        lines.append(f"{label:<{_W0}s}" + "".join(f"{vals.get(n, math.nan):>18.2f}" for n in names))
    breakdown = report.get("breakdown", {})
    lines.append(
        f"{'rest = full - mj - WBC - ACI':<{_W0}s}"
        + "".join(f"{breakdown.get(n, {}).get('rest_us', math.nan):>18.1f}" for n in names)
    )
    rtf = report.get("rtf", {})
    rtf_cpu = rtf.get("cpu", {})
    lines.append(
        f"{'headless RTF @ 500 Hz (wall)':<{_W0}s}"
        + "".join(f"{rtf.get(n, math.nan):>18.1f}" for n in names)
        + (f"   rope N=40: {rtf['rope_n40']:.1f}" if isinstance(rtf.get("rope_n40"), float) else "")
    )
    rtf_fresh = rtf.get("fresh", {})
    lines.append(
        f"{'  a new session, in turns (wall)':<{_W0}s}"
        + "".join(f"{rtf_fresh.get(n, math.nan):>18.1f}" for n in names)
    )
    lines.append(
        f"{'headless RTF (sim / CPU time)':<{_W0}s}"
        + "".join(f"{rtf_cpu.get(n, math.nan):>18.1f}" for n in names)
        + (f"   rope N=40: {rtf_cpu['rope_n40']:.1f}" if "rope_n40" in rtf_cpu else "")
    )
    return lines


def _section_lines(report: dict[str, Any]) -> list[str]:
    """One line each for the start-up, the rope scan, the switches, the render, telemetry, the
    interactive runs, and the error of each failed section."""
    lines = []
    startup = report.get("startup", {})
    if "cli_help_s" in startup:
        lines.append(
            f"start-up [s] (fresh processes, median of {startup['n']}): cocarry --help "
            f"{startup['cli_help_s']:.2f}, cocarry trial --help {startup['trial_help_s']:.2f}, "
            f"import mujoco, numpy {startup['bare_import_s']:.2f} "
            f"(--help / bare import {startup['cli_help_over_bare_import']:.2f})"
        )
    if "kernel_compile_s" in startup:
        lines.append(
            f"compiled kernels (numba) warm-up in a fresh process [s]: empty cache (compile) "
            f"{startup['kernel_compile_s']:.2f}, cached {startup['kernel_cached_s']:.2f}; "
            f"memory it adds (peak RSS) {startup['kernel_rss_mb']:.0f} MB"
        )
    chain = report.get("chain", {})
    if chain and "error" not in chain:
        lines.append(
            "mj_step, rope by segment count [us]: "
            + ", ".join(f"N={k[6:]} {_cell(e)}" for k, e in chain.items())
        )
    sw = report.get("switch", {})
    if "object_preset" in sw:
        lines.append(
            f"switch latency [ms] (median / p95): object preset {_cell(sw['object_preset'], 1e-3)}"
            f" (max {sw['object_preset_max_us'] / 1e3:.1f}), controller "
            f"{_cell(sw['controller'], 1e-3)}, object rebuild {_cell(sw['object_rebuild'], 1e-3)}"
        )
    render = report.get("render", {})
    if "clients_0" in render:
        lines.append(
            "viser render per frame [us] (render_once median / p95; CPU all threads): "
            + ", ".join(
                f"{k[8:]} clients {_cell(e)}; {e['cpu_per_frame_us']:.0f}"
                for k, e in render.items()
            )
        )
    for mode, entry in report.get("telemetry", {}).get("modes", {}).items():
        if "ms_per_sim_s" in entry:
            lines.append(
                f"rerun telemetry ({mode}): {entry['ms_per_sim_s']:.1f} ms CPU per simulated s "
                f"({100 * entry['ratio_to_control']:.1f} % of the control loop, median of "
                f"{entry['n']}), {entry['file_bytes_per_sim_s'] / 1e3:.0f} kB/s of recording; "
                f"once: start-up {entry['startup_ms']:.0f} ms, close {entry['close_ms']:.0f} ms"
            )
        else:
            lines.append(f"rerun telemetry ({mode}): {entry.get('error', '?')}")
    lines += _interactive_lines(report)
    sections = (
        "startup",
        "chain",
        "rtf",
        "switch",
        "render",
        "telemetry",
        "interactive",
        "interactive_crowd",
        "interactive_twin",
    )
    for name in sections:
        entry = report.get(name)
        if isinstance(entry, dict) and "error" in entry:
            lines.append(f"{name}: {entry['error']}")
    return lines


def _interactive_lines(report: dict[str, Any]) -> list[str]:
    """The interactive runs: one world, then twin mode (both worlds stepped and recorded)."""
    lines = []
    for key, what in (
        ("interactive", "interactive demo (runner + 30 Hz render + 1 client + rerun recording)"),
        ("interactive_crowd", "interactive demo, 3 clients, rerun serving and recording"),
        ("interactive_twin", "interactive demo, twin mode (both worlds stepped and recorded)"),
    ):
        entry = report.get(key, {})
        if "rtf" not in entry:
            continue
        twin = ""
        if "twin_steps" in entry:
            twin = (
                f", twin {entry['twin']} stepped {entry['twin_steps']} of "
                f"{entry['steps']} steps ({entry['twin_errors']} errors)"
            )
        lines.append(
            f"{what}: RTF {entry['rtf']:.2f}, control {entry['control_rate_hz']:.0f} Hz, "
            f"render {entry['render_hz']:.1f} Hz, CPU {entry['cpu_cores']:.2f} cores "
            f"(file writer {entry['writer_cpu_cores']:.2f}), "
            f"{entry['deadline_misses']} deadline misses{twin}"
        )
    return lines
