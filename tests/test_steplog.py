"""The step log's ring: what readers get back (:meth:`StepLog.since`)."""

from __future__ import annotations

from cocarry.app.core.steplog import StepLog


def test_the_step_log_returns_rows_in_order_across_its_wrap() -> None:
    """``StepLog.since`` with and without a wrap of the ring: every row once, in order, as
    copies; of a ring read late, only the rows it still holds."""
    log = StepLog(capacity=7)
    seq = 0
    seen: list[float] = []
    for k in range(40):
        log.row[:] = k
        log.commit()
        if k % 3 == 2:
            rows, seq = log.since(seq)
            rows[:, 0] = -1.0  # a copy: the log keeps its own
            seen += rows[:, 1].tolist()
    assert seen == [float(k) for k in range(39)]
    rows, _ = log.since(0)
    assert rows[:, 0].tolist() == [float(k) for k in range(33, 40)]
