"""
Closed-loop runs of a controller on a simulated rig, as on the real one.

The controller only ever sees the rig's measured sample and sends a pressure
command; the true state is recorded for the metrics alone.  This is the law
alone, or behind the node's command shaping (:class:`Supervised`): the node's
reference checks and motion limit are not modelled, and the references run
here stay within its limits, which pass them unchanged
(test/test_motionlimit.py checks the paper's).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Union

import numpy as np

from pma_epsmc.control.interaction import InteractionLimiter
from pma_epsmc.control.laws.base import Controller
from pma_epsmc.control.reference import Reference, RefSample
from pma_epsmc.control.safety import SafetyMode, Supervisor
from pma_epsmc.sim.rig import SimRig

#: Called before each period with the time and the rig (to hold it, push it...).
Event = Callable[[float, SimRig], None]


@dataclass
class Trace:
    """Everything recorded in a closed-loop run, one row per control period."""

    t: np.ndarray
    x: np.ndarray  # true position [m]
    v: np.ndarray  # true velocity [m/s]
    y: np.ndarray  # measured position [m]
    xd: np.ndarray  # reference position [m]
    u: np.ndarray  # pressure command [Pa]
    u_unsat: np.ndarray  # command before saturation [Pa]
    p_valve: np.ndarray  # pressure the muscle actually gets [Pa]
    proxy: np.ndarray  # proxy position where the law has one [m]
    dt: float

    def window(self, t_start: float, t_end: float = np.inf) -> "Trace":
        """Return the part of the run with ``t_start <= t < t_end``."""
        keep = (self.t >= t_start - 1e-12) & (self.t < t_end - 1e-12)
        return Trace(
            **{k: v[keep] for k, v in self.__dict__.items() if isinstance(v, np.ndarray)},
            dt=self.dt,
        )


class Supervised:
    """
    A law behind the controller node's :class:`~pma_epsmc.control.safety.Supervisor`, offline.

    Each period as the node's ``_on_sample`` does it: the supervisor takes the
    sample (and may trip on an oscillation), the law runs while the mode is
    ``running`` (restarted bumplessly whenever it becomes so), and the
    supervisor shapes its command (soft limits, valve range, rate limit) or
    gives the safe one.  Stands in for the law in :func:`run`; the node's
    input checks are not modelled (offline samples and references are good).
    ``trips`` holds the time of every oscillation trip.  With ``interaction``
    the law's command passes the interaction limits first, and their torque
    band is applied again after the rate limit; their vent disables the law, as
    in the node.
    """

    def __init__(
        self, law: Controller, supervisor: Supervisor,
        interaction: Optional[InteractionLimiter] = None,
    ) -> None:
        self.law, self.supervisor, self.interaction = law, supervisor, interaction
        self.trips: list[float] = []

    def reset(self, t: float, y: float, u: Optional[float] = None) -> None:
        """Start like a node that has had no sample yet (the law starts on the first)."""

    def switch(self, t: float, y: float, law: Controller) -> None:
        """Change the law bumplessly, as a live ``controller`` parameter change at ``t``."""
        if self.law.started:
            law.reset(t, y, self.supervisor.applied)
        self.law = law

    def update(self, t: float, y: float, ref: RefSample) -> float:
        """One sample through the supervisor and the law; return the command [Pa]."""
        sup, law = self.supervisor, self.law
        count = sup.oscillations
        limits = self.interaction
        if sup.sample(t, y):
            law.reset(t, y, sup.applied)
            if limits is not None:
                limits.restart()
        if sup.oscillations != count:
            self.trips.append(t)
        u_law = law.update(t, y, ref) if sup.mode(t) == SafetyMode.RUNNING else None
        if u_law is None:
            return sup.command(t, None, y)
        if limits is None:
            u = sup.command(t, u_law, y)
        else:
            out = limits.step(t, u_law, sup.applied, y, law.v_hat)
            sup.command(t, out.u, y)
            u = sup.limiter.clamp(out.lo, out.hi)
            if limits.latched:
                sup.enable(False)  # vented: the law waits for a reset and an enable
        law.applied(u)
        return u

    @property
    def u_unsat(self) -> float:
        """Return the law's last command before saturation [Pa]."""
        return self.law.u_unsat

    @property
    def proxy(self) -> float:
        """Return the law's proxy position, where it has one [m]."""
        return self.law.proxy


def run(
    controller: Union[Controller, Supervised],
    rig: SimRig,
    reference: Reference,
    duration: float,
    event: Optional[Event] = None,
) -> Trace:
    """
    Run ``controller`` on ``rig`` tracking ``reference`` for ``duration`` seconds.

    The rig is used from its current state; the controller is reset bumplessly
    on the first sample with the pressure the valve currently delivers.
    """
    n = int(round(duration / rig.params.dt))
    cols = np.empty((9, n))
    t = rig.t
    controller.reset(t, rig.sample(), rig.p_valve)
    update, sample, command, step = controller.update, rig.sample, rig.command, rig.step
    for k in range(n):
        t = rig.t
        if event is not None:
            event(t, rig)
        y = sample()
        ref = reference(t)
        u = update(t, y, ref)
        cols[0, k] = t
        cols[1, k] = rig.x
        cols[2, k] = rig.v
        cols[3, k] = y
        cols[4, k] = ref.x
        cols[5, k] = u
        cols[6, k] = controller.u_unsat
        cols[7, k] = rig.p_valve
        cols[8, k] = controller.proxy
        command(u)
        step()
    return Trace(*cols, dt=rig.params.dt)
