"""
The ROS loop on wall time: sim, controller and reference as separate processes over DDS.

Runs the three nodes at 1 kHz for ``--duration`` seconds (60 by default) the way
``pma-epsmc demo`` does (same processes, same recorder: :mod:`pma_epsmc.demo`),
and prints, beside the issue's acceptance bounds:

- EPSMC's steady MaxERROR / InteERROR (eq. 25, ``t >= 1/f``, the sim's true
  position) against the offline closed loop of the same length, same rig,
  model and gains (:func:`pma_epsmc.experiments.track`, run in this process);
- joint_state stamp -> pressure_command latency p50 / p99 (receipt by the
  recorder, and by the sim over its last diagnostics window);
- the fraction of periods late by more than one period (the sim's count);
- CPU per node (``/proc``, CPU seconds per wall second while tracking).

The figures depend on the machine and its load: run it on a quiet one.

Run from the repository root after ``pip install -e '.[ros]'``::

    python benchmarks/bench_ros_loop.py [--duration 60] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from pma_epsmc.config import RIG_FILE, load_gains, load_model
from pma_epsmc.demo import default_domain_id, loop_node_args, run_loop
from pma_epsmc.experiments import steady_start, track, tracking_metrics
from pma_epsmc.paramfile import share_file
from pma_epsmc.recording import loop_metrics
from pma_epsmc.reference import Sinusoid
from pma_epsmc.rig import RigParams

#: The acceptance bounds of the issue.
ERROR_RATIO = 1.5
LATENCY_P50_S = 0.5e-3
LATENCY_P99_S = 2e-3
LATE_FRACTION = 0.01


def offline(duration: float, controller: str) -> dict[str, float]:
    """Run the offline closed loop the nodes run: shipped rig, model and gains."""
    path = share_file(RIG_FILE)
    rig = RigParams.load(path) if path else RigParams()
    trace = track(controller, load_gains()[controller], load_model(), rig, duration)
    return tracking_metrics(trace, steady_start(Sinusoid()))


def report(ros: dict[str, Any], off: dict[str, float], cpu: dict[str, float]) -> list[str]:
    """Format the figures beside their bounds, one per line."""

    def row(name: str, value: float, bound: float, unit: str, scale: float) -> str:
        verdict = "ok" if value <= bound else "OVER"
        return (f"{name:38s} {value * scale:9.3f} {unit:3s} (bound {bound * scale:.3f}) "
                f"{verdict}")

    lines = [
        f"{'':38s} {'ROS':>9s}     offline  ratio (bound {ERROR_RATIO:g}x)",
    ]
    for key, label in (("max_error_m", "MaxERROR [mm]"), ("mean_abs_error_m", "InteERROR [mm]")):
        ratio = ros[key] / off[key]
        lines.append(f"{label:38s} {ros[key] * 1e3:9.4f} {off[key] * 1e3:9.4f}  {ratio:5.2f} "
                     f"{'ok' if ratio <= ERROR_RATIO else 'OVER'}")
    lines += [
        row("latency p50 (recorder receipt)", ros["latency_p50_s"], LATENCY_P50_S, "ms", 1e3),
        row("latency p99 (recorder receipt)", ros["latency_p99_s"], LATENCY_P99_S, "ms", 1e3),
        row("latency p50 (sim receipt, last window)", ros["sim_latency_p50_s"], LATENCY_P50_S,
            "ms", 1e3),
        row("latency p99 (sim receipt, last window)", ros["sim_latency_p99_s"], LATENCY_P99_S,
            "ms", 1e3),
        row("periods late by > 1 period (sim)", ros["sim_late_fraction"], LATE_FRACTION, "%",
            1e2),
        f"{'joint_state gaps > 2 periods (recorded)':38s} "
        f"{ros['sample_gaps_over_2dt_fraction'] * 1e2:9.3f} %",
        f"{'latency max (recorder receipt)':38s} {ros['latency_max_s'] * 1e3:9.3f} ms",
        "CPU per wall second: " + ", ".join(f"{k} {v:.2f}" for k, v in cpu.items()),
    ]
    return lines


def main() -> int:
    """Run the loop, the offline reference run, and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of tracking")
    parser.add_argument("--controller", default="epsmc", help="control law (default epsmc)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID")
    parser.add_argument("--logs", default="bench_out/ros_loop_logs", help="node logs go here")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the figures as JSON")
    args = parser.parse_args()
    domain = default_domain_id() if args.domain_id is None else args.domain_id
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"python {platform.python_version()}")
    t0 = time.perf_counter()
    off = offline(args.duration, args.controller)
    print(f"offline closed loop: {args.duration:g} s in {time.perf_counter() - t0:.2f} s")
    loop = run_loop(domain, args.duration, Path(args.logs), loop_node_args(args.controller),
                    progress=10.0)
    for note in loop.stop_notes:
        print(f"warning: {note}", file=sys.stderr)
    ros = loop_metrics(loop.records, steady_start(Sinusoid()), args.duration)
    print(f"ROS loop, {args.controller}, {args.duration:g} s of the paper's reference, "
          f"steady window t >= {steady_start(Sinusoid()):.2f} s "
          f"({ros['samples_in_window']} samples, {ros['commands']} commands)")
    print("\n".join(report(ros, off, loop.cpu)))
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"ros": ros, "offline": off, "cpu_per_wall_second": loop.cpu}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
