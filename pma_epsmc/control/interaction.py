"""
Interaction limits: what the joint may do to the person attached to it.

Between the law and the :class:`~pma_epsmc.control.safety.Supervisor`, each
command is checked against four limits (parameters ``interaction.*``, joint
units: N m and rad for a revolute joint, N and m for a prismatic one):

- ``tau_max``: the estimated joint torque ``|tau| <= tau_max``;
- ``tau_rate_max``: the command's share of the torque's change,
  ``|tau(u) - tau(applied)| <= tau_rate_max dt`` (the motion's share is the
  person's: fighting it would stiffen the joint against them);
- ``qd_max``: the joint speed ``|qd| <= qd_max``;
- ``q_min``, ``q_max``: soft joint limits (the range of motion the person's
  joint tolerates; the workspace ``safety.x_min..x_max`` lies inside it).

Torque estimate (:func:`joint_torque`): the model's actuator force beyond what
its own load's weight takes, ``F(P) - K(P) x - B(P, x') x' - M g`` (eq. 1-5), at
the command ``P``, the measured contraction ``x`` and its rate, through the
transmission (``tau = f / J``).  At rest that is the torque the person takes (a
push they resist, a limb left to hang on them), either sign.  It neglects the
valve (the command leads the muscle's pressure by the valve's dead time and lag,
so on a rising torque the estimate leads the true one), the model's error and the
muscle's hysteresis (both read as a torque on the person: a standing offset), the
segment's inertia (while it accelerates, ``M x''`` is counted too), and gravity's
nonlinearity (the model's weight is constant; a revolute joint's ``sin q`` is in
the identified model only as far as its linear terms hold it).  For an
antagonistic pair seen through one equivalent model
(:mod:`pma_epsmc.experiments.joint`) it is that model's net torque.

Reactions (``reaction``), when a limit is exceeded:

- ``comply`` (the default): the command is kept inside the limits: its torque is
  held at ``+-tau_max`` (the joint yields to the person), its torque changes by at
  most ``tau_rate_max dt``, and beyond ``qd_max`` or a soft limit it may not push
  the joint further that way (it may push back).  The torque band wins over the
  others.  On release the command goes on from the last one handed on
  and returns to the law's bumplessly, the offset between the two fading with
  ``release_tau``, monotonically (it never changes sign: no oscillation);
- ``vent``: the command falls to ``p_min`` at once and stays there, latched until
  :meth:`InteractionLimiter.reset` (the node's ``~/reset``); then it returns to
  the law's bumplessly as above.

A step at the time of the last one (the caller's clock has not advanced: in
lockstep, a sample handled before the ``/clock`` that stamps it) exceeds nothing:
the command in force stands, inside the torque band, and no episode starts or ends.

Each limit counts the episodes it was exceeded in (an episode lasts until the command is
the law's again).  With every limit out of reach
(the defaults) the law's command passes through unchanged, bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple, Optional

from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.safety import SafetyConfig
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.params.spec import param, validate

#: Reactions to an exceeded limit.
REACTIONS = ("comply", "vent")
#: The limits, as counted and reported.
LIMITS = ("torque", "torque_rate", "velocity", "position")


@dataclass(frozen=True)
class InteractionConfig:
    """Interaction limits and the reaction to exceeding one (parameters ``interaction.*``)."""

    reaction: str = param(
        "comply", choices=REACTIONS,
        description="on an exceeded interaction limit: comply (hold the command inside the "
        "limits, the joint yields) or vent (p_min at once, latched until ~/reset)",
    )
    tau_max: float = param(
        1.0e6, 0.0, 1.0e6, "largest estimated joint torque (force for a prismatic joint)",
        "N m or N", tighten="lower",
    )
    tau_rate_max: float = param(
        1.0e9, 0.0, 1.0e9, "largest change of the estimated joint torque by the command",
        "N m/s or N/s", tighten="lower",
    )
    qd_max: float = param(
        100.0, 0.0, 100.0, "joint speed above which the command may not push further",
        "m/s or rad/s", tighten="lower",
    )
    q_min: float = param(
        -10.0, -10.0, 10.0, "soft joint limit below the workspace (safety.x_min)",
        "m or rad", tighten="raise",
    )
    q_max: float = param(
        10.0, -10.0, 10.0, "soft joint limit above the workspace (safety.x_max)",
        "m or rad", tighten="lower",
    )
    release_tau: float = param(
        0.05, 1e-3, 10.0, "time constant over which the command returns to the law's after "
        "a limit releases (bumpless)", "s",
    )

    def __post_init__(self) -> None:
        validate(self)
        if not self.q_min < self.q_max:
            raise ValueError("InteractionConfig: q_min must be below q_max")


def check_workspace(cfg: InteractionConfig, safety: SafetyConfig) -> None:
    """Refuse soft joint limits that cut into the workspace (the law would push into them)."""
    if not cfg.q_min <= safety.x_min < safety.x_max <= cfg.q_max:
        raise ValueError("interaction.q_min..q_max must contain the workspace "
                         "safety.x_min..x_max")


def joint_torque(model: PmaModel, joint: Transmission, p: float, x: float, v: float) -> float:
    """Return the estimated joint torque [N m or N] at command ``p``, motion ``x``, ``v``."""
    a, b, jac = _torque_terms(model, joint, x, v)
    return (a + b * p) / jac


def _torque_terms(
    model: PmaModel, joint: Transmission, x: float, v: float
) -> tuple[float, float, float]:
    """Return ``(a, b, J)``: the force beyond the load's weight is ``a + b P`` [N]; ``dq/dx``."""
    b0, b1 = model.damping(v >= 0.0)
    a = model.F0 - model.K0 * x - b0 * v - model.M * model.g
    b = model.F1 - model.K1 * x - b1 * v
    return a, b, joint.jacobian(x)


