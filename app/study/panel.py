"""The viser "Study" panel: :class:`~cocarry.app.study.mode.StudyMode` in the browser, blind.

:func:`attach_study` puts the panel on a running demo
(:class:`~cocarry.app.web.demo.RunningDemo`): a folder at the top of the same server-level GUI
(every browser sees the same protocol), plus a few scene nodes under ``/study`` (the whole
path, the start zone, the sub-movement under way and the corner to reach). While it is attached
the demo's own panel is blinded (:class:`~cocarry.app.study.blind.Blinding`: everything it
declares as revealing is hidden, its session is a
:class:`~cocarry.app.study.blind.BlindSession`) and the simulation runs at 1× speed;
:meth:`StudyPanel.close` restores all of it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import sys
import threading
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import viser

from ..core.params import SessionParams
from ..web.demo import RunningDemo, start_demo
from ..web.ordered import CommandLane, ordered_callback
from ..web.panel import DemoUI
from .blind import Blinding, UndeclaredElementError
from .mode import StudyMode
from .protocol import RULES_MARKDOWN, StudyModeParams, blind_text
from .questionnaire import (
    LIKERT_ANCHORS,
    LIKERT_STATEMENTS,
    TLX_PAIRS,
    TLX_STEP,
    TLX_SUBSCALES,
    QuestionnaireError,
)
from .view import StudyView

__all__ = [
    "LIKERT_OPTIONS",
    "TLX_OPTIONS",
    "UNANSWERED",
    "StudyPanel",
    "attach_study",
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

    Raises:
        UndeclaredElementError: The demo shows an element its registry does not declare.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        ui: DemoUI,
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
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._cache: dict[tuple[int, str], Any] = {}
        self._last_state = ""
        self._error_text = ""
        self.refresh_errors = 0
        self._closed = False
        self._lane = CommandLane.of(server)  # the order of the clients' clicks
        self._blinding = Blinding(server, ui, lambda: self.study.labels)
        self._real_session = self._blinding.real_session
        if set_speed is not None:
            set_speed(1.0)
        self._build_panel()
        self._build_scene()
        self.refresh()

    # ------------------------------------------------------------------ the panel
    def _build_panel(self) -> None:
        """The Study folder: message, progress, ID entry, the protocol's buttons, the
        questionnaire and the experimenter's folder; then the buttons' callbacks."""
        gui = self.server.gui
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
                self._build_questionnaire()
            with gui.add_folder("Experimenter", expand_by_default=False):
                self.status_md = gui.add_markdown("")
                self.abort_button = gui.add_button(
                    "Abort this run (it is redone)", icon=viser.Icon.X, disabled=True
                )
                self.end_button = gui.add_button("End participant session", disabled=True)
                gui.add_markdown(f"Files: `{self.study.directory}`")
        self.begin_button.on_click(
            self._guarded(lambda: partial(self._on_begin, str(self.id_text.value)))
        )
        self.rules_button.on_click(self._guarded(lambda: self.study.accept_rules))
        self.again_button.on_click(self._guarded(lambda: self.study.again))
        self.continue_button.on_click(self._guarded(lambda: self.study.next))
        self.next_button.on_click(self._guarded(lambda: self.study.next))
        self.submit_button.on_click(
            self._guarded(lambda: partial(self._on_submit, self._answers()))
        )
        self.abort_button.on_click(self._guarded(lambda: self.study.abort_trial))
        self.end_button.on_click(self._guarded(lambda: self.study.end_participant))

    def _build_questionnaire(self) -> None:
        """Likert Q1-Q10, the six TLX ratings, the 15 TLX pairs (if asked), Submit."""
        gui = self.server.gui
        self.q_intro = gui.add_markdown("")
        gui.add_markdown(
            "**Part 1.** How much do you agree? (1 strongly disagree … 7 strongly agree)"
        )
        self.likert: list[Any] = []
        for i, statement in enumerate(LIKERT_STATEMENTS, start=1):
            gui.add_markdown(f"**Q{i}.** {statement}")
            self.likert.append(gui.add_dropdown(f"Q{i}", LIKERT_OPTIONS, initial_value=UNANSWERED))
        gui.add_markdown(
            "**Part 2. NASA-TLX.** Rate 0 … 100 (steps of 5) for the runs you just did."
        )
        self.tlx: list[Any] = []
        for _key, title, question in TLX_SUBSCALES:
            gui.add_markdown(f"**{title}.** {question}")
            self.tlx.append(gui.add_dropdown(title, TLX_OPTIONS, initial_value=UNANSWERED))
        self.pairs: list[Any] = []
        if self.study.params.tlx_weighting:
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

    def _guarded(self, read: Callable[[], Callable[[], object]]) -> Callable[[Any], Any]:
        """A click callback: ``read()``, at the click, gives the action with the values the
        client sent before it; the action runs in the server's lane, in the clients' order
        (:mod:`~cocarry.app.web.ordered`: it writes files, so not on viser's event loop). A
        refusal is shown in the panel; nothing raises into viser."""

        def act(fn: Callable[[], object]) -> None:
            try:
                fn()
                self._error_text = ""
            except (ValueError, RuntimeError) as error:
                self._show_error(str(error))
            except Exception as error:  # pragma: no cover - a bug: say so, keep running
                _LOG.exception("study panel callback failed")
                self._show_error(f"internal error: {type(error).__name__}: {error}")
            self.refresh(poll=False)

        return ordered_callback(lambda _event: self._lane.hand_off(partial(act, read())))

    def _show_error(self, text: str) -> None:
        """Show a refusal until the next successful action or change of state."""
        self._error_text = f"⚠ {blind_text(text, self.study.labels)}"

    def _on_begin(self, text: str) -> None:
        try:
            self.study.begin(text)
        except ValueError:
            self.id_text.value = ""  # whatever was typed (maybe a name) does not stay on screen
            raise

    def _answers(self) -> tuple[list[Any], list[Any], list[Any] | None]:
        """The questionnaire's values now: Likert, TLX ratings, TLX pairs (None if not asked)."""
        pairs = [h.value for h in self.pairs] if self.pairs else None
        return [h.value for h in self.likert], [h.value for h in self.tlx], pairs

    def _on_submit(self, answers: tuple[list[Any], list[Any], list[Any] | None]) -> None:
        try:
            self.study.submit_questionnaire(*answers)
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
        """Show ``v``: message and progress, the last refusal, the buttons, status, scene."""
        s = v.state
        if s != self._last_state:
            self._error_text = ""
            if s == "questionnaire":
                self._reset_questionnaire()
        self._last_state = s
        self._set(self.message, "content", v.message)
        self._render_progress(v)
        error = self._error_text
        self._set(self.error_md, "content", error)
        self._set(self.error_md, "visible", bool(error))
        self._set(self.q_error_md, "content", error)
        self._set(self.q_error_md, "visible", bool(error) and s == "questionnaire")
        self._render_buttons(v)
        self._render_status(v)
        self._render_scene(v)

    def _render_progress(self, v: StudyView) -> None:
        """The progress bar during a run; progress, time, interval and tilt while running."""
        s = v.state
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

    def _render_buttons(self, v: StudyView) -> None:
        """Only the inputs the current state accepts are shown (or enabled)."""
        s = v.state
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

    def _render_status(self, v: StudyView) -> None:
        """The experimenter's line: participant, trials done, real-time factor, safety."""
        snap = self._real_session.latest()
        safety = snap.safety_state + (f" ({snap.safety_reason})" if snap.safety_reason else "")
        status = (
            f"participant {v.participant or '-'} · {v.trials_done}/{v.n_trials} trials · "
            f"RTF {snap.rtf:.2f} · safety {blind_text(safety, self.study.labels)}"
        )
        self._set(self.status_md, "content", status)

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
        self._lane.wait_idle(5.0)  # the clicks already made reach the study
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for node in (self.path_line, self.segment_line, self.start_zone, self.corner):
                node.remove()
            self.folder.remove()
            self._blinding.undo()
        if self._owns_study:
            self.study.close()


_MISSING = object()


def attach_study(
    demo: RunningDemo, directory: str | os.PathLike[str], params: StudyModeParams | None = None
) -> StudyPanel:
    """Run the study protocol on a running demo, with a started panel.

    Args:
        demo: The demo (``.session``, ``.server``, ``.ui``, ``.runner``).
        directory: The study directory (created; files are appended).
        params: Protocol parameters (default: the paper's).

    Returns:
        The :class:`StudyPanel`; ``close()`` detaches it and closes the study.
    """
    study = StudyMode(demo.session, directory, params)
    panel = StudyPanel(
        demo.server,
        demo.ui,
        study,
        set_speed=demo.runner.set_speed,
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
    token: str | None = None,
) -> int:
    """``cocarry demo --study DIR``: the demo with the study panel, until Ctrl-C (status 0;
    2 when the demo shows an element the study cannot blind)."""
    p = StudyModeParams() if study is None else study
    session_params = SessionParams() if params is None else params
    session_params = dataclasses.replace(session_params, object=p.object)
    demo = start_demo(
        host=host, port=port, params=session_params, render_hz=render_hz, token=token
    )  # off loopback (or with ``token``) the page and its websocket require the token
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
    except UndeclaredElementError as error:
        print(f"cocarry demo --study: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\ncocarry demo --study: stopping (finished runs are on disk)", flush=True)
    finally:
        if panel is not None:
            panel.close()
        demo.stop()
    return 0
