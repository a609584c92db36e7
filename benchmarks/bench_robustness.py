"""
Issue 9, part 3, in one command: robust tuning, the robustness bench, the acceptance.

``python benchmarks/bench_robustness.py --tune`` runs

1. ``pma-epsmc tune --family --samples 8 --budget 200 --start config/gains_robust_start.yaml
   --corners --also-start config/gains_tuned.yaml`` (every law over the same 8 rigs drawn
   from config/rig_family.yaml, its 3 corners held under ``corner_cap``, with the same
   optimiser, budget, seed and cost, a trip of the oscillation supervisor included, from the
   nominal gains with each law's robust variant switched on and from the gains shipped now;
   the cost has a fast run, a 1 Hz sine; overwrites config/gains_tuned.yaml: this wrote the
   shipped gains, BENCHMARKS.md section 14), timed;
2. ``pma-epsmc bench --family --samples 50 --seed 0 --json PATH`` (50 other rigs, five
   references, box plots), timed;

3. ``pma-epsmc bench --plant config/rig_v2.yaml --gains config/gains_v2.yaml --model
   config/model_v2.yaml`` (v2 nominal, with the model identified on v2 and every law tuned
   on v2 the same way) and the 10 N push on v1 (shipped EPSMC and the paper's law with the
   nominal gains, as bench_model_error.py runs it);

then prints the issue's acceptance, figure by figure.  Without
``--tune`` it benches the gains shipped now.  Wall times depend on what else runs on
the machine (the load average is printed); CPU times include the worker processes.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import resource
import sys
import time
from typing import Optional, Sequence

from bench_model_error import push_acceptance

from pma_epsmc import cli
from pma_epsmc.control.laws import REGISTRY
from pma_epsmc.params.shipped import load_gains, load_model, NOMINAL_GAINS_FILE
from pma_epsmc.sim.rig import RigParams


def timed(argv: list[str]) -> tuple[float, float]:
    """Run ``pma-epsmc ARGV``; return its wall and CPU time (this process and its workers)."""
    def cpu() -> float:
        return sum(r.ru_utime + r.ru_stime for r in (
            resource.getrusage(resource.RUSAGE_SELF),
            resource.getrusage(resource.RUSAGE_CHILDREN)))

    print("$ pma-epsmc " + " ".join(argv), flush=True)
    t0, c0 = time.perf_counter(), cpu()
    if cli.main(argv):
        raise SystemExit(f"pma-epsmc {argv[0]} failed")
    return time.perf_counter() - t0, cpu() - c0


def acceptance(data: dict, names: Sequence[str]) -> list[tuple[str, str, bool]]:
    """Return the issue's robustness goals as (goal, measured, met) from the bench JSON."""
    paper = data["robustness"]["paper"]
    mx = {n: paper[n]["max_error_m"] for n in names}
    best_median = min(names, key=lambda n: mx[n]["median"])
    best_p90 = min(names, key=lambda n: mx[n]["p90"])
    diverged = {n: sum(data["robustness"][ref][n]["diverged"] for ref in data["robustness"])
                for n in names}
    chatter = {n: paper[n]["chattering_index"]["median"] for n in names}
    e = mx["epsmc"]
    return [
        ("EPSMC p90 MaxERROR <= 0.3 mm (paper)", f"{e['p90'] * 1e3:.3f} mm", e["p90"] <= 3e-4),
        ("EPSMC worst MaxERROR <= 0.6 mm (paper)", f"{e['worst'] * 1e3:.3f} mm",
         e["worst"] <= 6e-4),
        ("EPSMC best median MaxERROR (paper)", f"best: {best_median}", best_median == "epsmc"),
        ("EPSMC best p90 MaxERROR (paper)", f"best: {best_p90}", best_p90 == "epsmc"),
        ("no law diverges (any reference)",
         ", ".join(f"{n} {k}" for n, k in diverged.items()), not any(diverged.values())),
        ("EPSMC median chatter <= PID's (paper)",
         f"{chatter['epsmc']:.2f} vs {chatter['pid']:.2f}", chatter["epsmc"] <= chatter["pid"]),
    ]


def v2_nominal(path: str) -> list[tuple[str, str, bool]]:
    """Return the v2 goals from ``bench --plant config/rig_v2.yaml``'s JSON; print the order."""
    table = json.loads(Path(path).read_text())["table2"]
    e = table["epsmc"]
    order = sorted(table, key=lambda n: table[n]["max_error_m"])
    paper = sorted((n for n in table if REGISTRY[n].paper),
                   key=lambda n: REGISTRY[n].paper.max_error)
    print(f"v2 nominal, gains and model of v2, MaxERROR order: {' < '.join(order)}; "
          f"paper's Table 2: {' < '.join(paper)}")
    return [
        ("v2 EPSMC MaxERROR <= 0.5 mm", f"{e['max_error_m'] * 1e3:.3f} mm",
         e["max_error_m"] <= 5e-4),
        ("v2 EPSMC InteERROR <= 0.15 mm", f"{e['mean_abs_error_m'] * 1e3:.3f} mm",
         e["mean_abs_error_m"] <= 1.5e-4),
    ]


def push() -> None:
    """Print the 10 N push on v1: the shipped EPSMC and the paper's law (nominal gains)."""
    paper = load_gains(None, NOMINAL_GAINS_FILE)["epsmc"]
    laws = {"epsmc": ("epsmc", load_gains()["epsmc"]), "paper law": ("epsmc", paper)}
    print(push_acceptance(laws, load_model(), RigParams()))


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Tune (optionally), bench over the family, print the acceptance."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--tune", action="store_true", help="robust tune first (writes gains)")
    parser.add_argument("--samples", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0, help="draw seed of the bench")
    parser.add_argument("--json", default="bench_family.json", metavar="PATH")
    parser.add_argument("--figures", default="bench_out", metavar="DIR")
    parser.add_argument("--no-figures", action="store_true", help="no box plots (matplotlib)")
    args = parser.parse_args(argv)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    times = []
    if args.tune:
        wall, cpu = timed(["tune", "--family", "--samples", "8", "--budget", "200",
                           "--start", "config/gains_robust_start.yaml", "--corners",
                           "--also-start", "config/gains_tuned.yaml"])
        times.append(("robust tune, budget 200, 5 laws, 8 rigs + 3 corners", wall, cpu,
                      15 * 60))
    figures = ["--no-figures"] if args.no_figures else ["--figures", args.figures]
    wall, cpu = timed(["bench", "--family", "--samples", str(args.samples), "--seed",
                       str(args.seed), "--json", args.json, *figures, "--quiet"])
    times.append((f"bench --family --samples {args.samples}", wall, cpu, 3 * 60))
    data = json.loads(Path(args.json).read_text())
    names = list(data["robustness"]["paper"])
    print(f"\nAcceptance (issue 9, part 3), {data['family']['samples']} rigs of "
          f"{data['family']['name']}, draw seed {data['family']['seed']}:")
    v2_json = str(Path(args.json).with_suffix(".v2.json"))
    timed(["bench", "--plant", "config/rig_v2.yaml", "--gains", "config/gains_v2.yaml",
           "--model", "config/model_v2.yaml", "--json", v2_json, "--no-figures", "--quiet"])
    push()
    for goal, measured, met in acceptance(data, names) + v2_nominal(v2_json):
        print(f"  {goal:42s} {measured:34s} {'met' if met else 'MISSED'}")
    for what, wall, cpu, bound in times:
        print(f"  {what:42s} {wall:6.0f} s wall ({cpu:.0f} s CPU; bound {bound} s) "
              f"{'met' if wall <= bound else 'MISSED'}")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
