"""
The motion of the set-point the law follows, bounded in speed and acceleration.

:func:`~pma_epsmc.control.safety.check_reference` clamps what a reference *declares*
(its velocity and acceleration fields); :class:`MotionLimiter` bounds how the
set-point actually moves from one control sample to the next, whatever the
raw reference does (jumps, zig-zags, declared derivatives that do not match
its positions).  Plain Python, time injected.

Each output ``(x, v)`` is reachable from the one before within the sample
interval ``dt`` by a motion with ``|acceleration| <= a_max``, moving by at
most ``v_max dt`` with ``|v| <= v_max``, and from which the joint could still
stop inside the workspace ``[x_min, x_max]``.  A raw sample that is such a
step is passed through unchanged (the same object: bit-identical), so a
reference within the limits is never altered.  Any other sample is replaced
by a step toward it, integrated exactly (constant acceleration over the
step): time-optimal far from the raw reference (full acceleration, then full
speed, never faster toward it than braking at ``a_max`` onto it allows, the
raw reference modelled as moving on at its declared velocity), and a
critically damped approach with time constant :data:`SETTLE_TIME` near it;
never faster toward a workspace bound than braking allows either.  After a
jump the output therefore brakes in time (braking distance
``v^2 / (2 a_max)``) and settles on a raw reference that holds still without
passing it; once the raw reference is reachable again it passes through.
"""

from __future__ import annotations

import math
from typing import Optional

from pma_epsmc.control.reference import RefSample
from pma_epsmc.control.safety import SafetyConfig

#: Time constant [s] of the final approach: the gap to the reference closes at most at
#: its size over this, the velocity following over a quarter of it (critically damped), so
#: a small mismatch (a jittery stream) is smoothed, not corrected at full acceleration.
SETTLE_TIME = 0.02


def _onto_curve(c: float, a_dt: float, a_max: float) -> float:
    """
    Relative velocity ``w`` that ends a step on the braking curve, given ``c``.

    Solves ``c + w dt / 2 + w |w| / (2 a_max) = 0`` (``a_dt = a_max dt``): after
    the step, braking at ``a_max`` makes the relative position and velocity
    reach zero together.  ``c`` is the relative position the step would
    reach at zero relative velocity at its end.
    """
    q = 2.0 * a_max * abs(c)
    if q == 0.0:
        return 0.0
    r = q / (math.sqrt(0.25 * a_dt * a_dt + q) + 0.5 * a_dt)  # sqrt(..) - a_dt/2, stably
    return -r if c > 0.0 else r


def _stop_bounds(x: float, cfg: SafetyConfig) -> tuple[float, float]:
    """Velocities ``(down, up)`` from which braking at ``a_max`` stops inside the workspace."""
    two_a = 2.0 * cfg.a_max
    return (-math.sqrt(two_a * max(x - cfg.x_min, 0.0)),
            math.sqrt(two_a * max(cfg.x_max - x, 0.0)))


def reachable(last: RefSample, raw: RefSample, dt: float, cfg: SafetyConfig) -> bool:
    """
    Whether the set-point may go from ``last`` to ``raw`` in ``dt`` [s] within the limits.

    Velocity and acceleration fields within ``v_max``, ``a_max``; a position
    step of at most ``v_max dt``; a velocity step of at most ``a_max dt``; a
    position step that some motion with ``|acceleration| <= a_max`` joining
    the two velocities makes (within ``(a_max^2 dt^2 - dv^2) / (4 a_max)`` of
    the constant-acceleration one); inside the workspace, and able to stop
    there.
    """
    a_max, v_max = cfg.a_max, cfg.v_max
    dv = raw.v - last.v
    dx = raw.x - last.x
    slack = dx - 0.5 * dt * (last.v + raw.v)
    a_dt = a_max * dt
    down, up = _stop_bounds(raw.x, cfg)
    return (abs(raw.v) <= v_max and abs(raw.a) <= a_max
            and cfg.x_min <= raw.x <= cfg.x_max and down <= raw.v <= up
            and abs(dx) <= v_max * dt and abs(dv) <= a_dt
            and 4.0 * a_max * abs(slack) <= a_dt * a_dt - dv * dv
            and (a_max > 0.0 or slack == 0.0))


