"""One benchmark run: every section in order, each failure kept to its own section.

The sections that need viser or rerun (render, telemetry, interactive) import them when they
run, so the headless sections measure a process that has not loaded them.
"""

from __future__ import annotations

import dataclasses
import os
import platform
import time
from collections.abc import Callable
from typing import Any

from ....scenes.objects import PRESET_NAMES
from ...core import commands as cmd
from ...core.session import Session
from .config import SCHEMA_VERSION, BenchConfig
from .control import bench_preset
from .motion import new_session
from .physics import bench_chain, bench_switches, real_time_factors, rope
from .report import add_ratios_and_targets
from .startup import bench_startup

__all__ = ["run_bench"]


def run_bench(cfg: BenchConfig | None = None, log: Callable[[str], None] | None = None) -> dict:
    """Run every section; returns the report (the JSON written by ``--json``).

    Keys (durations in microseconds; ``{median_us, p95_us, n}`` is a *stats* entry):

    * ``schema``: 1. ``meta``: ``quick``, ``config`` (:class:`BenchConfig`), ``machine``
      (``cpus``, ``load_avg`` before and after, ``python``, versions of mujoco, mink, daqp,
      numpy, viser, rerun), ``wall_s`` and ``section_s`` (seconds per section).
    * ``startup``: median wall times [s] of fresh processes, ``cli_help_s`` (``cocarry
      --help``), ``trial_help_s`` (``cocarry trial --help``), ``bare_import_s`` (``python -c
      "import mujoco, numpy"``), ``cli_help_over_bare_import``,
      ``trial_help_over_bare_import``, ``n``, ``samples``, ``cli``, ``kernel_compile_s``,
      ``kernel_cached_s`` (the whole-body kernel's warm-up, empty and filled numba cache) and
      ``kernel_rss_mb`` (the memory it adds)
      (:mod:`.startup`).
    * ``presets.<preset>`` for rigid, partial, rope: stats entries ``full``
      (``Session.step``), ``mj_step`` (physics of one control period on a copy of the state),
      ``qp`` (the bare ``daqp.solve`` call), ``whole_body`` (``WholeBodyController.compute``),
      ``aci`` (wrench pipeline + collaborative controller update), ``wrench`` (its wrench
      part), ``peer`` (mink's examples: ``solve_ik`` + set-points + ``mj_step``),
      ``mj_step_in_peer`` (the physics part of ``peer``: ``mj_step`` right after Python
      control code, with colder caches than in the ``mj_step`` loop),
      ``peer_plain`` (``PlainMinkWholeBody.compute`` + set-points + ``mj_step``); ``state``
      (``resets``, ``safety_state``, ``qp_ok``, ``nq`` at the end: the run was a normal one).
    * ``chain.rope_n<N>``: stats of ``mj_step`` with a rope of N = 10, 20, 40 segments.
    * ``rtf.<preset>`` and ``rtf.rope_n40``: headless real-time factor at 500 Hz [-]
      (simulated / wall time); ``rtf.cpu.<same keys>``: simulated / CPU time of the stepping
      thread (the wall figure on a free core; on a loaded machine the wall one is lower);
      ``rtf.fresh.<preset>``: the wall figure of a new session (the others reuse the
      per-preset section's sessions), stepped in turns with the reused one
      (:func:`~.physics.real_time_factors`): the two agree when reuse costs nothing;
      ``rtf.rope_n40_nq``.
    * ``switch``: stats ``object_preset`` (rigid/partial/rope, a runtime parameter change),
      ``object_preset_max_us``, ``controller`` (aci <-> admittance), ``object_rebuild``
      (a rope of another segment count: the model is rebuilt).
    * ``render.clients_<0|1|3>``: stats of ``DemoUI.render_once`` plus ``cpu_per_frame_us``
      (process CPU of all threads per frame, the session's steps subtracted).
    * ``telemetry``: ``modes.<record|serve|serve_record>`` (recording alone, the served web
      viewer alone, both), each with medians over ``telemetry_repeats`` runs:
      ``ms_per_sim_s`` (steady-state telemetry CPU per simulated second, rerun's threads
      included), ``control_ms_per_sim_s``, ``ratio_to_control`` (``ratios``: every run),
      ``file_bytes_per_sim_s``, ``startup_ms`` and ``close_ms`` (one-off CPU of opening and of
      closing the outputs, all threads), ``sim_s``, ``n``; the record-only entry's keys also
      at the top level; the rates and periods used (``scalar_rate_hz``, ``pose_rate_hz``,
      ``live_period_s``, ``live_3d_period_s``, ``file_period_s``).
    * ``interactive`` (full run only): the demo in one world: ``rtf``, ``control_rate_hz``,
      ``render_hz``, ``cpu_cores`` (this process and the recording's file writer child),
      ``writer_cpu_cores``, ``deadline_misses``, ``steps``, ``wall_s``
      (:func:`~.interactive.run_demo`).
    * ``interactive_crowd`` (full run only): the same with three clients and rerun serving
      its web viewer and recording; also ``clients`` and ``serve``.
    * ``interactive_twin`` (full run only): the same in twin mode (leader ACI, twin
      admittance, both recorded), plus ``twin``, ``twin_steps`` (== ``steps``) and
      ``twin_errors``.
    * ``ratios``: ``full_over_physics_qp``, ``full_over_peer``, ``full_over_peer_plain``,
      each per preset (medians of the same run).
    * ``breakdown.<preset>``: medians ``physics_us``, ``whole_body_us`` (QP included),
      ``qp_us``, ``aci_us`` and ``rest_us`` = full - physics - whole body - ACI (MoCap,
      safety, set-points, divergence check, step log, commands).
    * ``targets``: list of ``{name, value, limit, kind ("max"|"min"), ok}``.

    A section that fails holds ``{"error": "..."}`` instead.
    """
    cfg = BenchConfig.full() if cfg is None else cfg
    say = log if log is not None else (lambda _text: None)
    t_start = time.perf_counter()
    report: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "meta": {
            "quick": cfg.label == "quick",
            "config": dataclasses.asdict(cfg),
            "machine": _machine(),
            "section_s": {},
        },
    }
    sections = _Sections(cfg, say)
    say("start-up: cocarry --help, cocarry trial --help, import mujoco, numpy")
    _section(report, "startup", lambda: bench_startup(cfg.startup_repeats))
    _section(report, "presets", sections.presets)
    _section(report, "chain", sections.chains)
    _section(report, "rtf", sections.rtfs)
    _section(report, "switch", sections.switches)
    _section(report, "render", sections.render)
    _section(report, "telemetry", sections.telemetry)
    if cfg.interactive_s > 0:
        from .interactive import bench_interactive, bench_interactive_crowd, bench_interactive_twin

        say("interactive demo")
        _section(report, "interactive", lambda: bench_interactive(cfg))
        say("interactive demo, 3 clients, rerun serving and recording")
        _section(report, "interactive_crowd", lambda: bench_interactive_crowd(cfg))
        say("interactive demo, twin mode")
        _section(report, "interactive_twin", lambda: bench_interactive_twin(cfg))
    add_ratios_and_targets(report)
    report["meta"]["machine"]["load_avg_after"] = list(os.getloadavg())
    report["meta"]["wall_s"] = round(time.perf_counter() - t_start, 2)
    return report


