"""The study's protocol constants and parameters: states, orders, rules, IDs, blind labels.

What a participant's session looks like (the paper's sec. IV-B and IV-D, done with real people
in the browser) is described in docs/study.md; :class:`StudyModeParams` holds every choice the
experimenter can make, :func:`validate_participant_id` keeps names out of the files, and
:func:`blind_text` replaces controller names by the participant's labels ``A``, ``B``, ….
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping

from ...controllers.aci import CONTROLLER_NAMES
from ..core.params import check_controller, check_object
from ..paper.path import PathParams

__all__ = [
    "ID_PATTERN",
    "INTERVAL_TITLES",
    "ORDERS",
    "RULES_MARKDOWN",
    "STATES",
    "StudyModeParams",
    "blind_text",
    "validate_participant_id",
]

ID_PATTERN = r"P\d{2,3}"
"""Anonymous participant IDs: ``P`` and 2-3 digits (``P01``, ``P123``), case-insensitive."""

STATES = (
    "idle",
    "rules",
    "arming",
    "ready",
    "running",
    "after_familiarisation",
    "after_trial",
    "questionnaire",
    "finished",
)
"""States of :class:`~cocarry.app.study.mode.StudyMode` (docs/study.md)."""

ORDERS = ("blocked", "interleaved")
"""Trial orders: one block per controller (questionnaires after each) or all mixed."""

RULES_MARKDOWN = """\
**Your task.** Together with the robot, carry the object along the green track as drawn:
① lower it and lift it back, then the square: ② pull it away from the robot, ③ move it to
your right, ④ push it towards the robot, ⑤ move it to your left, back to the start.

**Rules** (as in the original study):

1. Keep the object inside the drawn track.
2. If the object is tilted at the end of a sub-movement, do not start the next one: first
   push or pull the object so that the robot moves back into line, then go on.
3. Finish as fast as you can.

