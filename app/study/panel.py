"""The viser "Study" panel: :class:`cocarry.app.study.mode.StudyMode` in the browser, blind.

:func:`attach_study` puts the panel on a running :class:`cocarry.app.web.demo.Demo` without changing
:mod:`app.ui`: the panel is a folder at the top of the same server-level GUI (every browser
sees the same protocol), plus a few scene nodes under ``/study`` (the whole path, the start
zone, the sub-movement under way and the corner to reach).

Blinding. While a study is attached, the demo's own panel must not tell which controller
runs, so the panel

* hands :class:`~web.panel.DemoUI` a :class:`BlindSession` instead of the session: its snapshots
  carry the blind label (``A``/``B``) as the controller, alpha = 0 (the object keeps one colour:
  the admittance controller's alpha is always 0, the ACI's is not) and ``v_adm = v_d = 0``, and
  its notices name controllers by their labels; commands that would change the protocol
  (controller, object, tuning, reset, tare) are dropped, the hand target and pause pass;
* hides and disables the controller dropdown, whose options become one neutral entry (so not
  even its hidden value or options name a controller), the object and tuning controls, the
  status line (it shows alpha), the live charts, the help (it explains the controllers), the
  velocity arrows and the alpha label in the scene, and runs the simulation at 1× speed.

:meth:`StudyPanel.close` restores all of it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import os
import sys
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import viser

from ..core import commands as cmd
from ..core.session import SessionParams
from ..core.snapshot import Snapshot
from .mode import (
    LIKERT_ANCHORS,
    LIKERT_STATEMENTS,
    RULES_MARKDOWN,
    TLX_PAIRS,
    TLX_STEP,
    TLX_SUBSCALES,
    QuestionnaireError,
    StudyMode,
    StudyModeParams,
    StudyView,
    blind_text,
)

__all__ = [
    "BLIND_OPTION",
    "BLOCKED_COMMANDS",
    "LIKERT_OPTIONS",
    "TLX_OPTIONS",
    "UNANSWERED",
    "BlindSession",
    "StudyPanel",
    "attach_study",
    "blind_snapshot",
    "blind_text",
    "run_study_demo",
]

_LOG = logging.getLogger(__name__)

UNANSWERED = "—"
"""The option every questionnaire item starts at (rejected on submit)."""
LIKERT_OPTIONS: tuple[str, ...] = (
    UNANSWERED,
    *(f"{i} {anchor}" for i, anchor in enumerate(LIKERT_ANCHORS, start=1)),
)
"""Likert dropdown: unanswered, then ``1 strongly disagree`` … ``7 strongly agree``."""
TLX_OPTIONS: tuple[str, ...] = (UNANSWERED, *(str(v) for v in range(0, 101, TLX_STEP)))
"""NASA-TLX dropdown: unanswered, then 0, 5, …, 100."""
BLIND_OPTION = "(hidden during the study)"
"""The controller dropdown's only option while a study is attached."""

BLOCKED_COMMANDS: tuple[type, ...] = (
    cmd.SetController,
    cmd.SetObject,
    cmd.SetDeformability,
    cmd.SetAdmittance,
    cmd.SetReference,
    cmd.SetTrackingGain,
    cmd.SetHumanArm,
    cmd.SetMocap,
    cmd.Reset,
    cmd.Tare,
)
"""Commands from the demo panel that a :class:`BlindSession` drops (the study sets these)."""

_HIDDEN_HANDLES = (
    "status",
    "object_dropdown",
    "deformability_slider",
    "controller_dropdown",
    "reset_button",
    "tare_button",
    "speed_dropdown",
    "arrows_checkbox",
    "mass_slider",
    "damping_slider",
    "window_slider",
    "eps_number",
    "k_trans_slider",
    "k_rot_slider",
    "arm_stiffness_slider",
    "arm_damping_slider",
    "mocap_slider",
    "alpha_plot",
    "force_plot",
)
_KEPT_FOLDERS = ("Simulation",)  # its Pause button stays; the rest of it is hidden


def blind_snapshot(snap: Snapshot, labels: Mapping[str, str]) -> Snapshot:
    """A snapshot that does not tell the controller: label, alpha 0, no v_adm/v_d, notices
    with labels instead of names."""
    zero = np.zeros(3)
    return dataclasses.replace(
        snap,
        controller=labels.get(snap.controller, "?"),
        alpha=0.0,
        v_adm=zero,
        v_d=zero.copy(),
        notices=tuple(blind_text(n, labels) for n in snap.notices),
    )


