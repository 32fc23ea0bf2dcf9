r"""O(1) integral of a sampled vector signal over the last ``window_s`` seconds (eq. 4's windows).

The state lives in three arrays, so the per-step functions below run unchanged as Python (the
readable path) and compiled by numba (:mod:`.aci_kernel`, which compiles these very functions):

* ``buf`` Shape (capacity, dim + 1): a ring of samples, row = :math:`(v_k\,dt_k, dt_k)`;
* ``ints`` Shape (3,), int64: ``[head, count, pushes since the last recompute]``;
* ``floats`` Shape (2 + dim,): ``[span T, window W, running sum (dim)]``.

:class:`SlidingWindowIntegral` owns them and adds what is not per step (reset, growth, window
changes, take-over).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "SlidingWindowIntegral",
    "window_add",
    "window_integral",
    "window_recompute",
    "window_trim",
]

_HEAD, _COUNT, _SINCE = 0, 1, 2
_SPAN, _WINDOW, _SUM = 0, 1, 2


def window_add(
    buf: np.ndarray, ints: np.ndarray, floats: np.ndarray, v: np.ndarray, dt: float
) -> None:
    """Append the sample ``v`` (Shape (dim,)) held over ``dt`` [s]; the ring must have room
    (``ints[1] < len(buf)``). The caller runs :func:`window_trim` and
    :func:`window_recompute` next (:meth:`SlidingWindowIntegral.push`)."""
    dim = buf.shape[1] - 1
    cap = buf.shape[0]
    i = ints[_HEAD] + ints[_COUNT]
    if i >= cap:
        i -= cap
    for c in range(dim):
        inc = v[c] * dt
        floats[_SUM + c] += inc
        buf[i, c] = inc
    buf[i, dim] = dt
    floats[_SPAN] += dt
    ints[_COUNT] += 1
    ints[_SINCE] += 1


def window_trim(buf: np.ndarray, ints: np.ndarray, floats: np.ndarray) -> None:
    """Drop the oldest samples while the rest still cover the window."""
    dim = buf.shape[1] - 1
    cap = buf.shape[0]
    while ints[_COUNT] > 1 and floats[_SPAN] - buf[ints[_HEAD], dim] >= floats[_WINDOW]:
        h = ints[_HEAD]
        for c in range(dim):
            floats[_SUM + c] -= buf[h, c]
        floats[_SPAN] -= buf[h, dim]
        for c in range(dim + 1):
            buf[h, c] = 0.0
        ints[_HEAD] = h + 1 if h + 1 < cap else 0
        ints[_COUNT] -= 1


def window_recompute(buf: np.ndarray, ints: np.ndarray, floats: np.ndarray) -> None:
    """The running sums afresh from the ring (compensated sums: drift-free), once as many
    samples as the ring holds have been added since the last time."""
    dim = buf.shape[1] - 1
    cap = buf.shape[0]
    if ints[_SINCE] < cap:
        return
    for c in range(dim + 1):
        total = 0.0
        carry = 0.0  # Neumaier: what the running total lost to rounding
        for k in range(ints[_COUNT]):
            j = ints[_HEAD] + k
            if j >= cap:
                j -= cap
            x = buf[j, c]
            t = total + x
            if abs(total) >= abs(x):
                carry += (total - t) + x
            else:
                carry += (x - t) + total
            total = t
        if c < dim:
            floats[_SUM + c] = total + carry
        else:
            floats[_SPAN] = total + carry
    ints[_SINCE] = 0


def window_integral(buf: np.ndarray, ints: np.ndarray, floats: np.ndarray, out: np.ndarray) -> None:
    r""":math:`\int_{t_c - W}^{t_c} v\,dt` into ``out`` (Shape (dim,)): the retained samples'
    sum less the part of the oldest one that lies before the window."""
    dim = buf.shape[1] - 1
    excess = floats[_SPAN] - floats[_WINDOW]
    if excess <= 0.0 or ints[_COUNT] == 0:
        for c in range(dim):
            out[c] = floats[_SUM + c]
        return
    h = ints[_HEAD]
    frac = excess / buf[h, dim]
    for c in range(dim):
        out[c] = floats[_SUM + c] - frac * buf[h, c]


class SlidingWindowIntegral:
    r"""O(1) integral of a sampled vector signal over the last ``window_s`` seconds.

    Sample k holds the value :math:`v_k` over :math:`(t_{k-1}, t_k]` (zero-order hold, length
    :math:`dt_k`). The integral over :math:`[t_c - W, t_c]` is

    .. math::

        I = \sum_{k \in \text{window}} v_k\,dt_k - \max(0, T - W)\, v_{oldest},

    where the ring buffer keeps exactly the samples that overlap the window (span
    :math:`T = \sum dt_k`, :math:`T - dt_{oldest} < W`) and the second term removes the part of
    the oldest sample that lies before the window. This is exact for any ``dt`` sequence.

    * Start-up / after :meth:`reset`: the signal is taken as 0 before the first sample, so the
      integral is the sum of everything pushed so far (:attr:`span_s` < ``window_s``) and grows
      into the full window.
    * Drift: the running sums are recomputed (compensated summation) from the buffer every time
      as many samples as the buffer holds have been pushed (O(1) amortised).
    * :meth:`set_window` shrinking the window drops samples at once (still exact); growing it
      cannot recover discarded history, so the integral then covers the retained samples (the
      old window rounded up to whole samples, :attr:`span_s`) and grows into the new length as
      samples arrive, exactly as at start-up.

    Args:
        window_s: Window length W [s], > 0.
        dim: Signal dimension. Default 3.
        dt_hint: Expected sample period [s], sizes the buffer (it grows if needed).
    """

    def __init__(self, window_s: float, dim: int = 3, dt_hint: float = 0.002) -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"window_s must be finite and in (0, inf) [s], got {window_s}")
        if dim < 1:
            raise ValueError(f"dim must be >= 1, got {dim}")
        if not (math.isfinite(dt_hint) and dt_hint > 0.0):
            raise ValueError(f"dt_hint must be finite and in (0, inf) [s], got {dt_hint}")
        cap = math.ceil(window_s / dt_hint) + 2
        self.buf = np.zeros((cap, int(dim) + 1))
        """The ring of samples, rows ``(v dt, dt)`` (module docstring)."""
        self.ints = np.zeros(3, dtype=np.int64)
        """``[head, count, pushes since the last recompute]``."""
        self.floats = np.zeros(2 + int(dim))
        """``[span, window, running sum]``."""
        self.floats[_WINDOW] = float(window_s)
        self._out = np.zeros(int(dim))

    # ------------------------------------------------------------------ properties
    @property
    def window_s(self) -> float:
        """Window length W [s]."""
        return float(self.floats[_WINDOW])

    @property
    def dim(self) -> int:
        """Signal dimension."""
        return self.buf.shape[1] - 1

    @property
    def span_s(self) -> float:
        """Time covered by the retained samples [s] (< window_s until the window is full)."""
        return float(self.floats[_SPAN])

    @property
    def count(self) -> int:
        """Number of retained samples."""
        return int(self.ints[_COUNT])

    @property
    def is_full(self) -> bool:
        """Whether the retained samples cover the whole window."""
        return self.floats[_SPAN] >= self.floats[_WINDOW]

    @property
    def has_room(self) -> bool:
        """Whether the ring takes one more sample without growing."""
        return self.ints[_COUNT] < self.buf.shape[0]

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget all samples (the integral becomes 0)."""
        self.buf.fill(0.0)
        self.ints.fill(0)
        window = self.floats[_WINDOW]
        self.floats.fill(0.0)
        self.floats[_WINDOW] = window

    def copy_from(self, other: SlidingWindowIntegral) -> None:
        """Take over another window's samples (same dim); this window's length is kept.

        Args:
            other: Source window.
        """
        if other.dim != self.dim:
            raise ValueError(f"dim mismatch: {other.dim} vs {self.dim}")
        rows = other._ordered_rows()
        n = len(rows)
        self.buf = np.zeros((max(len(self.buf), n + 2), self.dim + 1))
        self.buf[:n] = rows
        self.ints[:] = (0, n, len(self.buf))  # due for a recompute at once
        window_recompute(self.buf, self.ints, self.floats)
        window_trim(self.buf, self.ints, self.floats)

    def set_window(self, window_s: float) -> None:
        """Change the window length (see the class docstring for what growing means).

        Args:
            window_s: New length W [s], > 0.
        """
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f"window_s must be finite and in (0, inf) [s], got {window_s}")
        self.floats[_WINDOW] = float(window_s)
        window_trim(self.buf, self.ints, self.floats)

    def grow(self) -> None:
        """Double the ring's capacity (the samples kept, oldest first)."""
        rows = self._ordered_rows()
        n = len(rows)
        self.buf = np.zeros((2 * len(self.buf), self.dim + 1))
        self.buf[:n] = rows
        self.ints[_HEAD] = 0

    def _ordered_rows(self) -> np.ndarray:
        """The retained rows, oldest first, Shape (count, dim + 1) (a copy)."""
        head, count = int(self.ints[_HEAD]), int(self.ints[_COUNT])
        return self.buf[(head + np.arange(count)) % len(self.buf)]

    # ------------------------------------------------------------------ per step
    def push(self, v: Sequence[float] | np.ndarray, dt: float) -> None:
        """Add one sample held over ``dt``.

        Args:
            v: Sample value, Shape (dim,) (array or sequence of floats).
            dt: Its duration [s], > 0.
        """
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 [s], got {dt}")
        sample = np.asarray(v, dtype=float)
        if sample.shape != (self.dim,):
            raise ValueError(f"sample must have {self.dim} values, got {sample.size}")
        if not self.has_room:
            self.grow()
        window_add(self.buf, self.ints, self.floats, sample, float(dt))
        window_trim(self.buf, self.ints, self.floats)
        window_recompute(self.buf, self.ints, self.floats)

    def integral_list(self) -> list[float]:
        """The window integral as a list of floats, Shape (dim,)."""
        window_integral(self.buf, self.ints, self.floats, self._out)
        return self._out.tolist()

    def integral(self) -> np.ndarray:
        r""":math:`\int_{t_c - W}^{t_c} v\,dt`, Shape (dim,) (a new array; [m] for velocities)."""
        return np.array(self.integral_list())

    def norm(self) -> float:
        """Euclidean norm of :meth:`integral` (a displacement [m] for velocities)."""
        return math.sqrt(math.fsum(x * x for x in self.integral_list()))
