"""
A 2-joint leg over DDS at 1 kHz per joint: one sim process, one controller process.

Starts ``multi_sim`` and ``multi_controller`` (``pma-epsmc run``, the same
executables as ``ros2 run``) on config/leg.yaml: hip and knee, each a
namespaced node in its process's one executor.  A client in this process
streams each joint its reference (the paper's sinusoid through the joint's
pulley, in rad) at ``--rate`` Hz on ``/<joint>/reference``, as a stack's
trajectory controller would.  Once the loop has closed it waits the demo's
:data:`~pma_epsmc.nodes.demo.SETTLE` (a participant joining the domain can stall
the loop's publishes ~315-335 ms some seconds later; BENCHMARKS.md section 15),
then measures for ``--duration`` seconds and prints, per joint:

- the sim's late periods (a period whose step ran more than one period late),
  from the sim's ``/diagnostics`` (counts at the end minus at the start);
- commands the sim received per period (1.0: every sample answered);
- stamp-to-command latency p50 / p99 as the controller reports it on
  ``/diagnostics`` (from the sample's stamp, the instant the rig's state
  belongs to, to the command's publish; each report covers the controller's
  last 4000 samples): the median over the reports of the run, and the worst;
- the controller's compute time, sensor timeouts and rejected samples;

and per process the CPU time per wall second and the run-queue wait (time
runnable without a CPU).  Only ``/diagnostics`` is recorded (the
:class:`~pma_epsmc.nodes.recorder.Recorder`, polled), so measuring costs the
loop little.

The figures depend on the machine and its load: the load average is printed
before and after.  Run from the repository root::

    python benchmarks/bench_leg.py [--duration 20] [--joints hip knee] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import threading
import time
from typing import Any, Mapping, Sequence

import rclpy
from rclpy.signals import SignalHandlerOptions
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.control.reference import Sinusoid
from pma_epsmc.nodes.common import make_executor, SAMPLE_PUB, spin_until, steady_clock
from pma_epsmc.nodes.demo import (
    cpu_seconds,
    default_domain_id,
    LoopError,
    Nodes,
    runqueue_wait_seconds,
    SETTLE,
)
from pma_epsmc.nodes.recorder import Recorder
from pma_epsmc.nodes.reference_node import point
from pma_epsmc.params.files import load_param_file, require_share_file

LEG_FILE = "config/leg.yaml"
HOSTS = ("multi_sim", "multi_controller")
#: The acceptance bounds of the issue.
LATE_FRACTION = 0.01
LATENCY_P50_US = 500.0
LATENCY_P99_US = 2000.0
STARTUP_S = 60.0


class ReferenceClient:
    """An outside client: each joint's reference on ``/<joint>/reference`` at ``rate`` Hz."""

    def __init__(self, domain_id: int, refs: Mapping[str, Sinusoid], rate: float) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("leg_reference_client", context=self.ctx,
                                      start_parameter_services=False)
        self.refs = refs
        self.pubs = {j: self.node.create_publisher(JointTrajectoryPoint, f"/{j}/reference",
                                                   SAMPLE_PUB) for j in refs}
        self.clock = steady_clock()
        self.t0 = self._now()
        self.node.create_timer(1.0 / rate, self._tick, clock=self.clock)
        self.executor = make_executor(self.ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=spin_until,
                                        args=(self.executor, self._stop, self.ctx), daemon=True)
        self._thread.start()

    def _now(self) -> float:
        return self.clock.now().nanoseconds * 1e-9

    def _tick(self) -> None:
        t = self._now() - self.t0
        for joint, pub in self.pubs.items():
            pub.publish(point(self.refs[joint], t))

    def close(self) -> None:
        """Stop streaming and shut the client's context down."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def joint_references(path: Path, joints: Sequence[str]) -> dict[str, Sinusoid]:
    """Return the paper's sinusoid (metres of contraction) through each joint's pulley, in rad."""
    ref = Sinusoid()
    out = {}
    for joint in joints:
        r = load_param_file(path, "controller", f"/{joint}")["joint"]["radius"]
        out[joint] = Sinusoid(amplitude=ref.amplitude / r, frequency=ref.frequency,
                              offset=ref.offset / r, phase=ref.phase)
    return out


def statuses(rec: Recorder, name: str, since_ns: int = 0) -> list[tuple[int, dict[str, str]]]:
    """``(receive ns, key values)`` of every /diagnostics status of node ``name`` since then."""
    out = []
    for t, msg in rec.messages("/diagnostics"):
        if t < since_ns:
            continue
        for status in msg.status:
            if status.name.startswith(f"{name}: "):
                out.append((t, {kv.key: kv.value for kv in status.values}))
    return out


def distinct(reports: Sequence[dict[str, str]]) -> list[dict[str, str]]:
    """
    Return the reports of a controller that cover new samples (drop back-to-back repeats).

    Under load its diagnostics timer sometimes fires twice in a row: the
    repeat's ``samples`` equal the report's before it.
    """
    out: list[dict[str, str]] = []
    for values in reports:
        if not out or values["samples"] != out[-1]["samples"]:
            out.append(values)
    return out


def joint_figures(rec: Recorder, joint: str, t0_ns: int) -> dict[str, Any]:
    """Late periods, answered samples, latency and loop figures of ``joint`` since ``t0_ns``."""
    sim = [v for _, v in statuses(rec, f"/{joint}/sim", t0_ns)]
    ctl = distinct([v for _, v in statuses(rec, f"/{joint}/controller", t0_ns)])
    if len(sim) < 2 or len(ctl) < 2:
        raise LoopError(f"{joint}: too few /diagnostics reports in the run")

    def delta(reports: Sequence[dict[str, str]], key: str) -> int:
        return int(reports[-1].get(key, "0")) - int(reports[0].get(key, "0"))

    steps = delta(sim, "steps")
    reports = ctl[1:]  # the first report's window reaches back before the run
    p50 = [float(v["stamp_to_command_p50_us"]) for v in reports]
    p99 = [float(v["stamp_to_command_p99_us"]) for v in reports]
    rejected = {k[len("rejected: "):]: delta(ctl, k) for k in ctl[-1]
                if k.startswith("rejected: ")}
    return {
        "late_periods": delta(sim, "late_periods"),
        "periods": steps,
        "late_fraction": delta(sim, "late_periods") / steps if steps else float("nan"),
        "commands_per_period": delta(sim, "commands") / steps if steps else float("nan"),
        "latency_reports": len(reports),
        "latency_p50_us_median": statistics.median(p50),
        "latency_p50_us_max": max(p50),
        "latency_p99_us_median": statistics.median(p99),
        "latency_p99_us_max": max(p99),
        "compute_p50_us_median": statistics.median(float(v["compute_p50_us"]) for v in reports),
        "sensor_timeouts": delta(ctl, "sensor_timeouts"),
        "rejected": {k: v for k, v in rejected.items() if v},
        "mode": ctl[-1]["mode"],
    }


def run(domain: int, joints: Sequence[str], duration: float, rate: float, logs: Path,
        ros_args: Sequence[str]) -> dict[str, Any]:
    """Run the leg; return the figures per joint and per process."""
    leg = require_share_file(LEG_FILE)
    logs.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", env["ROS_AUTOMATIC_DISCOVERY_RANGE"])
    joint_list = "[" + ", ".join(joints) + "]"
    args = ["--params-file", str(leg), "-p", f"joints:={joint_list}", *ros_args]
    rec = Recorder(domain, {"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"},
                   discover=False, poll=0.05)
    nodes = Nodes(env, logs)
    client = None
    try:
        for host in HOSTS:
            nodes.start(host, args)
        client = ReferenceClient(domain, joint_references(leg, joints), rate)
        nodes.wait_for(lambda: all(any(v["mode"] == "running" and int(v["samples"]) > 0
                                       for _, v in statuses(rec, f"/{j}/controller"))
                                   for j in joints),
                       STARTUP_S, "controller running for every joint")
        nodes.sleep(SETTLE, "the loop to settle")  # past a join's stall, as the demo waits
        t0_ns = time.time_ns()
        pids = {c.name: c.proc.pid for c in nodes.children}
        pids["bench (client, recorder)"] = os.getpid()
        cpu0 = {k: cpu_seconds(p) for k, p in pids.items()}
        wait0 = {k: runqueue_wait_seconds(p) for k, p in pids.items()}
        wall0 = time.monotonic()
        nodes.sleep(duration, "the run to end")
        wall = time.monotonic() - wall0
        cpu = {k: (cpu_seconds(p) - cpu0[k]) / wall for k, p in pids.items()}
        wait = {k: (runqueue_wait_seconds(p) - wait0[k]) / wall for k, p in pids.items()}
        time.sleep(0.2)  # the last reports arrive
        figures = {j: joint_figures(rec, j, t0_ns) for j in joints}
    finally:
        if client is not None:
            client.close()
        notes = nodes.stop(3.0)
        rec.close()
    return {"joints": figures, "cpu_per_wall_second": cpu, "runqueue_wait_per_wall_second": wait,
            "stop_notes": notes, "duration_s": wall}


def report(res: Mapping[str, Any]) -> list[str]:
    """Format the figures beside the issue's bounds, one line per figure."""
    def verdict(ok: bool) -> str:
        return "ok" if ok else "OVER"

    lines = []
    for joint, f in res["joints"].items():
        lines += [
            f"{joint}: mode {f['mode']}, {f['commands_per_period']:.3f} commands per period "
            "(sim), "
            f"compute p50 {f['compute_p50_us_median']:.0f} us, "
            f"{f['sensor_timeouts']} sensor timeouts, rejected {f['rejected'] or 'none'}",
            f"  late periods (sim)            {f['late_fraction'] * 1e2:7.3f} % "
            f"({f['late_periods']} of {f['periods']}; bound {LATE_FRACTION * 1e2:g} %) "
            f"{verdict(f['late_fraction'] < LATE_FRACTION)}",
            f"  stamp->command p50 (ctl diag) {f['latency_p50_us_median'] / 1e3:7.3f} ms median "
            f"of {f['latency_reports']} reports, worst {f['latency_p50_us_max'] / 1e3:.3f} "
            f"(bound {LATENCY_P50_US / 1e3:g}) "
            f"{verdict(f['latency_p50_us_median'] <= LATENCY_P50_US)}",
            f"  stamp->command p99 (ctl diag) {f['latency_p99_us_median'] / 1e3:7.3f} ms median, "
            f"worst {f['latency_p99_us_max'] / 1e3:.3f} (bound {LATENCY_P99_US / 1e3:g}) "
            f"{verdict(f['latency_p99_us_median'] <= LATENCY_P99_US)}",
        ]
    lines.append("CPU per wall second: " + ", ".join(
        f"{k} {v:.2f}" for k, v in res["cpu_per_wall_second"].items()))
    lines.append("run-queue wait per wall second (runnable, no CPU): " + ", ".join(
        f"{k} {v:.3f}" for k, v in res["runqueue_wait_per_wall_second"].items()))
    return lines