class BlindSession:
    """The session as :class:`~web.panel.DemoUI` sees it during a study (see the module docstring).

    Args:
        session: The real session.
        labels: Returns the current ``{controller: label}`` mapping.
    """

    def __init__(self, session: Any, labels: Callable[[], Mapping[str, str]]) -> None:
        self.inner = session
        self._labels = labels
        self.dropped = 0
        """Commands dropped so far."""

    @property
    def model(self) -> Any:
        """The session's current model (for rendering)."""
        return self.inner.model

    def submit(self, command: cmd.Command) -> None:
        """Forward the hand target and pause; drop what would change the protocol."""
        if isinstance(command, BLOCKED_COMMANDS):
            self.dropped += 1
            return
        self.inner.submit(command)

    def latest(self) -> Snapshot:
        """The latest snapshot, blinded."""
        return blind_snapshot(self.inner.latest(), self._labels())


@dataclasses.dataclass
class _Saved:
    handle: Any
    visible: bool
    disabled: bool | None


class StudyPanel:
    """The study's panel on a demo's viser server (see the module docstring).

    Args:
        server: The demo's server.
        ui: The demo's :class:`~cocarry.app.web.panel.DemoUI` (blinded while attached).
        study: The protocol.
        set_speed: The runner's speed setter (the study runs at 1×); None: leave it.
        poll_hz: How often the panel polls the study and refreshes [Hz].
        owns_study: :meth:`close` also closes ``study``.

    :meth:`start` runs the polling thread; tests may call :meth:`refresh` instead.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        ui: Any,
        study: StudyMode,
        set_speed: Callable[[float], None] | None = None,
        poll_hz: float = 20.0,
        owns_study: bool = False,
    ) -> None:
        if not 1.0 <= poll_hz <= 100.0:
            raise ValueError(f"poll_hz must be in [1, 100] Hz, got {poll_hz}")
        self.server = server
        self.ui = ui
        self.study = study
        self.poll_hz = float(poll_hz)
        self._owns_study = owns_study
        self._set_speed = set_speed
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._cache: dict[tuple[int, str], Any] = {}
        self._last_state = ""
        self._error_text = ""
        self.refresh_errors = 0
        self._saved: list[_Saved] = []
        self._saved_options: tuple[str, ...] | None = None
        self._real_session: Any = None
        self._closed = False
        self._blind()
        self._build_panel()
        self._build_scene()
        self.refresh()

    # ------------------------------------------------------------------ blinding
    def _hide(self, handle: Any) -> None:
        if handle is None:
            return
        disabled = getattr(handle, "disabled", None) if hasattr(handle, "disabled") else None
        self._saved.append(_Saved(handle, bool(handle.visible), disabled))
        handle.visible = False
        if disabled is not None:
            with contextlib.suppress(AssertionError, AttributeError):  # button groups
                handle.disabled = True

    def _demo_folders(self) -> list[Any]:
        """The demo panel's folders (:attr:`cocarry.app.web.panel.DemoUI.folders`)."""
        return list(getattr(self.ui, "folders", {}).values())

    def _blind(self) -> None:
        ui = self.ui
        self._real_session = ui.session
        ui.session = BlindSession(self._real_session, lambda: self.study.labels)
        for folder in self._demo_folders():
            if folder.label not in _KEPT_FOLDERS:
                self._hide(folder)
        for name in _HIDDEN_HANDLES:
            self._hide(getattr(ui, name, None))
        self._hide(getattr(ui, "alpha_label", None))
        dropdown = getattr(ui, "controller_dropdown", None)
        if dropdown is not None:
            self._saved_options = tuple(dropdown.options)
            dropdown.options = (BLIND_OPTION,)  # its value follows: no controller name left
        arrows = getattr(ui, "arrows_checkbox", None)
        if arrows is not None:
            arrows.value = False
        if self._set_speed is not None:
            self._set_speed(1.0)

    def _unblind(self) -> None:
        dropdown = getattr(self.ui, "controller_dropdown", None)
        if dropdown is not None and self._saved_options is not None:
            dropdown.options = self._saved_options  # fires a SetController the proxy drops
        for saved in reversed(self._saved):
            try:
                saved.handle.visible = saved.visible
                if saved.disabled is not None:
                    saved.handle.disabled = saved.disabled
            except Exception:  # a handle removed meanwhile
                _LOG.debug("could not restore a hidden handle", exc_info=True)
        self._saved.clear()
        if self._real_session is not None:
            self.ui.session = self._real_session

    # ------------------------------------------------------------------ the panel
    def _build_panel(self) -> None:
        gui = self.server.gui
        p = self.study.params
        self.folder = gui.add_folder("Study", order=-1000.0)
        with self.folder:
            self.message = gui.add_markdown("…")
            self.progress_bar = gui.add_progress_bar(0.0, visible=False)
            self.detail = gui.add_markdown("", visible=False)
            self.error_md = gui.add_markdown("", visible=False)
            self.id_text = gui.add_text(
                "Participant ID", "", hint="anonymous ID: P and 2-3 digits, e.g. P01 (no names)"
            )
            self.begin_button = gui.add_button("Start / resume", icon=viser.Icon.PLAYER_PLAY)
            self.rules_md = gui.add_markdown(RULES_MARKDOWN, visible=False)
            self.rules_button = gui.add_button("Start", visible=False)
            self.again_button = gui.add_button("Another familiarisation run", visible=False)
            self.continue_button = gui.add_button("Continue", visible=False)
            self.next_button = gui.add_button("Next trial", visible=False)
            self.q_folder = gui.add_folder("Questionnaire", visible=False)
            with self.q_folder:
                self.q_intro = gui.add_markdown("")
                gui.add_markdown(
                    "**Part 1.** How much do you agree? (1 strongly disagree … 7 strongly agree)"
                )
                self.likert: list[Any] = []
                for i, statement in enumerate(LIKERT_STATEMENTS, start=1):
                    gui.add_markdown(f"**Q{i}.** {statement}")
                    self.likert.append(
                        gui.add_dropdown(f"Q{i}", LIKERT_OPTIONS, initial_value=UNANSWERED)
                    )
                gui.add_markdown(
                    "**Part 2. NASA-TLX.** Rate 0 … 100 (steps of 5) for the runs you just did."
                )
                self.tlx: list[Any] = []
                for _key, title, question in TLX_SUBSCALES:
                    gui.add_markdown(f"**{title}.** {question}")
                    self.tlx.append(gui.add_dropdown(title, TLX_OPTIONS, initial_value=UNANSWERED))
                self.pairs: list[Any] = []
                if p.tlx_weighting:
                    gui.add_markdown(
                        "**Part 3.** For each pair: which one contributed more to the workload?"
                    )
                    for n, (a, b) in enumerate(TLX_PAIRS, start=1):
                        ta, tb = TLX_SUBSCALES[a][1], TLX_SUBSCALES[b][1]
                        short = f"{n}. {ta.split()[0]} or {tb.split()[0]}"
                        self.pairs.append(
                            gui.add_dropdown(short, (UNANSWERED, ta, tb), initial_value=UNANSWERED)
                        )
                self.q_error_md = gui.add_markdown("", visible=False)  # next to Submit
                self.submit_button = gui.add_button("Submit", icon=viser.Icon.CHECK)
            with gui.add_folder("Experimenter", expand_by_default=False):
                self.status_md = gui.add_markdown("")
                self.abort_button = gui.add_button(
                    "Abort this run (it is redone)", icon=viser.Icon.X, disabled=True
                )
                self.end_button = gui.add_button("End participant session", disabled=True)
                gui.add_markdown(f"Files: `{self.study.directory}`")
        self.begin_button.on_click(self._guarded(self._on_begin))
        self.rules_button.on_click(self._guarded(lambda: self.study.accept_rules()))
        self.again_button.on_click(self._guarded(lambda: self.study.again()))
        self.continue_button.on_click(self._guarded(lambda: self.study.next()))
        self.next_button.on_click(self._guarded(lambda: self.study.next()))
        self.submit_button.on_click(self._guarded(self._on_submit))
        self.abort_button.on_click(self._guarded(lambda: self.study.abort_trial()))
        self.end_button.on_click(self._guarded(lambda: self.study.end_participant()))

    def _guarded(self, fn: Callable[[], None]) -> Callable[[Any], None]:
        """A click callback: run ``fn``, show a refusal in the panel, never raise into viser."""

        def wrapped(_event: Any) -> None:
            try:
                fn()
                self._error_text = ""
            except (ValueError, RuntimeError) as error:
                self._show_error(str(error))
            except Exception as error:  # pragma: no cover - a bug: say so, keep running
                _LOG.exception("study panel callback failed")
                self._show_error(f"internal error: {type(error).__name__}: {error}")
            self.refresh(poll=False)

        return wrapped

    def _show_error(self, text: str) -> None:
        """Show a refusal until the next successful action or change of state."""
        self._error_text = f"⚠ {blind_text(text, self.study.labels)}"

    def _on_begin(self) -> None:
        text = str(self.id_text.value)
        try:
            self.study.begin(text)
        except ValueError:
            self.id_text.value = ""  # whatever was typed (maybe a name) does not stay on screen
            raise

    def _on_submit(self) -> None:
        try:
            self.study.submit_questionnaire(
                [h.value for h in self.likert],
                [h.value for h in self.tlx],
                [h.value for h in self.pairs] if self.pairs else None,
            )
        except QuestionnaireError as error:
            raise ValueError(f"not submitted: {error}") from error

    def _reset_questionnaire(self) -> None:
        for h in (*self.likert, *self.tlx, *self.pairs):
            h.value = UNANSWERED

    # ------------------------------------------------------------------ the scene
    def _build_scene(self) -> None:
        scene = self.server.scene
        zero = np.zeros((1, 2, 3), dtype=np.float32)
        self.path_line = scene.add_line_segments(
            "/study/path", zero, colors=(60, 60, 60), thickness=0.004, visible=False
        )
        self.segment_line = scene.add_line_segments(
            "/study/segment", zero, colors=(250, 190, 20), thickness=0.014, visible=False
        )
        r = self.study.params.start_zone
        self.start_zone = scene.add_icosphere(
            "/study/start_zone", radius=r, color=(40, 200, 90), opacity=0.35, visible=False,
            cast_shadow=False,
        )  # fmt: skip
        self.corner = scene.add_icosphere(
            "/study/next_corner", radius=self.study.params.reach, color=(250, 190, 20),
            opacity=0.35, visible=False, cast_shadow=False,
        )  # fmt: skip

    # ------------------------------------------------------------------ refresh
    def _set(self, handle: Any, prop: str, value: Any) -> None:
        """Set ``handle.prop`` only when it changed (each assignment is a message)."""
        key = (id(handle), prop)
        old = self._cache.get(key, _MISSING)
        same = (
            np.array_equal(old, value)
            if isinstance(value, np.ndarray) or isinstance(old, np.ndarray)
            else old == value
        )
        if old is _MISSING or not same:
            setattr(handle, prop, value)
            self._cache[key] = value

    def refresh(self, poll: bool = True) -> StudyView:
        """Poll the study (``poll``) and show its view; returns the view."""
        with self._lock:
            if self._closed:
                return self.study.view()
            if poll:
                self.study.poll()
            view = self.study.view()
            self._render(view)
            return view

    def _render(self, v: StudyView) -> None:
        s = v.state
        if s != self._last_state:
            self._error_text = ""
            if s == "questionnaire":
                self._reset_questionnaire()
        self._last_state = s
        self._set(self.message, "content", v.message)
        run = s in ("ready", "running", "after_trial", "after_familiarisation")
        self._set(self.progress_bar, "visible", run)
        self._set(self.progress_bar, "value", round(100.0 * min(1.0, max(0.0, v.progress)), 1))
        detail = ""
        if s == "running":
            detail = f"Progress **{100 * v.progress:.0f} %** · {v.elapsed_s:.1f} s"
            if v.interval:
                detail += f" · interval {v.interval}: {v.interval_title}"
            if math.isfinite(v.tilt_m):
                mark = "⚠ tilted" if v.tilted else "aligned"
                detail += f" · object {mark} ({100 * v.tilt_m:.1f} cm)"
        self._set(self.detail, "content", detail)
        self._set(self.detail, "visible", bool(detail))
        error = self._error_text
        self._set(self.error_md, "content", error)
        self._set(self.error_md, "visible", bool(error))
        self._set(self.q_error_md, "content", error)
        self._set(self.q_error_md, "visible", bool(error) and s == "questionnaire")
        self._set(self.id_text, "visible", s in ("idle", "finished"))
        self._set(self.begin_button, "visible", s in ("idle", "finished"))
        self._set(self.rules_md, "visible", s == "rules")
        self._set(self.rules_button, "visible", s == "rules")
        self._set(self.again_button, "visible", s == "after_familiarisation")
        self._set(self.continue_button, "visible", s == "after_familiarisation")
        self._set(self.next_button, "visible", s == "after_trial")
        self._set(self.q_folder, "visible", s == "questionnaire")
        if s == "questionnaire":
            self._set(self.q_intro, "content", f"About robot **{v.label}**.")
        self._set(self.abort_button, "disabled", s not in ("arming", "ready", "running"))
        self._set(self.end_button, "disabled", s in ("idle", "finished"))
        snap = self._real_session.latest() if self._real_session is not None else None
        if snap is not None:
            safety = snap.safety_state + (f" ({snap.safety_reason})" if snap.safety_reason else "")
            status = (
                f"participant {v.participant or '-'} · {v.trials_done}/{v.n_trials} trials · "
                f"RTF {snap.rtf:.2f} · safety {blind_text(safety, self.study.labels)}"
            )
            self._set(self.status_md, "content", status)
        self._render_scene(v)

    def _render_scene(self, v: StudyView) -> None:
        have = len(v.waypoints) == 7
        pts = np.asarray(v.waypoints, dtype=np.float32) if have else None
        self._set(self.path_line, "visible", have)
        if pts is not None:
            self._set(self.path_line, "points", np.stack([pts[:-1], pts[1:]], axis=1))
        self._set(self.start_zone, "visible", have and v.state == "ready")
        if pts is not None:
            self._set(self.start_zone, "position", tuple(float(c) for c in pts[0]))
        seg_on = pts is not None and v.state == "running" and 0 <= v.segment < 6
        self._set(self.segment_line, "visible", seg_on)
        if pts is not None and seg_on:
            self._set(self.segment_line, "points", pts[v.segment : v.segment + 2][None])
        corner_on = v.next_corner is not None and v.state in ("ready", "running")
        self._set(self.corner, "visible", corner_on)
        if v.next_corner is not None and corner_on:
            self._set(self.corner, "position", v.next_corner)

    # ------------------------------------------------------------------ thread
    def start(self) -> StudyPanel:
        """Start polling in a daemon thread (idempotent); returns self."""
        if self._thread is not None and self._thread.is_alive():
            return self
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="cocarry-study", daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        period = 1.0 / self.poll_hz
        while not self._stop.wait(period):
            try:
                self.refresh()
            except Exception:  # keep the protocol alive; the next poll may work
                self.refresh_errors += 1
                if self.refresh_errors < 5 or self.refresh_errors % 100 == 0:
                    _LOG.exception("study refresh failed (%d so far)", self.refresh_errors)

    def close(self) -> None:
        """Stop polling, remove the panel and the scene nodes, un-blind the demo (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(5.0)
        self._thread = None
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for node in (self.path_line, self.segment_line, self.start_zone, self.corner):
                node.remove()
            self.folder.remove()
            self._unblind()
        if self._owns_study:
            self.study.close()


_MISSING = object()


def attach_study(
    demo: Any, directory: str | os.PathLike[str], params: StudyModeParams | None = None
) -> StudyPanel:
    """Run the study protocol on a running :class:`cocarry.app.web.demo.Demo` (started panel).

    Args:
        demo: The demo (``.session``, ``.server``, ``.ui``, ``.runner``).
        directory: The study directory (created; files are appended).
        params: Protocol parameters (default: the paper's).

    Returns:
        The :class:`StudyPanel`; ``close()`` detaches it and closes the study.
    """
    study = StudyMode(demo.session, directory, params)
    runner = getattr(demo, "runner", None)
    panel = StudyPanel(
        demo.server,
        demo.ui,
        study,
        set_speed=runner.set_speed if runner is not None else None,
        owns_study=True,
    )
    return panel.start()


def run_study_demo(
    directory: str | os.PathLike[str],
    host: str = "127.0.0.1",
    port: int = 8080,
    params: SessionParams | None = None,
    study: StudyModeParams | None = None,
    render_hz: float = 30.0,
) -> int:
    """``cocarry demo --study DIR``: the demo with the study panel, until Ctrl-C (status 0)."""
    from ..web.demo import start_demo

    p = StudyModeParams() if study is None else study
    session_params = SessionParams() if params is None else params
    session_params = dataclasses.replace(session_params, object=p.object)
    demo = start_demo(host=host, port=port, params=session_params, render_hz=render_hz)
    panel = None
    try:
        panel = attach_study(demo, directory, p)
        print(
            f"cocarry demo --study: open {demo.url} (files in {Path(directory)}; Ctrl-C to stop)",
            flush=True,
        )
        stop = threading.Event()
        while not stop.wait(1.0):
            if not demo.runner.running:  # pragma: no cover - the runner never dies by design
                print("cocarry demo --study: the control loop stopped", file=sys.stderr)
                return 1
    except KeyboardInterrupt:
        print("\ncocarry demo --study: stopping (finished runs are on disk)", flush=True)
    finally:
        if panel is not None:
            panel.close()
        demo.stop()
    return 0
