"""
The ``sim`` node: the simulated rig (:class:`~pma_epsmc.sim.rig.SimRig`) on ROS topics.

Real-time mode (default): a sampling thread of the node's own (as the
driver samples its DAQ) sleeps to the end of each period on the steady clock,
with a 1 ns timer slack, then steps the rig (catching up missed periods, counted
as late) and publishes the measured position on ``joint_state`` (in joint units: the muscle's
contraction through the transmission ``joint.*``), stamped with the node's clock at the
instant the rig's state belongs to (its ``t0`` plus ``k dt``, not the
moment a late tick happens to publish it); the latest ``pressure_command`` is
applied to the valve as it arrives. Sampling does not wait for the
executor: an executor timer's callback would run ~0.2 ms after its period's
end on this package's 2-core machine (BENCHMARKS.md, section 13), and every
such delay is latency the controller reports from the sample's stamp.

Lockstep mode (``lockstep: true``): one plant step per received command that
answers the pending sample (same stamp); samples are stamped with the rig's
own time, which is also published on ``/clock``, so nodes with
``use_sim_time: true`` follow it.  Runs are then bit-reproducible through DDS.

The true state (position, velocity, valve pressure) is published on
``~/true_state`` for metrics only: a real rig has no such topic.

An antagonistic pair (``pair.enabled: true``): the node simulates
:class:`~pma_epsmc.sim.pair.SimPair` with the read-only ``pair.*`` (the knee of
:class:`~pma_epsmc.sim.pair.PairParams` by default; no rig file, no
``plant.*``), publishes the angle sensor's reading [rad] on ``joint_state``
and takes one command per valve on ``pressure_command/agonist`` and
``pressure_command/antagonist`` (each valve holds its last command); in
lockstep a step needs both answers to the pending sample.  ``~/true_state``
then holds :data:`PAIR_TRUE_FIELDS`.  The live ``patient_torque`` [N m] is the
patient's torque on the pair's joint (a push, e.g. against the interaction
limits), in force from the next period on.

The rig comes from ``rig_file``; ``plant.kind`` is declared first, then the
rest of the rig with that kind's parameters under ``plant.*`` (a kind other
than the file's starts from that kind's defaults).  All of it is read-only.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Optional, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from pma_epsmc.control.transmission import Transmission
from pma_epsmc.nodes import common
from pma_epsmc.nodes.common import (
    EVENT_QOS,
    from_sec,
    now_ns,
    PAIR_COMMANDS,
    SAMPLE_PUB,
    SAMPLE_SUB,
    tighten_timer_slack,
    to_sec,
    Window,
)
from pma_epsmc.nodes.params import Params
from pma_epsmc.params.nodes import JOINT_PREFIX, PAIR_PREFIX, PairSwitch, SimNodeConfig
from pma_epsmc.params.shipped import resolve, RIG_FILE
from pma_epsmc.sim.pair import PairParams, SimPair
from pma_epsmc.sim.rig import PlantKind, RigParams, SimRig
from pma_epsmc.sim.schedule import PeriodSchedule

NODE_NAME = "sim"
#: Longest ``destroy_node`` waits for the sampling thread to stop [s] (it sleeps a period).
SAMPLER_JOIN = 5.0

#: Names (in order) of the values published on ``~/true_state``.
TRUE_FIELDS = ("x", "v", "p_valve", "p_command", "t")
#: The same for a pair: angle [rad], its rate [rad/s], each valve's output and command [Pa].
PAIR_TRUE_FIELDS = ("q", "w", "p_valve_agonist", "p_valve_antagonist", "p_command_agonist",
                    "p_command_antagonist", "t")


class SimNode(Node):
    """The simulated rig behind ``joint_state`` / ``pressure_command``."""

    def __init__(self, sampling: bool = True, phase: Optional[float] = None,
                 **kwargs: Any) -> None:
        """
        Build the rig's node from its parameters; real time: start sampling.

        ``phase`` (real time): where in each period the samples are taken, a
        fraction of ``dt`` past a multiple of ``dt`` on the steady clock, so
        that sims started apart can sample at instants set apart (``multi_sim``
        staggers its joints); None: the periods count from the start.
        ``sampling=False`` builds the real-time node without starting its
        sampling thread, so that a benchmark can tick it by hand
        (benchmarks/bench_sample_cost.py).
        """
        if phase is not None and not 0.0 <= phase < 1.0:  # before a node exists to destroy
            raise ValueError(f"phase {phase}: a fraction of the period, in [0, 1)")
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.params = params = Params(self)
        self.cfg: SimNodeConfig = params.declare("", SimNodeConfig(), key="node")
        self.joint: Transmission = params.declare(JOINT_PREFIX, Transmission(), key="joint")
        #: The simulated antagonistic pair, or None: the single-muscle rig.
        self.pair: Optional[SimPair] = None
        if params.declare(PAIR_PREFIX, PairSwitch(), key="pair_switch").enabled:
            if not self.joint.identity:
                raise ValueError("joint.*: a pair publishes its angle sensor's reading; "
                                 "the sim's transmission must stay the default")
            pair_params = params.declare(PAIR_PREFIX, PairParams(), key="pair", read_only=True)
            params.start()
            self.pair = self.rig = SimPair(pair_params)
            self.dt = pair_params.dt
            described = "antagonistic pair (pair.*)"
        else:
            path = resolve(self.cfg.rig_file, RIG_FILE)
            base = RigParams.load(path)
            kind = params.declare("plant.", PlantKind(base.plant_kind), key="plant_kind").kind
            rig_params = params.declare("", base.with_plant_kind(kind), key="rig", read_only=True)
            params.start()
            self.rig = SimRig(rig_params)
            self.dt = rig_params.dt
            described = f"rig {rig_params.name} ({path}), plant {kind}"
        self._apply_disturbance()
        #: Held while the rig steps or publishes, takes a command, or is reported.
        self._lock = threading.Lock()
        #: Real time: the sampling thread (None in lockstep) and what stops it.
        self._sampler: Optional[threading.Thread] = None
        self._stop = threading.Event()
        #: Why sampling stopped (reported on /diagnostics as an error), or None.
        self.sampling_error: Optional[str] = None
        self.steady = common.steady_clock()
        self.latency_us = Window()
        self.commands = 0
        self.rejected = 0
        self.steps = 0

        self._sample = JointState(name=[self.cfg.joint_name])
        #: Real time: the samples' stamp, rewritten in place each period (cheaper than a new Time).
        self._stamp = Time()
        self._truth = JointState(
            name=list(TRUE_FIELDS if self.pair is None else PAIR_TRUE_FIELDS))
        self.pub_sample = self.create_publisher(JointState, "joint_state", SAMPLE_PUB)
        self.pub_truth = self.create_publisher(JointState, "~/true_state", SAMPLE_PUB)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", EVENT_QOS)
        if self.pair is None:
            self.create_subscription(
                FluidPressure, "pressure_command", self._on_command, SAMPLE_SUB
            )
        else:
            #: Each valve's last command [Pa] (both vented at start) and its stamp.
            self._pair_cmd = [self.pair.params.valve.p_min] * 2
            self._pair_stamp: list[Optional[Time]] = [None, None]
            for i, topic in enumerate(PAIR_COMMANDS):
                self.create_subscription(
                    FluidPressure, topic, lambda msg, i=i: self._on_pair_command(i, msg),
                    SAMPLE_SUB,
                )
        self.create_timer(self.cfg.diagnostics_period, self._publish_diagnostics,
                          clock=self.steady)
        self.schedule: Optional[PeriodSchedule] = None
        if self.cfg.lockstep:
            self.pub_clock = self.create_publisher(Clock, "/clock", SAMPLE_PUB)
            self._pending = from_sec(self.rig.t)
            self._resend_timer = self.create_timer(
                self.cfg.resend_period, self._resend, clock=self.steady
            )
            self._publish()
        else:
            t0 = self._now_steady()
            if phase is not None:  # the last instant on the phase's grid: the first period due
                t0 -= (t0 - phase * self.dt) % self.dt
            self.schedule = PeriodSchedule(self.dt, t0)
            self._clock_offset_ns = self._clock_offset()
        mode = "lockstep" if self.cfg.lockstep else f"real time at {1.0 / self.dt:.0f} Hz"
        self.get_logger().info(f"{described}, {mode}")
        if sampling and not self.cfg.lockstep:
            self._sampler = threading.Thread(target=self._sample_loop, daemon=True,
                                             name=f"sim-sampling:{self.get_name()}")
            self._sampler.start()

    def _now_steady(self) -> float:
        return now_ns(self.steady) * 1e-9

    def _clock_offset(self) -> int:
        """Return the node's clock minus the steady clock, now [ns]."""
        return now_ns(self.get_clock()) - now_ns(self.steady)

    def _state_stamp(self) -> Time:
        """
        Real time: the node-clock time of the rig's state, ``t0 + k dt`` on the steady clock.

        Written into :attr:`_stamp` (in place) and returned. The offset of the
        two clocks is taken at start and again only when the stamp would leave
        ``[now - (max_catch_up + 1) dt, now]`` (the node's clock was set): a
        late tick does not move its sample's stamp.
        """
        state_ns = round(self.schedule.state_time * 1e9)
        now = now_ns(self.get_clock())
        lag_ns = now - (self._clock_offset_ns + state_ns)
        if not 0 <= lag_ns <= (self.schedule.max_catch_up + 1) * self.dt * 1e9:
            self._clock_offset_ns = self._clock_offset()
        ns = max(self._clock_offset_ns + state_ns, 0)
        stamp = self._stamp
        stamp.sec, stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        return stamp

    def _apply_disturbance(self) -> None:
        if self.pair is not None:  # external_force and hold are the single muscle's
            self.pair.patient_torque = self.cfg.patient_torque
            return
        self.rig.external_force = self.cfg.external_force
        self.rig.hold = self.cfg.hold

    def _take_params(self) -> None:
        changed = self.params.take()
        if "node" in changed:
            self.cfg = changed["node"]
            self._apply_disturbance()

    def _publish(self) -> None:
        """Publish the current sample (and, in lockstep, the clock first)."""
        rig = self.rig
        if self.cfg.lockstep:
            stamp = self._pending
            self.pub_clock.publish(Clock(clock=stamp))
        else:
            stamp = self._state_stamp()
        msg = self._sample
        msg.header.stamp = stamp
        truth = self._truth
        truth.header.stamp = stamp
        if self.pair is None:
            msg.position = [self.joint.measure(rig.sample())]
            truth.position = [rig.x, rig.v, rig.p_valve, rig.p_command, rig.t]
        else:
            pair = self.pair
            msg.position = [pair.sample()]
            truth.position = [pair.q, pair.w, *pair.p_valve, *pair.p_command, pair.t]
        self.pub_sample.publish(msg)
        self.pub_truth.publish(truth)

    def _step(self) -> None:
        self.rig.step()
        self.steps += 1

    def _sample_loop(self) -> None:
        """Real time: sleep to each period's end, then tick; until stopped or the context ends."""
        why_not = tighten_timer_slack()
        if why_not:
            self.get_logger().warning(f"{why_not}: samples may come up to ~50 us late")
        schedule = self.schedule
        try:
            while not self._stop.is_set():
                delay = schedule.next_due - self._now_steady()
                if delay > 0.0:
                    time.sleep(delay)
                with self._lock:
                    self._tick()
        except Exception as exc:  # a dead context (shutdown) or a bug: stop sampling
            if self.context.ok() and not self._stop.is_set():
                self.sampling_error = f"sampling stopped: {exc!r}"
                self.get_logger().error(self.sampling_error)

    @property
    def sampling(self) -> bool:
        """Whether the sampling thread runs (never in lockstep or with ``sampling=False``)."""
        return self._sampler is not None and self._sampler.is_alive()

    def destroy_node(self) -> None:
        """Stop the sampling thread (it publishes through this node), then destroy the node."""
        self._stop.set()
        if self._sampler is not None and self._sampler is not threading.current_thread():
            self._sampler.join(timeout=SAMPLER_JOIN)
            if self._sampler.is_alive():
                self.get_logger().error(
                    f"the sampling thread did not stop within {SAMPLER_JOIN:g} s")
        super().destroy_node()

    def _tick(self) -> None:
        """Real time: advance the rig to wall time and publish one fresh sample (if it moved)."""
        self._take_params()
        steps = self.schedule.advance(self._now_steady())
        if not steps:  # a second tick in the same period: the sample is the same
            return
        for _ in range(steps):
            self._step()
        self._publish()

    def _on_command(self, msg: FluidPressure) -> None:
        """Apply a pressure command; in lockstep, an answer to the pending sample steps the rig."""
        u = msg.fluid_pressure
        with self._lock:
            if not math.isfinite(u):
                self.rejected += 1
                return
            self.rig.command(u)
            self._took(msg, msg.header.stamp == self._pending if self.cfg.lockstep else False)

    def _on_pair_command(self, valve: int, msg: FluidPressure) -> None:
        """Apply one valve's command; in lockstep, both answers to the pending sample step."""
        u = msg.fluid_pressure
        with self._lock:
            if not math.isfinite(u):
                self.rejected += 1
                return
            self._pair_cmd[valve] = u
            self._pair_stamp[valve] = msg.header.stamp
            self.pair.command(*self._pair_cmd)
            answered = self.cfg.lockstep and all(s == self._pending for s in self._pair_stamp)
            self._took(msg, answered)

    def _took(self, msg: FluidPressure, answered: bool) -> None:
        """Count an applied command; real time: its latency; lockstep, ``answered``: step."""
        self.commands += 1
        if not self.cfg.lockstep:
            lat = now_ns(self.get_clock()) * 1e-9 - to_sec(msg.header.stamp)
            self.latency_us.add(lat * 1e6)
            return
        if answered:
            self._take_params()
            self._step()
            self._pending = from_sec(self.rig.t)
            self._publish()
            self._resend_timer.reset()  # resend only after a silence

    def _resend(self) -> None:
        """Lockstep: publish the pending sample again (lost message, late subscriber)."""
        with self._lock:
            self._publish()

    def _publish_diagnostics(self) -> None:
        with self._lock:  # the counts of one instant; percentiles and publish outside it
            late, periods = (0, 0) if self.schedule is None else (
                self.schedule.late, self.schedule.periods)
            latency_us = self.latency_us.copy()
            values = {
                "mode": "lockstep" if self.cfg.lockstep else "real time",
                "sim_time_s": f"{self.rig.t:.3f}",
                "steps": str(self.steps),
                "commands": str(self.commands),
                "rejected_commands": str(self.rejected),
                "late_periods": str(late),
                "late_fraction": f"{late / periods:.5f}" if periods else "0",
            }
        values["command_latency_p50_us"] = f"{latency_us.percentile(50):.1f}"
        values["command_latency_p99_us"] = f"{latency_us.percentile(99):.1f}"
        level, message = ((DiagnosticStatus.OK, values["mode"]) if self.sampling_error is None
                          else (DiagnosticStatus.ERROR, self.sampling_error))
        self.pub_diag.publish(common.diagnostics(
            self, "simulated rig", level, message, self.cfg.joint_name, values,
        ))


def main(args: Optional[Sequence[str]] = None) -> int:
    """Console script ``sim`` (``ros2 run pma_epsmc sim``)."""
    return common.main_for(SimNode, args)
