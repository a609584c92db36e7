"""``pma-epsmc tune``: tune every law with the same optimiser, cost and budget (options, files)."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

from pma_epsmc.control.laws import REGISTRY
from pma_epsmc.experiments.family import load_family
from pma_epsmc.experiments.parallel import default_jobs, worker_pool
from pma_epsmc.experiments.tune import OPTIMISERS, tune_one, TuneSettings
from pma_epsmc.params import shipped
from pma_epsmc.sim.rig import RigParams


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pma-epsmc tune``."""
    parser.add_argument("--budget", type=int, default=TuneSettings.budget,
                        help="closed-loop evaluations per controller (default %(default)s)")
    parser.add_argument("--seed", type=int, default=TuneSettings.seed)
    parser.add_argument("--only", nargs="+", choices=sorted(REGISTRY), default=None,
                        help="tune only these controllers (the others keep their gains)")
    parser.add_argument("--model", default=None, help="model file (default: shipped)")
    parser.add_argument("--plant", default=None, metavar="FILE",
                        help="rig YAML, plant.kind picks the plant (default: nominal rig)")
    parser.add_argument("--start", default=None,
                        help="gains file to start from (default: the documented defaults)")
    parser.add_argument("--family", nargs="?", const="", default=None, metavar="FILE",
                        help=f"tune over rigs drawn from this family file (robust tuning; "
                             f"no FILE: {shipped.FAMILY_FILE}); with --plant, its family")
    parser.add_argument("--samples", type=int, default=8,
                        help="with --family: rigs drawn, the same for every law (default 8)")
    parser.add_argument("--corners", action="store_true",
                        help="with --family: also hold the family's corners under "
                             "corner_cap (a constraint beside the drawn rigs' cost)")
    parser.add_argument("--also-start", nargs="+", default=[], metavar="FILE",
                        help="gains files whose gains of each law the design also evaluates, "
                             "first after --start's (multi-start: e.g. the shipped gains)")
    parser.add_argument("--optimiser", choices=OPTIMISERS, default=None,
                        help="default: scipy with --family, else nelder-mead")
    parser.add_argument("--jobs", type=int, default=default_jobs(),
                        help="worker processes for the closed-loop runs (default: all cores)")
    parser.add_argument("--out", default=None,
                        help=f"gains file to write (default: {shipped.NOMINAL_GAINS_FILE}; "
                             f"with --family {shipped.GAINS_FILE}, the shipped one)")


def _cost_lines(text: str, names: set[str]) -> dict[str, str]:
    """Return the ``NAME: cost ...`` header lines of ``names`` in a gains file's ``text``."""
    found = (line[2:] for line in text.splitlines() if line.startswith("# "))
    return {line.split(":", 1)[0]: line for line in found
            if line.split(":", 1)[0] in names and ": cost " in line}


