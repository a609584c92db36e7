"""
``pma-epsmc tune``: the same optimiser, cost and budget for every controller.

Fairness is the point: every law is tuned on the nominal simulated rig, with
the identified model (never the plant's true values), by the same seeded
optimiser over the same relative search width around its documented
defaults, with the same number of closed-loop evaluations.  Each law
declares which of its gains are searched (``search``, plus what a selected
variant brings: ``Controller.searched``); the others keep their values.  The
noise seed of tuning differs from the benchmark's, so the benchmark is not
tuned to itself.

Optimiser: a Latin-hypercube design over log-gains, then bounded Nelder-Mead
from the best point until the budget is spent.  Cost of one evaluation (two
runs): steady-window ``InteERROR + w_max MaxERROR + w_chatter (chattering
index - 1)`` of a tracking run on which a patient starts resisting with a
constant force halfway through the steady window (robustness to a disturbance,
on the nominal plant), plus ``w_overshoot`` times the overshoot beyond
``overshoot_limit`` after a hold-and-release run: a person is attached, so
resuming safely is a constraint of the job, as stiff for every law.  Each of
the two runs on which the controller node's oscillation supervisor (its
shipped ``safety.*``) would trip adds ``w_trip``: gains that the node would
vent are no candidates, for any law (the nominal tuning, which reproduces the
paper's gains, leaves it at 0: ``pma-epsmc tune`` without ``--family``).  With
``w_fast`` > 0 (robust tuning; the nominal tuning sets 0 and runs no fast run) a
third, fast run from rest, a 1 Hz sine of the paper's amplitude for 3 s, adds
``w_fast`` times its steady MaxERROR, or 1 m (as a diverged evaluation) if that
exceeds ``fast_lost_above``; its trip counts as the other two's.  The 0.3 Hz
reference alone let laws be tuned into losing the faster one on weak muscles
(BENCHMARKS.md section 14); ``w_fast`` 0.05, a fifth of ``w_max``, makes the
fast run a guard, not a goal beside the paper's reference, and
``fast_lost_above`` is the bench's divergence bound, 5 mm (4 mm, a margin for
the bench's rigs beyond the tuning's, cost the shipped EPSMC its precision on
the paper's reference: section 14).  The steady window of 3 s
(from 1 s) gives the 20 s run's MaxERROR within 0.1 mm on the tuning rigs.  The
tuning hold is shorter and earlier than the benchmark's, and the benchmark's
loads are masses, not this force.

Robust tuning (``pma-epsmc tune --family``): the same two runs on each of N
rigs drawn from a family (:mod:`pma_epsmc.experiments.family`, with the seed
``noise_seed``), the same N rigs for every law; the cost of a gain vector is
``mean + tail_weight CVaR`` of its N rig costs, CVaR being the mean of the
worst ``1 - tail_level`` of them (at least the worst one).  The family's
corners (``--corners``), if given, are a constraint, not part of that tail:
each adds ``max(0, corner cost - corner_cap)``, so a corner may cost more than
a typical rig (it is an extreme one) but a law that loses it or trips on it
(1 m each) pays in full, while the drawn rigs alone set the typical cost.
``corner_cap`` is 20 mm-equivalent: above what a controlled corner costs the
laws (up to 17 mm-equivalent with the shipped gains and a first fair retune's,
nearly all of it the release overshoot on the soft, underdamped corner: BENCHMARKS.md
section 14), fifty times below one
trip or loss; a cap of a few mm would bind on that overshoot of the weaker
laws and make their corners, not their typical rigs, their cost.
Multi-start: the design also evaluates given extra start points (``pma-epsmc
tune --also-start FILE``: e.g. the gains shipped now, the previous tune's
result), each law's own, clipped to its search box, so a retune never ends
worse than those gains under its own cost.  The optimiser
there is ``scipy``: a scrambled Latin hypercube from ``scipy.stats.qmc``, then
``scipy.optimize.minimize``'s bounded Nelder-Mead from the best point, the
same split of the budget as the hand-written ``nelder-mead`` (kept for the
nominal tuning, which reproduces the paper-reproduction gains).  The rigs of
one evaluation, and the whole design, run in parallel.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import sys
import time
from typing import Any, Callable, Optional, Sequence

import numpy as np

from pma_epsmc.control.laws import LoopConfig, REGISTRY
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import Sinusoid
from pma_epsmc.experiments.parallel import Mapper
from pma_epsmc.experiments.scenarios import (
    oscillation_trip,
    Push,
    Recovery,
    recovery_metrics,
    steady_start,
    track,
    tracking_metrics,
)
from pma_epsmc.params.spec import param, validate
from pma_epsmc.sim.rig import RigParams

#: The optimisers ``pma-epsmc tune`` offers (see the module's docstring).
OPTIMISERS = ("nelder-mead", "scipy")


@dataclass(frozen=True)
class TuneSettings:
    """What every law's tuning shares."""

    budget: int = param(200, 4, 100000, "closed-loop evaluations per controller")
    span: float = param(30.0, 1.5, 1e4, "search range: default gain times/divided by this")
    seed: int = param(7, 0, 2**31 - 1, "seed of the optimiser")
    noise_seed: int = param(
        1000, 0, 2**31 - 1, "sensor-noise seed of the tuning runs (a family's: of its draws)"
    )
    duration: float = param(10.0, 1.0, 600.0, "length of one evaluation run", "s")
    w_max: float = param(0.25, 0.0, 100.0, "weight of MaxERROR in the cost")
    w_chatter: float = param(
        1e-5, 0.0, 1.0, "cost per unit of chattering index above 1", "m"
    )
    w_overshoot: float = param(
        1.0, 0.0, 100.0, "weight of the overshoot beyond the limit after release"
    )
    overshoot_limit: float = param(
        1e-3, 0.0, 0.1, "overshoot after release that the cost tolerates", "m"
    )
    w_trip: float = param(
        1.0, 0.0, 100.0,
        "cost per tuning run on which the node's oscillation supervisor trips (a diverged "
        "evaluation costs 1 m)", "m",
    )
    w_fast: float = param(
        0.05, 0.0, 100.0,
        "weight of the fast run's MaxERROR in the cost (0: no fast run, the nominal tuning)",
    )
    fast_frequency: float = param(
        1.0, 0.1, 10.0, "frequency of the fast run's sine (the paper's amplitude)", "Hz"
    )
    fast_duration: float = param(
        3.0, 1.0, 600.0, "length of the fast run (steady window from one period)", "s"
    )
    fast_lost_above: float = param(
        5e-3, 1e-4, 0.05,
        "the fast run's steady MaxERROR above which it costs as a lost run (1 m)", "m",
    )
    push_force: float = param(
        -10.0, -1e3, 1e3, "external force in the tracking run (negative resists)", "N"
    )
    push_at: float = param(6.0, 0.0, 600.0, "when the tracking run's force starts", "s")
    hold_at: float = param(3.0, 0.0, 600.0, "when the tuning run's joint is held", "s")
    hold_for: float = param(1.5, 0.0, 60.0, "how long the tuning run's joint is held", "s")
    optimiser: str = param("nelder-mead", choices=OPTIMISERS, description="search method")
    tail_weight: float = param(
        1.0, 0.0, 100.0, "over a family of rigs: weight of the tail (CVaR) beside the mean"
    )
    tail_level: float = param(
        0.75, 0.0, 0.99, "over a family: the tail is the worst 1 - tail_level of the rigs"
    )
    corner_cap: float = param(
        0.02, 0.0, 1.0,
        "over a family: a corner rig adds its cost beyond this (a lost or tripped run costs "
        "1 m)", "m",
    )

    def __post_init__(self) -> None:
        validate(self)


