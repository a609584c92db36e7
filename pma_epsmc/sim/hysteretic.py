"""
The muscle of the simulated rig ``pma-bench-v2``: v1's muscle plus what v1 leaves out.

Kind ``hysteretic`` in :data:`pma_epsmc.sim.rig.PLANTS`; the shipped rig is
``config/rig_v2.yaml``.  The muscle is v1's (:mod:`pma_epsmc.sim.plant`, Serres
et al. 2009, every coefficient inherited from :class:`PlantParams`), and around
it, each with its source beside its parameter:

* **Hysteresis**: the muscle acts at an *effective* pressure ``P_eff = H[P_m]``,
  a rate-independent, asymmetric Prandtl-Ishlinskii operator of its own
  pressure ``P_m``: the structure of the modified PI model of Liu et al. (2017,
  Strojniski vestnik 63(1):56-64; asymmetric length/pressure loops of a PMA,
  independent of small loads, with minor loops), here the mean of ``n`` play
  operators whose ascending and descending envelopes differ (a generalised play,
  Al Janaideh, Rakheja & Su 2011, IEEE/ASME Trans. Mechatronics 16(4):734-744).
  ``F(P_eff)``, ``K(P_eff)`` and ``B(P_eff)`` are v1's fit, so a quasi-static
  pressure loop gives a length loop, minor loops inside it.  The plays'
  thresholds grow with the gauge pressure above the valve's minimum (0 there):
  the hysteresis is friction inside the braid's weave (Tondu 2012, J Intell
  Mater Syst Struct 23(3):225-253), whose normal forces the pressure sets, so a
  muscle vented to the valve's minimum returns to its rest length on either
  branch, and ``x = 0`` stays v1's fully deflated position at no load.
* **Guide friction**: Coulomb, viscous and static (stiction) friction of the
  joint's linear guide (profile-rail figures: Rollon Mono Rail catalogue).
* **Valve flow**: the muscle's pressure follows the rig's valve output (the
  ITV1030's set-point response, :class:`pma_epsmc.sim.rig.Valve`) no faster
  than the mass flow into (from the supply) or out of (to the atmosphere) the
  muscle's volume allows: ISO 6358 flow through the ITV1000's sonic
  conductance, from SMC's catalogue figure.
* **Drift**: ``F1`` and ``K`` drift slowly (seeded, bounded, smooth).
* **Patient**: an attached limb: mass, stiffness and damping at the muscle, and
  a slow random voluntary force (seeded).

Stepping: per rig period the pressure is either reachable by the flow (then
the muscle has the valve's pressure over the period, as in v1) or it moves at
the flow's rate in ``substeps`` pieces (explicit midpoint, clamped at the
set-point).  The hysteresis operators are algebraic: over a monotone piece of
pressure their output depends on its end only, so they are exact.  With the
pressure, drift and patient force held over a piece, the mechanics (linear
with piecewise constant coefficients, as in v1, plus friction) is solved
exactly with v1's closed form, split where the velocity reaches zero (damping
branch; stick or slip decided there) and where a stop is hit.  With every
addition switched off the plant is v1's.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import textwrap
from typing import Optional

import numpy as np

from pma_epsmc.params.files import SOURCE_ROOT
from pma_epsmc.params.spec import param, specs
from pma_epsmc.params.valve import VALVE_P_MAX, VALVE_P_MIN
from pma_epsmc.sim.plant import advance, P_VALID, PlantParams, PlantState

#: Reference state of "ANR" volumetric flow (ISO 8778: 20 degC, 100 kPa absolute) [Pa].
P_ANR = 1.0e5

#: Critical pressure ratio of an ideal nozzle for air, ``(2 / (kappa + 1)) ** (kappa /
#: (kappa - 1))`` with kappa = 1.4 [-]: the ISO 6358 ``b`` used where a valve's is unpublished.
B_NOZZLE = round((2.0 / 2.4) ** (1.4 / 0.4), 3)


def flow_factor(ratio: float, b: float) -> float:
    """
    Return ISO 6358's flow function of the pressure ratio (downstream/upstream, absolute).

    1 while choked (``ratio <= b``), ``sqrt(1 - ((ratio - b) / (1 - b))**2)``
    above, 0 at ``ratio >= 1`` (no flow against the pressure).
    """
    if ratio <= b:
        return 1.0
    if ratio >= 1.0:
        return 0.0
    s = (ratio - b) / (1.0 - b)
    return math.sqrt(1.0 - s * s)


def sonic_conductance(q_anr: float, p_up: float, p_down: float, b: float,
                      p_atm: float) -> float:
    """
    Return the ISO 6358 sonic conductance C [m^3/(s Pa)] from one catalogue flow figure.

    ``q_anr`` [m^3/s, ANR] flows from gauge ``p_up`` to gauge ``p_down`` [Pa]:
    ``q = C p_up,abs flow_factor(p_down,abs / p_up,abs)``.
    """
    up, down = p_up + p_atm, p_down + p_atm
    return q_anr / (up * flow_factor(down / up, b))


#: Atmospheric pressure, the reference of every gauge pressure here [Pa] (ISO 2533).
P_ATM = 101325.0

#: ITV1000 series (ITV1030): 200 L/min (ANR) at supply 1.0 MPa, set pressure 0.6 MPa
#: (SMC, electro-pneumatic regulator catalogue, variation map of the ITV series), through
#: ISO 6358 with the ideal nozzle's b: C = 3.1e-9 m^3/(s Pa) = 0.31 dm^3/(s bar).
ITV1000_CONDUCTANCE = float(
    f"{sonic_conductance(200e-3 / 60.0, 1.0e6, 0.6e6, B_NOZZLE, P_ATM):.3g}")

#: Festo DMSP-20-200N, the muscle of v1's stroke (20 mm inner diameter, 200 mm nominal
#: length: pi/4 d^2 l = 63 cm^3), plus 1 m of 4 mm bore tubing to the valve (12.6 cm^3) [m^3].
MUSCLE_VOLUME = round(math.pi / 4.0 * (0.020**2 * 0.200 + 0.004**2 * 1.0), 7)

#: Forearm and hand about the elbow (Winter 2009, Biomechanics and Motor Control of Human
#: Movement, 4th ed., table 4.1: mass 0.022 M, radius of gyration about the elbow 0.827 of
#: the forearm length 0.146 H) for M = 75 kg, H = 1.75 m: 1.65 kg, I = 0.0737 kg m^2.
FOREARM_INERTIA = 0.022 * 75.0 * (0.827 * 0.146 * 1.75) ** 2

#: Lever arm of the muscle about the elbow: 50 mm turns v1's 50 mm stroke into 57 deg [m].
LEVER_ARM = 0.050

#: The limb's inertia as a mass at the muscle, I / r^2 [kg].
LIMB_MASS = round(FOREARM_INERTIA / LEVER_ARM**2, 1)


@dataclass(frozen=True)
class HystereticParams(PlantParams):
    """
    v1's muscle (inherited, Serres et al. 2009) with hysteresis, friction, flow, drift, patient.

    SI units, gauge pressures.  Every addition has an "off" value (0, or an
    unreachable flow limit) so a family of rigs can range each on its own.
    """

    hysteresis_width: float = param(
        35.0e3, 0.0, 2.0e5,
        "major-loop width of the pressure hysteresis P_eff = H[P_m] at mid-range, growing "
        "with the pressure from 0 at the valve minimum (braid friction: Tondu 2012) "
        "(structure: Liu et al. 2017 modified Prandtl-Ishlinskii; value: 10-20 % of the "
        "stroke at no load)", "Pa")
    hysteresis_asymmetry: float = param(
        0.5, -1.0, 1.0,
        "skew of the loop: the descending (> 0) or ascending (< 0) branch bulges by up to "
        "this times width/2 at mid-range (asymmetric PMA loops, Liu et al. 2017)")
    hysteresis_operators: int = param(
        8, 1, 64, "play operators in H, thresholds evenly spaced up to the widest")
    friction_coulomb: float = param(
        0.5, 0.0, 100.0,
        "sliding friction of the joint's guide: two seals 2 x 0.2 N plus mu 0.0025 of a "
        "40 N normal load (Rollon Mono Rail MRS20)", "N")
    friction_static: float = param(
        0.6, 0.0, 100.0,
        "breakaway (static) friction of the guide, >= Coulomb ('almost identical' to the "
        "moving friction, Rollon Mono Rail; 1.2x chosen)", "N")
    friction_viscous: float = param(
        2.0, 0.0, 1e4, "viscous friction of the guide's lubricant (no published value; "
                       "chosen, < 0.2 % of the muscle's damping)", "N s/m")
    supply_pressure: float = param(
        0.6e6, 0.0, P_VALID,
        "supply to the valve (SMC ITV: supply >= set pressure + 0.1 MPa; 0.5 MPa range)", "Pa")
    fill_conductance: float = param(
        ITV1000_CONDUCTANCE, 1e-12, 1e-3,
        "ISO 6358 sonic conductance supply -> muscle (ITV1000: 200 L/min ANR at 1.0 -> "
        "0.6 MPa, SMC catalogue)", "m^3/(s Pa)")
    exhaust_conductance: float = param(
        ITV1000_CONDUCTANCE, 1e-12, 1e-3,
        "ISO 6358 sonic conductance muscle -> atmosphere (relief flow unpublished: the "
        "fill figure)", "m^3/(s Pa)")
    critical_ratio: float = param(
        B_NOZZLE, 0.0, 0.99,
        "ISO 6358 critical pressure ratio b (unpublished for the ITV: ideal nozzle, 0.528)")
    volume: float = param(
        MUSCLE_VOLUME, 1e-7, 1e-2,
        "air volume behind the valve: DMSP-20-200N (63 cm^3) plus 1 m of 4 mm tubing", "m^3")
    polytropic_index: float = param(
        1.4, 1.0, 1.67, "polytropic index of the air in the muscle (adiabatic: 1.4)")
    drift_F1: float = param(
        0.03, 0.0, 0.5, "largest relative drift of F1 (seeded, smooth; a few per cent)")
    drift_K: float = param(
        0.03, 0.0, 0.5, "largest relative drift of K (seeded, smooth; a few per cent)")
    drift_time: float = param(
        300.0, 1.0, 1e6, "time between independent drift values (cosine-interpolated)", "s")
    drift_seed: int = param(0, 0, 2**31 - 1, "seed of the drift of F1 and K")
    patient_mass: float = param(
        LIMB_MASS, 0.0, 1000.0,
        "limb's inertia at the muscle: forearm and hand (Winter 2009, 75 kg, 1.75 m) "
        "I / r^2 at r = 50 mm (moves, does not weigh: arm supported)", "kg")
    patient_stiffness: float = param(
        800.0, 0.0, 1e6,
        "limb's passive stiffness at the muscle: relaxed elbow ~2 N m/rad (order of "
        "MacKay et al. 1986, J Biomech 19(3)) / (50 mm)^2", "N/m")
    patient_damping: float = param(
        80.0, 0.0, 1e5,
        "limb's passive damping at the muscle: relaxed elbow ~0.2 N m s/rad (order of "
        "MacKay et al. 1986) / (50 mm)^2", "N s/m")
    patient_force: float = param(
        5.0, 0.0, 1000.0,
        "standard deviation of the patient's slow voluntary force at the muscle (chosen: "
        "0.25 N m at the elbow)", "N")
    patient_bandwidth: float = param(
        0.5, 1e-3, 100.0, "bandwidth of the voluntary force (independent values every "
                          "1/(2 bandwidth), cosine-interpolated)", "Hz")
    patient_seed: int = param(0, 0, 2**31 - 1, "seed of the voluntary force")
    substeps: int = param(
        8, 1, 1000, "pieces per step while the flow limits the pressure (numerical)")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.friction_static < self.friction_coulomb:
            raise ValueError("HystereticParams: friction_static must be >= friction_coulomb")
        if (abs(self.hysteresis_asymmetry) + 1.0) * self.hysteresis_width > 0.5 * (
                VALVE_P_MAX - VALVE_P_MIN):
            raise ValueError("HystereticParams: (|asymmetry| + 1) * width must be <= half "
                             "the valve range (the envelopes must rise with the pressure)")


class PlayHysteresis:
    """
    ``P_eff = H[P]``: the mean of ``n`` generalised play operators (rate-independent).

    Operator ``i`` (threshold ``r_i = i w_max / n`` at mid-range) keeps ``y_i``
    inside ``[g_a(P) - 2 u r_i, g_d(P) + 2 u r_i]``, moving it only when an edge
    pushes it; ``u`` is ``P`` across the valve range, so the thresholds grow with
    the pressure from 0 at the valve's minimum (the braid's friction, whose
    normal forces the pressure sets: there both branches meet the input).  The
    envelopes are ``P`` minus (ascending) or plus (descending) a bulge
    ``2 |a| W u (1 - u)`` on the side of the asymmetry ``a``.  The saturated loop
    is ``W (1 + |a|/2)`` wide at mid-range; minor loops stay inside it.
    """

    def __init__(self, width: float, asymmetry: float, n: int, p0: float) -> None:
        r_max = width * n / (n + 1)
        self._r = [r_max * (i + 1) / n for i in range(n)]
        self._bulge_up = 2.0 * width * max(asymmetry, 0.0)
        self._bulge_down = 2.0 * width * max(-asymmetry, 0.0)
        self._on = width > 0.0
        self._inv_n = 1.0 / n
        self.reset(p0)

    def reset(self, p0: float) -> None:
        """Every operator at ``p0`` (a muscle at rest at ``p0`` since long)."""
        self._y = [p0] * len(self._r)
        self._out = p0

    @property
    def output(self) -> float:
        """Return the current ``P_eff`` [Pa]."""
        return self._out

    def _edges(self, P: float) -> tuple[float, float, float]:
        """Return the envelopes at ``P`` and the thresholds' scale ``2 u`` there."""
        u = min(max((P - VALVE_P_MIN) / (VALVE_P_MAX - VALVE_P_MIN), 0.0), 1.0)
        bump = u * (1.0 - u)
        return P - self._bulge_down * bump, P + self._bulge_up * bump, 2.0 * u

    def peek(self, P: float) -> float:
        """Return ``P_eff`` if the input moved to ``P`` now, without moving it."""
        if not self._on:
            return P
        lo, hi, scale = self._edges(P)
        total = 0.0
        for r, y in zip(self._r, self._y):
            r *= scale
            if y < lo - r:
                y = lo - r
            elif y > hi + r:
                y = hi + r
            total += y
        return total * self._inv_n

    def update(self, P: float) -> float:
        """Move the input to ``P`` (along a monotone path) and return ``P_eff`` [Pa]."""
        if not self._on:
            self._out = P
            return P
        lo, hi, scale = self._edges(P)
        ys = []
        for r, y in zip(self._r, self._y):
            r *= scale
            if y < lo - r:
                y = lo - r
            elif y > hi + r:
                y = hi + r
            ys.append(y)
        self._y = ys
        self._out = out = sum(ys) * self._inv_n
        return out