def run(args: argparse.Namespace) -> int:
    """Tune the requested controllers and write the gains file."""
    # The nominal tuning reproduces the paper-reproduction gains: no trip penalty, no fast run.
    nominal = args.family is None
    optimiser = args.optimiser or ("nelder-mead" if nominal else "scipy")
    settings = TuneSettings(budget=args.budget, seed=args.seed, optimiser=optimiser,
                            w_trip=0.0 if nominal else TuneSettings.w_trip,
                            w_fast=0.0 if nominal else TuneSettings.w_fast)
    out = args.out or (shipped.NOMINAL_GAINS_FILE if nominal else shipped.GAINS_FILE)
    model = shipped.load_model(args.model)
    rig_params = RigParams.load(args.plant) if args.plant else RigParams()
    family = (None if nominal else
              load_family(shipped.resolve(args.family, shipped.FAMILY_FILE),
                          rig_params if args.plant else None))
    rigs = family.draw(args.samples, settings.noise_seed) if family else None
    corners = family.corner_rigs(settings.noise_seed) if family and args.corners else []
    on = ("" if rigs is None else
          f" on {len(rigs) + len(corners)} rigs ({args.samples} drawn"
          + (f" + {len(corners)} corners under the cap)" if corners else ")"))
    start = (shipped.load_gains(args.start) if args.start
             else {n: cls.Gains() for n, cls in REGISTRY.items()})
    also = [shipped.load_gains(path) for path in args.also_start]
    names = args.only or list(REGISTRY)
    result = dict(start)
    kept: dict[str, str] = {}  # the cost lines of the laws not tuned now, from their file
    try:
        result.update({k: v for k, v in shipped.load_gains(out).items() if k not in names})
        kept = _cost_lines(Path(out).read_text(encoding="utf-8"), set(result) - set(names))
    except FileNotFoundError:
        pass
    lines: dict[str, str] = {}
    runs = (f"runs of {settings.duration:g} s" if rigs is None else
            f"evaluations, each {3 if settings.w_fast else 2} runs on "
            f"{len(rigs) + len(corners)} rigs")
    with worker_pool(args.jobs if rigs else 1) as mapper:
        for name in names:
            t0 = time.perf_counter()
            print(f"tuning {name}: {settings.budget} {runs} ...",
                  file=sys.stderr, flush=True)
            gains, value, history = tune_one(name, start[name], model, rig_params, settings,
                                             rigs, mapper, progress=rigs is not None,
                                             corners=corners,
                                             also=[g[name] for g in also if name in g])
            result[name] = gains
            first = history[0]
            line = (f"{name}: cost {first * 1e3:.4f} -> {value * 1e3:.4f} mm-equivalent "
                    f"in {len(history)} {'runs' if rigs is None else 'evaluations'}{on}, "
                    f"{time.perf_counter() - t0:.1f} s")
            print(line, file=sys.stderr, flush=True)
            lines[name] = line
    header = (
        "Tuned by pma-epsmc tune: same optimiser, cost and budget for every controller\n"
        f"budget {settings.budget} runs of {settings.duration:g} s, span x/{settings.span:g}, "
        f"seed {settings.seed}, noise seed {settings.noise_seed}, rig {rig_params.name} "
        f"({args.plant or 'default'}), model {args.model or shipped.MODEL_FILE}, start "
        f"{args.start or 'the documented defaults'}\n"
        if family is None else
        "Tuned by pma-epsmc tune --family: same optimiser, cost, budget and rigs for every "
        "controller\n"
        f"budget {settings.budget} evaluations, each on the same {args.samples} rigs drawn "
        f"with seed {settings.noise_seed} from family {family.name} "
        f"({args.family or shipped.FAMILY_FILE}), with --corners also its corners (the "
        f"rigs of each law: on its line); "
        f"optimiser {settings.optimiser}, seed {settings.seed}, span x/{settings.span:g}, "
        f"start {args.start or 'the documented defaults'}"
        + "".join(f", also {path}" for path in args.also_start) + "\n"
        f"cost over the rigs = mean + {settings.tail_weight:g} x CVaR at "
        f"{settings.tail_level:g} of the drawn rigs' costs + each corner's cost beyond "
        f"{settings.corner_cap * 1e3:g} mm-equivalent; the cost of one rig:\n"
    ) + (
        f"cost = InteERROR + {settings.w_max:g} MaxERROR + {settings.w_chatter:g} m x "
        f"(chattering index - 1), steady window, {settings.push_force:g} N push from "
        f"{settings.push_at:g} s; + {settings.w_overshoot:g} x overshoot beyond "
        f"{settings.overshoot_limit * 1e3:g} mm after a {settings.hold_for:g} s hold at "
        f"{settings.hold_at:g} s"
        + (f"; + {settings.w_fast:g} MaxERROR of a {settings.fast_duration:g} s "
           f"{settings.fast_frequency:g} Hz sine from rest (steady window), 1 m if above "
           f"{settings.fast_lost_above * 1e3:g} mm" if settings.w_fast else "")
        + (f"; + {settings.w_trip:g} m for each run on which the oscillation "
           f"supervisor (default safety.*) trips" if settings.w_trip else "")
        + "\n"
    ) + "\n".join(line for n in result for line in (lines.get(n) or kept.get(n),) if line)
    shipped.save_gains(out, result, header)
    print(f"wrote {out}")
    return 0