def fast_cost(metrics: dict[str, float], settings: TuneSettings) -> float:
    """
    Return the fast run's term [m]: ``w_fast`` MaxERROR, 1 m if it lost the reference.

    Lost: steady MaxERROR above ``fast_lost_above`` or not finite, as a
    diverged evaluation costs.
    """
    error = metrics["max_error_m"]
    return settings.w_fast * error if error <= settings.fast_lost_above else 1.0


def cost(
    metrics: dict[str, float], recovery: dict[str, float], settings: TuneSettings,
    tripped: int = 0, fast: Optional[dict[str, float]] = None,
) -> float:
    """
    Return the tuning cost [m] of a tracking run's and a recovery run's metrics.

    ``tripped``: how many of the runs tripped the oscillation supervisor;
    ``fast``: the fast run's metrics (:func:`fast_cost`), if there is one.
    """
    value = (
        metrics["mean_abs_error_m"]
        + settings.w_max * metrics["max_error_m"]
        + settings.w_chatter * (metrics["chattering_index"] - 1.0)
        + settings.w_overshoot * max(0.0, recovery["overshoot_m"] - settings.overshoot_limit)
    )
    extra = 0.0 if fast is None else fast_cost(fast, settings)
    return (value if math.isfinite(value) else 1.0) + extra + settings.w_trip * tripped