class SmoothNoise:
    """
    A seeded, smooth random signal of time: knot values every ``spacing`` s, cosine-blended.

    The value at ``t`` depends on the seed and ``t`` only (not on how the
    simulation steps), so runs at different steps see the same signal.
    Knots are normal with standard deviation ``scale`` or, with ``bound``,
    uniform in ``[-scale, scale]`` and the first at 0 (the signal never leaves
    ``[-scale, scale]``).
    """

    _BLOCK = 256

    def __init__(self, seed: int, stream: int, spacing: float, scale: float,
                 bound: bool = False) -> None:
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, stream]))
        self._inv = 1.0 / spacing
        self._scale = scale
        self._bound = bound
        self._knots: list[float] = [0.0] if bound else []
        self._on = scale > 0.0
        self._i = -1
        self._a = self._half = 0.0

    def _more(self) -> None:
        rng, s = self._rng, self._scale
        block = (rng.uniform(-s, s, self._BLOCK) if self._bound
                 else rng.standard_normal(self._BLOCK) * s)
        self._knots.extend(block.tolist())

    def __call__(self, t: float) -> float:
        """Return the signal at time ``t >= 0`` [s]."""
        if not self._on:
            return 0.0
        pos = t * self._inv
        i = int(pos)
        if i != self._i:
            while i + 1 >= len(self._knots):
                self._more()
            self._i = i
            self._a = a = self._knots[i]
            self._half = 0.5 * (self._knots[i + 1] - a)
        return self._a + self._half * (1.0 - math.cos(math.pi * (pos - i)))