class _Sections:
    """The sections of one run; the per-preset sessions of the first are reused by the next."""

    def __init__(self, cfg: BenchConfig, say: Callable[[str], None]) -> None:
        self.cfg = cfg
        self.say = say
        self.sessions: dict[str, Session] = {}

    def _session(self, preset: str) -> Session:
        """The preset's session of the per-preset section, or a new one if that failed."""
        return self.sessions.get(preset) or new_session(preset, self.cfg.settle_s)

    def presets(self) -> dict[str, Any]:
        out = {}
        for preset in PRESET_NAMES:
            self.say(f"control cycle: {preset}")
            self.sessions[preset] = new_session(preset, self.cfg.settle_s)
            out[preset] = bench_preset(self.sessions[preset], self.cfg)
        return out

    def chains(self) -> dict[str, Any]:
        cfg = self.cfg
        out = {}
        for n in cfg.segment_counts:
            self.say(f"mj_step: rope with {n} segments")
            out[f"rope_n{n}"] = bench_chain(n, cfg.chain_steps, max(50, cfg.chain_steps // 5))
        return out

    def rtfs(self) -> dict[str, Any]:
        sim_s = self.cfg.rtf_sim_s
        out: dict[str, Any] = {"cpu": {}, "fresh": {}}
        for preset in PRESET_NAMES:
            self.say(f"real-time factor: {preset}, reused and new session in turns")
            fresh = new_session(preset, self.cfg.settle_s)
            reused, new = real_time_factors([self._session(preset), fresh], sim_s)
            out[preset], out["cpu"][preset] = reused
            out["fresh"][preset] = new[0]
        self.say("real-time factor: rope with 40 segments")
        rope40 = self._session("rope")
        rope40.submit(cmd.SetObject(rope(40)))
        rope40.step()
        [(out["rope_n40"], out["cpu"]["rope_n40"])] = real_time_factors([rope40], sim_s)
        out["rope_n40_nq"] = int(rope40.model.nq)
        return out

    def switches(self) -> dict[str, Any]:
        self.say("switch latency")
        return bench_switches(self._session("partial"), self.cfg)

    def render(self) -> dict[str, Any]:
        self.say("viser render cost")
        from .render import bench_render

        return bench_render(self._session("rigid"), self.cfg)

    def telemetry(self) -> dict[str, Any]:
        self.say("rerun telemetry cost")
        from .telemetry import bench_telemetry

        return bench_telemetry(self._session("rigid"), self.cfg)


def _section(report: dict[str, Any], name: str, fn: Callable[[], Any]) -> None:
    """``report[name] = fn()``, or ``{"error": ...}`` if it raised (the other sections go on);
    its wall time into ``meta.section_s`` [s]."""
    t0 = time.perf_counter()
    try:
        report[name] = fn()
    except Exception as error:
        report[name] = {"error": f"{type(error).__name__}: {error}"}
    report["meta"]["section_s"][name] = round(time.perf_counter() - t0, 2)


def _machine() -> dict[str, Any]:
    """CPU count, load, Python, platform and the versions of the measured libraries."""
    from importlib import metadata

    versions = {}
    for dist in ("mujoco", "mink", "daqp", "numpy", "viser", "rerun-sdk"):
        try:
            versions[dist.removesuffix("-sdk")] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist.removesuffix("-sdk")] = "missing"
    return {
        "cpus": os.cpu_count(),
        "load_avg": list(os.getloadavg()),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
    }
