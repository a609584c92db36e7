"""
References that arrive as messages, turned into smooth ``RefSample`` streams.

Two ways a set-point reaches the controller (plain Python, no ROS):

- :class:`Trajectory`: a whole time-parameterised trajectory (knot times and
  positions, optionally velocities and accelerations), interpolated by
  quintic Hermite segments when accelerations are given, cubic Hermite when
  velocities are, and a natural cubic spline (C2) from positions alone.
- :class:`SetpointStream`: single set-points arriving at any rate.  Given
  velocities (and accelerations) are used exactly and extrapolated to each
  control sample; positions alone are smoothed by an integrator-chain
  observer (:class:`~pma_epsmc.control.estimators.ChainObserver`), which gives
  consistent velocity and acceleration without differentiating noise.  The
  observer passes a step by ~20 %, so a set-point to hold (the first of a
  stream, one sent three times running, or the first after a silence) is
  approached and never passed: the smoothing stops on it where it reaches it;
  so is the last one once the stream has been silent.  A silence is longer
  than both the extrapolation horizon and three of the stream's own intervals,
  so slow streams and streams sent twice over are smoothed as before.
  :class:`StreamClock` says when a streamed set-point was taken, so that one
  delayed on its way is extrapolated from its own time, not its arrival.
"""

from __future__ import annotations

import bisect
import collections
import math
from typing import Optional, Sequence

import numpy as np

from pma_epsmc.control.estimators import ChainObserver
from pma_epsmc.control.reference import RefSample


