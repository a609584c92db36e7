"""
The unchanged laws on an antagonistic joint: one rig adapter, one closed loop.

How a single-muscle law drives the pair (the law's interface stays one):

* position: the law sees the joint's arc length at the pulley, ``s = r q``
  [m] (the agonist's cable travel from ``q = 0``), and a reference in the same
  units, so its documented gains keep their scale;
* command: the law's output ``u`` in its :class:`LoopConfig` range
  ``[p_min, p_max]`` is read as the differential ``d = 2 (u - u_mid)`` with
  ``u_mid`` the middle of that range; :class:`~pma_epsmc.control.allocation.PairSplit`
  turns it and the co-contraction level into the two pressures, as the
  controller node does;
* model: the model-based laws get a :class:`PmaModel` identified by
  :mod:`pma_epsmc.experiments.identify` on :class:`JointRig` (the pair seen
  through this same adapter), never the plant's values.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Callable, Optional, Union

import numpy as np

from pma_epsmc.control.allocation import AllocationSpec, PairSplit
from pma_epsmc.control.interaction import InteractionConfig, InteractionLimiter
from pma_epsmc.control.laws.base import Controller, LoopConfig
from pma_epsmc.control.laws.epsmc import EpsmcGains
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import Reference, RefSample
from pma_epsmc.control.safety import SafetyConfig, Supervisor
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.experiments.closedloop import Supervised
from pma_epsmc.experiments.metrics import max_error, mean_abs_error
from pma_epsmc.params.files import load_param_file
from pma_epsmc.params.spec import from_mapping
from pma_epsmc.sim.pair import SimPair


@dataclass
class JointTrace:
    """A closed-loop run on the joint, one row per control period (angles in rad)."""

    t: np.ndarray
    q: np.ndarray  # true angle
    qd: np.ndarray  # reference angle
    u: np.ndarray  # the law's command [Pa, law units]
    p_ago: np.ndarray  # commanded agonist pressure [Pa]
    p_ant: np.ndarray  # commanded antagonist pressure [Pa]

    def window(self, t_start: float) -> "JointTrace":
        """Return the part of the run with ``t >= t_start``."""
        keep = self.t >= t_start - 1e-12
        return JointTrace(*(getattr(self, k)[keep] for k in self.__dataclass_fields__))


class JointRig:
    """
    The pair behind the single-muscle rig API (:class:`pma_epsmc.experiments.identify.Rig`).

    ``sample()`` is ``r`` times the measured angle [m]; ``command(u)`` takes
    the law's command [Pa].  ``reset()`` brings the joint to rest and charges
    both muscles to the co-contraction level for ``precharge`` seconds (the
    clock runs on), so every experiment starts from a taut, balanced pair.
    """

    def __init__(
        self,
        pair: SimPair,
        allocation: Optional[AllocationSpec] = None,
        loop: Optional[LoopConfig] = None,
        precharge: float = 1.5,
    ) -> None:
        self.pair = pair
        self.loop = loop or LoopConfig(nominal_dt=pair.params.dt)
        self.split = PairSplit(allocation or AllocationSpec(), self.loop.p_min, self.loop.p_max)
        self.allocator = self.split.allocator
        self.u_mid = self.split.u_mid
        self.radius = pair.params.joint.radius
        self.precharge = precharge
        self.p_cmd = (self.allocator.level, self.allocator.level)

    @property
    def t(self) -> float:
        """Time since the pair's reset [s]."""
        return self.pair.t

    def reset(self) -> None:
        """Rest at the initial angle, then ``precharge`` seconds at the co-contraction level."""
        pair = self.pair
        pair.reset()
        for _ in range(int(round(self.precharge / pair.params.dt))):
            self.command(self.u_mid)
            pair.step()

    def sample(self) -> float:
        """Return the measured arc length ``r q`` [m]."""
        return self.radius * self.pair.sample()

    def command(self, u: float) -> None:
        """Send the law's command ``u`` [Pa]: differential ``2 (u - u_mid)``, allocated."""
        self.p_cmd = self.split(self.pair.t, u)
        self.pair.command(*self.p_cmd)

    def step(self) -> None:
        """Advance one period."""
        self.pair.step()


@dataclass(frozen=True)
class PairController:
    """What a parameter file gives the controller node of a pair: model, EPSMC, allocation."""

    model: PmaModel  # the identified model, in the law's units (arc length)
    epsmc: EpsmcGains  # every EPSMC gain the file sets, over EpsmcGains' defaults
    allocation: AllocationSpec  # the file's pair.* (co-contraction, floor, range)

    @classmethod
    def load(cls, path: Union[str, Path]) -> "PairController":
        """Read the ``controller`` node's ``model.*``, ``epsmc.*`` and ``pair.*`` of ``path``."""
        cfg = load_param_file(path, "controller")
        pair = {k: v for k, v in cfg.get("pair", {}).items() if k != "enabled"}
        return cls(from_mapping(PmaModel, cfg.get("model", {})),
                   from_mapping(EpsmcGains, cfg.get("epsmc", {})),
                   from_mapping(AllocationSpec, pair))


def limited(law: Controller, rig: JointRig, model: PmaModel,
            cfg: InteractionConfig) -> Supervised:
    """
    Return ``law`` behind the node's supervisor and the interaction limits ``cfg`` on ``rig``.

    The limits see the law's model through the pulley (the law's metres are
    ``r q``); the supervisor starts with the precharge's balanced command in
    force, so call it after ``rig.reset()``.
    """
    loop = rig.loop
    limits = InteractionLimiter(cfg, model, Transmission(kind="revolute", radius=rig.radius),
                                loop.p_min, loop.p_max, loop.nominal_dt)
    sup = Supervisor(SafetyConfig(), loop.p_min, loop.p_max)
    sup.limiter.reset(rig.u_mid)
    return Supervised(law, sup, limits)


def scaled(reference: Reference, k: float) -> Reference:
    """Return ``reference`` multiplied by ``k`` (an angle as an arc length: ``k = r``)."""

    def ref(t: float) -> RefSample:
        x, v, a = reference(t)
        return RefSample(k * x, k * v, k * a)

    return ref


#: Called before each period with the time and the rig (a patient torque, a new level...).
JointEvent = Callable[[float, JointRig], None]


def run_joint(
    controller: Controller,
    rig: JointRig,
    reference: Reference,
    duration: float,
    event: Optional[JointEvent] = None,
) -> JointTrace:
    """
    Track the angle ``reference`` [rad] with ``controller`` on ``rig`` for ``duration`` s.

    Runs from the rig's current state; the controller starts bumplessly on the
    balanced command ``u_mid`` (what the precharge applied).
    """
    n = int(round(duration / rig.pair.params.dt))
    cols = np.empty((6, n))
    ref = scaled(reference, rig.radius)
    controller.reset(rig.t, rig.sample(), rig.u_mid)
    pair = rig.pair
    for k in range(n):
        t = rig.t
        if event is not None:
            event(t, rig)
        r = ref(t)
        u = controller.update(t, rig.sample(), r)
        rig.command(u)
        cols[:, k] = (t, pair.q, r.x / rig.radius, u, *rig.p_cmd)
        rig.step()
    return JointTrace(*cols)


def angle_errors_deg(trace: JointTrace, t_steady: float) -> tuple[float, float]:
    """Return steady MaxERROR and InteERROR (eq. 25) in degrees over ``t >= t_steady``."""
    w = trace.window(t_steady)
    return math.degrees(max_error(w.qd, w.q)), math.degrees(mean_abs_error(w.qd, w.q))
