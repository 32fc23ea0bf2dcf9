"""Twin mode headless: one scripted drag per direction, both worlds side by side (docs/twin.md).

Usage: ``python docs/twin_drag.py [--object partial] [--leader aci] [--distance-m 0.4]
[--duration-s 2.0] [--hold-s 1.0]``. A :class:`~cocarry.app.core.twin.TwinPair` steps the
leader (``--leader``) and a twin with the other controller on the same rate-limited hand
target. Per direction (+x pull, -x push, +y, -y, down, up) both worlds are reset, rest for
``REST_S``, then the gizmo set-point is dragged ``--distance-m`` along the direction with a
minimum-jerk profile in ``--duration-s`` (sent at the gizmo's 20 Hz) and held for
``--hold-s``. Prints a markdown table: each world's mean ``|F_H|`` [N] over the drag and the
hold, the end-effector's travel along the drag [m], the hand's, and the leader's mean alpha.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from cocarry.app.core import commands as cmd
from cocarry.app.core.params import SessionParams
from cocarry.app.core.session import Session
from cocarry.app.core.steplog import COLUMN
from cocarry.app.core.twin import TwinPair, TwinSpec
from cocarry.app.paper.path import min_jerk
from cocarry.app.tools.bench.motion import GIZMO_EVERY
from cocarry.controllers.aci import CONTROLLER_NAMES
from cocarry.scenes.objects import PRESET_NAMES

DIRECTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("+x pull", (1.0, 0.0, 0.0)),
    ("-x push", (-1.0, 0.0, 0.0)),
    ("+y", (0.0, 1.0, 0.0)),
    ("-y", (0.0, -1.0, 0.0)),
    ("down", (0.0, 0.0, -1.0)),
    ("up", (0.0, 0.0, 1.0)),
)
"""Name and world-frame unit vector of each drag."""

REST_S = 0.5
"""Rest after each reset, the target at home, before a drag starts [s]."""

_F = slice(COLUMN["f_x"], COLUMN["f_z"] + 1)
_EE = slice(COLUMN["x_ee_x"], COLUMN["x_ee_z"] + 1)
_HAND = slice(COLUMN["hand_x"], COLUMN["hand_z"] + 1)


def run_for(pair: TwinPair, seconds: float, target_at: np.ndarray | None = None) -> None:
    """Step the pair for ``seconds`` [s] (simulated); every :data:`GIZMO_EVERY` steps send the
    leader ``target_at[k]`` (the set-point at step ``k`` of this phase, Shape (n, 3)), if given."""
    for k in range(round(seconds / pair.control_dt_s)):
        if target_at is not None and k % GIZMO_EVERY == 0:
            pair.leader.submit(cmd.SetHandTarget.of(target_at[k]))
        pair.step()


def drag_targets(
    p0: np.ndarray, u: np.ndarray, distance_m: float, duration_s: float, hold_s: float, dt: float
) -> np.ndarray:
    """The set-point at every step of a drag and its hold [m], Shape (n, 3): ``p0`` moved
    ``distance_m`` along ``u`` with a minimum-jerk profile in ``duration_s`` [s], then held."""
    n = round((duration_s + hold_s) / dt)
    s = [min_jerk(k * dt / duration_s) for k in range(n)]
    return p0 + distance_m * np.outer(s, u)


def drag(pair: TwinPair, u: np.ndarray, args: argparse.Namespace) -> list[dict[str, float]]:
    """Reset both worlds, rest, drag along ``u`` and hold; per world (leader first): mean
    ``|F_H|`` [N], ee and hand travel along ``u`` [m], mean alpha, and whether the safety
    monitor stopped the robot (a protective stop or a QP failure)."""
    for session in pair.sessions():
        session.reset()
    p0 = pair.leader.latest().p_world_target.copy()
    run_for(pair, REST_S, np.tile(p0, (round(REST_S / pair.control_dt_s), 1)))
    seqs = [s.log.count for s in pair.sessions()]
    targets = drag_targets(p0, u, args.distance_m, args.duration_s, args.hold_s, pair.control_dt_s)
    run_for(pair, args.duration_s + args.hold_s, targets)
    out = []
    for session, seq in zip(pair.sessions(), seqs, strict=True):
        rows, _ = session.log.since(seq)
        out.append(
            {
                "f_h_n": float(np.mean(np.linalg.norm(rows[:, _F], axis=1))),
                "ee_m": float((rows[-1, _EE] - rows[0, _EE]) @ u),
                "hand_m": float((rows[-1, _HAND] - rows[0, _HAND]) @ u),
                "alpha": float(np.mean(rows[:, COLUMN["alpha"]])),
                "stopped": float(np.any(rows[:, COLUMN["safety"]] >= 2)),
            }
        )
    return out


def table(results: list[tuple[str, list[dict[str, float]]]], labels: tuple[str, str]) -> str:
    """The markdown table of :func:`drag`'s results, one row per direction."""
    a, b = labels
    lines = [
        f"| drag | mean \\|F_H\\| {a} [N] | mean \\|F_H\\| {b} [N] | ee travel {a} [m] "
        f"| ee travel {b} [m] | hand travel {a} / {b} [m] | mean alpha {a} |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (la, tw) in results:
        stopped = [w for w, r in zip(labels, (la, tw), strict=True) if r["stopped"]]
        stops = "".join(f" (stop: {w})" for w in stopped)
        lines.append(
            f"| {name}{stops} | {la['f_h_n']:.1f} | {tw['f_h_n']:.1f} | {la['ee_m']:.3f} "
            f"| {tw['ee_m']:.3f} | {la['hand_m']:.3f} / {tw['hand_m']:.3f} | {la['alpha']:.2f} |"
        )
    return "\n".join(lines)


def parse(argv: list[str]) -> argparse.Namespace:
    """The command line; bad values end with one line and exit status 2."""
    parser = argparse.ArgumentParser(description="Twin mode: a scripted drag per direction.")
    parser.add_argument("--object", default="partial", choices=PRESET_NAMES)
    parser.add_argument("--leader", default="aci", choices=CONTROLLER_NAMES)
    parser.add_argument("--distance-m", type=float, default=0.4)
    parser.add_argument("--duration-s", type=float, default=2.0)
    parser.add_argument("--hold-s", type=float, default=1.0)
    args = parser.parse_args(argv)
    for name in ("distance_m", "duration_s"):
        if not 0.0 < getattr(args, name) <= 5.0:
            parser.error(f"--{name.replace('_', '-')} must be in (0, 5], got {getattr(args, name)}")
    if not 0.0 <= args.hold_s <= 10.0:
        parser.error(f"--hold-s must be in [0, 10], got {args.hold_s}")
    return args


def main(argv: list[str]) -> int:
    args = parse(argv)
    params = SessionParams(object=args.object, controller=args.leader)
    spec = TwinSpec.parse(None, params)  # the other controller
    t0 = time.perf_counter()
    pair = TwinPair(Session(params))
    pair.attach(spec.build(params), spec)
    pair.step()  # the twin is attached at a step boundary
    results = [(name, drag(pair, np.array(u), args)) for name, u in DIRECTIONS]
    print(
        f"object {args.object}: leader {args.leader}, twin {spec.label}; "
        f"{args.distance_m} m in {args.duration_s} s (minimum jerk), held {args.hold_s} s; "
        f"twin errors {pair.twin_errors}; {time.perf_counter() - t0:.0f} s wall\n"
    )
    print(table(results, (args.leader, spec.label)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
