"""
Interaction limits over DDS: a patient pushing against the knee beyond the torque limit.

The sim (the antagonistic knee of config/knee_pair.yaml, real time) and the
controller (the same file: EPSMC with its tuned gains; ``interaction.tau_max``
8 N m, ``comply``, every sample on ``~/state``) run as processes on the default
scheduler, the controller first with its hold (30 deg, a trajectory on
``reference_trajectory``) before the sim's first sample: the sim's knee, its
muscles vented, falls from ``q_init`` as soon as the sim runs, and a controller
without a reference holds where the knee is, so one that starts late, or without
the hold, meets it swinging and chatters (the oscillation supervisor stops it).
This process holds the recorder, the hold and the push: once the knee has
held 30 deg for 4 s, the sim's live ``patient_torque`` is set to -15 N m
(towards extension) for 1 s, then 0, as the offline run of bench_interaction.py
pushes.  ``--lockstep``: the sim steps on the controller's answers and the
controller runs on ``/clock`` (what a loaded machine can reproduce; the loop then
runs as fast as DDS carries it, and its periods are sim time).  A run whose law
the oscillation supervisor stopped before the push prints "no run".

Measured from the recorded topics on the receiver's clock (this process's,
the rmw receive times), per run:

- crossing: the first ``joint_state`` sample after the push on which the law's
  command (``controller/state`` ``u``) has an estimated torque beyond
  ``tau_max``: the controller's own estimate (:func:`joint_torque` with the
  file's ``model.*``, the sample through the file's ``joint.*``, the state's
  ``v_hat``);
- reaction: the first ``pressure_command/agonist`` and ``/antagonist`` pair
  answering a sample at or after the crossing whose command (the state's
  ``command``, the law's units of the pair) is inside the torque band (the
  documented ``comply``; to :data:`AT_THE_LIMIT`); its delay is the arrival of
  the later of the two commands minus the arrival of the crossing sample; and
  the first ``/diagnostics`` of the controller counting the episode (its period
  50 ms bounds that one);
- beyond: how many of the push's periods published a command beyond the band,
  and by how much at most;
- valve range: the published commands on both topics and the sim's true valve
  pressures against the valve's 5-500 kPa;
- after the release: the time until the angle stays within 0.5 deg of the hold,
  the overshoot, the crossings of the hold by more than 0.5 deg on alternate
  sides (oscillation: two or more), and the oscillation supervisor's trips
  (the controller's ``oscillations`` on ``/diagnostics``).

Usage (from the repository root; DDS, so on this machine under the lock)::

    flock /tmp/dds.lock python benchmarks/bench_interaction_dds.py [--runs 3]
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import platform
import threading
import time
from typing import Any, Optional

from builtin_interfaces.msg import Duration
import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.control.interaction import joint_torque
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.experiments.metrics import overshoot, swings
from pma_epsmc.nodes.common import EVENT_QOS, from_sec, make_executor, spin_until
from pma_epsmc.nodes.controller_node import STATE_FIELDS
from pma_epsmc.nodes.demo import default_domain_id, Nodes
from pma_epsmc.nodes.recorder import Recorder
from pma_epsmc.nodes.recording import diagnostics_values, named, stamp_ns
from pma_epsmc.params.files import load_param_file, require_share_file
from pma_epsmc.params.spec import from_mapping
from pma_epsmc.sim.pair import PairParams

KNEE = require_share_file("config/knee_pair.yaml")
HOLD = math.radians(30.0)
PUSH, TAU_MAX = -15.0, 8.0  # N m
#: A torque within this fraction of ``TAU_MAX`` beyond it is at the limit, not beyond:
#: ``comply`` holds the command's torque on the band's edge, and the torque recomputed
#: here from the recorded command, sample and ``v_hat`` lands up to ~1e-9 N m either side
#: of it (rounding; 94-97 % of a push's periods sit there, BENCHMARKS.md section 12).
AT_THE_LIMIT = 1e-6
T_SETTLE, PUSH_TIME, T_AFTER = 4.0, 1.0, 3.0  # s
BAND = math.radians(0.5)
TOPICS = {
    "/joint_state": "sensor_msgs/msg/JointState",
    "/controller/state": "sensor_msgs/msg/JointState",
    "/pressure_command/agonist": "sensor_msgs/msg/FluidPressure",
    "/pressure_command/antagonist": "sensor_msgs/msg/FluidPressure",
    "/sim/true_state": "sensor_msgs/msg/JointState",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def controller_model() -> tuple[PmaModel, Transmission]:
    """Return the model and the transmission the file gives the controller."""
    cfg = load_param_file(KNEE, "controller")
    return from_mapping(PmaModel, cfg["model"]), from_mapping(Transmission, cfg["joint"])


class Operator:
    """This process's node: the set-point stream, and parameters of the nodes (the push)."""

    def __init__(self, domain: int) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("operator", context=self.ctx)
        self.trajectory = self.node.create_publisher(
            JointTrajectory, "reference_trajectory", EVENT_QOS)
        self.clients = {name: AsyncParameterClient(self.node, f"/{name}")
                        for name in ("sim", "controller")}
        self.executor = make_executor(self.ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(
            target=spin_until, args=(self.executor, self._stop, self.ctx), daemon=True)
        self.thread.start()

    def hold(self) -> None:
        """Send the controller the hold at 30 deg, as a trajectory (a minute of it)."""
        self.trajectory.publish(JointTrajectory(joint_names=["knee"], points=[
            JointTrajectoryPoint(positions=[HOLD], time_from_start=from_sec(t, Duration))
            for t in (0.0, 60.0)]))

    def set(self, node: str, name: str, value: float, timeout: float = 5.0) -> int:
        """Set parameter ``name`` of ``node``; return when it was accepted [ns, system clock]."""
        future = self.clients[node].set_parameters([Parameter(name, value=value)])
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise RuntimeError(f"{node} did not take {name}")
            time.sleep(1e-4)
        result = future.result().results[0]
        if not result.successful:
            raise RuntimeError(f"{node}: {name} refused: {result.reason}")
        return time.time_ns()

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def oscillation_trips(rec: Recorder) -> int:
    """Return the controller's oscillation-supervisor trips in its last ``/diagnostics``."""
    values = diagnostics_values(rec.messages("/diagnostics"), "/controller:")
    return int(values.get("oscillations", "0"))


def run(domain: int, logs: Path, lockstep: bool = False) -> dict[str, Any]:
    """
    Run one push over DDS; return the recorded series and the push's times.

    ``lockstep``: the sim steps on the controller's answers, the controller on
    ``/clock``.  RuntimeError if the oscillation supervisor stopped the law before
    the push.
    """
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", env["ROS_AUTOMATIC_DISCOVERY_RANGE"])
    rec = Recorder(domain, TOPICS, discover=False)
    nodes = Nodes(env, logs)
    nodes.log_dir.mkdir(parents=True, exist_ok=True)
    operator = Operator(domain)
    knee = ["--params-file", str(KNEE)]
    try:
        clock = ["-p", "use_sim_time:=true"] if lockstep else []
        nodes.start("controller", knee + clock + [
            "-p", f"interaction.tau_max:={TAU_MAX}", "-p", "interaction.reaction:=comply",
            "-p", "state_decimation:=1", "-p", "diagnostics_period:=0.05"])
        # The controller first: the sim's knee, its muscles vented, falls from q_init as
        # soon as it runs; a controller that starts late meets it swinging.
        # and the hold before the first sample: without a reference the law holds where
        # the knee is, and the knee, its muscles vented, falls while the pair charges
        nodes.wait_for(lambda: operator.trajectory.get_subscription_count() > 0, 30.0,
                       "the controller up")
        operator.hold()
        nodes.wait_for(lambda: diagnostics_values(rec.messages("/diagnostics"), "/controller:")
                       .get("reference") == "trajectory", 30.0, "the hold taken")
        nodes.start("sim", knee + (["-p", "lockstep:=true"] if lockstep else []))
        nodes.wait_for(lambda: rec.count("/pressure_command/agonist") > 100, 30.0,
                       "the loop closed")
        time.sleep(T_SETTLE)
        if oscillation_trips(rec):
            raise RuntimeError("the oscillation supervisor stopped the law before the push: "
                               + diagnostics_values(rec.messages("/diagnostics"),
                                                    "/controller:").get("oscillation_reason"))
        t_push = operator.set("sim", "patient_torque", PUSH)
        time.sleep(PUSH_TIME)
        t_release = operator.set("sim", "patient_torque", 0.0)
        time.sleep(T_AFTER)
        nodes.check("during the run")
    finally:
        rec.recording = False
        nodes.stop(3.0)
        operator.close()
        rec.close()
    return {"rec": rec, "t_push": t_push, "t_release": t_release}


def by_stamp(rec: Recorder, topic: str) -> dict[int, tuple[int, Any]]:
    """Return ``{stamp ns: (receive ns, message)}`` of ``topic`` (the first of each stamp)."""
    out: dict[int, tuple[int, Any]] = {}
    for t, m in rec.messages(topic):
        out.setdefault(stamp_ns(m), (t, m))
    return out


def figures(r: dict[str, Any], model: PmaModel, joint: Transmission) -> dict[str, Any]:
    """Measure what a run shows (the module docstring's list); times in ms, receiver clock."""
    rec, t_push, t_release = r["rec"], r["t_push"], r["t_release"]
    samples = by_stamp(rec, "/joint_state")
    states = by_stamp(rec, "/controller/state")
    ago, ant = (by_stamp(rec, f"/pressure_command/{side}") for side in ("agonist", "antagonist"))
    u_at, c_at, v_at = (STATE_FIELDS.index(k) for k in ("u", "command", "v_hat"))
    crossing: Optional[int] = None
    reaction: Optional[int] = None
    law_max = 0.0
    beyond = 0
    beyond_nm = 0.0
    for stamp in sorted(samples):
        t_sample, msg = samples[stamp]
        if t_sample < t_push or stamp not in states:
            continue
        x = joint.to_muscle(msg.position[0]).x
        state = states[stamp][1].position
        tau_law = joint_torque(model, joint, state[u_at], x, state[v_at])
        tau_out = joint_torque(model, joint, state[c_at], x, state[v_at])
        law_max = max(law_max, abs(tau_law)) if t_sample < t_release else law_max
        if crossing is None and abs(tau_law) > TAU_MAX:
            crossing = stamp
        if crossing is not None and t_sample < t_release:
            within = abs(tau_out) <= TAU_MAX * (1 + AT_THE_LIMIT)
            beyond += not within
            beyond_nm = max(beyond_nm, abs(tau_out) - TAU_MAX)
            if reaction is None and within and stamp in ago and stamp in ant:
                reaction = stamp
    diag_t = None
    for t, m in rec.messages("/diagnostics"):
        for s in m.status:
            kv = {v.key: v.value for v in s.values}
            if (t >= t_push and s.name.startswith("/controller")
                    and int(kv.get("interaction_exceeded: torque", "0")) > 0):
                diag_t = t if diag_t is None else diag_t
    commands = [m.fluid_pressure for topic in ("/pressure_command/agonist",
                                               "/pressure_command/antagonist")
                for _, m in rec.messages(topic)]
    truth = rec.messages("/sim/true_state")
    valves = [named(m, k) for _, m in truth
              for k in ("p_valve_agonist", "p_valve_antagonist")]
    after = [(t, named(m, "q")) for t, m in truth if t >= t_release]
    t_after = np.array([t for t, _ in after]) * 1e-9
    dq = np.array([q for _, q in after]) - HOLD
    outside = np.nonzero(np.abs(dq) > BAND)[0]
    valve = PairParams.load(KNEE).valve
    out = {
        "law_max_nm": law_max,
        "push_to_crossing_ms": None if crossing is None else
        (samples[crossing][0] - t_push) * 1e-6,
        "reaction_ms": None if reaction is None else
        (max(ago[reaction][0], ant[reaction][0]) - samples[crossing][0]) * 1e-6,
        "reaction_samples_later": None if reaction is None else
        sum(1 for s in samples if crossing <= s < reaction),
        "beyond_periods": beyond,
        "beyond_max_nm": beyond_nm,
        "diagnostics_ms": None if diag_t is None or crossing is None else
        (diag_t - samples[crossing][0]) * 1e-6,
        "command_kpa": (min(commands) / 1e3, max(commands) / 1e3),
        "valve_kpa": (min(valves) / 1e3, max(valves) / 1e3),
        "range_kpa": (valve.p_min / 1e3, valve.p_max / 1e3),
        "settle_s": (t_after[outside[-1]] - t_after[0]) if len(outside) else 0.0,
        "overshoot_deg": math.degrees(overshoot(dq)),
        "swings": swings(dq, BAND),
        "oscillation_trips": oscillation_trips(rec),
        "samples": len(samples),
    }
    return out


def report(k: int, f: dict[str, Any]) -> str:
    """Format one run's figures."""
    def ms(v: Optional[float]) -> str:
        return "none" if v is None else f"{v:.2f} ms"

    lo, hi = f["range_kpa"]
    return (
        f"run {k}: law over the limit {ms(f['push_to_crossing_ms'])} after the push "
        f"(law asked up to {f['law_max_nm']:.1f} N m); reaction {ms(f['reaction_ms'])} after "
        f"that sample arrived ({f['reaction_samples_later']} samples later; bound 20 ms), "
        f"published beyond the limit {f['beyond_periods']} periods (by up to "
        f"{f['beyond_max_nm']:.3g} N m); /diagnostics "
        f"{ms(f['diagnostics_ms'])}\n"
        f"  command {f['command_kpa'][0]:.1f}-{f['command_kpa'][1]:.1f} kPa, valve "
        f"{f['valve_kpa'][0]:.1f}-{f['valve_kpa'][1]:.1f} kPa (range {lo:g}-{hi:g})\n"
        f"  after the release: within {math.degrees(BAND):g} deg of the hold in "
        f"{f['settle_s']:.2f} s, overshoot {f['overshoot_deg']:.2f} deg, swings beyond "
        f"+-{math.degrees(BAND):g} deg {f['swings']}, oscillation trips "
        f"{f['oscillation_trips']}; {f['samples']} samples")


def main() -> int:
    """Run the pushes and print their figures."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="pushes, each a fresh loop")
    parser.add_argument("--lockstep", action="store_true",
                        help="sim in lockstep, controller on /clock (a loaded machine)")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID")
    parser.add_argument("--logs", default="bench_out/interaction_dds_logs", help="node logs")
    args = parser.parse_args()
    domain = default_domain_id() if args.domain_id is None else args.domain_id
    model, joint = controller_model()
    print(f"knee of {KNEE.name} over DDS (ROS_DOMAIN_ID={domain}, sim + controller "
          f"processes, default scheduler, {os.cpu_count()} CPUs; python "
          f"{platform.python_version()}; {'lockstep' if args.lockstep else 'real time'}): "
          f"held at 30 deg, pushed with {-PUSH:g} N m towards extension for {PUSH_TIME:g} s, "
          f"tau_max {TAU_MAX:g} N m, comply")
    for k in range(1, args.runs + 1):
        try:
            r = run(domain, Path(args.logs) / f"run{k}", args.lockstep)
        except RuntimeError as exc:
            print(f"run {k}: no run: {exc}", flush=True)
            continue
        print(report(k, figures(r, model, joint)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