class Limited(NamedTuple):
    """One limiter step: the command, the band of commands within ``tau_max``, the torque."""

    u: float  # the command to hand on [Pa]
    lo: float  # lowest command within the torque limit [Pa]
    hi: float  # highest command within the torque limit [Pa]
    tau: float  # estimated joint torque of ``u`` [N m or N]


class InteractionLimiter:
    """
    The interaction limits on a law's commands (time injected; see the module docstring).

    ``step`` takes the law's command, the command applied last (the
    supervisor's), and the measured motion in muscle space; it returns the
    command to hand on and the torque band, which the caller applies again after
    its own rate limit (``Supervisor.limiter.clamp``) so that the published
    command lies within the torque limit.
    """

    def __init__(
        self, cfg: InteractionConfig, model: PmaModel, joint: Transmission,
        p_min: float, p_max: float, period: float = 1e-3,
    ) -> None:
        self.joint = joint
        self.period = period
        self.configure(cfg, model, p_min, p_max)
        #: Episodes in which each limit was exceeded (an episode lasts until the command
        #: is the law's again); the limits exceeded in the current one.
        self.counts = dict.fromkeys(LIMITS, 0)
        self.active: tuple[str, ...] = ()
        #: Vent latched (``reaction: vent``) until :meth:`reset`, and why.
        self.latched = False
        self.reason = ""
        self.tau = 0.0
        self.restart()

    def configure(self, cfg: InteractionConfig, model: PmaModel, p_min: float,
                  p_max: float) -> None:
        """Take new limits, model or valve range between two samples."""
        self.cfg, self.model = cfg, model
        self.p_min, self.p_max = p_min, p_max

    def restart(self) -> None:
        """Forget the release offset and the last time (the law restarts)."""
        self._offset = 0.0
        self._limited = False
        self._last = self.p_min
        self._t: Optional[float] = None

    def reset(self) -> None:
        """Clear the vent latch; the command returns to the law's bumplessly."""
        self.latched = False

    @property
    def events(self) -> int:
        """Return how many times any limit became exceeded."""
        return sum(self.counts.values())

    def diagnostics(self) -> dict[str, str]:
        """Return the ``/diagnostics`` values of the limits (keys ``interaction_*``)."""
        values = {
            "interaction_reaction": self.cfg.reaction,
            "interaction_torque": f"{self.tau:.4g}",
            "interaction_active": ", ".join(self.active) or "none",
            "interaction_latched": str(self.latched).lower(),
            "interaction_reason": self.reason or "none",
        }
        values.update({f"interaction_exceeded: {k}": str(v) for k, v in self.counts.items()})
        return values

    def _note(self, exceeded: list[str], detail: str) -> None:
        """Count the limits new to this episode; latch a vent."""
        new = tuple(name for name in exceeded if name not in self.active)
        for name in new:
            self.counts[name] += 1
        if new:
            self.active += new
            self.reason = detail
        if self.cfg.reaction == "vent":
            self.latched = True

    def step(self, t: float, u_law: float, applied: float, x: float, v: float) -> Limited:
        """
        Return the command for the law's ``u_law`` [Pa] at our clock's ``t`` [s].

        ``applied`` is the command in force [Pa]; ``x``, ``v`` the measured
        contraction [m] and its rate [m/s].
        """
        dt = self.period if self._t is None else max(t - self._t, 0.0)
        self._t = t
        a, b, jac = _torque_terms(self.model, self.joint, x, v)
        q, qd, _ = self.joint.to_joint(x, v)
        if dt == 0.0 and not self.latched:
            # Our clock has not advanced since the last step (a sample ahead of /clock):
            # no time, no torque change; the command in force stands, inside the band,
            # and neither starts nor ends an episode (a release offset would lag the law).
            _, lo, hi, _ = self._limit(applied, applied, math.inf, a, b, jac, q, qd)
            out = min(max(applied, lo), hi)
            self.tau = (a + b * out) / jac
            return Limited(out, lo, hi, self.tau)
        motion = (applied, dt, a, b, jac, q, qd)
        u = u_law + self._offset if self._offset != 0.0 else u_law
        out, lo, hi, exceeded = self._limit(u, *motion)
        if out == u and self._limited:
            # Released: go on from the last command handed on, the offset fading from there.
            self._offset = self._last - u_law
            u = self._last
            out, lo, hi, exceeded = self._limit(u, *motion)
        if exceeded:
            self._note(exceeded, f"{', '.join(exceeded)} exceeded: torque "
                                 f"{(a + b * u) / jac:.4g}, speed {qd:.4g}, position {q:.4g}")
        if self.latched:
            out, lo, hi = self.p_min, self.p_min, self.p_min
        self._limited, self._last = self.latched or out != u, out
        if self._offset != 0.0:
            self._offset *= math.exp(-dt / self.cfg.release_tau)
            if abs(self._offset) < 1.0:
                self._offset = 0.0
        if not exceeded and not self._limited and self._offset == 0.0:
            self.active = ()  # the command is the law's again: the episode is over
        self.tau = (a + b * out) / jac
        return Limited(out, lo, hi, self.tau)

    def _limit(
        self, u: float, applied: float, dt: float, a: float, b: float, jac: float, q: float,
        qd: float,
    ) -> tuple[float, float, float, list[str]]:
        """Return ``(command, band lo, band hi, limits exceeded)`` for the command ``u``."""
        cfg = self.cfg
        lo, hi = self.p_min, self.p_max
        slope = b / jac  # torque per pascal of command
        exceeded = []
        if abs((a + b * u) / jac) > cfg.tau_max:
            exceeded.append("torque")
        step = math.inf
        if slope != 0.0 and math.isfinite(slope):
            band = sorted(((-cfg.tau_max * jac - a) / b, (cfg.tau_max * jac - a) / b))
            lo = min(max(band[0], self.p_min), self.p_max)
            hi = min(max(band[1], self.p_min), self.p_max)
            step = cfg.tau_rate_max * dt / abs(slope)
            if abs(u - applied) > step:
                exceeded.append("torque_rate")
        pushing = []  # directions (+1, -1) the joint must not be pushed further
        if abs(qd) > cfg.qd_max:
            exceeded.append("velocity")
            pushing.append(1.0 if qd > 0.0 else -1.0)
        if not cfg.q_min <= q <= cfg.q_max:
            exceeded.append("position")
            pushing.append(1.0 if q > cfg.q_max else -1.0)
        if not exceeded:
            return min(max(u, self.p_min), self.p_max), lo, hi, exceeded  # in range: u itself
        out = min(max(u, applied - step), applied + step)
        for d in pushing:
            if slope * d > 0.0:
                out = min(out, applied)
            elif slope * d < 0.0:
                out = max(out, applied)
        return min(max(out, lo), hi), lo, hi, exceeded
