"""
The driver node in lockstep: a backend the test steps, a fake clock, real DDS for the messages.

The node gets a :class:`StepBackend` (each read waits for the sample the test
feeds, or an error to raise) and a clock the test sets, so what the node
writes between two samples, and after a fault, is exact and no test waits on
time.  The behaviours that the state machine decides are tested without ROS
in ``test_driver_supervisor.py``; these check the node's wiring of them:
parameters in force at every write, faults of the sampling thread and of the
backend, the re-arm after the backend vented by itself, ``~/reset``, the
backend's warnings logged.
"""

import itertools
import math
import os
import queue
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rcl_interfaces.msg import Log
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosharness import TIMEOUT, wait_for
from sensor_msgs.msg import FluidPressure
from std_srvs.srv import Trigger

from pma_epsmc.driver.backend import Backend, BackendError
from pma_epsmc.driver.chain import Dac, ValveScale
from pma_epsmc.driver.serial_backend import BoardTimeout
from pma_epsmc.nodes import driver_node
from pma_epsmc.nodes.common import spin_until
from pma_epsmc.nodes.driver_node import DriverNode
from pma_epsmc.nodes.outbox import gil_free_sender

DOMAIN = 18
_NAMESPACES = (f"/driver_lockstep_{os.getpid()}_{k}" for k in itertools.count())
SCALE = ValveScale()
VENT_V = SCALE.v_lo
COMMAND_TIMEOUT = 0.05
#: Sensor volts at rest (x = 0 with the default calibration).
REST_V = 0.5


class StepBackend(Backend):
    """A hardware-paced backend whose every read returns (or raises) what the test feeds."""

    name = "step"
    paced = True
    #: Reads wait for the test's feed, not the device's: sampling never counts as stalled here.
    read_timeout = math.inf

    def __init__(self) -> None:
        super().__init__()
        self._feed: queue.Queue = queue.Queue()
        self.reads = 0  # reads begun
        self.taken = 0  # items fed and taken
        self.events: list[tuple[str, float]] = []  # ("enable" | "write" | "vent", volts)

    def open(self) -> None:
        self._dac = Dac(0.0, 5.0, 4095)

    def enable(self) -> None:
        self.events.append(("enable", VENT_V))

    def read_position_voltage(self) -> float:
        self.reads += 1
        item = self._feed.get(timeout=TIMEOUT)
        self.taken += 1
        if isinstance(item, BaseException):
            raise item
        return item

    def write_valve_voltage(self, volts: float) -> None:
        self.events.append(("write", volts))

    def vent(self) -> None:
        self.events.append(("vent", VENT_V))

    def close(self) -> None:
        pass

    def idle(self) -> bool:
        """Tell whether the sampling thread waits in a read for the next item."""
        return self.reads == self.taken + 1 and self._feed.empty()

    def feed(self, item) -> None:
        self._feed.put(item)

    def writes(self, since: int = 0) -> list[float]:
        """Return the volts written from event ``since`` on (vents included, as v_lo)."""
        return [v for kind, v in self.events[since:] if kind in ("write", "vent")]