class MotionLimiter:
    """
    Second-order (speed and acceleration) rate limiter of a set-point stream.

    Call :meth:`step` once per control sample with the sample's time and the
    raw reference there, and the limits in force (a live change applies from
    the next step on).  :meth:`restart` makes the next step start afresh on
    its raw reference (where the law restarts).
    """

    def __init__(self) -> None:
        self._t: Optional[float] = None
        self._out = RefSample(0.0)

    @property
    def started(self) -> bool:
        """Whether a step has set the output since the last :meth:`restart`."""
        return self._t is not None

    @property
    def output(self) -> RefSample:
        """Return the last output."""
        return self._out

    def restart(self) -> None:
        """Start afresh at the next step, on its raw reference (within the limits)."""
        self._t = None

    def step(self, t: float, raw: RefSample, cfg: SafetyConfig) -> RefSample:
        """
        Return the set-point at time ``t`` [s] for the finite raw reference ``raw``.

        The interval since the last step counts for at most
        ``cfg.sensor_timeout`` (a longer silence is a sensor fault, after
        which the law restarts); a ``t`` not after the last one repeats the
        last output.
        """
        if self._t is None:
            out = self._start(raw, cfg)
        else:
            dt = min(t - self._t, cfg.sensor_timeout)
            if dt <= 0.0:
                return self._out
            last = self._within(self._out, cfg)
            out = raw if reachable(last, raw, dt, cfg) else self._toward(last, raw, dt, cfg)
        self._t, self._out = t, out
        return out

    @staticmethod
    def _within(ref: RefSample, cfg: SafetyConfig) -> RefSample:
        """Return ``ref``, its velocity cut to what the limits allow (after a live change)."""
        down, up = _stop_bounds(ref.x, cfg)
        v = min(max(ref.v, -cfg.v_max, down), cfg.v_max, up)
        return ref if v == ref.v else RefSample(ref.x, v, 0.0)

    @staticmethod
    def _start(raw: RefSample, cfg: SafetyConfig) -> RefSample:
        """Return the first output: ``raw`` pulled into the workspace and the limits."""
        x = min(max(raw.x, cfg.x_min), cfg.x_max)
        down, up = _stop_bounds(x, cfg)
        v = min(max(raw.v, -cfg.v_max, down), cfg.v_max, up)
        a = min(max(raw.a, -cfg.a_max), cfg.a_max)
        return raw if (x, v, a) == tuple(raw) else RefSample(x, v, a)

    @staticmethod
    def _toward(last: RefSample, raw: RefSample, dt: float, cfg: SafetyConfig) -> RefSample:
        """Return the step from ``last`` toward ``raw`` (see the module docstring)."""
        a_max, v_max = cfg.a_max, cfg.v_max
        a_dt = a_max * dt
        x, v = last.x, last.v
        ahead = x + 0.5 * dt * v  # where the step ends at zero velocity at its end
        c = ahead - raw.x + 0.5 * dt * raw.v  # ... relative to the reference moving on
        fastest = _onto_curve(c, a_dt, a_max)  # toward it: any faster cannot brake in time
        goal = -c / SETTLE_TIME
        if abs(goal) > abs(fastest):
            goal = fastest
        v1 = v + min(4.0 * dt / SETTLE_TIME, 1.0) * (raw.v + goal - v)
        if x < raw.x:  # behind it: stop before it
            v1 = min(v1, raw.v + fastest)
        elif x > raw.x:
            v1 = max(v1, raw.v + fastest)
        v1 = min(max(v1, _onto_curve(ahead - cfg.x_min, a_dt, a_max)),
                 _onto_curve(ahead - cfg.x_max, a_dt, a_max))
        v1 = min(max(v1, v - a_dt, -v_max), v + a_dt, v_max)
        x1 = x + 0.5 * dt * (v + v1)
        if cfg.x_min <= x <= cfg.x_max:  # only rounding can carry it out: keep it in
            x1 = min(max(x1, cfg.x_min), cfg.x_max)
        down, up = _stop_bounds(x1, cfg)
        v1 = min(max(v1, down), up)  # likewise: on a bound, at rest
        # (v +- a_max dt - v) / dt may round past a_max: the limit, not the rounding, holds
        return RefSample(x1, v1, min(max((v1 - v) / dt, -a_max), a_max))
