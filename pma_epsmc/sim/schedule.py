"""
Wall-clock stepping of a simulated rig: how many periods a tick owes.

The sim node steps its rig from a sampling thread that sleeps to each
period's end (:attr:`PeriodSchedule.next_due`); a tick can come late, twice in
one period, or after a stall.  :class:`PeriodSchedule` keeps the rig's period
count ``k`` on ``t0 + k dt`` and says, for a tick at ``now``, how many periods
to step (0 for a second tick in the same period), catching up at most
``max_catch_up`` periods and dropping the rest (a debugger or an overload
must not make the rig race).  Pure: the caller passes the time.
"""

from __future__ import annotations


class PeriodSchedule:
    """Period bookkeeping of a real-time rig started at ``t0`` with period ``dt``."""

    def __init__(self, dt: float, t0: float, max_catch_up: int = 20) -> None:
        if not dt > 0.0 or max_catch_up < 1:
            raise ValueError("dt must be positive and max_catch_up at least 1")
        self.dt = dt
        self.t0 = t0
        self.max_catch_up = max_catch_up
        #: Periods the rig has been stepped (its state is at ``t0 + k dt``).
        self.k = 0
        #: Periods that were due, dropped ones included.
        self.periods = 0
        #: Periods stepped more than one period after they were due, or dropped.
        self.late = 0

    @property
    def state_time(self) -> float:
        """Return the steady-clock time the rig's state belongs to, ``t0 + k dt``."""
        return self.t0 + self.k * self.dt

    @property
    def next_due(self) -> float:
        """
        Return the steady-clock time the next period is due, ``t0 + (k + 1) dt``.

        A tick exactly on it may owe nothing, by rounding (``now - t0`` has
        the float resolution of the uptime); one a resolvable instant later owes
        the period: a thread that sleeps to it and finds nothing owed ticks again.
        """
        return self.t0 + (self.k + 1) * self.dt

    def advance(self, now: float) -> int:
        """Return how many periods to step for a tick at ``now`` (and count them)."""
        due = int((now - self.t0) / self.dt)
        if due <= self.k:
            return 0
        dropped = due - self.k - self.max_catch_up
        if dropped > 0:
            self.late += dropped
            self.periods += dropped
            self.k += dropped
        steps = due - self.k
        for _ in range(steps):
            self.k += 1
            self.periods += 1
            if now - self.state_time > self.dt:
                self.late += 1
        return steps
