"""The physics watchdog: when has the simulation diverged, and how does the session recover.

:class:`DivergenceWatch` checks after every control period that the state is finite, that no
joint is faster than ``SessionParams.divergence_speed`` and that MuJoCo raised no new warning.
:class:`AutoReset` is what follows a divergence or a failed step: a reset to home; a second
fault within 1 s (or a reset that fails) also restores the start settings, since a fault that
survives a reset may sit in a setting or in the model.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import mujoco
import numpy as np

__all__ = ["AutoReset", "DivergenceWatch"]


class DivergenceWatch:
    """Divergence checks on one ``MjData`` (rebuilt with the world's model).

    Args:
        data: The world's data; the watch keeps live views of ``qpos``, ``qvel`` and the
            warning counters.
        speed_limit: Bound on every ``|qvel|`` [m/s, rad/s].
        compiled: Run the per-step checks in :func:`.step_kernel.check_state` (numba) instead
            of numpy calls; the same tests.
    """

    def __init__(self, data: mujoco.MjData, speed_limit: float, compiled: bool = False) -> None:
        self.speed_limit = speed_limit
        self._qpos, self._qvel = data.qpos, data.qvel
        # A live int32 view of every warning counter: iterating ``data.warning`` builds
        # wrappers (≈ 250 µs per step here), each ``data.warning[i].number`` costs ≈ 1.5 µs.
        self._warn_number = data.warning.number
        self._abs_qvel = np.zeros(data.qvel.size)
        self._check_state = None
        if compiled:
            from .step_kernel import check_state

            self._check_state = check_state
        self._warn0 = self.warning_counts()
        self._warn0_array = np.array(self._warn0, dtype=self._warn_number.dtype)

    def warning_counts(self) -> list[int]:
        """MuJoCo's warning counters (``data.warning[i].number``), one per warning type."""
        return self._warn_number.tolist()

    def rebase(self) -> None:
        """Count MuJoCo's warnings from now on (after a reset's settling)."""
        self._warn0 = self.warning_counts()
        self._warn0_array[:] = self._warn0

    def diverged(self) -> str | None:
        """Why the physics diverged (``"physics diverged (…)"``), or None; every control period."""
        if self._check_state is not None:
            finite, vmax, new_warning = self._check_state(
                self._qpos, self._qvel, self._warn_number, self._warn0_array, self.speed_limit
            )
        else:
            finite, vmax, new_warning = self._checks()
        if finite and vmax <= self.speed_limit and not new_warning:
            return None
        new = np.array(self.warning_counts()) - np.array(self._warn0)
        names = [mujoco.mjtWarning(i).name for i in np.flatnonzero(new > 0)]
        if not (finite and math.isfinite(vmax)):
            names.append("non-finite state")
        elif vmax > self.speed_limit:
            names.append(f"joint speed {vmax:.3g} > {self.speed_limit:g}")
        return f"physics diverged ({', '.join(names)})"

    def _checks(self) -> tuple[bool, float, bool]:
        """``(finite, vmax, new_warning)`` as :func:`.step_kernel.check_state`, by numpy."""
        warn = self._warn_number.tolist()
        # q·q is finite iff every element is (barring |q| > 1e154, diverged anyway), and
        # q̇·q̇ <= v² bounds every |q̇_i| by v (one BLAS dot each, ≈ 2x cheaper than a ufunc
        # reduction); only above that is the largest |q̇_i| computed. NaN fails every test.
        lim = self.speed_limit
        qvel = self._qvel
        v2 = qvel.dot(qvel)
        if v2 <= lim * lim:
            vmax = math.sqrt(v2)  # an upper bound of max |q̇_i|, within the limit
        else:
            vmax = float(np.maximum.reduce(np.abs(qvel, out=self._abs_qvel)))
        finite = math.isfinite(self._qpos.dot(self._qpos))
        new_warning = warn != self._warn0 and any(
            n > n0 for n, n0 in zip(warn, self._warn0, strict=True)
        )
        return finite, vmax, new_warning

    def settled_ok(self) -> bool:
        """Finite, within the speed bound and no new MuJoCo warning since :meth:`rebase`
        (the check after a reset's settling)."""
        qvel = self._qvel
        vmax = float(np.abs(qvel).max()) if qvel.size else 0.0
        return (
            math.isfinite(self._qpos.sum())
            and vmax <= self.speed_limit
            and not any(n > n0 for n, n0 in zip(self.warning_counts(), self._warn0, strict=True))
        )


class AutoReset:
    """Resets after a fault and escalates one that repeats within 1 s.

    Args:
        control_dt_s: Control period [s] (the 1 s window is counted in control periods).
        notice: Records a message for the user.
        reset: Back home, settled and tared (``Session.reset``).
        restore_start: Rebuild the world and the control laws from the start parameters.
    """

    def __init__(
        self,
        control_dt_s: float,
        notice: Callable[[str], None],
        reset: Callable[[], None],
        restore_start: Callable[[], None],
    ) -> None:
        self._window_steps = round(1.0 / control_dt_s)
        self._notice, self._reset, self._restore_start = notice, reset, restore_start
        self.count = 0
        """Automatic resets so far."""
        self._last_step = -(10**9)

    def recover(self, why: str, step: int) -> None:
        """Reset after the fault ``why`` at control step ``step``; the message says what was done.

        Raises:
            Exception: The reset failed after the start settings were restored (nothing left).
        """
        self.count += 1
        repeated = step - self._last_step <= self._window_steps
        self._last_step = step
        if repeated:
            self._notice(f"{why}; again within 1 s of a reset: back to the start settings")
            self._restore_start()
        else:
            self._notice(f"{why}; reset to home")
        try:
            self._reset()
        except Exception as error:
            if repeated:
                raise
            self._notice(
                f"reset failed ({type(error).__name__}: {error}): back to the start settings"
            )
            self._restore_start()
            self._reset()
