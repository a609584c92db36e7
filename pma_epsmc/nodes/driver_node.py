"""
The ``driver`` node: real (or emulated) hardware on the same topics as the sim.

A lifecycle node (``rclpy.lifecycle``): *configure* opens the DAQ backend and
starts sampling (valve vented), *activate* enables the valve, *deactivate*,
*cleanup*, *shutdown* and *error* vent it.  With ``autostart: true`` it
configures and activates itself, for plain ``ros2 run``.

Per sample (paced by the hardware where the backend has a clock, otherwise
by a steady-clock loop): sensor volts -> checked position, published on
``joint_state`` (position in joint units, m or rad, through the transmission
``joint.*``; velocity is not measured, so left empty).  A
``pressure_command`` (gauge Pa) is written to the valve as it arrives, through
the driver's own limits and rate limit; each sample re-writes the current
command, so the rate limiter and the watchdog act even without new commands.
Commands that are not finite, or older than ``command_timeout`` by their
stamp, are dropped (counted on the diagnostics) and so do not feed the watchdog.

The valve is vented, and the reason reported on ``/diagnostics``, when the
node is not active, when no fresh command came for ``command_timeout``, on a
latched ``estop`` (std_msgs/Bool true), on an implausible sensor sample, on
any backend error, when the sampling thread stops (a bug) or a read of the
backend blocks beyond :meth:`DriverNode.stall_bound` (the executor times each
read: a read stuck in the device starves the watchdog), and on shutdown
or SIGINT/SIGTERM.  Faults and e-stops latch until ``~/reset`` (std_srvs/Trigger;
reopens a failed backend and restarts a stopped sampling thread); neither a
lifecycle transition nor a new *configure* clears them.  The one exception is
a backend that vented by itself (the serial board's own command timeout)
before any command was driven since activation, after which the valve is
re-armed (still vented).  What the backend warns of (a serial board that
refuses SLEW: only the driver's own rate limit then) is logged once, as a
warning, with the next status.  The valve is armed and written only while the
sampling thread (which runs the watchdog and the sensor checks) is alive.
Every one of these decisions is the pure
:class:`~pma_epsmc.driver.supervisor.DriverSupervisor`'s; this node holds the
messages, parameters, the sampling thread, the backend calls and the lock.

Calibration and watchdog parameters (``sensor.gain``, ``checks.*``,
``command_timeout``) can be changed only while the node is not active;
``sensor.offset`` (what ``~/zero`` sets) only while the valve is vented.
``~/zero`` (Trigger) sets x = 0 at the current, vented position and persists
it to ``zero_file``, reloaded at configure.  The valve's limits only tighten
live: ``limits.p_min`` is read-only, ``limits.p_max`` and ``limits.max_rate``
may only be lowered, and a valve above a lowered ``limits.p_max`` comes down
to it at ``limits.max_rate`` (:class:`~pma_epsmc.driver.chain.ValveChain`).
An accepted change is in force before ``set_parameters`` returns: the next
write, a sample's or a command's, uses it.

An antagonistic pair (``pair.enabled``): two valve channels (agonist,
antagonist) commanded on ``pressure_command/agonist`` and
``pressure_command/antagonist``, each through its own
:class:`~pma_epsmc.driver.chain.ValveChain` under the same limits, each with
its own command watchdog; every vent is of both
(:class:`~pma_epsmc.driver.supervisor.DriverSupervisor` with two channels).
It needs a backend with two valve outputs (``Backend.valve_channels``):
comedi with ``comedi.ao_channel2``, NI-DAQmx with ``nidaqmx.ao_channel2``, a
serial board whose INFO says two valves (``pma-epsmc emulate --pair``; the
``emulated`` backend starts that one with ``pair.enabled``); configure fails
on one with fewer (docs/wiring.md, "Antagonistic pair").

SIGKILL leaves no chance to vent: the serial board's firmware timeout does it
(``serial.firmware_timeout``); comedi and NI-DAQmx rigs need a hardware relief
valve or watchdog for the same guarantee (``docs/wiring.md``).
"""

from __future__ import annotations