def main() -> int:
    """Run the leg and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="seconds measured")
    parser.add_argument("--joints", nargs="+", default=["hip", "knee"],
                        help="joints of config/leg.yaml to run (default hip knee)")
    parser.add_argument("--rate", type=float, default=100.0,
                        help="reference points per second and joint (default 100)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID")
    parser.add_argument("--logs", default="bench_out/leg_logs", help="node logs go here")
    parser.add_argument("--json", default=None, metavar="PATH", help="write the figures as JSON")
    parser.add_argument("ros_args", nargs=argparse.REMAINDER,
                        help="after --: more ROS arguments for both processes")
    args = parser.parse_args()
    domain = default_domain_id() if args.domain_id is None else args.domain_id
    extra = [a for a in args.ros_args if a != "--"]
    print(f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; "
          f"python {platform.python_version()}; ROS_DOMAIN_ID={domain}")
    res = run(domain, args.joints, args.duration, args.rate, Path(args.logs), extra)
    for note in res["stop_notes"]:
        print(f"warning: {note}", file=sys.stderr)
    print(f"leg {' + '.join(args.joints)}: multi_sim + multi_controller at 1 kHz per joint, "
          f"references at {args.rate:g} Hz from this process, {res['duration_s']:.1f} s")
    print("\n".join(report(res)))
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
