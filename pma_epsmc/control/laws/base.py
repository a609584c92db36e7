"""
The one small interface every control law implements.

``update(t, y, ref) -> pressure command``: sample time [s] from an injected
clock, measured position [m], reference (x, x', x''); the result is a gauge
pressure command [Pa] already inside the valve range.  ``reset`` gives a
bumpless start from the measured state and the command currently applied.

A law declares what it is on its class (name, gains, model use, tuning
search space, the paper's result); :func:`pma_epsmc.control.laws.register`
checks that and makes it known to the benchmark, the tuner and the nodes.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
import math
from typing import Any, ClassVar, Generic, Optional, TypeVar

from pma_epsmc.control.estimators import VelocityEstimator
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import RefSample
from pma_epsmc.params.spec import param, validate
from pma_epsmc.params.valve import VALVE_P_MAX, VALVE_P_MIN

G = TypeVar("G")


@dataclass(frozen=True)
class PaperRow:
    """A law's result on the paper's hardware (its Table 2), steady window [m]."""

    max_error: float
    mean_abs_error: float


#: Anti-windup strategies a law may offer for its integral terms.
ANTI_WINDUP = ("none", "conditional", "back_calculation")


def stable(span: str = "") -> str:
    """
    Return a gain's description suffix: the span it was found stable over, or the whole range.

    Measured by benchmarks/bench_gain_ranges.py on pma-bench-v1, one gain at
    a time with the others as shipped (BENCHMARKS.md); beyond the span the
    oscillation supervisor (``safety.oscillation_*``) is the guard.
    """
    if not span:
        return "; stable over the whole range on pma-bench-v1"
    return f"; stable {span} on pma-bench-v1, beyond: oscillation supervisor"


@dataclass(frozen=True)
class LoopConfig:
    """What every law shares: output range, velocity estimator, bumpless transfer."""

    p_min: float = param(
        VALVE_P_MIN, 0.0, 5.0e4,
        "lowest pressure command: the valve minimum, and what a vent commands", "Pa",
        read_only=True,
    )
    p_max: float = param(
        VALVE_P_MAX, 0.0, 1.0e6, "highest pressure command (valve maximum)", "Pa", tighten="lower"
    )
    velocity_bandwidth_hz: float = param(
        25.0, 0.1, 400.0, "bandwidth of the velocity observer on the position samples", "Hz"
    )
    bumpless_tau: float = param(
        0.5, 1e-3, 60.0, "time constant over which a start or switch offset fades", "s"
    )
    nominal_dt: float = param(1.0e-3, 1e-5, 0.1, "nominal control period", "s", read_only=True)

    def __post_init__(self) -> None:
        validate(self)
        if self.p_min >= self.p_max:
            raise ValueError("LoopConfig: p_min must be below p_max")


class Controller(ABC, Generic[G]):
    """
    Base of every law: timing, estimation, saturation and bumpless transfer.

    Subclasses implement :meth:`_law` (one period of the law, returning the
    unsaturated command) and :meth:`_reset_law`, and declare the class
    attributes below.  After each update the attributes ``u``, ``u_unsat``,
    ``saturated``, ``y``, ``error``, ``x_hat``, ``v_hat`` (and, where the law has
    them, ``proxy``, ``s_p``, ``s_x``) describe the step, for plotting and
    diagnostics; ``skipped`` counts the samples :meth:`update` did not use.
    """

    #: The law's name: its parameter prefix, gains-file section and benchmark row.
    name: ClassVar[str]
    #: The spec dataclass of its gains (defaults: the documented ones).
    Gains: ClassVar[type]
    #: Whether it needs the identified :class:`~pma_epsmc.control.model.PmaModel`.
    uses_model: ClassVar[bool] = False
    #: The gains ``pma-epsmc tune`` searches (positive floats: the search is in
    #: log space); the others keep their values.
    search: ClassVar[tuple[str, ...]]
    #: Its row of the paper's Table 2, or None for a law the paper did not test.
    paper: ClassVar[Optional[PaperRow]] = None

    @classmethod
    def searched(cls, gains: Any) -> tuple[str, ...]:
        """
        Return the gains ``tune`` searches from ``gains``: ``search``, plus a variant's own.

        A law whose selectable variant brings a gain (EPSMC's observer bandwidth,
        SMC's boundary layer) adds it here where ``gains`` selects that variant, so
        the variant is tuned as fully as the law, while the paper's law keeps its
        search space (and the nominal tuning its gains).
        """
        return cls.search

    def __init__(
        self,
        gains: G,
        loop: Optional[LoopConfig] = None,
        model: Optional[PmaModel] = None,
    ) -> None:
        if self.uses_model and model is None:
            raise ValueError(f"{self.name} needs a PmaModel")
        self.loop = loop or LoopConfig()
        self.model = model
        self.gains = self._checked(gains)
        self.estimator = VelocityEstimator(self.loop.velocity_bandwidth_hz, self.loop.nominal_dt)
        self._t: Optional[float] = None
        self._bump = 0.0
        self._match: Optional[float] = None
        self._held = self.loop.p_min  # the command applied at the reset the offset is from [Pa]
        self.u = self.loop.p_min
        self.u_unsat = self.u
        self.saturated = False
        self.error = 0.0
        self.y = 0.0
        self.x_hat = 0.0
        self.v_hat = 0.0
        self.proxy = math.nan
        self.s_p = math.nan
        self.s_x = math.nan
        self.skipped = 0
        self._at_start = False

    def _checked(self, gains: G) -> G:
        if not isinstance(gains, self.Gains):
            raise TypeError(f"{self.name} takes {self.Gains.__name__}, got {type(gains).__name__}")
        validate(gains)
        self._check_gains(gains)
        return gains

    def _check_gains(self, gains: G) -> None:
        """Cross-field checks beyond the declared ranges (override where needed)."""

    def set_gains(self, gains: G) -> None:
        """Swap in new gains atomically; invalid gains raise and change nothing."""
        self.gains = self._checked(gains)
        self._gains_changed()

    def _gains_changed(self) -> None:
        """Recompute anything derived from the gains (override where needed)."""

    def reset(self, t: float, y: float, u: Optional[float] = None) -> None:
        """
        Start bumplessly at time ``t`` from position ``y`` and applied command ``u``.

        The law's states start at the measured position; its first output is
        offset onto ``u`` and that offset fades with ``bumpless_tau``.  While
        it fades, the command stays between ``u`` and the law's own command
        (see :meth:`update`).  With ``u=None`` (nothing applied yet) the law
        starts unmodified.
        """
        self._t = t
        self._at_start = True
        self.estimator.reset(y, 0.0)
        self.y, self.x_hat, self.v_hat = y, y, 0.0
        self._reset_law(y)
        lo, hi = self.loop.p_min, self.loop.p_max
        self._bump = 0.0
        self._match = None if u is None else min(max(u, lo), hi)
        self.u = self.u_unsat = lo if self._match is None else self._match
        self.saturated = False

    def applied(self, u: float) -> None:
        """
        Take the command the valve got this period [Pa], after the node's shaping.

        The supervisor (soft limits, rate limit) and the interaction limits may
        change the law's command; the next period then starts from what was
        applied (:attr:`u`): the input of EPSMC's disturbance observer and the
        back-calculation of PID's and fuzzy's integral see what the muscle got
        (control_toolbox's tracking anti-windup: the actuator's real output fed
        back), so a joint that a patient holds against the torque limit winds
        no estimate up.  The paper's law does not read it.
        """
        self.u = u

    @property
    def started(self) -> bool:
        """Whether :meth:`reset` has been called."""
        return self._t is not None

    def update(
        self, t: float, y: float, ref: RefSample, v_meas: Optional[float] = None
    ) -> float:
        """
        Run one period on the sample ``y`` taken at ``t``; return the command [Pa].

        ``v_meas`` is a measured velocity where the rig has one; otherwise the
        velocity comes from the observer on the position samples.  A sample
        with a non-finite time or position, or at the time of the last one, is
        skipped (counted in ``skipped``; the last command stands), except the
        sample the law was reset on, which gets the start command.  Raises
        ValueError on a sample older than the last one: time must not run back.
        """
        if not (math.isfinite(y) and math.isfinite(t)):
            self.skipped += 1
            return self.u  # a broken sample must not poison the observer's state
        if self._t is None:
            self.reset(t, y)
        dt = t - self._t
        if dt < 0.0:
            raise ValueError(f"{self.name}: sample at {t!r} s before the last one, {self._t!r} s")
        if dt == 0.0:
            if self._at_start:
                self._at_start = False  # the reset's own sample: answered, not skipped
            else:
                self.skipped += 1
            return self.u
        self._t = t
        self._at_start = False
        x_hat, v_hat = self.estimator.update(y, round(dt / self.loop.nominal_dt))
        if v_meas is not None:
            v_hat = v_meas
        self.x_hat, self.v_hat = x_hat, v_hat
        self.y = y
        self.error = ref.x - y
        asked = self._law(dt, y, x_hat, v_hat, ref)  # the law's own command
        lo, hi = self.loop.p_min, self.loop.p_max
        own = min(max(asked, lo), hi)  # ... as the valve takes it
        if self._match is not None:
            # First period after a reset: offset the law onto the applied command,
            # measured against the law's command as the valve takes it, so that a
            # first command far outside the range (a set-point's transient) cannot
            # become an offset larger than the range.
            if math.isfinite(asked):
                self._bump = self._match - own
                self._held = self._match
            self._match = None
        u_lo, u_hi = lo, hi
        raw = asked + self._bump
        if self._bump != 0.0:
            # While the offset fades, the command stays between the command applied
            # at the reset and the law's own: never a pressure neither asked for.
            u_lo, u_hi = (own, self._held) if own < self._held else (self._held, own)
            self._bump *= math.exp(-dt / self.loop.bumpless_tau)
            if abs(self._bump) < 1.0:
                self._bump = 0.0
        self.u_unsat = raw
        u = u_lo if raw < u_lo else u_hi if raw > u_hi else raw
        if u != u:  # NaN from a broken law must never reach the valve
            u = lo
        # Saturated (the anti-windup's cue): the command is neither what the law and the
        # offset ask nor what the law alone asks (a clip onto the law's own command
        # gives the law what it asks).
        self.saturated = u != raw and u != asked
        self.u = u
        return u

    @abstractmethod
    def _law(self, dt: float, y: float, x_hat: float, v_hat: float, ref: RefSample) -> float:
        """One period of the law: the unsaturated command [Pa]."""

    @abstractmethod
    def _reset_law(self, y: float) -> None:
        """Reset the law's own states to rest at position ``y``."""

    def state(self) -> dict[str, Any]:
        """Return the quantities published on ``~/state``."""
        return {
            "proxy": self.proxy,
            "s_p": self.s_p,
            "s_x": self.s_x,
            "error": self.error,
            "u_unsat": self.u_unsat,
            "u": self.u,
            "x_hat": self.x_hat,
            "v_hat": self.v_hat,
        }