**How.** Drag the arrows of the gizmo at the hand. The trial starts when the hand leaves the
start and ends when it comes back there at the end of the square. You will meet two robot
behaviours, called **A** and **B**; after each you answer a short questionnaire.
"""
"""The rules shown before the first trial (the paper's guidelines, sec. IV-B)."""

INTERVAL_TITLES: tuple[str, ...] = (
    "lowering and lifting",
    "pulling",
    "moving sideways to the right",
    "pushing",
    "moving sideways to the left",
)
"""Interval k's name in the paper (Fig. 4), for the panel."""


@dataclasses.dataclass(frozen=True)
class StudyModeParams:
    """How the study runs (the defaults are the paper's protocol).

    Attributes:
        controllers: Controllers compared (distinct; 2 for the sign tests).
        reps: Repetitions per controller, >= 1 (paper: 5).
        object: Object carried (``rigid``, ``partial``, ``rope``; paper: partial).
        order: ``blocked`` (one block per controller, questionnaires after each) or
            ``interleaved`` (all trials mixed, questionnaires at the end).
        familiarisation: Offer a familiarisation run per controller before the trials.
        scale: Scale of the path (depth, side, band), in (0, 3]; < 1 for quick tests.
        path: Path geometry before scaling (paper: 0.3 m down-up, 1 m square, 0.1 m band).
        start_zone_m: Radius of the start zone [m]; None: a quarter of the scaled band.
        reach_m: Radius within which a corner counts as reached [m]; None: half the scaled
            band. Must be below half the shortest sub-movement.
        tilt_tolerance_m: The panel warns "tilted" when the D_AM vector is longer [m].
        max_trial_s: A trial still running after this long is aborted [s of sim time].
        tlx_weighting: Ask the 15 pairwise comparisons of the NASA-TLX too.
        record_rrd: Write one rerun ``.rrd`` per run (needs rerun).
        seed: Study seed, combined with the participant ID for the order.
    """

    controllers: tuple[str, ...] = ("aci", "admittance")
    reps: int = 5
    object: str = "partial"
    order: str = "blocked"
    familiarisation: bool = True
    scale: float = 1.0
    path: PathParams = dataclasses.field(default_factory=PathParams)
    start_zone_m: float | None = None
    reach_m: float | None = None
    tilt_tolerance_m: float = 0.05
    max_trial_s: float = 300.0
    tlx_weighting: bool = False
    record_rrd: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        self._check_choices()
        self._check_geometry()
        if not (math.isfinite(self.tilt_tolerance_m) and self.tilt_tolerance_m > 0):
            raise ValueError(f"tilt_tolerance_m must be > 0 [m], got {self.tilt_tolerance_m}")
        if not (math.isfinite(self.max_trial_s) and self.max_trial_s > 0):
            raise ValueError(f"max_trial_s must be > 0 [s], got {self.max_trial_s}")

    def _check_choices(self) -> None:
        """Controllers, repetitions, object and order are ones the study knows."""
        if not self.controllers or len(set(self.controllers)) != len(self.controllers):
            raise ValueError(f"controllers must be distinct and non-empty, got {self.controllers}")
        for c in self.controllers:
            check_controller(c)
        if len(self.controllers) > 26:
            raise ValueError("at most 26 controllers (labels A-Z)")
        if not (isinstance(self.reps, int) and 1 <= self.reps <= 100):
            raise ValueError(f"reps must be an integer in [1, 100], got {self.reps!r}")
        check_object(self.object)
        if self.order not in ORDERS:
            raise ValueError(f"unknown order {self.order!r}; valid orders: {', '.join(ORDERS)}")

    def _check_geometry(self) -> None:
        """The scale is sane and both zones fit inside the shortest sub-movement."""
        if not (math.isfinite(self.scale) and 0 < self.scale <= 3):
            raise ValueError(f"scale must be in (0, 3], got {self.scale}")
        path = self.scaled_path
        shortest = min(path.depth_m if path.depth_m > 0 else math.inf, path.side_m)
        if not (0 < self.reach <= shortest / 2):
            raise ValueError(
                f"reach_m must be in (0, {shortest / 2:.4g}] m (half the shortest sub-movement), "
                f"got {self.reach}"
            )
        if not (0 < self.start_zone < shortest):
            raise ValueError(
                f"start_zone_m must be in (0, {shortest:.4g}) m (the shortest sub-movement), "
                f"got {self.start_zone}"
            )

    @property
    def scaled_path(self) -> PathParams:
        """The path actually used (``path`` scaled by ``scale``)."""
        return self.path.scaled(self.scale)

    @property
    def reach(self) -> float:
        """Corner reach radius [m] (``reach_m`` or half the scaled band)."""
        return self.reach_m if self.reach_m is not None else self.scaled_path.band_m / 2

    @property
    def start_zone(self) -> float:
        """Start-zone radius [m] (``start_zone_m`` or a quarter of the scaled band)."""
        return self.start_zone_m if self.start_zone_m is not None else self.scaled_path.band_m / 4


_NAMES_RE = re.compile(
    "(?<![a-z])(" + "|".join(sorted(CONTROLLER_NAMES, key=len, reverse=True)) + ")(?![a-z])",
    re.IGNORECASE,
)  # whole words only: "facing" keeps its "aci"


def blind_text(text: str, labels: Mapping[str, str]) -> str:
    """``text`` with every controller name replaced by its blind label (``?`` if unknown)."""
    return _NAMES_RE.sub(lambda m: labels.get(m.group(0).lower(), "?"), text)


def validate_participant_id(text: str) -> str:
    """The participant ID normalised (upper case), or ValueError with a message.

    Only anonymous IDs are accepted (:data:`ID_PATTERN`): never a name.
    """
    pid = str(text).strip().upper()
    if not re.fullmatch(ID_PATTERN, pid):
        shown = str(text).strip()[:40]
        raise ValueError(
            f"participant ID {shown!r} is not an anonymous ID: use P and 2-3 digits, e.g. P01 "
            "(never a name)"
        )
    return pid
