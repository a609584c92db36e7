"""
The experiments of the paper (and those it did not run), shared by bench and tune.

Each experiment is a closed-loop run on a freshly reset simulated rig; the
metrics are computed on the rig's true position.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from pma_epsmc.control.laws import LoopConfig, make, REGISTRY
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.motionlimit import MotionLimiter
from pma_epsmc.control.reference import Reference, RefSample, Sinusoid
from pma_epsmc.control.safety import SafetyConfig, Supervisor
from pma_epsmc.experiments.closedloop import Event, run, Supervised, Trace
from pma_epsmc.experiments.metrics import chattering_index, max_error, mean_abs_error
from pma_epsmc.params.spec import param, validate
from pma_epsmc.sim.rig import RigParams, SimRig

#: The paper's reference, eq. 24.
PAPER_REFERENCE = Sinusoid()


@dataclass(frozen=True)
class Recovery:
    """The joint held still by an external force, then released."""

    t_hold: float = param(5.0, 0.0, 1e3, "when the joint is grabbed", "s")
    hold_duration: float = param(2.0, 0.0, 60.0, "how long it is held", "s")
    window: float = param(2.0, 0.1, 60.0, "how long after release overshoot is sought", "s")

    def __post_init__(self) -> None:
        validate(self)

    @property
    def t_release(self) -> float:
        """When the joint is let go."""
        return self.t_hold + self.hold_duration

    def event(self) -> Event:
        """Return the per-period event that holds the rig between grab and release."""
        t0, t1 = self.t_hold, self.t_release

        def hold(t: float, rig: SimRig) -> None:
            rig.hold = t0 <= t < t1

        return hold


@dataclass(frozen=True)
class Push:
    """A constant external force on the joint from ``t_on`` on (a patient resisting)."""

    force: float = param(-10.0, -1e3, 1e3, "force, positive toward contraction", "N")
    t_on: float = param(6.0, 0.0, 1e3, "when the force starts", "s")

    def __post_init__(self) -> None:
        validate(self)

    def event(self) -> Event:
        """Return the per-period event that applies the force."""
        force, t_on = self.force, self.t_on

        def push(t: float, rig: SimRig) -> None:
            rig.external_force = force if t >= t_on else 0.0

        return push


def track(
    name: str,
    gains: object,
    model: PmaModel,
    rig_params: RigParams,
    duration: float,
    reference: Reference = PAPER_REFERENCE,
    event: Optional[Event] = None,
    loop: Optional[LoopConfig] = None,
) -> Trace:
    """Run law ``name`` from rest on a fresh rig; return the trace."""
    loop = loop or LoopConfig(nominal_dt=rig_params.dt)
    law = make(name, gains, loop, model if REGISTRY[name].uses_model else None)
    rig = SimRig(rig_params)
    rig.reset()
    return run(law, rig, reference, duration, event)


def oscillation_trip(trace: Trace, loop: LoopConfig, safety: Optional[SafetyConfig] = None) -> str:
    """
    Why the controller node's oscillation supervisor would trip on ``trace``, or ``""``.

    Replays the run's commands and samples, as the node feeds them, through the
    detector of a :class:`~pma_epsmc.control.safety.Supervisor` with ``safety``
    (default: the node's ``safety.*`` defaults, as shipped) and ``loop``'s valve
    range: what the law behind the supervisor
    (:class:`~pma_epsmc.experiments.closedloop.Supervised`) meets up to its trip,
    wherever the supervisor's rate limit does not act.
    """
    sup = Supervisor(safety or SafetyConfig(), loop.p_min, loop.p_max, period=loop.nominal_dt)
    return sup.detector.replay(trace.t.tolist(), trace.u.tolist(), trace.y.tolist(), loop.p_min)


def tracking_metrics(trace: Trace, t_steady: float) -> dict[str, float]:
    """MaxERROR, InteERROR (eq. 25) and chattering over ``t >= t_steady`` and the whole run."""
    steady = trace.window(t_steady)
    if steady.t.size < 2:
        raise ValueError("run too short for its steady window")
    finite = bool(np.all(np.isfinite(trace.x)))
    return {
        "max_error_m": max_error(steady.xd, steady.x) if finite else float("inf"),
        "mean_abs_error_m": mean_abs_error(steady.xd, steady.x) if finite else float("inf"),
        "chattering_index": chattering_index(steady.u, trace.dt),
        "max_error_whole_m": max_error(trace.xd, trace.x) if finite else float("inf"),
        "mean_abs_error_whole_m": mean_abs_error(trace.xd, trace.x) if finite else float("inf"),
        "saturated_fraction": float(np.mean(steady.u != steady.u_unsat)),
    }


def recovery_metrics(trace: Trace, recovery: Recovery) -> dict[str, float]:
    """
    Overshoot past the reference and peak speed after the release.

    Overshoot is how far the joint passes the reference on the far side of
    the error it had at release (0 if it never crosses).
    """
    after = trace.window(recovery.t_release, recovery.t_release + recovery.window)
    e0 = after.xd[0] - after.x[0]
    side = 1.0 if e0 >= 0.0 else -1.0
    overshoot = max(0.0, float(np.max(side * (after.x - after.xd))))
    return {
        "overshoot_m": overshoot,
        "peak_speed_m_s": float(np.max(np.abs(after.v))),
        "error_at_release_m": float(abs(e0)),
    }


def steady_start(reference: Reference = PAPER_REFERENCE) -> float:
    """Start of the steady window: one period of a periodic reference, else 1 s."""
    freq = getattr(reference, "frequency", None)
    return 1.0 / freq if freq else 1.0


@dataclass(frozen=True)
class Stall:
    """
    The sensor stream stops while the rig stands still, then resumes (a publisher stalled).

    As the sim node meets a stall of its own process (a middleware write held
    ~333 ms, BENCHMARKS.md section 15): no sample for ``duration``, the plant
    stepped only for the last ``catch_up`` periods of it, the node's watchdog
    venting meanwhile; the reference the controller holds is the one from the
    stall's start until the law restarts on the first fresh sample, and the
    live one from the next, through the node's motion limiter.
    """

    t_start: float = param(8.65, 0.0, 1e3, "when the samples stop", "s")
    duration: float = param(0.34, 0.0, 10.0, "how long no sample comes", "s")
    catch_up: int = param(20, 0, 1000, "periods the plant catches up at the end of it")
    after: float = param(2.0, 0.1, 60.0, "how long the run goes on after it", "s")

    def __post_init__(self) -> None:
        validate(self)

    @property
    def t_end(self) -> float:
        """When the first fresh sample comes (the law restarts on it)."""
        return self.t_start + self.duration


def stall_run(
    name: str,
    gains: object,
    model: PmaModel,
    rig_params: RigParams,
    stall: Stall = Stall(),
    reference: Reference = PAPER_REFERENCE,
    safety: Optional[SafetyConfig] = None,
) -> Trace:
    """Run law ``name`` behind the node's supervisor and motion limiter through ``stall``."""
    cfg = safety or SafetyConfig()
    dt = rig_params.dt
    loop = LoopConfig(nominal_dt=dt)
    law = make(name, gains, loop, model if REGISTRY[name].uses_model else None)
    sup = Supervisor(cfg, loop.p_min, loop.p_max, period=dt)
    ctrl, limiter = Supervised(law, sup), MotionLimiter()
    rig = SimRig(rig_params)
    rig.reset()
    ctrl.reset(0.0, rig.sample(), rig.p_valve)
    stale = RefSample(reference(stall.t_start).x)
    frozen_until = stall.t_end - stall.catch_up * dt
    n = int(round((stall.t_end + stall.after) / dt))
    cols = np.empty((9, n))
    for k in range(n):
        t = k * dt
        y = rig.sample()
        ref = reference(t)
        if stall.t_start <= t < stall.t_end - dt / 2:  # no sample: the watchdog vents
            sup.check(t)
            u = sup.command(t, None, y)
            limiter.restart()
        else:
            raw = stale if stall.t_start <= t < stall.t_end + dt / 2 else ref
            u = ctrl.update(t, y, limiter.step(t, raw, cfg))
        cols[:, k] = (t, rig.x, rig.v, y, ref.x, u, law.u_unsat, rig.p_valve, law.proxy)
        rig.command(u)
        if not stall.t_start <= t < frozen_until - dt / 2:  # the stalled sim's plant stands
            rig.step()
    return Trace(*cols, dt=dt)
