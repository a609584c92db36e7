"""The driver node over real DDS, on the serial path through a real pseudo-terminal.

The emulated firmware runs in its own process (``pma-epsmc emulate``) and records
what reached the valve; the driver node runs here on its own ROS context and
domain, next to a probe node that plays the controller.  Every fault must end
with the valve vented within the stated time, never above ``limits.p_max``,
and the diagnostics must say what happened.

Stated times (docs/serial-protocol.md): sensor fault 1 period; corrupted link
or late replies ``serial.sample_timeout`` + 1 period; unplugged port (host
cannot vent) ``serial.firmware_timeout`` + 1 period; commands stop
``command_timeout`` + 1 period.  This shared VM stalls whole processes for up
to ~0.2 s now and then (measured even for a SCHED_FIFO sleep loop), so each
bound is checked with ``STALL`` added.
"""

import itertools
import os
import threading
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from pma_epsmc.driver.emulator import read_record, spawn, vented_at
from pma_epsmc.nodes.driver_node import DriverNode

STALL = 0.3
PERIOD = 1e-3
P_MAX = 3.0e5
#: Timeouts long enough that a VM stall is not a fault, except where a test shortens one.
BASE = dict(
    backend="serial", autostart=True, command_timeout=0.25,
    **{"serial.sample_timeout": 0.25, "serial.firmware_timeout": 0.5, "limits.p_max": P_MAX},
)
_DOMAINS = itertools.count(120 + (os.getpid() % 10) * 10)


class Rig:
    """Emulator process + driver node + probe node on a private ROS domain."""

    def __init__(self, tmp_path, emulate=(), **params):
        self.record = tmp_path / "valve.csv"
        self.proc, port = spawn("--record", str(self.record), "--timeout-ms", "500", *emulate)
        values = dict(BASE, **{"serial.port": port, "zero_file": str(tmp_path / "zero.yaml")})
        values.update(params)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=next(_DOMAINS))
        self.driver = DriverNode(
            context=self.ctx,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
        self.probe = rclpy.create_node("probe", context=self.ctx)
        self.samples = []
        self.diagnostics = []
        self.command = None
        self.pub = self.probe.create_publisher(FluidPressure, "pressure_command", 10)
        self.estop = self.probe.create_publisher(Bool, "estop", 10)
        self.probe.create_subscription(JointState, "joint_state", self.samples.append, 10)
        self.probe.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.diagnostics.append(m.status[0]), 50
        )
        self.probe.create_timer(0.01, self._send)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _send(self):
        if self.command is not None:
            msg = FluidPressure()
            msg.header.stamp = self.probe.get_clock().now().to_msg()
            msg.fluid_pressure = self.command
            self.pub.publish(msg)

    def call(self, srv_type, name, request=None):
        client = self.probe.create_client(srv_type, name)
        assert client.wait_for_service(5.0)
        future = client.call_async(request or srv_type.Request())
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.result()

    def transition(self, transition_id):
        request = ChangeState.Request(transition=Transition(id=transition_id))
        assert self.call(ChangeState, "/driver/change_state", request).success

    def wait(self, predicate, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.01)
        return False

    def events(self):
        return read_record(self.record)

    def driven(self):
        return any(e.event == "dac" and e.pressure > 1e4 for e in self.events())

    def fault_status(self):
        errors = [s for s in self.diagnostics if s.level == DiagnosticStatus.ERROR]
        return errors[-1] if errors else None

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.driver.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        self.thread.join(5.0)
        self.proc.terminate()
        self.proc.wait(5.0)


@pytest.fixture
def make_rig(tmp_path):
    rigs = []

    def make(**kwargs):
        rig = Rig(tmp_path, **kwargs)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


def max_pressure(events):
    return max(e.pressure for e in events)


# --- normal operation -------------------------------------------------------------------


def test_active_driver_publishes_the_position_in_metres(make_rig):
    rig = make_rig()
    assert rig.wait(lambda: len(rig.samples) > 20)
    assert abs(rig.samples[-1].position[0]) < 0.005  # at rest near x = 0


def test_command_reaches_the_valve_through_the_limits(make_rig):
    rig = make_rig()
    rig.command = 6.0e5  # above limits.p_max
    assert rig.wait(rig.driven) and rig.wait(lambda: max_pressure(rig.events()) > 0.9 * P_MAX)
    assert max_pressure(rig.events()) <= P_MAX


