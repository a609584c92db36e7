"""
The emulated rig through the driver, against the sim node, with the EPSMC controller.

Three figures, each with its acceptance from issue 4:

- tracking of the paper's reference (eq. 24): RMS error on the controller's
  ``~/state`` with the plant behind the driver (emulator process + driver
  process, serial protocol over a pseudo-terminal) divided by the same RMS
  with the plant in the sim node's process; acceptance: ratio <= 1.5;
- vent latency after the controller stops (the driver's command watchdog):
  acceptance <= ``command_timeout`` + one period;
- vent latency after the driver is SIGKILLed (the emulated firmware's own
  timeout): acceptance <= the firmware timeout + one period.

Latencies are read from the emulator's record of what reached its valve, on
the machine's monotonic clock, twice: from the event (the controller taken
out of its executor, the SIGKILL), and from the last command that reached
the valve before the vent (what the watchdogs time; the event can precede a
command still in flight by about a period).  Defaults of ``config/driver.yaml`` except
``serial.sample_timeout`` (lengthened so that a loaded machine's stalls do
not fault the link).  The controller and reference nodes and the
recording probe run in this process, the plant in another, over DDS on ROS
domain 49 in a namespace of their own.  Run from the repository root::

    python benchmarks/bench_driver.py [--duration 8] [--repeats 5]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import signal
import subprocess
import tempfile
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from pma_epsmc.driver.config import DriverParams
from pma_epsmc.driver.emulator import (
    cli_process,
    read_record,
    spawn,
    stop_process,
    VENT_CODE,
    vented_at,
    wait_until,
)
from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS
from pma_epsmc.nodes.reference_node import ReferenceNode

DOMAIN = 49
#: All nodes of one bench run in this namespace: other runs on the domain do not cross it.
NAMESPACE = f"/bench_driver_{os.getpid()}"
PERIOD = 1e-3
DEFAULTS = DriverParams()
COMMAND_TIMEOUT = DEFAULTS.command_timeout
FIRMWARE_TIMEOUT = DEFAULTS.serial.firmware_timeout
#: Longer than the default (50 ms): on a loaded machine a stalled driver is not what is measured.
SAMPLE_TIMEOUT = 0.25
ERROR_AT = STATE_FIELDS.index("error")


class Bench:
    """Controller, reference and probe nodes here; the plant in a process of its own."""

    def __init__(self) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN)
        self.controller = ControllerNode(
            context=self.ctx, namespace=NAMESPACE,
            parameter_overrides=[Parameter("state_decimation", value=10)],
        )
        self.reference = ReferenceNode(context=self.ctx, namespace=NAMESPACE)
        self.probe = rclpy.create_node("bench_probe", context=self.ctx, namespace=NAMESPACE)
        self.errors: list[tuple[float, float]] = []
        self.probe.create_subscription(JointState, "controller/state", self._on_state, 100)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        for node in (self.controller, self.reference, self.probe):
            self.executor.add_node(node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_state(self, msg: JointState) -> None:
        self.errors.append((time.monotonic(), msg.position[ERROR_AT]))

    def controller_running(self, on: bool) -> None:
        """Add the controller to the executor or take it out (it stops answering)."""
        if on:
            self.executor.add_node(self.controller)
        else:
            self.executor.remove_node(self.controller)

    def rms_error(self, duration: float, settle: float = 1.0) -> float:
        """Measure the RMS tracking error [m] over ``duration`` s after ``settle`` s."""
        if not wait_until(lambda: len(self.errors) > 0, 30.0):
            raise RuntimeError("no state from the controller: is the plant up?")
        start = time.monotonic() + settle
        time.sleep(settle + duration)
        window = [e for t, e in self.errors if start <= t <= start + duration]
        return math.sqrt(sum(e * e for e in window) / len(window))

    def close(self) -> None:
        """Stop the executor and the nodes."""
        self.executor.shutdown(timeout_sec=2.0)
        for node in (self.controller, self.reference, self.probe):
            node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        self.thread.join(5.0)


def node_process(name: str, params: dict[str, str], log: Path) -> subprocess.Popen:
    """``pma-epsmc run NAME`` with ``params`` on the bench's domain."""
    args = [a for k, v in params.items() for a in ("-p", f"{k}:={v}")]
    with open(log, "w") as out:
        return cli_process(
            "run", name, "--ros-args", "-r", f"__ns:={NAMESPACE}", *args,
            env={"ROS_DOMAIN_ID": str(DOMAIN)}, stdout=out, stderr=subprocess.STDOUT,
        )


