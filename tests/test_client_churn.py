"""Clients that switch, drag and leave: switch storms from a browser, an object switch mid-drag,
a client leaving mid-drag, and many clients joining and leaving the running demo at once."""

from __future__ import annotations

import threading
from collections.abc import Callable

import numpy as np
import pytest
from conftest import FastParams, Rig, assert_still_steps

from cocarry.app.core import commands as cmd
from cocarry.app.tools.wsclient import ViserClient, wait_until
from cocarry.app.web.demo import RunningDemo


def test_ten_switches_per_second_from_a_browser(rig: Rig) -> None:
    """Object and controller dropdowns flipped every 0.1 s by a client for 2 s: the UI
    rebuilds the scene as needed, never fails a frame, and ends on the last choice."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        for k in range(20):
            obj = ("rope", "rigid", "partial")[k % 3]
            ctrl = ("admittance", "aci")[k % 2]
            client.set_gui(ui.object_dropdown, obj)
            client.set_gui(ui.controller_dropdown, ctrl)
            # viser sets the values, then runs the callbacks in its thread pool (in any
            # order): each switch reaches the session before the next one is sent.
            rig.step_until(
                lambda o=obj, c=ctrl: (s.latest().object_name, s.latest().controller) == (o, c),
                what=f"switch {k}",
            )
            assert (ui.object_dropdown.value, ui.controller_dropdown.value) == (obj, ctrl)
            rig.run(0.1)
        rig.step_until(
            lambda: (s.latest().object_name, s.latest().controller) == ("rigid", "aci"),
            what="the last switch applied",
        )
        rig.run(0.5)
        snap = s.latest()
        assert (snap.object_name, snap.controller) == ("rigid", "aci")
        assert snap.auto_resets == 0 and rig.ui.frame_errors == 0
        assert rig.ui.renderer.model is s.model  # the scene shows the current model
        assert_still_steps(s, 0.1)
    finally:
        client.close()


def test_switching_the_object_mid_drag(rig: Rig) -> None:
    """A drag goes on across an object switch (partial-to-rope mass change: re-tare with the
    robot held): the target keeps following the drag, the gizmo is never taken away from the
    dragging client."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    try:
        start = s.latest().p_world_target.copy()
        client.drag(None, "start")
        for k in range(1, 21):
            p = start + np.array([0.01 * k, 0.005 * k, 0.0])
            client.drag(p)
            wait_until(lambda p=p: rig.gizmo_at(p), what="the drag update")
            if k == 10:
                client.set_gui(ui.object_dropdown, "rope")  # lighter: re-tared, robot held
                rig.step_until(lambda: s.latest().object_name == "rope", what="the switch")
            rig.step_until(
                lambda p=p: np.allclose(s.latest().p_world_target, p, atol=1e-9),
                what=f"drag update {k} applied",
            )
            rig.run(0.05)
            assert np.allclose(s.latest().p_world_target, p, atol=1e-9), k
            assert np.allclose(ui.gizmo.position, p, atol=1e-9)  # not yanked back
        client.drag(None, "end")
        rig.run(0.2)
        snap = s.latest()
        assert snap.object_name == "rope" and "F/T sensor tared" in snap.notices
        assert ui.renderer.model is s.model and ui.frame_errors == 0
        assert snap.auto_resets == 0
    finally:
        client.close()


@pytest.mark.parametrize("how", ["close", "drop"])
def test_a_client_leaving_mid_drag(rig: Rig, how: str) -> None:
    """A client starts a drag and leaves (politely or by cutting the connection): the drag
    lock is released, the gizmo follows the session again, the simulation goes on."""
    s, ui = rig.session, rig.ui
    client = rig.client()
    start = s.latest().p_world_target.copy()
    client.drag(None, "start")
    p = start + np.array([0.05, 0.0, 0.0])
    client.drag(p)
    wait_until(lambda: rig.gizmo_at(p), what="the drag update")
    rig.step_until(lambda: bool(ui._dragging), what="the UI to see the drag")
    getattr(client, how)()
    wait_until(lambda: not rig.server.get_clients(), what="the server to drop the client")
    # viser unlists the client first, then synthesizes its drag end (the UI's gizmo callback
    # is a coroutine, awaited on viser's event loop in message order) and runs the disconnect
    # callbacks on its thread pool: the release follows shortly after, and well before the
    # 3 s stale-drag fallback of the render loop could hide a missing handler.
    wait_until(lambda: not ui._dragging, timeout_s=2.0, what="the drag lock to be released")
    goal = start + np.array([0.0, 0.08, 0.0])
    s.submit(cmd.SetHandTarget.of(goal))  # e.g. another client or a reset

    def gizmo_follows() -> bool:
        rig.run(0.01)
        return bool(np.allclose(ui.gizmo.position, goal, atol=3e-3))

    wait_until(gizmo_follows, what="the gizmo to follow the session again")
    assert_still_steps(s, 0.1)
    assert ui.frame_errors == 0


def test_many_clients_at_once_on_the_running_demo(
    make_demo: Callable[..., RunningDemo], fast_params: FastParams
) -> None:
    """Twelve clients connect at once to the full stack (real-time loop, render thread): all
    get the scene, the loop keeps stepping, and when they all leave the server is empty."""
    demo = make_demo(host="127.0.0.1", params=fast_params())
    clients: list[ViserClient] = []
    failed: list[str] = []

    def join() -> None:  # all at once: no waiting for one another's registration
        try:
            clients.append(ViserClient(demo.port))
        except Exception as error:
            failed.append(f"{type(error).__name__}: {error}")

    try:
        threads = [threading.Thread(target=join) for _ in range(12)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert len(clients) == 12 and not failed, failed
        wait_until(lambda: len(demo.server.get_clients()) == 12, what="12 registered clients")
        step0 = demo.session.latest().step

        def all_updated() -> bool:
            return all(
                any(m.get("type") == "SceneNodeUpdateMessage" and str(m.get("name", ""))
                    .startswith("/mj/") for m in c.snapshot()) for c in clients
            )  # fmt: skip

        wait_until(all_updated, timeout_s=60, what="scene updates on every client")
        wait_until(lambda: demo.session.latest().step > step0 + 250, what="the loop to go on")
        for c in clients[::2]:
            c.close()
        for c in clients[1::2]:
            c.drop()
        wait_until(lambda: not demo.server.get_clients(), what="all clients gone")
        step1 = demo.session.latest().step
        wait_until(lambda: demo.session.latest().step > step1 + 100, what="the loop to go on")
        assert demo.runner.errors == 0 and demo.ui.frame_errors == 0 and demo.runner.running
    finally:
        for c in clients:
            c.close()