class HystereticPlant(PlantState[HystereticParams]):
    """
    The state of the ``pma-bench-v2`` muscle: ``x``, ``v``, its pressure, hysteresis and clock.

    Parameters
    ----------
    params : HystereticParams, optional
        The plant (defaults: ``pma-bench-v2``).

    """

    def __init__(self, params: Optional[HystereticParams] = None) -> None:
        self._p = p = params if params is not None else HystereticParams()
        self._m = p.mass + p.load + p.patient_mass
        self._mg = (p.mass + p.load) * p.g
        self._hyst = PlayHysteresis(p.hysteresis_width, p.hysteresis_asymmetry,
                                    p.hysteresis_operators, VALVE_P_MIN)
        # fill and exhaust: dP/dt = n p_ANR C p_up,abs phi / V (ISO 6358 flow, ideal gas at ANR)
        gain = p.polytropic_index * P_ANR / p.volume
        self._k_fill = gain * p.fill_conductance
        self._k_exhaust = gain * p.exhaust_conductance
        # a change this small per second is reachable anywhere in the valve's range
        self._rate_floor = min(self.fill_rate(VALVE_P_MAX), self.exhaust_rate(VALVE_P_MIN))
        self._x = self._v = self._t = 0.0
        self._pm = self._p_in = VALVE_P_MIN
        self._up = True
        self.reset(0.0)

    @property
    def t(self) -> float:
        """Time since reset [s] (advanced by :meth:`step` only; a hold stops it)."""
        return self._t

    @property
    def pressure(self) -> float:
        """Return the muscle's own pressure ``P_m`` [Pa] (behind the flow limit)."""
        return self._pm

    @property
    def p_effective(self) -> float:
        """Return ``P_eff = H[P_m]`` [Pa], the pressure the muscle's fit sees."""
        return self._hyst.output

    def drift(self, t: float) -> tuple[float, float]:
        """Return the relative drifts ``(dF1/F1, dK/K)`` at time ``t`` [s]."""
        return self._drift_F1(t), self._drift_K(t)

    def voluntary_force(self, t: float) -> float:
        """Return the patient's voluntary force at time ``t`` [N], positive toward contraction."""
        return self._voluntary(t)

    def reset(self, x: float) -> None:
        """At rest at ``x``: pressure and hysteresis at the valve's lowest, clock at 0."""
        p = self._p
        if not (p.x_min <= x <= p.x_max):
            raise ValueError(f"x = {x!r} outside [{p.x_min}, {p.x_max}]")
        self._x, self._v, self._t, self._up = float(x), 0.0, 0.0, True
        self._pm = self._p_in = VALVE_P_MIN
        self._hyst.reset(VALVE_P_MIN)
        self._drift_F1 = SmoothNoise(p.drift_seed, 1, p.drift_time, p.drift_F1, bound=True)
        self._drift_K = SmoothNoise(p.drift_seed, 2, p.drift_time, p.drift_K, bound=True)
        self._voluntary = SmoothNoise(p.patient_seed, 3, 0.5 / p.patient_bandwidth,
                                      p.patient_force)

    def _terms(self, pe: float, t: float, f_ext: float) -> tuple[float, float, float, float]:
        """Return ``(F, K, b_up, b_down)`` at ``P_eff = pe`` and time ``t``."""
        p = self._p
        K = p.K0_low + p.K1_low * pe if pe < p.P_K else p.K0_high + p.K1_high * pe
        K = K * (1.0 + self._drift_K(t)) + p.patient_stiffness
        F = p.F0 + p.F1 * (1.0 + self._drift_F1(t)) * pe - self._mg + f_ext + self._voluntary(t)
        extra = p.patient_damping + p.friction_viscous
        b_down = p.B_d_low if pe < p.P_B else p.B0_d_high + p.B1_d_high * pe
        return F, K, p.B_i + extra, b_down + extra

    def equilibrium(self, P: float, f_ext: float = 0.0) -> float:
        """Return the rest position [m] at ``P`` held long (no hysteresis, drift or friction)."""
        p = self._p
        K = p.K0_low + p.K1_low * P if P < p.P_K else p.K0_high + p.K1_high * P
        x = (p.F0 + p.F1 * P - self._mg + f_ext) / (K + p.patient_stiffness)
        return min(max(x, p.x_min), p.x_max)

    def net_force(self, P: float, f_ext: float = 0.0) -> float:
        """
        Return the static force on the plant here [N], positive toward contraction.

        With the muscle at the valve's pressure ``P`` (a held muscle fills to
        it) through the hysteresis from its present state, at the present time.
        """
        F, K, _, _ = self._terms(self._hyst.peek(P), self._t, f_ext)
        return F - K * self._x

    def fill_rate(self, P: float) -> float:
        """Return the largest dP/dt [Pa/s] filling from the supply with the muscle at ``P``."""
        supply = self._p.supply_pressure + P_ATM
        return self._k_fill * supply * flow_factor((P + P_ATM) / supply,
                                                   self._p.critical_ratio)

    def exhaust_rate(self, P: float) -> float:
        """Return the largest -dP/dt [Pa/s] venting to the atmosphere with the muscle at ``P``."""
        up = P + P_ATM
        return self._k_exhaust * up * flow_factor(P_ATM / up, self._p.critical_ratio)

    def _rate(self, P: float, rising: bool) -> float:
        return self.fill_rate(P) if rising else -self.exhaust_rate(P)

    def _pressure_piece(self, target: float, h: float) -> tuple[float, float]:
        """Move ``P_m`` toward ``target`` at the flow's rate for ``h`` s; return (end, mean)."""
        pm = self._pm
        rising = target > pm
        half = pm + 0.5 * h * self._rate(pm, rising)
        half = min(half, target) if rising else max(half, target)
        rate = self._rate(half, rising)
        end = pm + h * rate
        if (end >= target) if rising else (end <= target):
            tau = (target - pm) / rate if rate != 0.0 else 0.0
            mean = target - 0.5 * (target - pm) * tau / h
            end = target
        else:
            mean = pm + 0.5 * h * rate
        self._pm = end
        return end, mean

    def step(self, P: float, f_ext: float, dt: float) -> None:
        """
        Advance ``dt`` [s] with the valve's pressure ``P`` [Pa] and external force ``f_ext`` [N].

        Drift and voluntary force are taken at the middle of the step.
        """
        if not (dt > 0.0 and math.isfinite(P) and math.isfinite(f_ext)):
            raise ValueError(f"need dt > 0 and finite inputs, got {P!r}, {f_ext!r}, {dt!r}")
        pm = self._pm
        change = abs(P - pm)
        if (change <= self._rate_floor * dt and VALVE_P_MIN <= P <= VALVE_P_MAX
                or change <= abs(self._rate(P, P > pm)) * dt):
            # P is the valve's mean over the step; its value at the end, where the next
            # step starts from, is half a step further along (linear in the inputs), as
            # far as the flow allows
            end = P + 0.5 * (P - self._p_in)
            if end > pm:
                end = min(end, pm + self.fill_rate(pm) * dt)
            else:
                end = max(end, pm - self.exhaust_rate(pm) * dt)
            self._pm = end
            F, K, b_up, b_down = self._terms(self._hyst.update(P), self._t + 0.5 * dt, f_ext)
            self._move(F, K, b_up, b_down, dt)
        else:
            n = self._p.substeps
            h = dt / n
            for j in range(n):
                end, mean = self._pressure_piece(P, h)
                pe = self._hyst.peek(mean)
                self._hyst.update(end)
                F, K, b_up, b_down = self._terms(pe, self._t + (j + 0.5) * h, f_ext)
                self._move(F, K, b_up, b_down, h)
        self._p_in = P
        self._t += dt

    def _move(self, F: float, K: float, b_up: float, b_down: float, dt: float) -> None:
        """Advance the mechanics ``dt`` exactly (v1's stepping, with the guide's friction)."""
        p = self._p
        self._x, self._v, self._up = advance(
            self._x, self._v, self._up, F, K, b_up, b_down, 1.0 / self._m, p.x_min, p.x_max,
            dt, p.friction_coulomb, p.friction_static)