class EmulatedRig:
    """``pma-epsmc emulate`` and the driver on its port, each in its own process."""

    def __init__(self, tmp: Path) -> None:
        self.record = tmp / "valve.csv"
        self.emulator, port = spawn(
            "--record", str(self.record), "--timeout-ms", str(round(FIRMWARE_TIMEOUT * 1e3))
        )
        self.driver = node_process(
            "driver",
            {"backend": "serial", "serial.port": port, "autostart": "true",
             "zero_file": str(tmp / "zero.yaml"), "serial.sample_timeout": str(SAMPLE_TIMEOUT)},
            tmp / "driver.log",
        )

    def wait_driven(self, since: float = -math.inf) -> bool:
        """Wait until the controller drives the valve; print the driver's log if it never does."""
        if wait_until(lambda: self.driven(since), 30.0):
            return True
        print(f"  (spoilt: the driver never drove the valve: {self.log().strip()})")
        return False

    def log(self) -> str:
        """Return the driver process's output."""
        return (self.record.parent / "driver.log").read_text()

    def driven(self, since: float = -math.inf) -> bool:
        """Tell whether the valve got more than 50 kPa after ``since``."""
        return any(e.t > since and e.event == "dac" and e.pressure > 5e4
                   for e in read_record(self.record))

    def vent_latency(self, t: float) -> tuple[float, float]:
        """
        Seconds until the valve was vented for good: from ``t``, and from its last drive.

        NaN if it was not vented within 5 s, or already vented at ``t`` (the
        loop stalled before the measurement: it is repeated).
        """
        wait_until(lambda: vented_at(read_record(self.record), t) is not None, 5.0)
        events = read_record(self.record)
        at = vented_at(events, t)
        if at is None or at == t:
            return math.nan, math.nan
        last = max(e.t for e in events if e.t < at and e.event == "dac" and e.code != VENT_CODE)
        return at - t, at - last

    def close(self) -> None:
        """Stop both processes."""
        stop_process(self.driver, 10.0)
        stop_process(self.emulator, 10.0)


def sim_tracking(bench: Bench, tmp: Path, duration: float) -> float:
    """RMS error with the sim node (real-time mode) as the plant."""
    sim = node_process("sim", {}, tmp / "sim.log")
    try:
        bench.errors.clear()
        return bench.rms_error(duration)
    finally:
        stop_process(sim, 10.0)


def driver_tracking(bench: Bench, tmp: Path, duration: float) -> float:
    """RMS error with the emulated rig behind the driver as the plant."""
    rig = EmulatedRig(tmp)
    try:
        if not rig.wait_driven():
            return math.nan
        bench.errors.clear()
        rms = bench.rms_error(duration)
        if "vented:" in rig.log():
            print(f"  (the driver faulted while tracking: {rig.log().strip()})")
        return rms
    finally:
        rig.close()


def vent_latencies(bench: Bench, tmp: Path, how: str, repeats: int) -> list[tuple[float, float]]:
    """
    Vent latencies after the controller stops (``how="stop"``) or SIGKILL of the driver.

    A fresh rig each time, driven by the controller for half a second first;
    a measurement spoilt by a stall before it (NaN) is repeated, up to
    ``2 * repeats`` tries.
    """
    out: list[tuple[float, float]] = []
    for k in range(2 * repeats):
        if len(out) == repeats:
            break
        sub = tmp / f"{how}{k}"
        sub.mkdir()
        rig = EmulatedRig(sub)
        try:
            if not rig.wait_driven():
                continue
            time.sleep(0.5)
            if how == "stop":
                bench.controller_running(False)
            else:
                os.kill(rig.driver.pid, signal.SIGKILL)
            latency = rig.vent_latency(time.monotonic())
            if not math.isnan(latency[0]):
                out.append(latency)
        finally:
            if how == "stop":
                bench.controller_running(True)
            rig.close()
    return out


def report(what: str, latencies: list[tuple[float, float]], bound: float) -> None:
    """Print one latency figure with its acceptance."""
    print(f"vent after {what} [ms] (acceptance <= {bound * 1e3:.0f}):")
    if not latencies:
        print("  no valid measurement (every try spoilt by stalls)")
        return
    worst = max(x for x, _ in latencies)
    worst_last = max(y for _, y in latencies)
    print("  from the event:             " + ", ".join(f"{x * 1e3:.1f}" for x, _ in latencies)
          + f"   max {worst * 1e3:.1f}: {verdict(worst <= bound)}")
    print("  from the last valve change: " + ", ".join(f"{y * 1e3:.1f}" for _, y in latencies)
          + f"   max {worst_last * 1e3:.1f}: {verdict(worst_last <= bound)}")


def verdict(ok: bool) -> str:
    """PASS or FAIL."""
    return "PASS" if ok else "FAIL"


def main() -> int:
    """Run the three measurements and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--duration", type=float, default=8.0, help="tracking window [s]")
    parser.add_argument("--repeats", type=int, default=5, help="latency measurements each")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    bench = Bench()
    try:
        with tempfile.TemporaryDirectory() as name:
            tmp = Path(name)
            rms_sim = sim_tracking(bench, tmp, args.duration)
            rms_drv = driver_tracking(bench, tmp, args.duration)
            stops = vent_latencies(bench, tmp, "stop", args.repeats)
            kills = vent_latencies(bench, tmp, "kill", args.repeats)
    finally:
        bench.close()
    ratio = rms_drv / rms_sim
    stop_bound = COMMAND_TIMEOUT + PERIOD
    kill_bound = FIRMWARE_TIMEOUT + PERIOD
    print(f"tracking RMS error, paper's reference, {args.duration:g} s window:")
    print(f"  sim node       {rms_sim * 1e3:.3f} mm")
    print(f"  emulated rig   {rms_drv * 1e3:.3f} mm   ratio {ratio:.2f}"
          f"  (acceptance <= 1.5: {verdict(ratio <= 1.5)})")
    report("the controller stops", stops, stop_bound)
    report("SIGKILL of the driver", kills, kill_bound)
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
