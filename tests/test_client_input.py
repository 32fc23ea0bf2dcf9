"""Bad input from a browser (raw websocket clients on a real ``ViserServer``): NaN and huge
gizmo drags, sliders far outside their ranges, no free text field; the status line counts the
automatic resets."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from conftest import Rig, assert_still_steps, new_notices

from cocarry.app.tools.wsclient import wait_until


def test_bad_gizmo_values_from_a_browser(rig: Rig) -> None:
    """NaN, inf and 1e9 from a client's drag: rejected or clamped with a notice (shown to the
    clients as a notification); the gizmo goes back to the session's target after the drag."""
    client = rig.client()
    s = rig.session
    try:
        client.drag(None, "start")
        for bad, message in (
            ((math.nan, 0.0, 1.0), "rejected SetHandTarget: hand target must be 3 finite"),
            ((math.inf, 0.0, 0.0), "rejected SetHandTarget: hand target must be 3 finite"),
            ((1e9, -1e9, 1e9), "hand target clamped to the workspace"),
        ):
            n0 = s.notice_count
            client.drag(bad)
            wait_until(lambda bad=bad: rig.gizmo_at(bad), what="the drag update")
            rig.step_until(
                lambda m=message, n0=n0: any(n.startswith(m) for n in new_notices(s, n0)),
                what=message,
            )
            assert_still_steps(s, 0.05)
        client.drag(None, "end")
        wait_until(lambda: any(m.get("type") == "NotificationShowMessage" and
                          "rejected SetHandTarget" in str(m.get("props", {}).get("body"))
                          for m in client.snapshot()), what="the notification")  # fmt: skip
        target = s.latest().p_world_target

        def gizmo_back() -> bool:
            rig.run(0.01)
            return bool(np.allclose(rig.ui.gizmo.position, s.latest().p_world_target, atol=3e-3))

        wait_until(gizmo_back, what="the gizmo back on the session's target")
        assert np.all(np.isfinite(target)) and rig.ui.frame_errors == 0
    finally:
        client.close()


SLIDER_EXTREMES = [
    ("mass_slider", 0.0, "rejected SetAdmittance: mass_kg must be finite and in (0, inf)"),
    ("damping_slider", 0.0, "rejected SetAdmittance: damping_ns_m must be finite and in"),
    ("mass_slider", -1e9, "rejected SetAdmittance: mass_kg must be finite and in (0, inf)"),
    ("window_slider", 0.0, "rejected SetReference: window_s must be in [0.004, 10] [s]"),
    ("window_slider", 1e9, "rejected SetReference: window_s must be in (0, 10] [s]"),
    ("eps_number", 0.0, "rejected SetReference: eps_m must be in (0, 1] [m]"),
    ("eps_number", -1.0, "rejected SetReference: eps_m must be in (0, 1] [m]"),
    ("k_trans_slider", 1e6, "rejected SetTrackingGain: tracking gains must be in (0, 500]"),
    ("arm_stiffness_slider", 0.0, "rejected SetHumanArm: stiffness_n_m must be > 0"),
    ("mocap_slider", 1e9, "rejected SetMocap: mocap rate_hz must be in [1, 2000] Hz"),
    ("deformability_slider", math.nan, "rejected SetDeformability: deformability must be in"),
]


def test_slider_extremes_and_invalid_combinations_from_a_browser(rig: Rig) -> None:
    """A client sets sliders far outside their ranges (viser does not clamp what a client
    sends): every one is rejected with the valid range, the session keeps its old values and
    steps; a valid value afterwards is taken."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        params0 = (s.controller.params, s.wbc.params, s.world.human_params, s.mocap.params)
        for name, value, message in SLIDER_EXTREMES:
            handle = getattr(ui, name)
            n0 = s.notice_count
            client.set_gui(handle, value)
            wait_until(lambda h=handle, v=value: _same(h.value, v), what=f"{name} = {value}")
            rig.step_until(
                lambda m=message, n0=n0: any(n.startswith(m) for n in new_notices(s, n0)),
                what=f"{message} ({name} = {value})",
            )
            assert (s.controller.params, s.wbc.params, s.world.human_params,
                    s.mocap.params) == params0  # fmt: skip
            default = {"mass_slider": 6.0, "damping_slider": 30.0, "window_slider": 0.25,
                       "eps_number": 1e-4, "k_trans_slider": 1.0, "arm_stiffness_slider": 500.0,
                       "mocap_slider": 60.0, "deformability_slider": 0.5}[name]  # fmt: skip
            handle.value = default  # as the user puts it back (the panel does not snap back)
            rig.run(0.02)
        assert_still_steps(s, 0.2)
        client.set_gui(ui.mass_slider, 12.0)
        rig.step_until(
            lambda: s.controller.params.admittance.mass_kg == (12.0, 12.0, 12.0),
            what="a valid mass taken",
        )
        assert rig.ui.frame_errors == 0
    finally:
        client.close()


def _same(a: Any, b: Any) -> bool:
    return bool(a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)))


def test_the_panel_takes_no_text_from_users(rig: Rig) -> None:
    """Nothing in the panel is a free text field, so no path (recording or other) can come
    from user text; recordings get generated names (``telemetry.stream.recording_name``)."""
    client = rig.client()  # returns once the whole initial state is in
    try:
        kinds = {str(m["type"]) for m in client.snapshot() if str(m["type"]).startswith("Gui")}
    finally:
        client.close()
    assert "GuiSliderMessage" in kinds  # the panel is there
    assert not {k for k in kinds if "Text" in k or "Upload" in k}, kinds


def test_automatic_resets_are_counted_in_the_status_line(rig: Rig) -> None:
    s, ui = rig.session, rig.ui
    rig.run(0.1)
    ui._last_status_wall = -math.inf
    ui.render_once()
    assert "auto-resets" not in ui.status.content
    s.data.xfrc_applied[s.world.human.hand_body, :3] = (1e6, 0.0, 0.0)
    rig.run(0.05)
    ui._last_status_wall = -math.inf
    ui.render_once()
    assert "**auto-resets** 1" in ui.status.content
    assert any(n.startswith("physics diverged") for n in s.latest().notices)