import collections
import math
import sys
import threading
import time
from typing import Any, Callable, Mapping, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import Node as LifecycleNode
from rclpy.lifecycle import State, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from pma_epsmc.control.safety import SafetyMode
from pma_epsmc.driver.backend import Backend, BackendError, SelfVented
from pma_epsmc.driver.chain import load_zero, save_zero, SensorChain, ValveChain
from pma_epsmc.driver.config import DriverParams, make_backend
from pma_epsmc.driver.supervisor import DriverSupervisor
from pma_epsmc.nodes import common
from pma_epsmc.nodes.common import (
    diagnostics,
    EVENT_QOS,
    PAIR_COMMANDS,
    SAMPLE_PUB,
    SAMPLE_SUB,
    tighten_timer_slack,
    to_sec,
    Window,
)
from pma_epsmc.nodes.outbox import Outbox, Sender
from pma_epsmc.nodes.params import Params

NODE_NAME = "driver"

_LEVEL = {
    SafetyMode.RUNNING: DiagnosticStatus.OK, SafetyMode.DISABLED: DiagnosticStatus.OK,
    SafetyMode.WAITING: DiagnosticStatus.OK, SafetyMode.TIMEOUT: DiagnosticStatus.WARN,
    SafetyMode.ESTOP: DiagnosticStatus.ERROR, SafetyMode.FAULT: DiagnosticStatus.ERROR,
}