class Rig:
    """
    The driver node on step backends and a fake clock, and a probe, on domain ``domain``.

    Each backend is a ``backend_cls``; the probe publishes the commands on
    ``topics`` (one per valve channel, :meth:`command`'s ``channel``).
    """

    def __init__(self, domain: int = DOMAIN, backend_cls: type = StepBackend,
                 topics: tuple[str, ...] = ("pressure_command",), sender=None,
                 **params) -> None:
        self.t = 0.0
        self.backends: list[StepBackend] = []
        self._backend_cls = backend_cls
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.ns = next(_NAMESPACES)
        values = dict(autostart=True, command_timeout=COMMAND_TIMEOUT, zero_file="", **params)
        self.driver = DriverNode(
            context=self.ctx, namespace=self.ns, backend_factory=self._backend,
            clock=lambda: self.t, sender=sender,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
        self.probe = rclpy.create_node("probe", context=self.ctx, namespace=self.ns)
        self.pubs = [self.probe.create_publisher(FluidPressure, t, 10) for t in topics]
        self.statuses: list[DiagnosticStatus] = []
        self.probe.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.statuses.extend(m.status), 100
        )
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.probe)
        self._stop = threading.Event()
        self.thread = threading.Thread(
            target=spin_until, args=(self.executor, self._stop, self.ctx), daemon=True
        )
        self.thread.start()
        self._sensor = itertools.count()

    def _backend(self, cfg) -> StepBackend:
        self.backends.append(self._backend_cls())
        return self.backends[-1]

    @property
    def backend(self) -> StepBackend:
        return self.backends[-1]

    def sample(self) -> None:
        """Feed one sample, near rest and never the same twice; wait until it is handled."""
        wait_for(self.backend.idle, "the sampling thread waiting for a sample")
        taken = self.backend.taken
        self.backend.feed(REST_V + 1e-5 * (next(self._sensor) % 100))
        wait_for(lambda: self.backend.taken > taken and self.backend.idle(), "sample handled")

    def fail_read(self, exc: BaseException) -> None:
        """Make the sampling thread's next read raise ``exc``; wait until it has taken it."""
        wait_for(self.backend.idle, "the sampling thread waiting for a sample")
        taken = self.backend.taken
        self.backend.feed(exc)
        wait_for(lambda: self.backend.taken > taken, "the read raised")

    def handled(self) -> int:
        counts = self.driver.counts
        return counts["commands"] + counts["commands_rejected"] + counts["commands_stale"]

    def command(self, p: float, written: bool = True, channel: int = 0) -> None:
        """
        Publish a pressure command on ``channel``, unstamped (no age); wait until the node took it.

        And, if ``written``, until the valve write it makes (the node counts a
        command before it writes it).
        """
        pub = self.pubs[channel]
        wait_for(lambda: pub.get_subscription_count() > 0, "pressure_command matched")
        n, events = self.handled(), len(self.backend.events)
        pub.publish(FluidPressure(fluid_pressure=p))
        wait_for(lambda: self.handled() > n and (not written or len(self.backend.events) > events),
                 "command handled")

    def error(self):
        """Return the newest ERROR status of the driver, or None."""
        errors = [s for s in self.statuses if s.level == DiagnosticStatus.ERROR]
        return errors[-1] if errors else None

    def reset(self):
        client = self.probe.create_client(Trigger, f"{self.ns}/driver/reset")
        wait_for(client.service_is_ready, "~/reset")
        future = client.call_async(Trigger.Request())
        wait_for(future.done, "~/reset answered")
        return future.result()

    def close(self) -> None:
        for backend in self.backends:
            backend.feed(BackendError("test over"))  # ends a sampling thread still waiting
        self._stop.set()
        self.thread.join(10.0)
        self.executor.shutdown()
        self.driver.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def make_rig():
    rigs = []

    def make(**params):
        rigs.append(Rig(**params))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


def driving(rig, p=2.0e5):
    """Drive the valve at ``p``: a command, then one second later (rate limit) another."""
    rig.sample()
    rig.command(p)
    rig.t += 1.0
    rig.command(p)
    assert rig.backend.writes()[-1] == pytest.approx(SCALE.volts(p), abs=2e-3)


# --- parameters in force at every write -------------------------------------------------


def test_a_command_after_a_lowered_p_max_is_written_within_it_before_any_sample(make_rig):
    rig = make_rig()
    driving(rig, 2.0e5)
    assert rig.driver.set_parameters([Parameter("limits.p_max", value=1.0e5)])[0].successful
    since = len(rig.backend.events)
    rig.t += 1.0  # the rate limit (2e7 Pa/s) lets the ceiling fall to 1e5 at once
    rig.command(3.0e5)
    written = rig.backend.writes(since)
    assert written and max(written) <= SCALE.volts(1.0e5)


def test_a_command_after_a_lowered_max_rate_rises_no_faster_before_any_sample(make_rig):
    rig = make_rig()
    driving(rig, 1.0e5)
    assert rig.driver.set_parameters([Parameter("limits.max_rate", value=1.0e4)])[0].successful
    since = len(rig.backend.events)
    rig.t += 1.0
    rig.command(3.0e5)
    written = rig.backend.writes(since)
    assert written and max(written) <= SCALE.volts(1.0e5 + 1.0e4 * 1.0) + 1e-9


def latched(rig, words):
    """Tell whether a fault saying ``words`` is reported, vented, and keeps commands out."""
    wait_for(rig.error, "an ERROR status")
    vented = rig.backend.writes()[-1] == VENT_V
    since = len(rig.backend.events)
    rig.command(2.0e5, written=False)
    kept_out = all(v == VENT_V for v in rig.backend.writes(since))
    return words in rig.error().message and vented and kept_out


