"""
The ``controller`` node: one control law on the joint_state stream, made safe.

The node only translates: each ``joint_state`` sample is checked
(:mod:`pma_epsmc.control.safety`), handed with the current reference
(:mod:`pma_epsmc.control.trajectory`, its motion bounded by
:mod:`pma_epsmc.control.motionlimit`) to a core
:class:`~pma_epsmc.control.laws.base.Controller`,
and the shaped command goes out on ``pressure_command`` stamped with the
sample's stamp.  Samples, references and limits are in joint units; the law,
its model, its gains and ``~/state`` in the muscle's, behind the transmission
``joint.*`` (:mod:`pma_epsmc.control.transmission`).  ros2_control's topic-based
hardware drives it on ``joint_command`` (sensor_msgs/JointState).  Parameters
(gains of every law, ``loop.``, ``safety.``, ``model.``, ``joint.``) are the spec
dataclasses of the core, declared through :mod:`pma_epsmc.nodes.params`; live
changes apply between two samples, atomically, and a switch of ``controller`` is
bumpless.  The law's command passes the interaction limits ``interaction.*``
(:mod:`pma_epsmc.control.interaction`) before the supervisor shapes it.

An antagonistic pair (``pair.enabled``): the law runs on the joint's model as
on one muscle, its command is split into the two valves' pressures at the
co-contraction level (``pair.*``, a live parameter, and the ``co_contraction``
topic; changes are rate limited, so bumpless) by
:class:`~pma_epsmc.control.allocation.PairSplit`, and each valve's pressure
goes through the supervisor's shaping (soft limit, rate limit, clamp; e-stop,
timeout and oscillation vent both) out on ``pressure_command/agonist`` and
``pressure_command/antagonist`` instead of ``pressure_command``.

Topics, services and QoS: docs/ros-interface.md.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.control.allocation import AllocationSpec, PairSplit, within
from pma_epsmc.control.interaction import check_workspace, InteractionConfig, InteractionLimiter
from pma_epsmc.control.laws import Controller, LoopConfig, make, REGISTRY
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.motionlimit import MotionLimiter
from pma_epsmc.control.reference import RefSample
from pma_epsmc.control.safety import (
    check_reference,
    check_sample,
    check_stamp,
    SafetyConfig,
    SafetyMode,
    Supervisor,
)
from pma_epsmc.control.trajectory import SetpointStream, StreamClock, Trajectory
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.control.watchdog import ReferenceWatchdog
from pma_epsmc.nodes import common
from pma_epsmc.nodes.common import (
    diagnostics,
    EVENT_QOS,
    now_ns,
    PAIR_COMMANDS,
    SAMPLE_PUB,
    SAMPLE_SUB,
    to_sec,
    Window,
)
from pma_epsmc.nodes.params import Params
from pma_epsmc.nodes.trajectory_intake import TrajectoryIntake
from pma_epsmc.params.nodes import ControllerFiles, ControllerNodeConfig, parameter_groups
from pma_epsmc.params.shipped import CONTROLLER_NODE

#: Default node name; shipped parameter files use ``/**/controller``.
NODE_NAME = CONTROLLER_NODE

#: Names (in order) of the values published on ``~/state``.
STATE_FIELDS = (
    "xd", "vd", "ad", "proxy", "s_p", "s_x", "error", "u_unsat", "u", "x_hat", "v_hat",
    "command",
)

#: The sensor watchdog is due this fraction of a period after ``sensor_timeout`` of silence:
#: just after (the timeout has surely passed, on any clock), leaving the rest of the
#: period of the stated bound (``sensor_timeout`` + one period) to publish the vent.
WATCHDOG_MARGIN = 0.01

#: On the steady clock the watchdog's timer ticks this long before the vent is due [s] (at
#: most a quarter of the timeout) and the tick waits for the due instant on the CPU, taking
#: any sample that comes meanwhile: the timer's wake-up lag (p99 0.2 ms, worst 3-5 ms seen on
#: the 2-core VM under load, SCHED_FIFO) then does not delay the vent. Not under sim time,
#: whose clock cannot move while a callback waits.
WATCHDOG_LEAD = 0.005

#: Serialized bytes a ``reference_trajectory`` may take per allowed point (one joint with
#: positions, velocities, accelerations and efforts: 72 in either CDR encoding), and once
#: for its header and joint names; a larger message is rejected unread.
POINT_BYTES, HEADER_BYTES = 72, 1024

#: The name of the node that takes ``reference_trajectory`` for a controller (its child
#: process, :mod:`pma_epsmc.nodes.trajectory_intake`): the controller's name and this.
INTAKE_SUFFIX = "_trajectory_intake"

_LEVEL = {SafetyMode.RUNNING: DiagnosticStatus.OK, SafetyMode.TIMEOUT: DiagnosticStatus.ERROR,
          SafetyMode.ESTOP: DiagnosticStatus.ERROR, SafetyMode.OSCILLATION: DiagnosticStatus.ERROR}


class ControllerNode(Node):
    """EPSMC (or another law) on the ``joint_state`` stream; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.params = params = Params(self)
        files = params.declare("", ControllerFiles(), key="files")
        groups, self.model_source = parameter_groups(files)
        for prefix, defaults, key in groups:
            params.declare(prefix, defaults, key=key)
        self.cfg: ControllerNodeConfig = params.get("node")
        self.loop: LoopConfig = params.get("loop.")
        self.safety: SafetyConfig = params.get("safety.")
        self.model: PmaModel = params.get("model.")
        self.joint: Transmission = params.get("joint")
        _check_covers(self.joint, self.safety)
        self.interaction_cfg: InteractionConfig = params.get("interaction.")
        check_workspace(self.interaction_cfg, self.safety)
        self.pair_spec: AllocationSpec = params.get("pair")
        #: The split of the law's command into the pair's two pressures; None: one muscle.
        self.split: Optional[PairSplit] = (
            PairSplit(self.pair_spec, self.loop.p_min, self.loop.p_max)
            if params.get("pair_switch").enabled else None
        )
        self.gains: dict[str, Any] = {name: params.get(name) for name in REGISTRY}
        self.ctrl: Controller = self._build(self.cfg.controller, self.loop, self.model)
        self.sup = Supervisor(
            self.safety, self.loop.p_min, self.loop.p_max, enabled=self.cfg.enable_on_start,
            period=self.loop.nominal_dt, rising=self.joint.rising,
            valves=1 if self.split is None else 2,
        )
        self.stream = SetpointStream(
            self.cfg.reference_bandwidth_hz, self.loop.nominal_dt, self.cfg.reference_horizon
        )
        self.stream_clock = StreamClock(max_age=self.cfg.reference_horizon)
        self.trajectory: Optional[Trajectory] = None
        self.ref_watch = ReferenceWatchdog()
        #: What the law follows: the reference, its motion within safety.v_max and a_max.
        self.limiter = MotionLimiter()
        #: What the law's command may do to the person: interaction.* (before the supervisor).
        self.interaction = InteractionLimiter(
            self.interaction_cfg, self.model, self.joint, self.loop.p_min, self.loop.p_max,
            self.loop.nominal_dt,
        )
        self._interaction_events = 0
        params.start(check=self._check)

        self.steady = common.steady_clock()
        #: The supervisor's time base: steady, or sim time under ``use_sim_time`` (lockstep:
        #: a stalled host is not a sensor fault; the sample stream stopping stops time).
        sim_time = self.get_parameter("use_sim_time").value
        self.watch_clock = self.get_clock() if sim_time else self.steady
        self._lead_max = 0.0 if sim_time else WATCHDOG_LEAD
        self.rejected: dict[str, int] = {}
        self.samples = 0
        self.compute_us = Window()
        self.stamp_to_publish_us = Window()
        self._t_last: Optional[float] = None
        self._y_last: Optional[float] = None
        #: ROS time the watchdog found the stream silent; older samples cannot end the fault.
        self._fault_stamp: Optional[float] = None
        topics = ("pressure_command",) if self.split is None else PAIR_COMMANDS
        #: The last answer of each valve (a resent sample gets them again).
        self._answers = [FluidPressure() for _ in topics]
        for answer in self._answers:
            answer.header.frame_id = self.cfg.joint_name
        self._state = JointState(name=list(STATE_FIELDS))
        self._rate_count = 0
        self._rate_t = self._now()
        self.loop_rate_hz = 0.0

        self.pub_commands = [self.create_publisher(FluidPressure, t, SAMPLE_PUB) for t in topics]
        self.pub_state = self.create_publisher(JointState, "~/state", SAMPLE_PUB)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", EVENT_QOS)
        self._samples = self.create_subscription(
            JointState, "joint_state", self._on_sample, SAMPLE_SUB
        )
        self.create_subscription(JointTrajectoryPoint, "reference", self._on_point, SAMPLE_SUB)
        # taken by a child process: a message of any size costs this process one bounded read
        self.intake = TrajectoryIntake(
            self.resolve_topic_name("reference_trajectory"), self.context.get_domain_id(),
            f"{self.get_name()}{INTAKE_SUFFIX}", self.get_namespace(), self._trajectory_bytes(),
            on_restart=lambda: self.get_logger().error(
                "the trajectory intake process exited: restarted (trajectories sent "
                "meanwhile were lost)"
            ),
        )
        self.create_subscription(Bool, "estop", self._on_estop, EVENT_QOS)
        self.create_subscription(JointState, "joint_command", self._on_joint_command, SAMPLE_SUB)
        if self.split is not None:
            self.create_subscription(
                FluidPressure, "co_contraction", self._on_co_contraction, EVENT_QOS
            )
        self.create_service(SetBool, "~/enable", self._on_enable)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self._watchdog = None
        self._watch_after = self._watch_due = self._lead = 0.0
        #: The other joints' controllers in this process (:mod:`pma_epsmc.nodes.joints`),
        #: which the watchdog's wait for its due instant keeps answering.
        self.peers: list[ControllerNode] = []
        #: Latest and longest sensor-loss vent after ``sensor_timeout`` of silence [s].
        self.vent_late = self.vent_late_max = 0.0
        self._arm_watchdog()
        self.create_timer(self.cfg.diagnostics_period, self._publish_diagnostics,
                          clock=self.steady)
        self.get_logger().info(
            f"{self.cfg.controller} on joint_state; model from {self.model_source}"
        )

    def destroy_node(self) -> None:
        """Stop the trajectory intake process, then destroy the node."""
        self.intake.close()
        super().destroy_node()

    def _now(self) -> float:
        """Time of the supervisor's clock [s]."""
        return self.watch_clock.now().nanoseconds * 1e-9

    # --- parameters -------------------------------------------------------------------

    def _build(self, name: str, loop: LoopConfig, model: PmaModel,
               gains: Optional[Mapping[str, Any]] = None) -> Controller:
        gains = self.gains if gains is None else gains
        return make(name, gains[name], loop, model)

    def _check(self, cand: Mapping[str, Any]) -> None:
        """Reject a batch the laws would not accept (cross-field gain rules)."""
        for name in REGISTRY:
            self._build(name, cand["loop."], cand["model."], gains=cand)
        check_workspace(cand["interaction."], cand["safety."])
        loop = cand["loop."]
        within(cand["pair"], loop.p_min, loop.p_max)

    def _take_params(self, t: Optional[float], y: Optional[float]) -> None:
        """Apply the parameter changes accepted since the last call (sample ``t``, ``y``)."""
        changed = self.params.take()
        if changed:
            self._apply(changed, t, y)

    def _apply(self, changed: Mapping[str, Any], t: Optional[float], y: Optional[float]) -> None:
        """Take accepted parameter changes between two samples (or on the watchdog)."""
        rebuild = False
        if "node" in changed:
            new = changed["node"]
            rebuild = new.controller != self.cfg.controller
            self.cfg = new
        if "loop." in changed or "model." in changed:
            self.loop = changed.get("loop.", self.loop)
            self.model = changed.get("model.", self.model)
            rebuild = True
        if "pair" in changed or "loop." in changed:
            new = changed.get("pair", self.pair_spec)
            if self.split is not None:
                self.split.configure(new, self.loop.p_min, self.loop.p_max)
                if new.p0 != self.pair_spec.p0:
                    self.split.allocator.set_level(new.p0)
            self.pair_spec = new
        for name in REGISTRY:
            if name in changed:
                self.gains[name] = changed[name]
                if name == self.ctrl.name and not rebuild:
                    self.ctrl.set_gains(changed[name])
        if "safety." in changed or "loop." in changed:
            old = self.safety.sensor_timeout
            self.safety = changed.get("safety.", self.safety)
            self.sup.configure(self.safety, self.loop.p_min, self.loop.p_max)
            if self.safety.sensor_timeout != old:
                self._arm_watchdog()
            if self._trajectory_bytes() != self.intake.limit:
                self.intake.set_limit(self._trajectory_bytes())
        if {"interaction.", "loop.", "model."} & set(changed):
            self.interaction_cfg = changed.get("interaction.", self.interaction_cfg)
            self.interaction.configure(
                self.interaction_cfg, self.model, self.loop.p_min, self.loop.p_max
            )
        if rebuild:
            running = self.ctrl.started
            skipped = self.ctrl.skipped
            self.ctrl = self._build(self.cfg.controller, self.loop, self.model)
            self.ctrl.skipped = skipped  # the node's count, across rebuilds and switches
            if running and t is not None and y is not None:
                self.ctrl.reset(t, y, self._applied())  # bumpless: from the applied command

    # --- inputs -----------------------------------------------------------------------

    def _reject(self, reason: str) -> None:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1

    def _position(self, msg: JointState) -> tuple[Optional[float], Optional[float], str]:
        """``(y, v or None, "")`` of our joint in a sample, or ``(None, None, reason)``."""
        pos, names = msg.position, msg.name
        joint = self.cfg.joint_name
        if joint:
            if joint not in names:
                return None, None, "joint not in sample"
            if len(pos) != len(names):
                return None, None, "wrong-length arrays"
            i = names.index(joint)
        else:
            if len(pos) != 1 or len(names) > 1:
                return None, None, "wrong-length arrays"
            i = 0
        vel = msg.velocity
        if len(vel) not in (0, len(pos)) or len(msg.effort) not in (0, len(pos)):
            return None, None, "wrong-length arrays"
        if vel and not math.isfinite(vel[i]):
            return None, None, "non-finite velocity"
        v = vel[i] if vel and self.cfg.use_measured_velocity else None
        return pos[i], v, ""

    def _on_sample(self, msg: JointState) -> None:
        """One control period: check, run the law, shape and publish the command."""
        t0 = now_ns(self.steady)
        y, v_meas, reason = self._position(msg)
        stamp = to_sec(msg.header.stamp)
        if not reason:
            if self._t_last is not None and stamp == self._t_last:
                # The same sample again (a lockstep resend): answer it again.
                self._poll_watchdog()
                self._publish_answers()
                self._reject("duplicate sample")
                return
            now_ros = now_ns(self.get_clock()) * 1e-9
            reason = (check_stamp(self.safety, stamp, now_ros, self._t_last)
                      or check_sample(self.safety, y))
        if reason:
            self._reject(reason)
            self._poll_watchdog()  # a flood of bad samples cannot hold the watchdog off
            return
        if self._fault_stamp is not None:
            if stamp <= self._fault_stamp:  # queued before the fault: not the stream resuming
                self._reject("sample older than the sensor fault")
                self._poll_watchdog()
                return
            self._fault_stamp = None
        x, v_x = self._to_muscle(y, v_meas)  # the law's units, behind the transmission
        self._take_params(stamp, x)
        now = self._now()
        self._t_last, self._y_last = stamp, x
        trips = self.sup.oscillations
        restart = self.sup.sample(now, x)
        if self.sup.oscillations != trips:
            self.get_logger().error(
                f"oscillation: vented, law disabled, latched until ~/reset: "
                f"{self.sup.oscillation_reason}"
            )
        self._watchdog.reset()
        self._watch_due = now + self._watch_after
        ctrl = self.ctrl
        if restart:
            if not self.stream.started:
                self.stream.reset(y)
            self.limiter.restart()  # the set-point starts on the reference, as the law does
            self.interaction.restart()
            ctrl.reset(stamp, x, self._applied())
        u_law = None
        ref = None
        if self.sup.mode(now) == SafetyMode.RUNNING:
            stale = self.ref_watch.check(now_ros, self.cfg.reference_timeout)
            held = self._hold_reference(stamp) if stale else self._reference(stamp)
            ref = self.joint.reference_to_muscle(held)
            u_law = ctrl.update(stamp, x, ref, v_x)
        u = self._shape(now, u_law, y, x)
        for answer in self._answers:
            answer.header.stamp = msg.header.stamp
        self._publish_answers()
        if u_law is not None:
            ctrl.applied(u)  # the law's next period starts from what the valve got
        self.samples += 1
        self._rate_count += 1
        t1 = now_ns(self.steady)
        self.compute_us.add((t1 - t0) * 1e-3)
        self.stamp_to_publish_us.add(
            (now_ns(self.get_clock()) * 1e-9 - stamp) * 1e6
        )
        if ref is not None and self.samples % self.cfg.state_decimation == 0:
            self._publish_state(msg, ref, u)
        self._take_trajectory()  # after the answer: its cost delays no command of this sample

    def _shape(self, now: float, u_law: Optional[float], y: Optional[float],
               x: Optional[float] = None) -> float:
        """
        Shape the law's command (None: it did not run) into the answers; return it, law units.

        ``y`` is the sample (None: none), ``x`` the position in muscle space
        the law ran on (with ``u_law``).

        The interaction limits act on the law's command first.  One muscle:
        the supervisor's command, then the torque band once more (after the
        rate limit).  A pair: the limited command split into the two
        pressures, each shaped by the supervisor; returned as the law's
        command those amount to.
        """
        out = None if u_law is None else self.interaction.step(
            now, u_law, self._applied(), x, self.ctrl.v_hat)
        if self.split is None:
            u = self.sup.command(now, None if out is None else out.u, y)
            if out is not None and (out.lo > self.loop.p_min or out.hi < self.loop.p_max):
                u = self.sup.limiter.clamp(out.lo, out.hi)  # torque band, after the rate limit
            self._answers[0].fluid_pressure = u
        else:
            targets = None if out is None else self.split(now, out.u)
            for answer, p in zip(self._answers, self.sup.commands(now, targets, y)):
                answer.fluid_pressure = p
            u = self._applied()
        if out is not None:
            self._interaction_reacted()
        return u

    def _interaction_reacted(self) -> None:
        """After an interaction step: a vent latches the law off; a new episode is logged."""
        if self.interaction.latched:
            self.sup.enable(False)  # vented: the law waits for ~/reset and ~/enable
        events = self.interaction.events
        if events != self._interaction_events:
            self._interaction_events = events
            reaction = self.interaction_cfg.reaction
            log = self.get_logger()
            (log.error if reaction == "vent" else log.warning)(
                f"interaction limit ({reaction}): {self.interaction.reason}",
                throttle_duration_sec=1.0,
            )

    def _applied(self) -> float:
        """Return the command in force in the law's units (a pair: its two pressures' worth)."""
        if self.split is None:
            return self.sup.applied
        return self.split.law_command(*self.sup.applied_all)

    def _publish_answers(self) -> None:
        for pub, answer in zip(self.pub_commands, self._answers):
            pub.publish(answer)
        self.sup.handed_out(self._now())  # the rate limit counts from here, not the shaping

    def _to_muscle(self, y: float, v: Optional[float]) -> tuple[float, Optional[float]]:
        """Return a checked joint-space sample (position, velocity or None) in muscle space."""
        if self.joint.identity:
            return y, v
        x, v_x, _ = self.joint.to_muscle(y, 0.0 if v is None else v)
        return x, None if v is None else v_x

    def _reference(self, t: float) -> RefSample:
        """
        Return the set-point the law follows at sample time ``t``, in joint units.

        The reference there, checked, its motion limited to ``safety.v_max``
        and ``a_max`` (:class:`~pma_epsmc.control.motionlimit.MotionLimiter`).
        """
        raw = self.trajectory(t) if self.trajectory is not None else self.stream.sample(t)
        ref, note = check_reference(self.safety, raw)
        if note:
            self._reject(note)
        if ref is None:
            ref = RefSample(self.joint.to_joint(self.ctrl.x_hat).q)
        out = self.limiter.step(t, ref, self.safety)
        if out is not ref:
            self._reject("reference motion limited")
        return out

    def _hold_reference(self, t: float) -> RefSample:
        """
        Hold the set-point at rest where it is at ``t`` (the reference watchdog fired).

        Return the set-point at ``t`` (:meth:`_reference`, taken once: its
        checks count once); the stream holds at its position from then on.
        """
        ref = self._reference(t)
        self.trajectory = None
        self.stream.reset(ref.x)
        self.get_logger().warning(
            f"no reference for {self.cfg.reference_timeout:g} s: holding at {ref.x:g}"
        )
        return ref

    def control_first(self) -> None:
        """
        Before any other input: a sample waiting, then the watchdog if it is due.

        The executor runs callbacks in the order their messages came, so a
        flood on any input would queue the samples and the watchdog's timer
        behind it: the command path would stall and the vent come late. Each
        other input's callback first takes the sample waiting (if any; its own
        callback then finds none) and runs the watchdog when due, so neither
        waits for more than one callback, whatever the queue holds.
        """
        handle = self._samples.handle
        with handle:
            taken = handle.take_message(JointState, False)
        if taken is not None:
            self._on_sample(taken[0])
        self._poll_watchdog()

    def _on_point(self, msg: JointTrajectoryPoint) -> None:
        """Take a streamed set-point: positions (and, if given, velocities, accelerations)."""
        self.control_first()
        n = len(msg.positions)
        if n != 1 or len(msg.velocities) > 1 or len(msg.accelerations) > 1 or (
            msg.accelerations and not msg.velocities
        ):
            self._reject("wrong-length arrays")
            return
        x = msg.positions[0]
        v = msg.velocities[0] if msg.velocities else None
        a = msg.accelerations[0] if msg.accelerations else None
        ref, note = check_reference(
            self.safety, RefSample(x, 0.0 if v is None else v, 0.0 if a is None else a)
        )
        if ref is None:
            self._reject(note)
            return
        if note:
            self._reject(note)
            if ref.x != x:  # clamped into the workspace: a set-point at rest there
                v = a = None
        if self.trajectory is not None and self.limiter.started:
            self.stream.reset(*self.limiter.output)  # the stream goes on from the set-point
        self.trajectory = None
        # placed at the time it was taken (its time_from_start), not when it got here
        t = self.stream_clock.place(self.get_clock().now().nanoseconds * 1e-9,
                                    to_sec(msg.time_from_start))
        self.stream.push(t, ref.x, None if v is None else ref.v, None if a is None else ref.a)
        self.ref_watch.fresh(self.get_clock().now().nanoseconds * 1e-9)

    def _trajectory_bytes(self) -> int:
        """Return the most serialized bytes a trajectory may take to be read at all."""
        return HEADER_BYTES + POINT_BYTES * self.safety.max_trajectory_points

    def _take_trajectory(self) -> None:
        """
        Take what the trajectory intake has: at most one trajectory, and its rejections.

        Called after each sample's answer and before each status: the intake
        process took the message off DDS and checked its size; reading a
        trajectory here costs the loop in proportion to its points, so one
        at a time, between two samples.
        """
        data, too_large = self.intake.take()
        for _ in range(too_large):
            self._reject("bad trajectory: too large")
        if data is not None:
            self._on_trajectory(data)

    def _on_trajectory(self, data: bytes) -> None:
        """
        Take a whole trajectory (serialized); header.stamp zero means it starts on receipt.

        Reading a message stalls the control loop in proportion to its size:
        one bigger than ``safety.max_trajectory_points`` points of
        :data:`POINT_BYTES` is rejected before it is deserialised (by the
        intake process, and here again against the limit in force now), one
        with more points after.
        """
        if len(data) > self._trajectory_bytes():
            self._reject("bad trajectory: too large")
            return
        try:
            self.trajectory = self._trajectory(deserialize_message(data, JointTrajectory))
        except ValueError as exc:
            self._reject(f"bad trajectory: {exc}")
            return
        self.ref_watch.fresh(self.trajectory.end)

    def _trajectory(self, msg: JointTrajectory) -> Trajectory:
        """Return the core trajectory of our joint in ``msg``; raise ValueError why not."""
        joint = self.cfg.joint_name
        names = list(msg.joint_names)
        if joint and names:
            if joint not in names:
                raise ValueError("joint not in trajectory")
            i = names.index(joint)
        elif len(names) > 1:
            raise ValueError("several joints and no joint_name set")
        else:
            i = 0
        width = max(len(names), 1)
        now = self.get_clock().now().nanoseconds * 1e-9
        start = to_sec(msg.header.stamp) or now
        if not msg.points:
            raise ValueError("no points")
        if len(msg.points) > self.safety.max_trajectory_points:
            raise ValueError("too many points")
        if start + to_sec(msg.points[-1].time_from_start) < now:
            raise ValueError("trajectory in the past")
        if start > now + self.safety.max_trajectory_lead:
            raise ValueError("trajectory starts too far ahead")
        times, xs, vs, accs = [], [], [], []
        for p in msg.points:
            if len(p.positions) != width or len(p.velocities) not in (0, width) or len(
                p.accelerations
            ) not in (0, width):
                raise ValueError("wrong-length arrays")
            times.append(start + to_sec(p.time_from_start))
            xs.append(p.positions[i])
            vs.append(p.velocities[i] if p.velocities else None)
            accs.append(p.accelerations[i] if p.accelerations else None)
        x = np.array(xs)
        x_in = x[np.isfinite(x)]  # non-finite ones are Trajectory's to reject
        if np.any(x_in < self.safety.x_min) or np.any(x_in > self.safety.x_max):
            raise ValueError("positions outside the workspace")
        have_v = all(v is not None for v in vs)
        have_a = have_v and all(a is not None for a in accs)
        return Trajectory(times, x, vs if have_v else None, accs if have_a else None)

    def _on_joint_command(self, msg: JointState) -> None:
        """Take a ros2_control command: our joint's set-point, as a ``reference`` point."""
        point, reason = command_point(msg, self.cfg.joint_name)
        if point is None:
            self._reject(reason)
            self.control_first()
            return
        self._on_point(point)

    def _on_co_contraction(self, msg: FluidPressure) -> None:
        """Take a co-contraction level [Pa]: the level in force moves there at pair.p0_rate."""
        try:
            self.split.allocator.set_level(msg.fluid_pressure)
        except ValueError:
            self._reject("non-finite co-contraction")

    def _on_estop(self, msg: Bool) -> None:
        """E-stop: vent at once and latch (also disables the law) until ~/reset."""
        if not msg.data:
            self.control_first()
            return
        self.sup.estop(self._now())
        self.sup.enable(False)
        self._publish_safe()
        self.get_logger().error("e-stop: vented, latched until ~/reset")

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        self.control_first()
        on = bool(request.data)
        why = ("interaction vent latched: call reset first" if on and self.interaction.latched
               else self.sup.enable(on))
        response.success = not why
        response.message = why or ("enabled" if request.data else "disabled")
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        self.control_first()
        self.sup.reset()
        self.interaction.reset()
        mode = self.sup.check(self._now())
        response.success = mode not in (SafetyMode.ESTOP, SafetyMode.TIMEOUT)
        response.message = f"latches cleared; mode {mode}"
        return response

    # --- outputs ----------------------------------------------------------------------

    def _arm_watchdog(self) -> None:
        """
        (Re)create the sensor watchdog: due just after ``sensor_timeout`` of silence.

        Its timer ticks every half of that less the lead (each accepted sample
        restarts it), the second tick :data:`WATCHDOG_LEAD` before the due
        instant; while the fault lasts the safe command goes out again every
        tick; input callbacks run it too when it is due (:meth:`_poll_watchdog`).
        """
        if self._watchdog is not None:
            self.destroy_timer(self._watchdog)
        self._watch_after = self.safety.sensor_timeout + WATCHDOG_MARGIN * self.loop.nominal_dt
        self._lead = min(self._lead_max, self._watch_after / 4)
        self._watch_due = self._now() + self._watch_after
        self._watchdog = self.create_timer((self._watch_after - self._lead) / 2,
                                           self._on_watchdog, clock=self.watch_clock)

    def _on_watchdog(self) -> None:
        """Tick of the watchdog's timer: within the lead of the due instant, wait for it."""
        if 0.0 < self._watch_due - self._now() <= self._lead:
            self._await_due()
        self._poll_watchdog()

    def _await_due(self) -> None:
        """
        Wait on the CPU until the vent is due; a sample accepted meanwhile ends the wait.

        Meanwhile it answers every joint of the process (:attr:`peers`): their
        samples waiting, their watchdogs when due.
        """
        due = self._watch_due
        while self._watch_due == due:  # until it vented, or a sample moved it
            for node in (self, *self.peers):
                node.control_first()

    def _poll_watchdog(self) -> None:
        """Run the sensor watchdog if it is due (its timer, and every input, ask)."""
        now, due = self._now(), self._watch_due
        if now < due:
            return  # a sample came since, or it ran already
        self._watch_due = now + (self._watch_after - self._lead) / 2  # its next tick: no wait
        self._watchdog.reset()  # its next tick then, whoever ran it now
        # Limits tightened while the stream is silent apply to what the watchdog publishes.
        self._take_params(self._t_last, self._y_last)
        mode = self.sup.check(self._now())
        found = mode == SafetyMode.TIMEOUT and self._fault_stamp is None
        if found:
            self._fault_stamp = self.get_clock().now().nanoseconds * 1e-9
        if mode in (SafetyMode.TIMEOUT, SafetyMode.ESTOP, SafetyMode.OSCILLATION):
            self._publish_safe()
        if found:
            self._time_vent(due - self._watch_after, now - due)
            self.get_logger().warning(
                f"no sample for sensor_timeout ({self.safety.sensor_timeout * 1e3:g} ms): "
                f"vented; the law restarts on the next sample stamped after this"
            )

    def _time_vent(self, silent_since: float, tick_late: float) -> None:
        """Record how long after the timeout the sensor-loss vent went out; warn if late."""
        self.vent_late = self._now() - silent_since - self.safety.sensor_timeout
        self.vent_late_max = max(self.vent_late_max, self.vent_late)
        if self.vent_late > self.loop.nominal_dt:
            self.get_logger().warning(
                f"sensor-loss vent {self.vent_late * 1e3:.2f} ms after the timeout (stated: "
                f"within one period, {self.loop.nominal_dt * 1e3:g} ms); the watchdog ran "
                f"{tick_late * 1e3:.2f} ms after its due"
            )

    def _publish_safe(self) -> None:
        """Publish the safe command now (no sample to answer: stamped with the clock)."""
        now = self._now()
        stamp = self.get_clock().now().to_msg()
        # A resend of the last sample must get the vent, not the command from before it.
        self._shape(now, None, None)
        for pub, answer in zip(self.pub_commands, self._answers):
            msg = FluidPressure(fluid_pressure=answer.fluid_pressure)
            msg.header.stamp = stamp
            msg.header.frame_id = self.cfg.joint_name
            pub.publish(msg)

    def _publish_state(self, sample: JointState, ref: RefSample, command: float) -> None:
        s = self.ctrl.state()
        values = dict(s, xd=ref.x, vd=ref.v, ad=ref.a, command=command)
        msg = self._state
        msg.header.stamp = sample.header.stamp
        msg.position = [float(values[k]) for k in STATE_FIELDS]
        self.pub_state.publish(msg)

    def _publish_diagnostics(self) -> None:
        self._take_trajectory()  # its rejections are counted with no sample coming too
        now = self._now()
        mode = self.sup.check(now)
        span = now - self._rate_t
        if span > 0:
            self.loop_rate_hz = self._rate_count / span
        self._rate_count, self._rate_t = 0, now
        values = {
            "mode": mode.value,
            "controller": self.ctrl.name,
            "loop_rate_hz": f"{self.loop_rate_hz:.1f}",
            "compute_p50_us": f"{self.compute_us.percentile(50):.1f}",
            "compute_p99_us": f"{self.compute_us.percentile(99):.1f}",
            "stamp_to_command_p50_us": f"{self.stamp_to_publish_us.percentile(50):.1f}",
            "stamp_to_command_p99_us": f"{self.stamp_to_publish_us.percentile(99):.1f}",
            "samples": str(self.samples),
            "skipped_samples": str(self.ctrl.skipped),
            "sensor_timeouts": str(self.sup.timeouts),
            "sensor_vent_late_ms": f"{self.vent_late * 1e3:.3f}",
            "sensor_vent_late_max_ms": f"{self.vent_late_max * 1e3:.3f}",
            "estop_latched": str(self.sup.estopped).lower(),
            "oscillations": str(self.sup.oscillations),
            "oscillation_latched": str(self.sup.oscillating).lower(),
            "oscillation_reason": self.sup.oscillation_reason or "none",
            "saturated": str(self.ctrl.saturated).lower(),
            "reference": "trajectory" if self.trajectory is not None else "stream",
            "reference_timeouts": str(self.ref_watch.timeouts),
            "trajectory_intake_restarts": str(self.intake.restarts),
            "command_pa": f"{self._applied():.1f}",
            "model": self.model_source,
        }
        values.update(self.interaction.diagnostics())
        if self.split is not None:
            alloc = self.split.allocator
            p_ago, p_ant = self.sup.applied_all
            values.update({
                "command_agonist_pa": f"{p_ago:.1f}",
                "command_antagonist_pa": f"{p_ant:.1f}",
                "co_contraction_pa": f"{alloc.level:.1f}",
                "co_contraction_target_pa": f"{alloc.target:.1f}",
            })
        values.update({f"rejected: {k}": str(v) for k, v in sorted(self.rejected.items())})
        level, message = _LEVEL.get(mode, DiagnosticStatus.WARN), mode.value
        if mode == SafetyMode.OSCILLATION:
            message = f"{mode.value}: {self.sup.oscillation_reason}"
        if mode == SafetyMode.RUNNING and self.ref_watch.stale:
            level, message = DiagnosticStatus.WARN, f"{mode.value}; reference: timeout"
        if self.interaction.latched:
            level, message = DiagnosticStatus.ERROR, f"{mode.value}; interaction: vented"
        elif mode == SafetyMode.RUNNING and self.interaction.active:
            level = max(level, DiagnosticStatus.WARN)
            message = f"{message}; interaction: {', '.join(self.interaction.active)}"
        self.pub_diag.publish(diagnostics(
            self, self.ctrl.name, level, message, self.cfg.joint_name or "pma", values,
        ))


