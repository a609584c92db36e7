"""
Extended proxy-based sliding mode control (EPSMC), the paper's eq. 10-12.

The proxy is a virtual mass ``m_p`` pulled onto the reference by a sliding
mode force ``Gamma sgn(s_p)`` and coupled to the muscle by ``Kp (p - x)``;
the muscle is driven by the model-based coupling law of eq. 11.

Discrete time: the proxy dynamics (eq. 12) are stepped by backward Euler with
the set-valued ``sgn`` solved exactly (projection form, Acary & Brogliato
2010; Kikuuwe et al. 2010): once on the manifold, the proxy stays there with
a sliding force of magnitude below ``Gamma`` instead of chattering.  The
explicit ``sgn`` of a naive forward-Euler step is kept as ``sgn_mode:
explicit`` so the difference can be shown.

Large errors: eq. 11 in eq. 6 leaves the muscle's error ``e = xd - x`` the
dynamics ``e'' + H e' + I e = -Kp (p - x) - d``.  An error larger than the
proxy can lead (a push, a held joint let go: ``Kp |p - x|`` beyond ``Gamma``,
the proxy dragged along with the muscle) leaves the coupling small, and the
return follows ``e'' + H e' + I e = -d`` alone: with ``H < 2 sqrt(I)``
(underdamped) it comes back past zero (BENCHMARKS.md section 12, the knee).

Beyond the paper, ``disturbance: eso``: the closed loop of eq. 12 leaves the
steady error ``e = -d / (Kp + I)`` for a constant lumped disturbance ``d`` of
eq. 6 (a model error, a load, a push), since the integral of eq. 10 acts on
the proxy, not on the muscle.  An extended state observer
(:class:`~pma_epsmc.control.estimators.DisturbanceObserver`) on the position
samples and the applied command estimates ``d`` and eq. 11 subtracts it, so
eq. 12 holds with ``d - d_hat`` in place of ``d``: Theorem 2 is kept for that
residual, and a constant ``d`` leaves no steady error.  ``disturbance: none``
is the paper's law.  ``eso_hold`` says when the estimate is held: with the
integrals (``anti_windup``), which also freezes it while a joint that lags
the valve overpowers the proxy, when it is needed most; only on a saturated
command (``command``); or on a saturated command and for a still joint that
overpowers the proxy, as a held one does (``at_rest``, the shipped choice).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from pma_epsmc.control.estimators import DisturbanceObserver
from pma_epsmc.control.laws.base import Controller, PaperRow, stable
from pma_epsmc.control.reference import RefSample
from pma_epsmc.params.spec import param


@dataclass(frozen=True)
class EpsmcGains:
    """Gains of eq. 10-12, with the discrete-time and safety choices."""

    H: float = param(
        30.0, 0.0, 1e4, "sliding manifold proportional weight, eq. 10" + stable("0-100"), "1/s"
    )
    I: float = param(
        100.0, 0.0, 1e6, "sliding manifold integral weight, eq. 10" + stable("0-2.8e3"),
        "1/s^2",
    )
    Kp: float = param(
        300.0, 0.0, 1e7,
        "proxy-muscle coupling stiffness, eq. 11-12; stable 0-3.4e3 on pma-bench-v1, above"
        " it the command chatters (~15 % of the valve range, below the oscillation"
        " supervisor's threshold)", "1/s^2",
    )
    Gamma: float = param(
        0.05, 0.0, 1e6, "sliding mode force bound on the proxy, eq. 12" + stable(), "N"
    )
    m_p: float = param(0.01, 1e-6, 1e3, "proxy mass, eq. 12" + stable(), "kg")
    b_min: float = param(
        1e-9, 1e-15, 1.0, "smallest |b| used to divide in eq. 11 (guard)" + stable(),
        "m/s^2/Pa",
    )
    sgn_mode: str = param(
        "implicit", choices=("implicit", "explicit"),
        description="proxy sgn realised set-valued (implicit) or as plain sign (explicit)",
    )
    anti_windup: str = param(
        "conditional", choices=("none", "conditional"),
        description="hold the integrals of eq. 10 (and the estimate of d) while the command"
        " or the proxy's sliding force saturates (conditional), or never (none)",
    )
    disturbance: str = param(
        "none", choices=("none", "eso"),
        description="estimate of the lumped disturbance d of eq. 6 that eq. 11 cancels:"
        " none (the paper's law) or an extended state observer (eso, beyond the paper)",
    )
    eso_bandwidth_hz: float = param(
        3.0, 0.1, 100.0, "bandwidth of the disturbance observer (disturbance: eso)", "Hz"
    )
    eso_hold: str = param(
        "anti_windup", choices=("anti_windup", "command", "at_rest"),
        description="hold the estimate of d whenever the integrals of eq. 10 are held"
        " (anti_windup: also while the proxy's sliding force is overpowered), only while"
        " the command saturates (command: it keeps rejecting d while the proxy lags), or"
        " while the command saturates or the integrals are held with the joint at rest"
        " (at_rest: a held joint is still, a lagging one moves)",
    )
    eso_rest_speed: float = param(
        2e-3, 0.0, 1.0, "below this speed the joint counts as at rest (eso_hold: at_rest)",
        "m/s",
    )


class Epsmc(Controller[EpsmcGains]):
    """EPSMC on the identified model; see the module docstring."""

    name = "epsmc"
    Gains = EpsmcGains
    uses_model = True
    search = ("H", "I", "Kp", "Gamma", "m_p")
    paper = PaperRow(max_error=1.1e-3, mean_abs_error=3.3e-4)

    @classmethod
    def searched(cls, gains: EpsmcGains) -> tuple[str, ...]:
        """``search``; with ``disturbance: eso`` also the observer's bandwidth."""
        return cls.search + (("eso_bandwidth_hz",) if gains.disturbance == "eso" else ())

    #: The disturbance observer where ``disturbance: eso``, else None.
    eso: Optional[DisturbanceObserver] = None

    def _gains_changed(self) -> None:
        """Start the observer where it is switched on or its bandwidth changes."""
        g, old = self.gains, self.eso
        if g.disturbance != "eso":
            self.eso, self.d_hat = None, 0.0
        elif old is None or old.bandwidth_hz != g.eso_bandwidth_hz:
            self.eso = DisturbanceObserver(g.eso_bandwidth_hz, self.loop.nominal_dt)
            self.eso.reset(self.y, self.v_hat, 0.0 if old is None else old.d)

    def _reset_law(self, y: float) -> None:
        self.p = y  # proxy position
        self.pv = 0.0  # proxy velocity
        self.ep_int = 0.0  # int (xd - p) dt
        self.ex_int = 0.0  # int (xd - x) dt
        self.proxy = y
        self.inflating = True
        self.sigma = 0.0
        # The estimate of d starts at 0, as the paper's law: a reset cannot tell a
        # joint at rest from a moving one, and the d that would hold it at rest is
        # wrong by the damping B v / M on a moving one.
        self.d_hat = 0.0
        self._gains_changed()
        if self.eso is not None:
            self.eso.reset(y)
        self._f, self._b = self._fb(y, 0.0)  # for the observer's first prediction

    def _law(self, dt: float, y: float, x_hat: float, v: float, ref: RefSample) -> float:
        g = self.gains
        h, i_gain, kp, gamma, mp = g.H, g.I, g.Kp, g.Gamma, g.m_p
        xd, vd, ad = ref
        x = y
        p0, pv0 = self.p, self.pv
        # Anti-windup: hold the integrals while the last command was saturated, or
        # while the coupling overpowered the proxy's sliding force (|sigma| = 1)
        # and integrating would push further the same way: a held joint must not
        # wind up the proxy's manifold (eq. 10) and jump when released.
        hold = g.anti_windup == "conditional" and (
            self.saturated or (self.sigma * (xd - p0) > 0.0 and abs(self.sigma) >= 1.0)
        )
        ep_int = self.ep_int
        c = 1.0 + h * dt + (0.0 if hold else i_gain * dt * dt)
        # eq. 10, s_p at k+1 as a linear function of the new proxy velocity:
        # s_p = a_lin - c * pv,  with p = p0 + dt pv, E_p = ep_int + dt (xd - p).
        e0 = xd - p0
        a_lin = vd + h * e0 + i_gain * (ep_int + (0.0 if hold else dt * e0))
        # eq. 12 by backward Euler: pv (m_p/dt + Kp dt + m_p H + m_p I dt) = r + Gamma sgn(s_p)
        d_coef = mp / dt + kp * dt + mp * h + (0.0 if hold else mp * i_gain * dt)
        r = mp * pv0 / dt - kp * (p0 - x) + mp * ad + mp * h * vd + mp * i_gain * e0
        if g.sgn_mode == "implicit":
            s_free = a_lin - c * r / d_coef  # s_p with zero sliding force
            reach = c * gamma / d_coef  # how far Gamma can move s_p in one step
            if s_free > reach:
                sigma = 1.0
            elif s_free < -reach:
                sigma = -1.0
            else:
                sigma = s_free / reach if reach > 0.0 else 0.0  # on the manifold: s_p = 0
        else:
            s_prev = self.s_p if self.s_p == self.s_p else 0.0
            sigma = 1.0 if s_prev > 0.0 else -1.0 if s_prev < 0.0 else 0.0
        pv = (r + gamma * sigma) / d_coef
        p = p0 + dt * pv
        self.p, self.pv, self.proxy, self.sigma = p, pv, p, sigma
        if not hold:
            self.ep_int = ep_int + dt * (xd - p)
            self.ex_int += dt * (xd - x)
        self.s_p = vd - pv + h * (xd - p) + i_gain * self.ep_int  # eq. 10
        self.s_x = vd - v + h * (xd - x) + i_gain * self.ex_int  # eq. 10
        if self.eso is not None:  # eq. 6: d = x'' - f - b u over the last period
            periods = round(dt / self.loop.nominal_dt)
            held = (hold if g.eso_hold == "anti_windup" else self.saturated or (
                g.eso_hold == "at_rest" and hold and abs(v) < g.eso_rest_speed))
            self.d_hat = self.eso.update(y, self._f + self._b * self.u, periods, held)
        # eq. 9: damping branch from the sign of the velocity, held at rest.
        if v > 0.0:
            self.inflating = True
        elif v < 0.0:
            self.inflating = False
        f, b = self._f, self._b = self._fb(x, v)
        # eq. 11: the coupling applied to the muscle (d_hat = 0: the paper's).
        return (kp * (p - x) - f - self.d_hat + ad + h * (vd - v) + i_gain * (xd - x)) / b

    def _fb(self, x: float, v: float) -> tuple[float, float]:
        """Return f (eq. 7) and b (eq. 8, kept off zero) on the current branch of eq. 9."""
        m, b_min = self.model, self.gains.b_min
        b = m.b(x, v, self.inflating)  # eq. 8
        if -b_min < b < b_min:
            b = b_min if b >= 0.0 else -b_min
        return m.f(x, v, self.inflating), b  # eq. 7

    def lyapunov(self) -> float:
        """V of eq. 13-19 after the last update (s_x uses the velocity the law used)."""
        g = self.gains
        dpx = self.p - self.y
        int_px = self.ex_int - self.ep_int  # int (p - x) = int (xd - x) - int (xd - p)
        return (
            0.5 * g.m_p * self.s_p ** 2
            + 0.5 * self.s_x ** 2
            + 0.5 * g.Kp * dpx ** 2
            + 0.5 * g.Kp * g.I * int_px ** 2
        )