# --- a flood of commands ----------------------------------------------------------------


def test_a_command_flood_between_two_samples_writes_one_frame_then_the_newest_at_the_sample(
        make_rig):
    """A flood wrote a frame per command (21 per board period): the link backlog faulted."""
    rig = make_rig()
    driving(rig, 1.0e5)
    rig.sample()
    since = len(rig.backend.events)
    for k in range(20):  # within the same instant of the driver's clock
        rig.command(1.0e5 + 1.0e3 * (k + 1), written=k == 0)
    assert len(rig.backend.writes(since)) == 1
    rig.t += 1e-3
    rig.sample()
    written = rig.backend.writes(since)
    assert len(written) == 2  # the sample wrote the newest command, rate-limited
    assert written[-1] == pytest.approx(SCALE.volts(1.0e5 + 2.0e4), abs=2e-3)


# --- faults of the sampling thread ------------------------------------------------------


def test_stopped_sampling_thread_latches_a_fault_reactivation_does_not_clear(make_rig):
    rig = make_rig()
    driving(rig)
    rig.fail_read(RuntimeError("injected bug"))
    wait_for(rig.error, "an ERROR status")
    assert rig.backend.writes()[-1] == VENT_V  # the stop itself vented
    rig.driver.trigger_deactivate()
    rig.driver.trigger_activate()
    assert latched(rig, "sampling stopped")


class StallingBackend(StepBackend):
    """A step backend whose reads may take 1 s (the stall bound: 2 s and a period)."""

    read_timeout = 1.0


def advance_until_faulted(rig, step=0.1, until=10.0):
    """Move the clock on by ``step`` per check of the executor until an ERROR (or ``until``)."""
    while rig.error() is None and rig.t < until:
        rig.t += step  # below STALL_HELD: a check that sees it is not a hold of the process
        time.sleep(2 * driver_node.STALL_CHECK_PERIOD)  # (a check missed: it waits for more)


def test_a_read_blocked_in_the_device_is_a_fault_that_the_executor_vents_and_reports(make_rig):
    """The read never returns, so the sampling thread's own timeouts cannot run: the node's do."""
    rig = make_rig(backend_cls=StallingBackend)
    driving(rig)
    rig.sample()
    began = rig.t  # the next read begins at once
    advance_until_faulted(rig)
    bound = rig.driver.stall_bound(rig.backend)
    assert bound == pytest.approx(2 * StallingBackend.read_timeout + 1e-3)
    assert rig.t - began > bound
    assert latched(rig, "sampling stalled")


def test_reset_refuses_to_reopen_while_the_blocked_read_holds_the_old_thread(
        make_rig, monkeypatch):
    """A second sampling thread on the same device would race the blocked one for it."""
    monkeypatch.setattr(driver_node, "RELEASE_JOIN", 0.2)
    rig = make_rig(backend_cls=StallingBackend)
    driving(rig)
    rig.sample()
    advance_until_faulted(rig)
    refused = rig.reset()
    assert not refused.success and "still blocked in a read" in refused.message
    assert len(rig.backends) == 1  # nothing was opened
    rig.backends[0].feed(REST_V)  # the read returns: the old thread sees the stop and ends
    wait_for(lambda: rig.reset().success, "~/reset reopening once the old thread ended")
    assert len(rig.backends) == 2


def test_a_hold_of_the_whole_process_gives_the_read_its_full_bound_again(make_rig):
    """A stopped host (the clock jumps, no check ran): its backlog is read, no fault."""
    rig = make_rig(backend_cls=StallingBackend)
    driving(rig)
    rig.sample()
    rig.t += 10.0  # far beyond the bound, in one jump: the executor was held too
    time.sleep(4 * driver_node.STALL_CHECK_PERIOD)
    rig.sample()
    assert rig.error() is None


class HeldWrites:
    """
    The outbox's sender, its ``joint_state`` writes held until ``release`` is set.

    As Fast DDS held them for 0.3-2 s while discovery matched new endpoints at a
    rig's start (BENCHMARKS.md section 10, run C); the rest is written at once.
    """

    def __init__(self) -> None:
        self.release = threading.Event()
        self.held = threading.Event()
        self._send = gil_free_sender()

    def __call__(self, publisher, data: bytes) -> None:
        if publisher.topic_name.endswith("/joint_state"):
            self.held.set()
            self.release.wait(TIMEOUT)
        self._send(publisher, data)