def _check_covers(joint: Transmission, safety: SafetyConfig) -> None:
    """Refuse a transmission that does not cover the workspace and the plausible samples."""
    lo, hi = joint.joint_range()
    if not lo <= min(safety.x_min, safety.y_min) <= max(safety.x_max, safety.y_max) <= hi:
        raise ValueError(
            f"joint.*: the transmission covers joint positions [{lo:g}, {hi:g}] only, not "
            "the whole of safety.x_min..x_max and safety.y_min..y_max"
        )


def command_point(msg: JointState, joint: str) -> tuple[Optional[JointTrajectoryPoint], str]:
    """
    Return our joint's set-point in a ``joint_command`` message, or ``(None, reason)``.

    Matched by name as ``joint_state`` samples are (``joint: ''``: the message's
    only joint).  ``position`` is required and ``velocity`` used where given;
    ``effort`` is ignored (docs/ros-interface.md says why).  The header stamp is
    the set-point's time, as a ``reference`` point's ``time_from_start`` is.
    """
    names = list(msg.name)
    if joint:
        if joint not in names:
            return None, "joint_command: joint not in command"
        i = names.index(joint)
    elif len(names) > 1:
        return None, "joint_command: several joints and no joint_name set"
    else:
        i = 0
    n = max(len(names), 1)
    if len(msg.position) != n or len(msg.velocity) not in (0, n) or len(msg.effort) not in (
        0, n
    ):
        return None, "joint_command: wrong-length arrays"
    stamp = msg.header.stamp
    point = JointTrajectoryPoint(
        positions=[msg.position[i]],
        time_from_start=Duration(sec=stamp.sec, nanosec=stamp.nanosec),
    )
    if msg.velocity:
        point.velocities = [msg.velocity[i]]
    return point, ""


def main(args: Optional[Sequence[str]] = None) -> int:
    """Console script ``controller`` (``ros2 run pma_epsmc controller``)."""
    return common.main_for(ControllerNode, args)