def _natural_spline_slopes(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Knot velocities of the natural cubic spline through ``(t, x)`` (Thomas algorithm)."""
    h = np.diff(t)
    d = np.diff(x) / h
    # Tridiagonal system in the knot slopes m (C2 continuity, natural ends).
    lower = np.concatenate(([0.0], h[1:], [1.0]))
    diag = np.concatenate(([2.0], 2.0 * (h[:-1] + h[1:]), [2.0]))
    upper = np.concatenate(([1.0], h[:-1], [0.0]))
    rhs = np.concatenate(([3.0 * d[0]], 3.0 * (h[1:] * d[:-1] + h[:-1] * d[1:]), [3.0 * d[-1]]))
    # The recurrences run on Python floats: the same arithmetic, without NumPy's per-element cost.
    lo, dg, up, r = lower.tolist(), diag.tolist(), upper.tolist(), rhs.tolist()
    for i in range(1, len(dg)):
        w = lo[i] / dg[i - 1]
        dg[i] -= w * up[i - 1]
        r[i] -= w * r[i - 1]
    m = r
    m[-1] = r[-1] / dg[-1]
    for i in range(len(dg) - 2, -1, -1):
        m[i] = (r[i] - up[i] * m[i + 1]) / dg[i]
    return np.array(m)


class Trajectory:
    """
    Smooth interpolation of a time-parameterised single-joint trajectory.

    Before the first knot the trajectory holds its first position, after the
    last knot its last position (both at rest).

    Parameters
    ----------
    times:
        Strictly increasing knot times [s] (absolute, on the caller's clock).
    positions:
        Knot positions [m].
    velocities, accelerations:
        Knot derivatives [m/s], [m/s^2], or None where the message omits them.

    """

    def __init__(
        self,
        times: Sequence[float],
        positions: Sequence[float],
        velocities: Optional[Sequence[float]] = None,
        accelerations: Optional[Sequence[float]] = None,
    ) -> None:
        t = np.asarray(times, float)
        x = np.asarray(positions, float)
        if t.ndim != 1 or t.size == 0 or x.shape != t.shape:
            raise ValueError("times and positions must be non-empty and of the same length")
        for name, arr in (("velocities", velocities), ("accelerations", accelerations)):
            if arr is not None and len(arr) != t.size:
                raise ValueError(f"{name} must have one value per knot")
        if accelerations is not None and velocities is None:
            raise ValueError("accelerations need velocities")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
            raise ValueError("non-finite knot time or position")
        if t.size > 1 and not np.all(np.diff(t) > 0.0):
            raise ValueError("knot times must be strictly increasing")
        if velocities is not None:
            v = np.asarray(velocities, float)
        elif t.size > 1:
            v = _natural_spline_slopes(t, x)
        else:
            v = np.zeros(1)
        a = np.asarray(accelerations, float) if accelerations is not None else None
        if not np.all(np.isfinite(v)) or (a is not None and not np.all(np.isfinite(a))):
            raise ValueError("non-finite knot velocity or acceleration")
        self.quintic = a is not None
        self.t = t.tolist()
        self._coeffs = self._segments(t, x, v, a)
        self._x0, self._x1 = float(x[0]), float(x[-1])
        self._k = 0
        self._row = self._coeffs[0].tolist() if t.size > 1 else []

    @property
    def start(self) -> float:
        """Time of the first knot [s]."""
        return self.t[0]

    @property
    def end(self) -> float:
        """Time of the last knot [s]."""
        return self.t[-1]

    @staticmethod
    def _segments(
        t: np.ndarray, x: np.ndarray, v: np.ndarray, a: Optional[np.ndarray]
    ) -> np.ndarray:
        """Polynomial coefficients ``c0..c5`` in ``s = t - t_k``, one row per segment."""
        h = np.diff(t)
        x0, x1, v0, v1 = x[:-1], x[1:], v[:-1], v[1:]
        out = np.zeros((h.size, 6))
        out[:, 0], out[:, 1] = x0, v0
        if a is None:  # cubic Hermite
            out[:, 2] = (3.0 * (x1 - x0) / h - 2.0 * v0 - v1) / h
            out[:, 3] = (2.0 * (x0 - x1) / h + v0 + v1) / (h * h)
            return out
        # quintic Hermite: match x, v, a at both ends
        a0, a1 = a[:-1], a[1:]
        dx = x1 - x0 - v0 * h - 0.5 * a0 * h * h
        dv = v1 - v0 - a0 * h
        da = a1 - a0
        # powers by the C library's pow(), as a scalar's: NumPy's vector pow rounds differently
        h3, h4, h5 = (np.array([hk**n for hk in h.tolist()]) for n in (3, 4, 5))
        out[:, 2] = 0.5 * a0
        out[:, 3] = (10.0 * dx - 4.0 * dv * h + 0.5 * da * h * h) / h3
        out[:, 4] = (-15.0 * dx + 7.0 * dv * h - da * h * h) / h4
        out[:, 5] = (6.0 * dx - 3.0 * dv * h + 0.5 * da * h * h) / h5
        return out

    def __call__(self, t: float) -> RefSample:
        """Return position, velocity and acceleration at time ``t`` [s]."""
        times = self.t
        if t <= times[0]:
            return RefSample(self._x0)
        if t >= times[-1]:
            return RefSample(self._x1)
        k = self._k
        if not times[k] <= t < times[k + 1]:  # samples usually move on by one segment
            k = bisect.bisect_right(times, t) - 1
            self._k = k
            self._row = self._coeffs[k].tolist()  # Python floats: cheaper to evaluate
        s = t - times[k]
        c0, c1, c2, c3, c4, c5 = self._row
        x = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
        v = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
        acc = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
        return RefSample(x, v, acc)


class SetpointStream:
    """
    A reference from set-points that arrive one at a time, at any rate.

    Parameters
    ----------
    bandwidth_hz:
        Bandwidth of the smoothing observer for position-only set-points.
    dt:
        Control period [s] (how often :meth:`sample` is called).
    horizon:
        Longest extrapolation of a set-point with derivatives [s]; beyond it
        the set-point is held where the extrapolation stopped.

    """

    def __init__(self, bandwidth_hz: float, dt: float, horizon: float = 0.1) -> None:
        self.observer = ChainObserver(3, bandwidth_hz, dt)
        self.horizon = horizon
        self._t: Optional[float] = None
        self._point = RefSample(0.0)
        self._exact = False
        self._last_v: Optional[tuple[float, float]] = None
        self._started = False
        self._side = 0.0  # sign of (held set-point - smoothed position) when held, else 0
        self._stopped = False  # stopped on the held set-point (until a new one)
        self._before = math.nan  # the position-only set-point before the last one
        self._interval = 0.0  # time between the last two set-points [s]

    def reset(self, x: float, v: float = 0.0, a: float = 0.0) -> None:
        """
        Start at ``x`` (e.g. the measured position when enabled), at rest unless ``v``, ``a``.

        Set-points from positions alone then glide on from there; until one
        arrives the stream settles at ``x``.
        """
        self.observer.reset([x, v, a])
        self._point = RefSample(x)
        self._t = None
        self._exact = False
        self._last_v = None
        self._started = True
        self._side = 0.0
        self._stopped = False
        self._before = math.nan
        self._interval = 0.0

    @property
    def started(self) -> bool:
        """Whether :meth:`reset` or :meth:`push` has given a starting point."""
        return self._started

    def push(
        self, t: float, x: float, v: Optional[float] = None, a: Optional[float] = None
    ) -> None:
        """
        Take the set-point ``x`` [m] received at ``t`` [s], with derivatives if given.

        A missing acceleration next to a given velocity is the difference of
        the last two velocities over their arrival times.
        """
        if not self._started:
            self.reset(x)
        if v is None:
            # The first set-point of a stream, one sent three times running, or the first
            # after a silence: a step to hold, not a sample of a smooth motion.
            last = self._point.x
            held = (self._exact or self._t is None or x == last == self._before
                    or self._silent(t))
            self._before = last
            self._exact = False
            self._last_v = None
            self._point = RefSample(x)
            self._side, self._stopped = 0.0, False
            if held:
                self._hold(x)
        else:
            if a is None:
                prev = self._last_v
                a = (v - prev[1]) / (t - prev[0]) if prev and t > prev[0] else 0.0
            self._last_v = (t, v)
            self._exact = True
            self._point = RefSample(x, v, a)
            # keep the observer on the exact stream so a switch to positions is smooth
            self.observer.reset([x, v, a])
        if self._t is not None and t > self._t:
            self._interval = t - self._t
        self._t = t

    def _silent(self, t: float) -> bool:
        """Whether no set-point came for longer than the horizon and three intervals."""
        return self._t is not None and t - self._t > max(self.horizon, 3.0 * self._interval)

    def sample(self, t: float) -> RefSample:
        """Return the reference at control sample time ``t`` [s] (call once per period)."""
        p = self._point
        if self._exact and self._t is not None:
            s = t - self._t
            if s <= 0.0:
                return p
            if s < self.horizon:
                return RefSample(p.x + s * (p.v + 0.5 * s * p.a), p.v + s * p.a, p.a)
            s = self.horizon  # the stream stopped: hold where extrapolation ended
            return RefSample(p.x + s * (p.v + 0.5 * s * p.a))
        if self._side == 0.0 and not self._stopped and self._silent(t):
            self._hold(p.x)  # the stream went silent: it holds its last set-point
        if self._stopped:
            return RefSample(p.x)
        z = self.observer.update(p.x)
        if self._side != 0.0 and (float(z[0]) - p.x) * self._side > 0.0:
            self._stop(p.x)  # passed the set-point it holds: stop on it
            return RefSample(p.x)
        return RefSample(float(z[0]), float(z[1]), float(z[2]))

    def _hold(self, x: float) -> None:
        """Hold ``x``: stop on it where the smoothing reaches it (no jump onto it)."""
        gap = x - float(self.observer.state[0])
        if gap == 0.0:
            self._stop(x)
        else:
            self._side = 1.0 if gap > 0.0 else -1.0

    def _stop(self, x: float) -> None:
        self.observer.reset([x])
        self._side, self._stopped = 0.0, True


class StreamClock:
    """
    The local time a streamed set-point was taken at, from its source's own time.

    A set-point carries its source's time (``time_from_start``); the offset to
    the local clock is the smallest ``arrival - source time`` of the last
    ``window`` seconds, the least delayed arrival, so a point held up on its
    way (a preempted sender, a busy receiver) is placed where it belongs.
    A source time that does not advance (a restarted or untimed source, such
    as one that always sends 0) starts over from the arrival, as does a
    placement more than ``max_age`` seconds before the arrival (a source whose
    time runs slower than the local clock); either way the arrival time is
    the answer then.
    """

    def __init__(self, window: float = 1.0, max_age: float = 0.1) -> None:
        self.window = window
        self.max_age = max_age
        self._offsets: collections.deque[tuple[float, float]] = collections.deque()
        self._last: Optional[float] = None

    def place(self, arrival: float, source_time: float) -> float:
        """Return the local time [s] of a set-point that arrived at ``arrival`` [s]."""
        offsets = self._offsets
        if self._last is not None and source_time <= self._last:
            offsets.clear()
        self._last = source_time
        offset = arrival - source_time
        while offsets and offsets[-1][1] >= offset:  # the front is the window's minimum
            offsets.pop()
        offsets.append((arrival, offset))
        while offsets[0][0] < arrival - self.window:
            offsets.popleft()
        placed = source_time + offsets[0][1]
        if arrival - placed > self.max_age:
            offsets.clear()
            offsets.append((arrival, offset))
            placed = arrival
        return placed
