"""
A sensor stall, the watchdog's vent and the law's restart, offline, for all five laws.

Each run is the controller node's supervisor and motion limiter around a law
with its shipped gains on ``pma-bench-v1`` (nominal), tracking the paper's
reference, through a :class:`~pma_epsmc.experiments.scenarios.Stall`: no
sample for ``duration`` while the plant stands still (the sim's own stall),
then the restart on a stale set-point and the live one after it.  The stall
starts at 12 phases of the reference's period and lasts 0.1, 0.34 or 1 s; per
law, the worst over those runs of: the highest position reached after the
restart above the reference's top, the highest command, the largest error, the
mean error over the 2 s after the restart, and the time until the error stays
under 1 mm.

Run from the repository root::

    python benchmarks/bench_restart.py [--laws epsmc smc] [--phases 12]
"""

from __future__ import annotations

import argparse
import platform

import numpy as np

from pma_epsmc.control.laws import REGISTRY
from pma_epsmc.experiments.scenarios import PAPER_REFERENCE, Stall, stall_run
from pma_epsmc.params.shipped import load_gains, load_model, require_share_file
from pma_epsmc.sim.rig import RigParams

DURATIONS = (0.1, 0.34, 1.0)
SETTLED = 1e-3  # m: the error counts as recovered once it stays below this


def _figures(name: str, gains: object, phases: int) -> dict[str, float]:
    model = load_model()
    rig = RigParams.load(require_share_file("config/rig_nominal.yaml"))
    period = 1.0 / PAPER_REFERENCE.frequency
    top = PAPER_REFERENCE.offset + PAPER_REFERENCE.amplitude
    worst = {"above_top_mm": 0.0, "u_max_kpa": 0.0, "max_error_mm": 0.0,
             "mean_error_2s_mm": 0.0, "recovery_s": 0.0}
    for duration in DURATIONS:
        for k in range(phases):
            stall = Stall(t_start=4.0 + period * k / phases, duration=duration)
            after = stall_run(name, gains, model, rig, stall).window(stall.t_end)
            err = np.abs(after.xd - after.x)
            late = np.nonzero(err >= SETTLED)[0]
            settled = float(after.t[late[-1]] - stall.t_end) + after.dt if late.size else 0.0
            figures = {
                "above_top_mm": max(0.0, float(after.x.max()) - top) * 1e3,
                "u_max_kpa": float(after.u.max()) * 1e-3,
                "max_error_mm": float(err.max()) * 1e3,
                "mean_error_2s_mm": float(err.mean()) * 1e3,
                "recovery_s": settled,
            }
            worst = {key: max(worst[key], figures[key]) for key in worst}
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--laws", nargs="+", default=list(REGISTRY), choices=list(REGISTRY))
    parser.add_argument("--phases", type=int, default=12, help="stall starts per reference period")
    args = parser.parse_args()
    gains = load_gains()
    print(f"machine: {platform.machine()}, python {platform.python_version()}")
    print(f"stall: {', '.join(f'{d:g}' for d in DURATIONS)} s, {args.phases} phases each;"
          " worst over those runs, from the restart on (2 s)")
    print(f"{'law':8s}{'x above top':>13s}{'max command':>13s}{'max error':>11s}"
          f"{'mean error':>12s}{'error < 1 mm after':>20s}")
    for name in args.laws:
        w = _figures(name, gains[name], args.phases)
        print(f"{name:8s}{w['above_top_mm']:10.2f} mm{w['u_max_kpa']:9.1f} kPa"
              f"{w['max_error_mm']:8.2f} mm{w['mean_error_2s_mm']:9.3f} mm"
              f"{w['recovery_s']:17.3f} s")


if __name__ == "__main__":
    main()
