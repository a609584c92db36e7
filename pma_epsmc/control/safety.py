"""
Safety of the loop, in plain Python: a person is attached to the muscle.

Everything the controller node does before a sample reaches the law and
after the law's command leaves it lives here, free of ROS and with injected
time, so it is unit-tested with a fake clock:

- :func:`check_sample`, :func:`check_reference`, :func:`check_stamp`: reject
  (or clamp) bad input with a reason, counted by the node;
- :class:`RateLimiter` and :func:`soft_limit`: shape the command;
- :class:`Supervisor`: the enable / sensor-timeout / e-stop / oscillation
  state machine that decides whether the law runs and what the valve gets
  otherwise;
- :class:`SafetyMode`: the modes of this state machine and of the driver's
  (:mod:`pma_epsmc.driver.supervisor`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
import math
from typing import Optional, Sequence

from pma_epsmc.control.oscillation import OscillationDetector
from pma_epsmc.control.reference import RefSample
from pma_epsmc.params.spec import param, validate


class SafetyMode(str, Enum):
    """
    Modes of the safety state machines: the controller's and the driver's.

    The value is what the controller's ``/diagnostics`` reports as ``mode``
    (the driver words its ``vent_reason`` from it); each state machine
    documents which modes it uses and which wins when several apply.
    """

    ESTOP = "estop"  # e-stop latched until ~/reset
    OSCILLATION = "oscillation"  # the controller's loop oscillated: latched until ~/reset
    FAULT = "fault"  # a fault latched until ~/reset (the driver's sensor, backend, sampling)
    TIMEOUT = "timeout"  # the input stream stopped (controller: samples; driver: commands)
    WAITING = "waiting"  # no input yet (since start; driver: since activation)
    DISABLED = "disabled"  # the law is disabled; the driver is not active
    RUNNING = "running"  # the valve is driven

    def __str__(self) -> str:
        """Return the value, as diagnostics and messages show it."""
        return self.value


#: What the valve gets when the sample stream stops.
TIMEOUT_ACTIONS = ("vent", "hold")


@dataclass(frozen=True)
class SafetyConfig:
    """Limits and fault handling of the controller node (parameters ``safety.*``)."""

    rate_limit: float = param(
        2.0e7, 1.0e3, 1.0e9, "largest change of the pressure command per second", "Pa/s",
        tighten="lower",
    )
    sensor_timeout: float = param(
        0.02, 1e-3, 10.0, "no fresh joint_state for this long is a sensor fault", "s",
        tighten="lower",
    )
    timeout_action: str = param(
        "vent", choices=TIMEOUT_ACTIONS,
        description="pressure on a sensor fault: vent to p_min, or hold the last command",
    )
    reset_after_timeout: bool = param(
        False, description="after a sensor fault, also require ~/reset once samples resume"
    )
    x_min: float = param(
        -0.005, -10.0, 10.0, "workspace lower bound, joint units (references clamped)",
        "m or rad", tighten="raise",
    )
    x_max: float = param(
        0.04, -10.0, 10.0, "workspace upper bound, joint units (references clamped)",
        "m or rad", tighten="lower",
    )
    limit_margin: float = param(
        0.005, 0.0, 10.0,
        "beyond the workspace by this much (joint units) the command may only move back "
        "toward it", "m or rad", tighten="lower",
    )
    y_min: float = param(
        -0.01, -10.0, 10.0, "lowest plausible sensor sample, joint units (else rejected)",
        "m or rad", tighten="raise",
    )
    y_max: float = param(
        0.16, -10.0, 10.0, "highest plausible sensor sample, joint units (else rejected)",
        "m or rad", tighten="lower",
    )
    v_max: float = param(
        0.5, 0.0, 100.0, "largest speed of the set-point the law follows (motion limited)",
        "m/s or rad/s", tighten="lower",
    )
    a_max: float = param(
        50.0, 0.0, 1e5, "largest acceleration of the set-point the law follows (motion limited)",
        "m/s^2 or rad/s^2", tighten="lower",
    )
    max_stamp_age: float = param(
        0.5, 0.0, 1e3, "samples stamped longer ago than this are rejected", "s",
        tighten="lower",
    )
    max_stamp_lead: float = param(
        0.05, 0.0, 1e3, "samples stamped further in the future than this are rejected", "s",
        tighten="lower",
    )
    max_trajectory_lead: float = param(
        10.0, 0.0, 3600.0, "trajectories starting later than this from now are rejected", "s",
        tighten="lower",
    )
    max_trajectory_points: int = param(
        300, 1, 100000,
        "trajectories with more points are rejected (reading one stalls the loop ~10 us a point)",
        tighten="lower",
    )

    oscillation_window: float = param(
        1.0, 0.01, 10.0,
        "oscillation supervisor: this many seconds holding oscillation_reversals reversals of"
        " the command or the position is an oscillation (vent, latched until ~/reset)", "s",
        tighten="raise",
    )
    oscillation_reversals: int = param(
        6, 2, 1000,
        "oscillation supervisor: reversals (half periods) within oscillation_window that trip"
        " it; with the window they set the slowest oscillation caught, (n - 1) / (2 window)",
        tighten="lower",
    )
    oscillation_command_swing: float = param(
        0.3, 0.01, 1.0,
        "oscillation supervisor: smallest command swing counted, as a fraction of the valve"
        " range p_max - p_min (the shipped laws' chattering stays far below)",
        tighten="lower",
    )
    oscillation_position_swing: float = param(
        0.002, 1e-4, 0.2,
        "oscillation supervisor: smallest position swing counted", "m", tighten="lower",
    )

    def __post_init__(self) -> None:
        validate(self)
        if not self.x_min < self.x_max:
            raise ValueError("SafetyConfig: x_min must be below x_max")
        if not self.y_min < self.y_max:
            raise ValueError("SafetyConfig: y_min must be below y_max")


def _finite(*values: float) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def check_sample(cfg: SafetyConfig, y: float) -> Optional[str]:
    """Why the position sample ``y`` [m] must not reach the law, or None."""
    if not _finite(y):
        return "non-finite sample"
    if not cfg.y_min <= y <= cfg.y_max:
        return "sample out of range"
    return None


def check_stamp(
    cfg: SafetyConfig, stamp: float, now: float, last: Optional[float]
) -> Optional[str]:
    """
    Why a sample stamped ``stamp`` [s] at clock time ``now`` is unusable, or None.

    ``last`` is the stamp of the last accepted sample: time must move forward.
    """
    if not _finite(stamp):
        return "non-finite stamp"
    if stamp < now - cfg.max_stamp_age:
        return "stamp in the past"
    if stamp > now + cfg.max_stamp_lead:
        return "stamp in the future"
    if last is not None and stamp <= last:
        return "stamp not increasing"
    return None


def check_reference(cfg: SafetyConfig, ref: RefSample) -> tuple[Optional[RefSample], str]:
    """
    Return ``(usable reference or None, note)``.

    Non-finite values reject the reference (None, reason); a position outside
    the workspace or derivatives above the limits are clamped (sample, note);
    a good reference gives ``(ref, "")``.
    """
    if not _finite(*ref):
        return None, "non-finite reference"
    x = min(max(ref.x, cfg.x_min), cfg.x_max)
    v = min(max(ref.v, -cfg.v_max), cfg.v_max)
    a = min(max(ref.a, -cfg.a_max), cfg.a_max)
    if x != ref.x:
        # On the workspace boundary the reference is at rest there.
        return RefSample(x, 0.0, 0.0), "reference outside workspace"
    if (v, a) != (ref.v, ref.a):
        return RefSample(x, v, a), "reference derivative clamped"
    return ref, ""


def soft_limit(
    cfg: SafetyConfig, y: float, u: float, applied: float, rising: bool = True
) -> float:
    """
    Keep the command from driving the joint further past the workspace.

    Pressure contracts the muscle (x grows with pressure).  With ``rising``
    (the joint position ``y`` grows with contraction) beyond the upper limit
    the command may not rise above the applied one, and below the lower limit
    it may not fall below it; a transmission that reverses the direction
    (``rising`` False) swaps the two.
    """
    beyond_hi = y > cfg.x_max + cfg.limit_margin
    beyond_lo = y < cfg.x_min - cfg.limit_margin
    if not rising:
        beyond_hi, beyond_lo = beyond_lo, beyond_hi
    if beyond_hi and u > applied:
        return applied
    if beyond_lo and u < applied:
        return applied
    return u


class RateLimiter:
    """
    Limit how fast a command may change, on the caller's own clock.

    ``|u_k - u_{k-1}| <= rate (t_k - t_{k-1})``, where ``t`` is the time the
    caller hands each command out (its own monotonic clock, never a sender's
    stamp); the first step after :meth:`reset` without a time may move by
    ``rate * period``.
    """

    def __init__(self, rate: float, value: float, period: float = 1e-3) -> None:
        self.rate = rate
        self.value = value
        self.period = period
        self.t: Optional[float] = None

    def reset(self, value: float, t: Optional[float] = None) -> None:
        """Jump to ``value`` (e-stop venting, start-up), handed out at ``t`` if given."""
        self.value, self.t = value, t

    def step(self, target: float, t: float) -> float:
        """Move toward ``target`` by at most ``rate`` times the time since the last value."""
        dt = self.period if self.t is None else max(t - self.t, 0.0)
        d = self.rate * dt
        u = self.value
        self.value = target if abs(target - u) <= d else (u + d if target > u else u - d)
        self.t = t
        return self.value

    def hold(self, t: float) -> float:
        """Hand out the last value again at ``t``."""
        self.t = t
        return self.value

    def clamp(self, lo: float, hi: float) -> float:
        """Pull the last value into ``[lo, hi]`` (a tightened limit applies at once)."""
        self.value = min(max(self.value, lo), hi)
        return self.value


class Supervisor:
    """
    Enable, sensor-timeout, e-stop and oscillation state machine (time injected, no clock).

    Modes (:class:`SafetyMode`; most severe first, which wins): ``estop``
    (latched until :meth:`reset`), ``oscillation`` (the
    :class:`~pma_epsmc.control.oscillation.OscillationDetector` tripped on the
    running loop: vented, the law disabled, latched until :meth:`reset`;
    :meth:`enable` then restarts the law bumplessly),
    ``timeout`` (no fresh sample for ``sensor_timeout``; with
    ``reset_after_timeout`` also latched until :meth:`reset`), ``waiting``
    (no sample yet since start), ``disabled``, ``running`` (the law drives
    the valve).  :meth:`command` turns the law's output, or the safe pressure
    when the law does not run, into what the valve gets.

    An antagonistic pair (``valves=2``): :meth:`commands` shapes each valve's
    target the same way, with its own rate limiter; valve 0 (the agonist)
    pulls the joint the way ``rising`` says, valve 1 (the antagonist) the other
    way, and every vent, hold and clamp applies to both.
    """

    def __init__(
        self, cfg: SafetyConfig, p_min: float, p_max: float, enabled: bool = True,
        period: float = 1e-3, rising: bool = True, valves: int = 1,
    ) -> None:
        if valves not in (1, 2):
            raise ValueError(f"Supervisor: one valve or an antagonistic pair, not {valves}")
        self.cfg = cfg
        #: Whether the position handed to :meth:`command` grows with pressure (the joint's).
        self.rising = rising
        self.p_min, self.p_max = p_min, p_max
        self.enabled = enabled
        self.estopped = False
        self.timeout_latched = False
        self.last_sample: Optional[float] = None
        self.timeouts = 0
        #: One rate limiter per valve; :attr:`limiter` is the first (the single muscle's).
        self.limiters = tuple(RateLimiter(cfg.rate_limit, p_min, period) for _ in range(valves))
        self.limiter = self.limiters[0]
        #: Oscillation latched; trips counted; why the last one tripped ("" before any).
        self.oscillating = False
        self.oscillations = 0
        self.oscillation_reason = ""
        self.detector = OscillationDetector(*self._oscillation_limits())
        self._last_mode = SafetyMode.WAITING
        self._running = False

    def _oscillation_limits(self) -> tuple[float, int, float, float]:
        cfg = self.cfg
        return (cfg.oscillation_window, cfg.oscillation_reversals,
                cfg.oscillation_command_swing * (self.p_max - self.p_min),
                cfg.oscillation_position_swing)

    def configure(self, cfg: SafetyConfig, p_min: float, p_max: float) -> None:
        """Take new limits between two samples (live parameter change)."""
        self.cfg = cfg
        self.p_min, self.p_max = p_min, p_max
        for lim in self.limiters:
            lim.rate = cfg.rate_limit
        self.detector.configure(*self._oscillation_limits())

    def handed_out(self, t: float) -> None:
        """
        Record that the last commands left at ``t`` [s] (the caller's clock, after the publish).

        The next may move by at most the rate times the time since: a publish that
        took long (a preempted or blocked write) cannot let the next command out
        closer to it than the rate allows, on any clock that stamped both.
        """
        for lim in self.limiters:
            lim.t = t if lim.t is None else max(lim.t, t)

    @property
    def applied(self) -> float:
        """Return the last command handed to the valve [Pa]."""
        return self.limiter.value

    @property
    def applied_all(self) -> tuple[float, ...]:
        """Return the last command handed to each valve [Pa]."""
        return tuple(lim.value for lim in self.limiters)

    def _vent(self, now: Optional[float]) -> None:
        for lim in self.limiters:
            lim.reset(self.p_min, now)

    def mode(self, now: float) -> SafetyMode:
        """Return the mode at clock time ``now`` [s] (no side effects)."""
        if self.estopped:
            return SafetyMode.ESTOP
        if self.oscillating:
            return SafetyMode.OSCILLATION
        if self.last_sample is None:
            return SafetyMode.WAITING
        if self.timeout_latched or now - self.last_sample > self.cfg.sensor_timeout:
            return SafetyMode.TIMEOUT
        return SafetyMode.RUNNING if self.enabled else SafetyMode.DISABLED

    def check(self, now: float) -> SafetyMode:
        """
        Advance the state machine to ``now`` (the watchdog calls it); return the mode.

        Entering ``timeout`` counts a fault in :attr:`timeouts` and, with
        ``reset_after_timeout``, latches it.
        """
        mode = self.mode(now)
        if mode == SafetyMode.TIMEOUT and self._last_mode != SafetyMode.TIMEOUT:
            self.timeouts += 1
            if self.cfg.reset_after_timeout:
                self.timeout_latched = True
        if mode != SafetyMode.RUNNING:
            self._running = False
        self._last_mode = mode
        return mode

    def sample(self, now: float, y: Optional[float] = None) -> bool:
        """
        Note a fresh, accepted sample ``y`` at ``now``; return True if the law must (re)start.

        A restart (bumpless reset of the law from the measured position and
        the applied command) is due whenever the mode becomes ``running``.
        While running, the sample and the command in force go to the
        oscillation detector; if it trips, the loop vents at once and latches
        (:meth:`trip`), and this sample's command is already the vent.
        """
        self.check(now)  # a gap since the last sample is a timeout, even unwatched
        self.last_sample = now
        running = self.check(now) == SafetyMode.RUNNING
        restart = running and not self._running
        if restart:
            self.detector.clear()
        if running and y is not None:
            reason = self.detector.update(now, self.limiter.value, y)
            if reason:
                self.trip(reason, now)
                running = restart = False
        self._running = running
        return restart

    def trip(self, reason: str, now: Optional[float] = None) -> None:
        """Oscillation: vent now, disable the law, latch until :meth:`reset`; count it."""
        self.oscillating = True
        self.oscillations += 1
        self.oscillation_reason = reason
        self.enabled = False
        self._running = False
        self._vent(now)

    def enable(self, on: bool) -> str:
        """Enable or disable the law; return why not, or ``""`` if done."""
        if on and self.estopped:
            return "e-stop latched: call reset first"
        if on and self.oscillating:
            return "oscillation latched: call reset first"
        self.enabled = on
        if not on:
            self._running = False
        return ""

    def estop(self, now: Optional[float] = None) -> None:
        """Vent now and latch until :meth:`reset`."""
        self.estopped = True
        self._running = False
        self._vent(now)

    def reset(self) -> None:
        """Clear the e-stop, oscillation and sensor-fault latches (the stream must be fresh)."""
        self.estopped = False
        self.oscillating = False
        self.timeout_latched = False

    def command(self, now: float, u_law: Optional[float], y: Optional[float]) -> float:
        """
        Return what the valve gets at ``now``; ``u_law`` is None when the law did not run.

        ``now`` is the caller's own clock (the time the command is handed
        out), which alone paces the rate limit.  Running: the law's command,
        soft-limited at the workspace and rate-limited.  E-stop, oscillation,
        waiting, and a sensor fault with ``vent``: p_min at once.  A fault with
        ``hold``: the applied command.  Disabled: a rate-limited return to
        p_min.  On every path the result is then clamped into ``[p_min, p_max]``
        as in force now, so a lowered ``p_max`` is obeyed at once (a fall faster
        than the rate limit, as a vent is).
        """
        return self._shape(self.mode(now), self.limiter, now, u_law, y, self.rising)

    def commands(
        self, now: float, targets: Optional[Sequence[float]], y: Optional[float]
    ) -> tuple[float, ...]:
        """
        Return what each valve gets at ``now``: :meth:`command` for each of ``targets``.

        ``targets`` holds one pressure per valve (None: the law did not run);
        each is shaped as :meth:`command` shapes the single valve's, with its
        own rate limiter and the soft limit of the way it pulls.
        """
        mode = self.mode(now)
        return tuple(
            self._shape(mode, lim, now, None if targets is None else targets[i], y,
                        self.rising == (i == 0))
            for i, lim in enumerate(self.limiters)
        )

    def _shape(self, mode: SafetyMode, lim: RateLimiter, now: float, u_law: Optional[float],
               y: Optional[float], rising: bool) -> float:
        """Shape one valve's command in ``mode`` with its limiter (see :meth:`command`)."""
        if mode == SafetyMode.RUNNING and u_law is not None:
            u = u_law if y is None else soft_limit(self.cfg, y, u_law, lim.value, rising)
            lim.step(min(max(u, self.p_min), self.p_max), now)
        elif mode == SafetyMode.DISABLED:
            lim.step(self.p_min, now)
        elif mode == SafetyMode.RUNNING or (
            mode == SafetyMode.TIMEOUT and self.cfg.timeout_action == "hold"
        ):
            lim.hold(now)  # hold: the applied command (running: the law produced nothing)
        else:
            lim.reset(self.p_min, now)
        return lim.clamp(self.p_min, self.p_max)
