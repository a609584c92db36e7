"""
CPU per sample of the controller's and the sim's own code, in one process, without DDS timing.

Builds the leg's hip (config/leg.yaml) as one ``sim`` and one ``controller``
node in this process, unspun, with discovery off, and drives one 1 kHz
period after another by hand: the sim's tick (its sampling thread not
started, its schedule set so that one period is due: plant step,
``joint_state`` and ``~/true_state`` published), the sample handed to the
controller's ``_on_sample`` (checks, reference, law, interaction limits,
supervisor, the command and ``~/state`` published, the trajectory intake
read), the command to the sim's ``_on_command``.  A reference point comes
every tenth period (100 Hz, as benchmarks/bench_leg.py streams it).  The
controller runs on sim time, each
sample 1 ms after the last, so the law sees the loop's period whatever the
loop's own speed.  Publishing goes through rclpy and the RMW with no
subscriber; the executor, the take and deserialisation of the inputs and the
middleware's threads are not in these figures (bench_leg.py measures the
processes whole).

Prints the median microseconds per period of each node's part, per run and
the median of the runs, and the load average::

    PYTHONPATH=. python benchmarks/bench_sample_cost.py [--periods 3000] [--runs 5]
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import statistics
import time
from typing import Optional, Sequence

import rclpy
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.joints import pinned
from pma_epsmc.nodes.sim_node import SimNode
from pma_epsmc.params.files import require_share_file

LEG_FILE = "config/leg.yaml"
#: The controller's sim time at the first sample [s], and the period [ns].
T0_NS, PERIOD_NS = 1000 * 10**9, 10**6
#: Periods run before measuring (the law closes the loop, the reference starts).
SETTLE = 500


class Loop:
    """The hip's sim and controller, unspun, stepped one period at a time."""

    def __init__(self, ctx: rclpy.Context) -> None:
        self.sim = SimNode(sampling=False, context=ctx, node_name="sim",
                           cli_args=pinned("/hip", "sim"))
        # the sim's samples (real time) reach the controller by hand only, restamped
        self.ctl = ControllerNode(
            context=ctx, node_name="controller",
            cli_args=pinned("/hip", "controller") + ["-r", "joint_state:=unused_joint_state"],
            parameter_overrides=[Parameter("use_sim_time", value=True)],
        )
        self.clock = self.ctl.get_clock()
        self.k = 0
        self.clock.set_ros_time_override(Time(nanoseconds=T0_NS))
        self.ctl.sup.enable(True)

    def reference(self) -> JointTrajectoryPoint:
        """Return the reference point now: 0.6 +- 0.3 rad at 0.5 Hz."""
        t, w = (T0_NS + self.k * PERIOD_NS) * 1e-9, math.pi
        return JointTrajectoryPoint(positions=[0.6 + 0.3 * math.sin(w * t)],
                                    velocities=[0.3 * w * math.cos(w * t)],
                                    accelerations=[-0.3 * w * w * math.sin(w * t)])

    def run(self, periods: int) -> tuple[list[float], list[float]]:
        """Run ``periods`` periods; return the controller's and the sim's us per period."""
        sim, ctl, clock = self.sim, self.ctl, self.clock
        sample = sim._sample
        ctl_us, sim_us = [], []
        for _ in range(periods):
            if self.k % 10 == 0:
                ctl._on_point(self.reference())
            self.k += 1
            sim.schedule.t0 = time.monotonic() - (sim.schedule.k + 1.5) * sim.dt  # one due
            t0 = time.perf_counter()
            sim._tick()
            t1 = time.perf_counter()
            ns = T0_NS + self.k * PERIOD_NS
            sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(ns, 10**9)
            clock.set_ros_time_override(Time(nanoseconds=ns + PERIOD_NS // 10))
            t2 = time.perf_counter()
            ctl._on_sample(sample)
            t3 = time.perf_counter()
            sim._on_command(ctl._answers[0])
            t4 = time.perf_counter()
            ctl_us.append((t3 - t2) * 1e6)
            sim_us.append((t1 - t0 + t4 - t3) * 1e6)
        return ctl_us, sim_us

    def close(self) -> None:
        """Destroy both nodes."""
        self.ctl.destroy_node()
        self.sim.destroy_node()


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print the per-period cost of each node (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--periods", type=int, default=3000, help="periods per run")
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "OFF"  # nothing of ours leaves the process
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "--params-file", str(require_share_file(
        LEG_FILE))], signal_handler_options=SignalHandlerOptions.NO)
    loop = Loop(ctx)
    try:
        loop.run(SETTLE)
        gc.freeze()  # as the nodes' main does once they are built
        runs = [loop.run(args.periods) for _ in range(args.runs)]
        mode = loop.ctl.sup.mode(loop.ctl._now())
        print(f"hip of {LEG_FILE}: controller {loop.ctl.ctrl.name}, mode {mode.value}, "
              f"rejected {loop.ctl.rejected or 'none'}; {args.runs} runs of {args.periods} "
              "periods")
        for i, name in enumerate(("controller _on_sample", "sim tick + command")):
            medians = [statistics.median(run[i]) for run in runs]
            print(f"  {name:22s} {statistics.median(medians):6.1f} us per period "
                  f"(median of runs: {', '.join(f'{m:.1f}' for m in medians)})")
        print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    finally:
        loop.close()
        rclpy.shutdown(context=ctx)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