def family_cost(
    costs: Sequence[float], settings: TuneSettings, corners: Sequence[float] = (),
) -> float:
    """
    Cost over a family's rigs: ``mean + tail_weight CVaR`` of the drawn rigs' costs.

    CVaR at ``tail_level`` is the mean of the worst ``ceil((1 - tail_level) n)``
    of the ``n`` costs (at least the worst one).  Each of the ``corners``'
    costs adds its excess over ``corner_cap`` (a constraint, not the tail).
    """
    if not costs:
        raise ValueError("a family cost needs at least one rig")
    worst = sorted(costs, reverse=True)
    k = max(1, math.ceil((1.0 - settings.tail_level) * len(worst) - 1e-9))
    excess = sum(max(0.0, c - settings.corner_cap) for c in corners)
    return float(np.mean(worst)) + settings.tail_weight * float(np.mean(worst[:k])) + excess


def rig_cost(task: tuple[str, Any, PmaModel, RigParams, TuneSettings]) -> float:
    """Return one rig's cost of a law's gains: ``task = (name, gains, model, rig, settings)``."""
    name, gains, model, rig, settings = task
    hold = Recovery(t_hold=settings.hold_at, hold_duration=settings.hold_for)
    push = Push(force=settings.push_force, t_on=settings.push_at)
    loop = LoopConfig(nominal_dt=rig.dt)
    trace = track(name, gains, model, rig, settings.duration, event=push.event(), loop=loop)
    held = track(name, gains, model, rig, hold.t_release + hold.window, event=hold.event(),
                 loop=loop)
    runs = [trace, held]
    fast = None
    if settings.w_fast > 0.0:
        sine = Sinusoid(frequency=settings.fast_frequency)
        runs.append(track(name, gains, model, rig, settings.fast_duration, reference=sine,
                          loop=loop))
        fast = tracking_metrics(runs[-1], steady_start(sine))
    tripped = sum(bool(oscillation_trip(run, loop)) for run in runs)
    return cost(tracking_metrics(trace, steady_start()), recovery_metrics(held, hold), settings,
                tripped, fast)