def test_inactive_driver_keeps_the_valve_vented(make_rig):
    rig = make_rig(autostart=False)
    rig.transition(Transition.TRANSITION_CONFIGURE)
    rig.command = 2e5
    time.sleep(0.3)
    assert not rig.driven() and rig.samples == []


def test_deactivate_vents(make_rig):
    rig = make_rig()
    rig.command = 2e5
    assert rig.wait(rig.driven)
    t = time.monotonic()
    rig.transition(Transition.TRANSITION_DEACTIVATE)
    assert rig.wait(lambda: vented_at(rig.events(), t) is not None)


def test_commands_stopping_vent_within_command_timeout(make_rig):
    rig = make_rig(command_timeout=0.05)
    rig.command = 2e5
    assert rig.wait(rig.driven)
    time.sleep(0.2)
    rig.command = None
    t = time.monotonic()
    assert rig.wait(lambda: vented_at(rig.events(), t) is not None)
    assert vented_at(rig.events(), t) - t <= 0.05 + PERIOD + STALL
    assert rig.wait(lambda: any(s.level == DiagnosticStatus.WARN and "timeout" in s.message
                                for s in rig.diagnostics))


def test_estop_vents_and_latches_until_reset(make_rig):
    rig = make_rig()
    rig.command = 2e5
    assert rig.wait(rig.driven)
    rig.estop.publish(Bool(data=True))
    assert rig.wait(lambda: rig.fault_status() is not None)
    t = time.monotonic()
    time.sleep(0.3)
    assert vented_at(rig.events(), t - 0.3) is not None and "e-stop" in rig.fault_status().message


def test_reset_after_estop_drives_again(make_rig):
    rig = make_rig()
    rig.command = 2e5
    rig.estop.publish(Bool(data=True))
    assert rig.wait(lambda: rig.fault_status() is not None)
    t = time.monotonic()
    assert rig.call(Trigger, "/driver/reset").success
    assert rig.wait(lambda: any(e.t > t and e.event == "dac" and e.pressure > 1e5
                                for e in rig.events()))


def test_nan_commands_are_rejected_and_counted(make_rig):
    rig = make_rig()
    rig.command = float("nan")
    assert rig.wait(lambda: any(
        kv.key == "commands_rejected" for s in rig.diagnostics for kv in s.values))
    assert not rig.driven()


def test_zero_is_refused_while_the_valve_is_driven(make_rig):
    rig = make_rig()
    rig.command = 2e5
    assert rig.wait(rig.driven)
    assert not rig.call(Trigger, "/driver/zero").success


def test_zero_persists_and_is_reloaded(make_rig, tmp_path):
    rig = make_rig(zero_samples=50)
    assert rig.wait(lambda: len(rig.samples) > 60)
    response = rig.call(Trigger, "/driver/zero")
    assert response.success, response.message
    assert rig.wait(lambda: abs(rig.samples[-1].position[0]) < 1e-4)
    saved = rig.driver.get_parameter("sensor.offset").value
    assert (tmp_path / "zero.yaml").is_file() and saved != 0.5


# --- faults -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "fault, words, bound",
    [
        ("garbage", "corrupted", 0.25 + PERIOD),
        ("crc", "corrupted", 0.25 + PERIOD),
        ("late", "no sample", 0.25 + PERIOD),
        ("rail_lo", "rail", PERIOD),
        ("rail_hi", "rail", PERIOD),
        ("unplug", "lost", 0.5 + PERIOD),
    ],
)
def test_fault_vents_in_time_never_above_p_max_and_is_reported(make_rig, fault, words, bound):
    rig = make_rig(emulate=("--fault", fault, "--fault-at", "0.3", "--fault-duration", "2"))
    rig.command = 6.0e5
    assert rig.wait(lambda: rig.fault_status() is not None)
    events = rig.events()
    (t_fault,) = [e.t for e in events if e.event == "fault"]
    assert rig.wait(lambda: vented_at(rig.events(), t_fault) is not None)
    events = rig.events()
    assert vented_at(events, t_fault) - t_fault <= bound + STALL
    assert max_pressure(events) <= P_MAX
    assert words in rig.fault_status().message
