"""The runtime re-tare of the F/T sensor as a small state machine (a Tare command, an object
of another mass).

The robot holds still while the object settles, then while the sensor's readings are averaged
into the new bias; afterwards the controllers restart from the held pose. The tare at reset is
not this machine: ``Session.reset`` settles and tares before the session runs.

::

    IDLE --request--> SETTLING --t >= settle end--> AVERAGING --t >= hold end--> IDLE (tared)
      any phase --request--> SETTLING (samples so far are dropped)
      any phase --cancel---> IDLE (a reset tared the sensor itself)
"""

from __future__ import annotations

import enum
from typing import Protocol

import numpy as np

__all__ = ["RuntimeTare", "TarePhase", "TareSink"]


class TarePhase(enum.Enum):
    """Where a runtime tare stands."""

    IDLE = "idle"
    """No tare pending: the controllers run."""
    SETTLING = "settling"
    """The robot holds still and the object settles; no samples yet."""
    AVERAGING = "averaging"
    """The robot holds still; every control period adds one F/T sample to the average."""


class TareSink(Protocol):
    """What a tare feeds (a :class:`~cocarry.controllers.wrench.WrenchPipeline`)."""

    def tare_begin(self) -> None: ...

    def add_tare_sample(self, f_site: np.ndarray, R_world_site: np.ndarray) -> None: ...

    def tare_end(self) -> int: ...


class RuntimeTare:
    """A runtime tare's phase and deadlines; :meth:`advance` once per held control period.

    Args:
        settle_s: Holding before the first sample [s] (``SessionParams.retare_settle_s``).
        average_s: Length of the averaging [s] (``SessionParams.tare_average_s``), > 0.
    """

    __slots__ = ("_average_end_s", "_average_start_s", "average_s", "holding", "phase", "settle_s")

    def __init__(self, settle_s: float, average_s: float) -> None:
        self.settle_s = settle_s
        self.average_s = average_s
        self.phase = TarePhase.IDLE
        self.holding = False
        """Whether the robot must hold still (the phase is not IDLE): the per-step test."""
        self._average_start_s = -1.0
        self._average_end_s = -1.0

    def request(self, t_s: float) -> None:
        """Start a tare at simulated time ``t_s`` [s]: hold, settle, average.

        A tare already averaging starts over: its samples were taken with the previous object
        and would bias the new tare.
        """
        self.phase = TarePhase.SETTLING
        self.holding = True
        self._average_start_s = t_s + self.settle_s
        self._average_end_s = self._average_start_s + self.average_s

    def cancel(self) -> None:
        """Forget a pending tare (its hold and any samples collected so far)."""
        self.phase = TarePhase.IDLE
        self.holding = False
        self._average_start_s = -1.0
        self._average_end_s = -1.0

    def advance(
        self, t_s: float, sink: TareSink, f_site: np.ndarray, R_world_site: np.ndarray
    ) -> bool:
        """One held control period at ``t_s`` [s] with the raw F/T reading ``f_site`` [N],
        Shape (3,), and the sensor's rotation ``R_world_site``, Shape (3, 3) or (9,).

        Returns:
            True when the tare finished in this period (the sink holds the new bias).
        """
        if self.phase is TarePhase.SETTLING and t_s >= self._average_start_s:
            sink.tare_begin()
            self.phase = TarePhase.AVERAGING
        if self.phase is not TarePhase.AVERAGING:
            return False
        sink.add_tare_sample(f_site, R_world_site)
        if not t_s >= self._average_end_s:
            return False
        sink.tare_end()
        self.cancel()
        return True