def nelder_mead_bounded(
    f: Callable[[np.ndarray], float],
    lo: np.ndarray,
    hi: np.ndarray,
    budget: int,
    rng: np.random.Generator,
    x0: Optional[np.ndarray] = None,
    also: Sequence[np.ndarray] = (),
) -> tuple[np.ndarray, float, list[float]]:
    """
    Minimise ``f`` in the box ``[lo, hi]`` with at most ``budget`` evaluations.

    A quarter of the budget goes to a Latin-hypercube design (after ``x0``
    and the ``also`` points, evaluated first in that order);
    Nelder-Mead then starts from the best point, every trial clipped to the
    box.  Returns the best point, its value and every value in order.
    """
    dim = lo.size
    history: list[float] = []
    best = [np.empty(0), math.inf]

    def ev(x: np.ndarray) -> float:
        x = np.clip(x, lo, hi)
        value = f(x) if len(history) < budget else math.inf
        if len(history) < budget:
            history.append(value)
            if value < best[1]:
                best[0], best[1] = x.copy(), value
        return value

    n_design = max(min(budget, dim + 1), budget // 4)
    points = [np.clip(x, lo, hi) for x in ([] if x0 is None else [x0]) + list(also)]
    strata = (rng.permuted(np.tile(np.arange(n_design), (dim, 1)), axis=1).T
              + rng.random((n_design, dim))) / n_design
    points.extend(lo + strata[i] * (hi - lo) for i in range(n_design - len(points)))
    for x in points:
        ev(x)
    scale = 0.15 * (hi - lo)
    simplex = [best[0].copy()] + [best[0] + scale * e for e in np.eye(dim)]
    values = [best[1]] + [ev(x) for x in simplex[1:]]
    while len(history) < budget:
        order = np.argsort(values)
        simplex = [simplex[i] for i in order]
        values = [values[i] for i in order]
        centroid = np.mean(simplex[:-1], axis=0)
        worst = simplex[-1]
        xr = np.clip(centroid + (centroid - worst), lo, hi)
        fr = ev(xr)
        if fr < values[0]:
            xe = np.clip(centroid + 2.0 * (centroid - worst), lo, hi)
            fe = ev(xe)
            simplex[-1], values[-1] = (xe, fe) if fe < fr else (xr, fr)
        elif fr < values[-2]:
            simplex[-1], values[-1] = xr, fr
        else:
            xc = np.clip(centroid + 0.5 * (worst - centroid), lo, hi)
            fc = ev(xc)
            if fc < values[-1]:
                simplex[-1], values[-1] = xc, fc
            else:  # shrink towards the best vertex
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex[1:]]
                values = [values[0]] + [ev(x) for x in simplex[1:]]
    return best[0], best[1], history


