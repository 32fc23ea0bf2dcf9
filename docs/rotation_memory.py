"""RSS of a headless session with telemetry after each closed recording file (docs/session.md,
"Memory of a long-running demo").

Each file holds ``--file-s`` simulated seconds of the bench's hand motion; with ``--events``,
ten switches per file cycling rigid, partial, rope and a 30-segment rope (a model rebuild),
the controller toggled, a reset every third. Prints the RSS after every file and the growth
per file over the second half (the first files are warm-up).

    MUJOCO_GL=egl .venv/bin/python docs/rotation_memory.py --files 12 --events
    MALLOC_MMAP_THRESHOLD_=131072 ...   # the same with glibc's threshold pinned from the start
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import tempfile
from pathlib import Path

import psutil

from cocarry.app.core import commands as cmd
from cocarry.app.core.memory import pin_mmap_threshold
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.telemetry.params import TelemetryParams
from cocarry.app.telemetry.stream import Telemetry
from cocarry.app.tools.bench.motion import drive
from cocarry.scenes.objects import object_preset


def main() -> None:
    parser = argparse.ArgumentParser(description="RSS after each closed recording file.")
    parser.add_argument("--files", type=int, default=12)
    parser.add_argument("--file-s", type=float, default=30.0)
    parser.add_argument("--events", action="store_true")
    parser.add_argument("--no-record", action="store_true")
    parser.add_argument("--pin", action="store_true", help="pin_mmap_threshold() first")
    args = parser.parse_args()
    if args.pin:
        pin_mmap_threshold()
    session = Session(SessionParams(object="partial", settle_s=1.0))
    tel = Telemetry(session, TelemetryParams(live="off"))
    rope30 = dataclasses.replace(object_preset("rope"), n_segments=30)
    objects = ["rigid", "partial", "rope", rope30]
    p0, k, event = session.world.human_hand_pos(), session.step_count, 0
    steps = round(args.file_s / session.control_dt_s)
    rss: list[float] = []
    with tempfile.TemporaryDirectory() as folder:
        for n in range(args.files):
            if not args.no_record:
                tel.start_recording(path=Path(folder) / f"file{n % 2}.rrd")
            for i in range(steps):
                if args.events and i % (steps // 10) == 0:
                    event += 1
                    session.submit(cmd.SetObject(objects[event % 4]))
                    session.submit(cmd.SetController("aci" if event % 2 else "admittance"))
                    if event % 3 == 0:
                        session.submit(cmd.Reset())
                drive(session, p0, k)
                session.step()
                k += 1
                tel.on_step()
            if not args.no_record:
                tel.stop_recording()
            gc.collect()
            rss.append(psutil.Process().memory_info().rss / 1e6)
            print(f"file {n + 1}: RSS {rss[-1]:.1f} MB", flush=True)
        tel.close()
    half = len(rss) // 2
    per_file = (rss[-1] - rss[half]) / max(1, len(rss) - 1 - half)
    print(f"growth per file over the second half: {per_file:+.2f} MB")


if __name__ == "__main__":
    main()
