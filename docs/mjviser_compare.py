"""GeomRenderer (ours) against mjviser's ViserMujocoScene on cocarry's world (docs/mjviser.md).

Usage: ``PYTHONPATH=<mjviser> python docs/mjviser_compare.py [FRAMES] [OBJECT]``. Both render
the same snapshots at 30 Hz, frames alternating, each on its own viser server with the same
number of raw websocket clients; prints median and p90 wall time and thread CPU per frame.
"""

from __future__ import annotations

import contextlib
import io
import statistics
import sys
import time
from collections.abc import Callable

import mujoco
import numpy as np
import viser
from mjviser import ViserMujocoScene  # type: ignore[import-not-found]

from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.core.snapshot import Snapshot
from cocarry.app.tools.bench.clients import raw_clients
from cocarry.app.tools.bench.motion import drive
from cocarry.app.web.render import GeomRenderer


def quiet_server() -> viser.ViserServer:
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner
        return viser.ViserServer(host="127.0.0.1", port=0, verbose=False)


def ms(values: list[float], q: float = 50.0) -> float:
    return 1e3 * float(np.percentile(values, q))


def main(frames: int, preset: str) -> None:
    session = Session(SessionParams(object=preset))
    model = session.model
    s_ours, s_mjv = quiet_server(), quiet_server()
    t0 = time.perf_counter()
    ours = GeomRenderer(s_ours.scene, model)
    t1 = time.perf_counter()
    mjv = ViserMujocoScene(s_mjv, model, num_envs=1)
    t2 = time.perf_counter()
    mjv.camera_tracking_enabled = False
    data = mujoco.MjData(model)
    print(f"build: ours {1e3 * (t1 - t0):.0f} ms, mjviser {1e3 * (t2 - t1):.0f} ms")

    def frame_mjviser(snap: Snapshot) -> None:
        data.qpos[:] = snap.qpos
        if model.nmocap:
            data.mocap_pos[:] = snap.mocap_pos
        mujoco.mj_kinematics(model, data)
        mjv.update_from_mjdata(data)

    def frame_ours(snap: Snapshot) -> None:
        rgb = (245, 140, 20) if snap.alpha > 0.5 else (40, 110, 230)
        ours.update(snap.qpos, snap.mocap_pos, rgb)

    renderers: dict[str, Callable[[Snapshot], None]] = {
        "ours": frame_ours,
        "mjviser": frame_mjviser,
    }
    p0 = session.world.human_hand_pos()
    k = session.step_count
    period = 1.0 / 30.0
    steps_per_frame = round(period / session.control_dt_s)
    for n_clients in (1, 3):
        wall: dict[str, list[float]] = {name: [] for name in renderers}
        cpu: dict[str, list[float]] = {name: [] for name in renderers}
        with raw_clients(s_ours, n_clients), raw_clients(s_mjv, n_clients):
            next_t = time.perf_counter()
            for i in range(frames):
                for _ in range(steps_per_frame):
                    drive(session, p0, k)
                    session.step()
                    k += 1
                snap = session.latest()
                order = list(renderers) if i % 2 else list(reversed(renderers))
                for name in order:
                    c0, w0 = time.thread_time(), time.perf_counter()
                    renderers[name](snap)
                    wall[name].append(time.perf_counter() - w0)
                    cpu[name].append(time.thread_time() - c0)
                next_t += period
                time.sleep(max(0.0, next_t - time.perf_counter()))  # pace to 30 Hz
        for name in renderers:
            print(
                f"{preset}, {n_clients} client(s), {name}: median {ms(wall[name]):.2f} ms, "
                f"p90 {ms(wall[name], 90):.2f} ms, thread CPU "
                f"{1e3 * statistics.median(cpu[name]):.2f} ms"
            )
    with contextlib.redirect_stdout(io.StringIO()):
        s_ours.stop()
        s_mjv.stop()


if __name__ == "__main__":
    main(
        int(sys.argv[1]) if len(sys.argv) > 1 else 150,
        sys.argv[2] if len(sys.argv) > 2 else "partial",
    )