#: The plant's kind in :data:`pma_epsmc.sim.rig.PLANTS` and the shipped rig's name and file.
KIND = "hysteretic"
NAME = "pma-bench-v2"
RIG_FILE_V2 = "config/rig_v2.yaml"

_INTRO = f"""\
{NAME}: the second simulated rig (SimRig), SI units, pressures gauge in Pa.
Written by `python -m pma_epsmc.sim.hysteretic` from the declarations of
pma_epsmc.sim.hysteretic.HystereticParams; test/test_plant_v2.py checks it.
Load with RigParams.load(path), `--plant {RIG_FILE_V2}` (bench, tune, identify) or as
the sim node's rig_file. pma-bench-v1 (config/rig_nominal.yaml) stays the paper's rig.
valve.*, sensor.*, dt: v1's (ITV1030 set-point response, GA-75 on a 12-bit ADC).
plant.mass .. plant.x_max: v1's muscle, Serres et al. (2009), Comput Methods Biomech
Biomed Engin 12(4), converted to SI (pma_epsmc/sim/plant.py).
The rest of plant.*, each with its source (Liu et al. 2017: Strojniski vestnik
63(1):56-64; SMC: ITV electro-pneumatic regulator catalogue; ISO 6358 and ISO 8778;
Rollon: Mono Rail catalogue; Winter 2009: Biomechanics and Motor Control of Human
Movement, 4th ed.; MacKay et al. 1986: J Biomech 19(3):231-238; Tondu 2012: J Intell
Mater Syst Struct 23(3):225-253):"""


def header() -> str:
    """Return the comment block of the shipped rig file: every added parameter's source."""
    inherited = {s.name for s in specs(PlantParams)}
    lines = [_INTRO]
    for s in specs(HystereticParams):
        if s.name not in inherited:
            unit = f" [{s.unit}]" if s.unit else ""
            lines += textwrap.wrap(f"plant.{s.name}{unit}: {s.description}", 90,
                                   initial_indent="  ", subsequent_indent="      ")
    return "\n".join(lines)


def main() -> None:
    """Write ``config/rig_v2.yaml`` into the checkout."""
    from pma_epsmc.sim.rig import plant_types, RigParams  # the rig imports this module

    params_type, _ = plant_types(KIND)  # as registered (this file may run as __main__)
    rig = RigParams(plant=params_type(), plant_kind=KIND, name=NAME)
    rig.save(SOURCE_ROOT / RIG_FILE_V2, header=header())


if __name__ == "__main__":
    main()