class DriverNode(LifecycleNode):
    """
    DAQ backend <-> ``joint_state`` / ``pressure_command``; see the module docstring.

    ``backend_factory`` builds the backend from the parameters at each
    configure (default :func:`~pma_epsmc.driver.config.make_backend`);
    ``clock`` is the steady clock [s] of the watchdog and of the pacing
    (default ``time.monotonic``); ``sender`` writes what the node publishes,
    from the thread of each topic's :class:`~pma_epsmc.nodes.outbox.Outbox`
    (default: rcl's write with the GIL released).  Tests pass their own of all three.
    """

    def __init__(
        self, *, backend_factory: Callable[[DriverParams], Backend] = make_backend,
        clock: Callable[[], float] = time.monotonic, sender: Optional[Sender] = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(kwargs.pop("node_name", NODE_NAME), **kwargs)
        self.params = Params(self)
        self.cfg: DriverParams = self.params.declare("", DriverParams(), key="driver")
        self._make_backend = backend_factory
        self._now = clock
        self.steady = common.steady_clock()
        self._lock = threading.RLock()
        self._backend: Optional[Backend] = None
        #: One valve chain per channel (agonist, antagonist for a pair), once open.
        self._valves: list[ValveChain] = []
        self.channels = 2 if self.cfg.pair.enabled else 1
        self._sensor = SensorChain(self.cfg.sensor, self.cfg.checks)
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self.state = "unconfigured"
        self.sup = DriverSupervisor(self.cfg.command_timeout, self.channels)
        self.counts = self.sup.counts  # the supervisor's events and the node's own
        self._written = False
        #: A command came too soon after the last one written: the next sample writes it.
        self._pending = False
        #: When a command last wrote each valve channel (a pair's two arrive together).
        self._t_command: dict[int, float] = {}
        self._readings: collections.deque[float] = collections.deque(
            maxlen=self.cfg.zero_samples
        )
        self.position = math.nan
        self.sensor_volts = math.nan
        self.intervals = Window()
        self.latency = Window()
        self._t_sample: Optional[float] = None
        #: When the sampling thread's current read began (None: not in a read).
        self._t_read: Optional[float] = None
        #: When the executor last checked the reads (:meth:`_check_sampling`), and when it
        #: last resumed from a hold of the whole process.
        self._t_checked = self._t_resumed = self._now()
        #: A sampling thread that outlived its release, blocked in a read (no reopen then).
        self._blocked: Optional[threading.Thread] = None
        self.params.start(self._check_params, self._apply_params)

        self._msg = JointState(name=[self.cfg.joint_name])
        # Published from an outbox thread per topic: a write blocked in the middleware holds
        # the GIL in rclpy, and with it the sampling thread (watchdog, heartbeat) if it wrote.
        self.pub_state = Outbox(
            self.create_lifecycle_publisher(JointState, "joint_state", SAMPLE_PUB),
            depth=1, name="driver-joint-state", send=sender,
        )
        self.pub_diag = Outbox(
            self.create_publisher(DiagnosticArray, "/diagnostics", EVENT_QOS),
            depth=16, name="driver-diagnostics", send=sender,
        )
        topics = ("pressure_command",) if self.channels == 1 else PAIR_COMMANDS
        for channel, topic in enumerate(topics):
            self.create_subscription(
                FluidPressure, topic, lambda msg, c=channel: self._on_command(msg, c), SAMPLE_SUB
            )
        self.create_subscription(Bool, "estop", self._on_estop, EVENT_QOS)
        self.create_service(Trigger, "~/zero", self._on_zero)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_timer(self.cfg.diagnostics_period, self.publish_diagnostics,
                          clock=self.steady)
        self.create_timer(STALL_CHECK_PERIOD, self._check_sampling, clock=self.steady)
        self.context.on_shutdown(self.release)  # rclpy.shutdown() in this process vents at once
        self.get_logger().info(f"driver on backend {self.cfg.backend}")
        if not self.pub_state.gil_free:
            self.get_logger().warning(
                "librcl not found loaded: publishing holds the GIL, and a blocked write "
                "holds the sampling thread with it"
            )
        if self.cfg.autostart and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    # --- lifecycle ----------------------------------------------------------------------

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Open the backend, load the zero file and start sampling with the valve vented."""
        try:
            self._open()
        except (BackendError, ValueError, OSError) as exc:
            self._set_fault(f"configure: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.state = "inactive"
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Enable the valve; it stays vented until a fresh pressure_command arrives."""
        with self._lock:
            self.sup.activate()
            self._arm()
        self.state = "active"
        return super().on_activate(state)

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Vent and disable the valve; sampling goes on."""
        with self._lock:
            self.sup.deactivate()
            self._vent()
        self.state = "inactive"
        return super().on_deactivate(state)

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Vent and close the backend."""
        self.release()
        self.state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        """Vent and close the backend."""
        self.release()
        self.state = "finalized"
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Vent and close the backend; back to unconfigured."""
        self.release()
        self.state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """Vent and release the hardware before the node goes (SIGINT, SIGTERM, exit)."""
        self.release()
        closed = [box.close(OUTBOX_CLOSE) for box in (self.pub_state, self.pub_diag)]
        if not all(closed):
            self.get_logger().warning(
                f"a publish still blocked in the middleware after {OUTBOX_CLOSE:.0f} s "
                "(the valve is vented)"
            )
        super().destroy_node()

    # --- backend ------------------------------------------------------------------------

    def _open(self) -> None:
        if self._blocked is not None and self._blocked.is_alive():
            raise BackendError("the last sampling thread is still blocked in a read of the "
                               "device: restart the driver")
        zero_file = self.cfg.zero_file
        offset = load_zero(zero_file) if zero_file else None
        if offset is not None:
            self.set_parameters([Parameter("sensor.offset", value=offset)])
            self.get_logger().info(f"sensor zero {offset:.5f} V from {zero_file}")
        backend = self._make_backend(self.cfg)
        backend.open()  # vented; a serial board says how many valves it drives only now
        if backend.valve_channels < self.channels:
            backend.close()
            raise BackendError(
                f"{backend.name} drives {backend.valve_channels} valve channel(s); "
                f"pair.enabled needs {self.channels}"
            )
        with self._lock:
            cfg = self.cfg
            backend.retune(cfg)  # changes accepted while it opened
            self._backend = backend
            self._valves = [ValveChain(cfg.valve, cfg.limits, backend.dac)
                            for _ in range(self.channels)]
            self._sensor = SensorChain(cfg.sensor, cfg.checks)
            self.sup.opened()
        self.get_logger().info(  # before sampling starts: a log's /rosout write holds the GIL
            f"{backend.name} open; valve DAC step {backend.dac.lsb * 1e3:.3f} mV, "
            f"{'hardware' if backend.paced else 'timer'}-paced"
        )
        self._stop.clear()
        self._t_sample = self._t_read = None
        self._thread = threading.Thread(target=self._loop, name="driver-sampling", daemon=True)
        self._thread.start()

    def release(self) -> None:
        """Vent, stop sampling and close the backend (idempotent)."""
        with self._lock:
            self.sup.deactivate()
            self._vent()
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(RELEASE_JOIN)
            if thread.is_alive():
                self._blocked = thread
        with self._lock:
            backend, self._backend = self._backend, None
        if backend is not None:
            try:
                backend.close()
            except BackendError as exc:
                self.get_logger().error(f"closing {backend.name}: {exc}")

    def _check_sampling(self) -> None:
        """
        Fault if a read of the backend has gone on for longer than :meth:`stall_bound`.

        The sampling thread's own timeouts run only when its read returns, and
        it runs the command watchdog and the sensor checks: a read blocked in
        the device or its kernel driver would starve them, so the executor
        times each read too (every :data:`STALL_CHECK_PERIOD`).  A check that
        comes late by more than :data:`STALL_HELD` (the whole process was held,
        e.g. a stopped or starved host) restarts the count from now: the thread
        gets its full bound to read the backlog.
        """
        now = self._now()
        if now - self._t_checked > STALL_HELD:
            self._t_resumed = now
        self._t_checked = now
        backend, began = self._backend, self._t_read
        if backend is None or began is None or self.sup.fault or not self._sampling():
            return
        reading = now - max(began, self._t_resumed)
        bound = self.stall_bound(backend)
        if reading > bound:
            self._set_fault(
                f"sampling stalled: a read of {backend.name} blocked for "
                f"{reading * 1e3:.0f} ms (bound {bound * 1e3:.0f} ms)", broken=True)

    def stall_bound(self, backend: Backend) -> float:
        """
        Return how long one read may take before sampling counts as stalled [s].

        Twice the backend's read timeout (else ``command_timeout``) plus a
        period, at least :data:`STALL_FLOOR`: a thread that is only held up
        (a loaded machine) is not a fault; a read that does not return is.
        """
        timeout = backend.read_timeout
        base = self.cfg.command_timeout if timeout is None else timeout
        return max(STALL_FLOOR, 2.0 * base + (backend.period or self.cfg.period))

    def _sampling(self) -> bool:
        """Whether the sampling thread (watchdog, sensor checks) is alive."""
        thread = self._thread
        return thread is not None and thread.is_alive()

    def _arm(self) -> None:
        """Enable the valve output if the supervisor allows it (lock held)."""
        if self.sup.arm(self._backend is not None and self._sampling()):
            try:
                self._backend.enable()
            except BackendError as exc:
                self._backend_error(exc)

    def _vent(self) -> None:
        """
        Vent and disable the valve output (lock held); a failure to vent is reported only.

        Tried even on a failed backend: a link that stopped delivering samples
        may still carry the VENT.
        """
        for valve in self._valves:
            valve.vent()
        if self._backend is not None:
            try:
                self._backend.vent()
            except BackendError as exc:
                self.counts["vent_errors"] += 1
                self.get_logger().error(f"venting through {self._backend.name} failed: {exc}")

    def _backend_error(self, exc: BackendError) -> None:
        self._set_fault(f"backend: {exc}", broken=True)

    def _set_fault(self, reason: str, broken: bool = False) -> None:
        """Latch a fault: vent, disable, report at once."""
        with self._lock:
            first = self.sup.fail(reason, broken)
            self._vent()
        if first:
            self.get_logger().error(f"vented: {reason}")
            self.publish_diagnostics()

    # --- sampling -----------------------------------------------------------------------

    def _loop(self) -> None:
        """Run the sampling thread: read, check, publish, drive; until stopped or failed."""
        backend = self._backend
        assert backend is not None
        why_not = tighten_timer_slack()  # a paced sleep wakes on time, not up to 50 us late
        if why_not:
            self.get_logger().warning(why_not)
        next_t = self._now()
        while not self._stop.is_set():
            if not backend.paced:
                next_t += self.cfg.period
                delay = next_t - self._now()
                if delay > 0.0:
                    time.sleep(delay)
                elif delay < -10 * self.cfg.period:
                    next_t = self._now()  # far behind: resynchronise, do not race
            try:
                self._t_read = self._now()
                v = backend.read_position_voltage()
                self._t_read = None
                self._on_sample(v, self._now())
            except SelfVented as exc:
                if not self._rearm_after(exc):
                    self._backend_error(exc)
                    return
            except BackendError as exc:
                self._backend_error(exc)
                return
            except Exception as exc:  # a bug or a dead context: vent, never leave it driven
                reason = f"sampling stopped: {exc!r}"
                if not self.context.ok():  # SIGINT/SIGTERM shut the context down
                    with self._lock:
                        self.sup.fail(reason, broken=True)
                        self._vent()
                    return
                self._set_fault(reason, broken=True)  # ~/reset reopens, restarting sampling
                return

    def _rearm_after(self, exc: SelfVented) -> bool:
        """Re-arm after the backend vented by itself, if the supervisor allows it."""
        with self._lock:
            rearmed = self.sup.self_vented()
            if rearmed:
                self._arm()
                rearmed = self.sup.armed
        if rearmed:
            self.get_logger().warning(f"{exc} before any command: re-armed")
        return rearmed

    def _on_sample(self, v: float, now: float) -> None:
        if self._t_sample is not None:
            self.intervals.add(now - self._t_sample)
        self._t_sample = now
        with self._lock:
            self.counts["samples"] += 1
            self.sensor_volts = v
            self._readings.append(v)
            assert self._valves
            reason = self._sensor.check(now, v, self._valves[0].pressure)
            if reason is not None:
                self._set_fault(f"sensor: {reason}")
                return
            self.position = self._sensor.position(v)
            if self.sup.active:
                msg = self._msg
                msg.header.stamp = self.get_clock().now().to_msg()
                msg.position = [self.cfg.joint.measure(self.position)]
                self.pub_state.publish(msg)
            if not self._written or self._pending:
                self._drive(now)
            self._written = self._pending = False

    # --- parameters ---------------------------------------------------------------------

    def _check_params(self, candidate: Mapping[str, Any]) -> None:
        """Refuse live changes the supervisor forbids now (see its ``check_change``)."""
        with self._lock:
            self.sup.check_change(self.cfg, candidate["driver"], self._now())

    def _apply_params(self, changed: Mapping[str, Any]) -> None:
        """
        Put an accepted change in force at once, before it is reported accepted.

        Under the lock, so every later write (a sample's or a command's) uses
        the new limits, and none is half old, half new.
        """
        cfg = changed["driver"]
        with self._lock:
            self.cfg = cfg
            self.sup.command_timeout = cfg.command_timeout
            for valve in self._valves:
                valve.set_limits(cfg.limits)
            self._sensor.calibration = cfg.sensor
            self._sensor.checks = cfg.checks
            if self._backend is not None:
                self._backend.retune(cfg)
            if self._readings.maxlen != cfg.zero_samples:
                self._readings = collections.deque(self._readings, maxlen=cfg.zero_samples)

    # --- the valve ----------------------------------------------------------------------

    def _drive(self, now: float) -> None:
        """Write the valve for ``now`` (lock held): the command, or vent if anything forbids."""
        if not self.sup.armed or not self._valves or self._backend is None:
            return
        if not self._sampling():  # no watchdog: never write (the loop's own failure vents)
            return
        mode, timed_out = self.sup.check(now)
        if mode == SafetyMode.RUNNING:
            volts = [v.command(p, now) for v, p in zip(self._valves, self.sup.commands)]
        else:
            volts = [v.vent() for v in self._valves]
        try:
            if self.channels == 1:
                self._backend.write_valve_voltage(volts[0])
            else:
                self._backend.write_valve_voltages(volts)
        except BackendError as exc:
            self._backend_error(exc)
        if timed_out:  # logged after the vent: the log's /rosout write holds the GIL
            self.get_logger().warning(
                f"no pressure_command for {self.cfg.command_timeout * 1e3:.0f} ms: vented"
            )

    # --- inputs -------------------------------------------------------------------------

    def _on_command(self, msg: FluidPressure, channel: int = 0) -> None:
        """
        Write a fresh, finite pressure command on ``channel`` now (through the limits), or soon.

        At once, unless one on this channel was written since the last sample less than half a
        period ago: then the next sample writes it (the newest command by
        then), so a flood of commands cannot flood the link (the board applies
        one code a period; frames beyond its pace only queue, until it
        acknowledges them too late and the driver faults).

        Its age is the driver's clock minus its stamp (the controller stamps
        each command with the sample it answers, so this is the loop's round
        trip); one older than ``command_timeout`` is stale and dropped, as a
        NaN or infinite one is.  A zero stamp (``ros2 topic pub``) has no age.
        """
        now = self._now()
        p = msg.fluid_pressure
        age = None
        stamp = to_sec(msg.header.stamp)
        if stamp > 0.0 and math.isfinite(p):
            age = self.get_clock().now().nanoseconds * 1e-9 - stamp
            self.latency.add(age)
        with self._lock:
            if self.sup.take_command(p, now, age, self.cfg.limits, channel):
                last = self._t_command.get(channel, -math.inf)
                if self._written and now - last < MIN_WRITE_INTERVAL * self.cfg.period:
                    self._pending = True
                else:
                    self._drive(now)
                    self._written = True
                    self._t_command[channel] = now

    def _on_estop(self, msg: Bool) -> None:
        if not msg.data:
            return
        with self._lock:
            self.sup.estop()
            self._vent()
        self.get_logger().error("e-stop: vented, latched until ~/reset")
        self.publish_diagnostics()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        """Clear the e-stop and fault latches; reopen a failed backend or stopped sampling."""
        if self.sup.needs_reopen(self._sampling()) and self.state in ("inactive", "active"):
            self.release()
            try:
                self._open()
            except (BackendError, ValueError, OSError) as exc:
                response.success, response.message = False, f"reopening failed: {exc}"
                return response
        with self._lock:
            self.sup.reset(self.state == "active")
            self._arm()
            response.success = not self.sup.fault
            response.message = self.sup.fault or f"latches cleared; {self.state}"
        return response

    def _on_zero(self, request: Trigger.Request, response: Trigger.Response):
        """Set x = 0 at the mean of the last samples, taken with the valve vented; persist it."""
        with self._lock:
            vented = self.sup.mode(self._now()) != SafetyMode.RUNNING and bool(self._valves)
            readings = list(self._readings)
        if not vented:
            response.success, response.message = False, "refused: valve is not vented"
            return response
        if len(readings) < (self._readings.maxlen or 1):
            response.success = False
            response.message = f"refused: {len(readings)} samples so far, zero_samples needed"
            return response
        offset = self._sensor.zeroed(sum(readings) / len(readings)).offset
        result = self.set_parameters([Parameter("sensor.offset", value=offset)])[0]
        if not result.successful:
            response.success, response.message = False, f"refused: {result.reason}"
            return response
        where = "not persisted (zero_file empty)"
        if self.cfg.zero_file:
            try:
                save_zero(self.cfg.zero_file, offset, f"{self.cfg.backend} {self.cfg.joint_name}")
                where = f"saved to {self.cfg.zero_file}"
            except OSError as exc:
                where = f"NOT saved: {exc}"
        response.success = True
        response.message = f"x = 0 at {offset:.5f} V; {where}"
        self.get_logger().info(response.message)
        return response

    # --- diagnostics --------------------------------------------------------------------

    def publish_diagnostics(self) -> None:
        """Publish the driver's status on ``/diagnostics`` now; log the backend's warnings."""
        if not self.context.ok():
            return
        backend = self._backend
        for text in backend.warnings() if backend is not None else ():
            self.get_logger().warning(text)
        now = self._now()
        with self._lock:
            sup = self.sup
            mode = sup.mode(now)
            reason = sup.vent_reason(now)
            backend = self._backend
            valve = self._valves[0] if self._valves else None
            period = (backend.period if backend else None) or self.cfg.period
            values: dict[str, Any] = {
                "state": self.state,
                "backend": self.cfg.backend,
                "valve": "driven" if not reason else "vented",
                "vent_reason": reason or "-",
                "fault": sup.fault or "-",
                "estop_latched": str(sup.estopped).lower(),
                "position_m": f"{self.position:.6f}",
                "sensor_v": f"{self.sensor_volts:.5f}",
                "sensor_offset_v": f"{self._sensor.calibration.offset:.5f}",
                "valve_v": f"{valve.volts:.4f}" if valve else "-",
                "pressure_written_pa": f"{valve.pressure:.0f}" if valve else "-",
                "command_age_s": f"{now - sup.command_t:.4f}",
                "period_p50_ms": f"{self.intervals.percentile(50) * 1e3:.3f}",
                "jitter_p99_us": f"{_jitter(self.intervals, period, 99) * 1e6:.0f}",
                "jitter_max_us": f"{_jitter(self.intervals, period, 100) * 1e6:.0f}",
                "command_latency_p50_us": f"{self.latency.percentile(50) * 1e6:.0f}",
                "command_latency_p99_us": f"{self.latency.percentile(99) * 1e6:.0f}",
            }
            if self.channels == 2 and valve is not None:
                for side, chain in zip(("agonist", "antagonist"), self._valves):
                    values[f"valve_v_{side}"] = f"{chain.volts:.4f}"
                    values[f"pressure_written_{side}_pa"] = f"{chain.pressure:.0f}"
            values.update({k: str(v) for k, v in sorted(self.counts.items())})
            boxes = (self.pub_state, self.pub_diag)
            values["publish_dropped"] = str(sum(box.dropped for box in boxes))
            values["publish_failed"] = str(sum(box.failed for box in boxes))
            if backend is not None:
                values.update({f"{backend.name}.{k}": str(v) for k, v in backend.status().items()})
            fault = sup.fault
        message = f"vented: {reason}" if reason else "driving the valve"
        if fault:
            message = f"vented: {fault}"
        self.pub_diag.publish(
            diagnostics(self, "driver", _LEVEL[mode], message, self.cfg.joint_name, values)
        )


#: How often the executor times the sampling thread's current read [s].
STALL_CHECK_PERIOD = 0.05
#: A check this late means the whole process was held: the read's time restarts [s].
STALL_HELD = 3 * STALL_CHECK_PERIOD
#: The least time a read may take before sampling counts as stalled [s] (a VM's host
#: stops a CPU for 100 ms now and then: BENCHMARKS.md section 10).
STALL_FLOOR = 0.5

#: How long releasing the backend waits for the sampling thread to end [s]; one still in
#: a read then is left (``~/reset`` refuses to reopen while it lives).
RELEASE_JOIN = 5.0

#: How long destroying the node waits for the outbox to write what is queued [s]: longer
#: than the 0.3-2 s writes held at a rig's start (BENCHMARKS.md section 10).
OUTBOX_CLOSE = 3.0

#: Between two samples, commands are written at most this fraction of ``period`` apart.
MIN_WRITE_INTERVAL = 0.5

#: The GIL switch interval of the driver process [s]: how long the sampling thread (the
#: sensor checks, the watchdog) can wait for the executor's thread to let it run; Python's
#: default, 5 ms, is five board periods.
SWITCH_INTERVAL = 1e-4


def _jitter(intervals: Window, period: float, q: float) -> float:
    """Percentile ``q`` of the sample intervals' distance from the nominal period [s]."""
    hi, lo = intervals.percentile(q), intervals.percentile(100 - q)
    return max(abs(hi - period), abs(period - lo))


def main(args: Optional[Sequence[str]] = None) -> int:
    """
    Console script ``driver`` (``ros2 run pma_epsmc driver``).

    Spins a SingleThreadedExecutor: the EventsExecutor of the Jazzy wheels
    busy-waits and does not return on shutdown, so SIGTERM would never reach
    :meth:`DriverNode.destroy_node`.  SIGINT/SIGTERM shut the context down
    at once (rclpy's own handlers), which vents (``context.on_shutdown``).
    The GIL switch interval is :data:`SWITCH_INTERVAL`.
    """
    sys.setswitchinterval(SWITCH_INTERVAL)
    return common.main_for(
        DriverNode, args, executor=SingleThreadedExecutor, shutdown_on_signal=True
    )