def test_a_joint_state_write_held_in_the_middleware_holds_neither_sampling_nor_the_watchdog(
        make_rig):
    """
    The sampling thread wrote joint_state itself: a held write held its watchdog.

    (And, rclpy keeping the GIL through the write, every thread of the process.)
    Nor does it hold the report on ``/diagnostics`` (a campaign run: a fault
    reported 1.97 s late, behind a joint_state write held at a rig's start).
    """
    held = HeldWrites()
    rig = make_rig(sender=held)
    try:
        driving(rig)
        wait_for(held.held.is_set, "a joint_state write held")
        rig.sample()  # sampling goes on
        rig.t += 1.0
        rig.command(2.5e5)  # commands are written
        assert rig.backend.writes()[-1] == pytest.approx(SCALE.volts(2.5e5), abs=2e-3)
        rig.sample()  # (the command wrote this period)
        rig.t += COMMAND_TIMEOUT + 1e-3
        rig.sample()
        assert rig.backend.writes()[-1] == VENT_V  # the watchdog vented on time
        assert rig.driver.counts["command_timeouts"] == 1
        # and reported it, the joint_state write still held
        wait_for(lambda: any(s.level == DiagnosticStatus.WARN for s in rig.statuses),
                 "the timeout reported")
        assert not held.release.is_set()
    finally:
        held.release.set()


def test_reset_after_a_stopped_sampling_thread_restores_the_watchdog(make_rig):
    rig = make_rig()
    driving(rig)
    rig.fail_read(RuntimeError("injected bug"))
    wait_for(rig.error, "an ERROR status")
    response = rig.reset()
    assert response.success, response.message
    assert len(rig.backends) == 2  # reopened
    driving(rig)
    rig.t += COMMAND_TIMEOUT + 1e-3
    rig.sample()  # the first sample after a written command does not write again
    rig.sample()  # the watchdog runs in the restarted sampling thread
    assert rig.backend.writes()[-1] == VENT_V
    assert rig.driver.counts["command_timeouts"] == 1


# --- the backend venting by itself ------------------------------------------------------


def test_board_timeout_before_any_command_re_arms(make_rig):
    rig = make_rig()
    rig.sample()
    enables = sum(kind == "enable" for kind, _ in rig.backend.events)
    rig.fail_read(BoardTimeout("board vented on its own command timeout (host too slow)"))
    wait_for(rig.backend.idle, "sampling goes on")
    assert sum(kind == "enable" for kind, _ in rig.backend.events) == enables + 1
    assert rig.driver.counts["board_timeouts"] == 1
    driving(rig)
    assert rig.error() is None


def test_board_timeout_while_driving_latches(make_rig):
    rig = make_rig()
    driving(rig)
    rig.fail_read(BoardTimeout("board vented on its own command timeout (host too slow)"))
    assert latched(rig, "own command timeout")


# --- what the backend warns of ----------------------------------------------------------


class WarningBackend(StepBackend):
    """A step backend with warnings the test gives it (a serial board refusing SLEW)."""

    def __init__(self) -> None:
        super().__init__()
        self.pending: list[str] = []

    def warnings(self) -> list[str]:
        out, self.pending = self.pending, []
        return out


def test_a_backend_warning_is_logged_once_as_a_warning(make_rig):
    rig = make_rig(backend_cls=WarningBackend, diagnostics_period=0.05)
    logs: list[Log] = []
    rig.probe.create_subscription(
        Log, "/rosout", logs.append,
        QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    words = "refused SLEW (NAK UNKNOWN_TYPE)"
    rig.backend.pending = [f"board /dev/pts/9 {words}: only limits.max_rate"]
    wait_for(lambda: any(words in m.msg for m in logs), "the warning on /rosout")
    seen = len(rig.statuses)
    wait_for(lambda: len(rig.statuses) >= seen + 3, "three more diagnostics")
    assert [(m.level, m.name) for m in logs if words in m.msg] == [
        (Log.WARN, f"{rig.ns[1:]}.driver")
    ]
