"""``python -m cocarry.app.telemetry``: record a headless run of the paper's path, or measure cost.

The scripted hand follows :func:`~cocarry.app.paper.timing.paper_path_target` (29 s by
default); ``--record`` takes a directory (generated name) or a ``FILE.rrd``; ``--bench`` prints
:func:`~cocarry.app.telemetry.cost.measure_overhead`'s summary instead.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..core import commands as cmd
from ..core.params import SessionParams
from ..core.session import Session
from ..paper.timing import paper_path_target
from .cost import measure_overhead
from .params import LIVE_MODES, TelemetryParams
from .signals import install_signal_flush
from .stream import Telemetry

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m cocarry.app.telemetry",
        description="Record a headless run of the paper's path, or measure the cost.",
    )
    parser.add_argument("--object", default="partial", choices=("rigid", "partial", "rope"))
    parser.add_argument("--controller", default="aci", choices=("aci", "admittance"))
    parser.add_argument("--seconds", type=float, default=29.0, help="simulated time [s]")
    parser.add_argument("--record", default="recordings", help="directory, or a FILE.rrd")
    parser.add_argument("--live", default="off", choices=LIVE_MODES)
    parser.add_argument("--connect-url", default=None)
    parser.add_argument("--bench", action="store_true", help="measure the overhead instead")
    return parser


def _record(session: Session, tel: Telemetry, record: Path, seconds: float) -> Path:
    """Start the recording, drive ``seconds`` of the paper's path, close; returns the file."""
    path = (
        tel.start_recording(path=record) if record.suffix == ".rrd" else tel.start_recording(record)
    )
    if tel.viewer_url:
        print(f"live viewer: {tel.viewer_url}")
    print(f"recording {path}")
    p0 = session.latest().p_world_target
    for k in range(round(seconds / session.control_dt_s)):
        if k % 10 == 0:
            session.submit(cmd.SetHandTarget.of(paper_path_target(p0, k * session.control_dt_s)))
        session.step()
        tel.on_step()
    tel.close()
    return path


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run, return the exit status."""
    args = _parser().parse_args(argv)
    session = Session(SessionParams(object=args.object, controller=args.controller))
    if args.bench:
        print(measure_overhead(args.seconds, session).summary())
        return 0
    tel = Telemetry(session, TelemetryParams(live=args.live, connect_url=args.connect_url))
    install_signal_flush(tel)
    path = _record(session, tel, Path(args.record), args.seconds)
    print(f"wrote {path}; open it with: rerun {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