def qmc_nelder_mead(
    fs: Callable[[list[np.ndarray]], list[float]],
    lo: np.ndarray,
    hi: np.ndarray,
    budget: int,
    seed: int,
    x0: Optional[np.ndarray] = None,
    also: Sequence[np.ndarray] = (),
) -> tuple[np.ndarray, float, list[float]]:
    """
    Minimise in the box ``[lo, hi]`` with exactly ``budget`` evaluations, by scipy.

    ``fs`` evaluates a batch of points (the design is one batch).  A quarter
    of the budget goes to a scrambled Latin hypercube (``scipy.stats.qmc``,
    after ``x0`` and the ``also`` points, evaluated first in that order);
    ``scipy.optimize.minimize`` (Nelder-Mead with bounds) then starts from
    the best point, its first simplex 15 % of the box wide, and is stopped
    when the budget is spent (or restarted from the best point if it
    converges earlier).  Returns the best point, its value and every value.
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    dim = lo.size
    history: list[float] = []
    best = [np.empty(0), math.inf]

    class Spent(Exception):
        """The budget is used up."""

    def record(points: list[np.ndarray]) -> list[float]:
        points = [np.clip(x, lo, hi) for x in points][:budget - len(history)]
        values = fs(points) if points else []
        for x, value in zip(points, values):
            history.append(value)
            if value < best[1]:
                best[0], best[1] = x.copy(), value
        return values

    def one(x: np.ndarray) -> float:
        if len(history) >= budget:
            raise Spent
        return record([x])[0]

    n_design = max(min(budget, dim + 1), budget // 4)
    points = ([] if x0 is None else [x0]) + list(also)
    design = qmc.LatinHypercube(d=dim, seed=np.random.default_rng(seed))
    points.extend(qmc.scale(design.random(n_design - len(points)), lo, hi))
    record(points)
    bounds = list(zip(lo, hi))
    while len(history) < budget:
        simplex = np.array([best[0]] + [np.clip(best[0] + 0.15 * (hi - lo) * e, lo, hi)
                                        for e in np.eye(dim)])
        try:
            minimize(one, best[0], method="Nelder-Mead", bounds=bounds,
                     options={"initial_simplex": simplex, "maxfev": budget, "xatol": 1e-6,
                              "fatol": 1e-12})
        except Spent:
            break
    return best[0], best[1], history


def tune_one(
    name: str,
    start: Any,
    model: PmaModel,
    rig_params: RigParams,
    settings: TuneSettings,
    rigs: Optional[Sequence[RigParams]] = None,
    mapper: Mapper = map,
    progress: bool = False,
    corners: Sequence[RigParams] = (),
    also: Sequence[Any] = (),
) -> tuple[Any, float, list[float]]:
    """
    Tune law ``name`` from gains ``start``; return the best gains, cost and history.

    Without ``rigs``: on ``rig_params`` with the noise seed of ``settings``
    (the nominal tuning).  With ``rigs`` (a family's draws): the family cost
    over them, ``corners`` (its corner rigs) held under ``corner_cap``.
    ``also``: more gains of this law evaluated first after ``start`` (their
    searched gains, clipped to the box).  ``mapper`` runs the rigs' closed
    loops (e.g. a process pool's); ``progress`` prints the evaluations done on
    stderr.
    """
    fields = REGISTRY[name].searched(start)
    first = [float(getattr(start, k)) for k in fields]
    if not all(v > 0.0 for v in first):
        raise ValueError(f"{name}: the searched gains {fields} must start positive, got {first}")
    centre = np.log(first)
    half = math.log(settings.span)
    lo, hi = centre - half, centre + half
    family = rigs is not None
    if corners and not family:
        raise ValueError("corner rigs belong to a family: give the drawn rigs too")
    drawn = list(rigs) if family else [dataclasses.replace(rig_params, seed=settings.noise_seed)]
    runs = drawn + list(corners)
    extra = [np.log([float(getattr(g, k)) for k in fields]) for g in also]
    t0 = time.perf_counter()
    done = [0, math.inf]

    def gains_at(z: np.ndarray) -> Any:
        values = {k: float(f"{math.exp(v):.6g}") for k, v in zip(fields, z)}
        return dataclasses.replace(start, **values)

    def valid(z: np.ndarray) -> Optional[Any]:
        try:
            gains = gains_at(z)
            validate(gains)
        except ValueError:
            return None
        return gains

    def objectives(points: list[np.ndarray]) -> list[float]:
        candidates = [valid(z) for z in points]
        tasks = [(name, g, model, rig, settings) for g in candidates if g is not None
                 for rig in runs]
        costs = iter(mapper(rig_cost, tasks))
        values = []
        for g in candidates:
            each = [1.0] * len(runs) if g is None else [next(costs) for _ in runs]
            values.append(family_cost(each[:len(drawn)], settings, each[len(drawn):])
                          if family else each[0])
            done[0], done[1] = done[0] + 1, min(done[1], values[-1])
            if progress and (done[0] % max(1, settings.budget // 10) == 0
                             or done[0] == settings.budget):
                print(f"  {name}: {done[0]}/{settings.budget} evaluations, best "
                      f"{done[1] * 1e3:.4f} mm-equivalent, {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr, flush=True)
        return values

    if settings.optimiser == "scipy":
        z, value, history = qmc_nelder_mead(objectives, lo, hi, settings.budget,
                                            settings.seed, centre, extra)
    else:
        rng = np.random.default_rng(settings.seed)
        z, value, history = nelder_mead_bounded(lambda x: objectives([x])[0], lo, hi,
                                                settings.budget, rng, centre, extra)
    return gains_at(z), value, history
