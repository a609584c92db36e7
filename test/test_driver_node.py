"""
The driver node's lifecycle, watchdog, latches and zero, over real DDS and a real pty.

The emulated firmware runs in its own process (``pma-epsmc emulate``) and records
what reached the valve; the driver node runs here on its own ROS context and
domain, next to a probe node that plays the controller (so commands, stamps
and timing are the test's to choose).  Faults with the real controller, host
stalls, and killed or interrupted driver processes: ``test_driver_e2e.py``;
the state machine on a fake clock: ``test_driver_supervisor.py``; faults of
the sampling thread and parameters in force at every write, in lockstep:
``test_driver_lockstep.py``.

Stated time (docs/serial-protocol.md): commands stop, ``command_timeout`` +
one period.  This shared VM stalls whole processes for up to ~0.2 s now and
then, so the bound is checked with ``STALL`` added.
"""

import itertools
import math
import os
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from pma_epsmc.driver.chain import load_zero, save_zero
from pma_epsmc.driver.config import DriverParams
from pma_epsmc.driver.emulator import read_record, spawn, vented_at, wait_until
from pma_epsmc.nodes import driver_node
from pma_epsmc.nodes.common import from_sec
from pma_epsmc.nodes.driver_node import DriverNode

STALL = 0.3
PERIOD = 1e-3
P_MAX = 3.0e5
#: Timeouts long enough that a VM stall is not a fault, except where a test shortens one.
BASE = dict(
    backend="serial", autostart=True, command_timeout=0.25,
    **{"serial.sample_timeout": 0.25, "serial.firmware_timeout": 0.5, "limits.p_max": P_MAX},
)
#: ROS domains of this file (45-49 are test_driver_e2e.py's); and a namespace per rig, so
#: that another run of this suite on the machine (same domains) never crosses this one.
_DOMAINS = itertools.cycle(range(40, 45))
_NAMESPACES = (f"/driver_test_{os.getpid()}_{k}" for k in itertools.count())


class Rig:
    """Emulator process + driver node + probe node on a private ROS domain."""

    def __init__(self, tmp_path, emulate=(), **params):
        self.record = tmp_path / "valve.csv"
        self.proc, port = spawn("--record", str(self.record), "--timeout-ms", "500", *emulate)
        values = dict(BASE, **{"serial.port": port, "zero_file": str(tmp_path / "zero.yaml")})
        values.update(params)
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=next(_DOMAINS))
        self.ns = next(_NAMESPACES)
        self.driver = DriverNode(
            context=self.ctx, namespace=self.ns,
            parameter_overrides=[Parameter(k, value=v) for k, v in values.items()],
        )
        self.probe = rclpy.create_node("probe", context=self.ctx, namespace=self.ns)
        self.samples = []
        self.diagnostics = []
        self.command = None
        self.stamp_age = 0.0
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
            now = self.probe.get_clock().now().nanoseconds * 1e-9
            msg.header.stamp = from_sec(now - self.stamp_age)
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
        assert self.call(ChangeState, f"{self.ns}/driver/change_state", request).success

    def wait(self, predicate, timeout=5.0):
        return wait_until(predicate, timeout)

    def events(self):
        return read_record(self.record)

    def driven(self):
        return any(e.event == "dac" and e.pressure > 1e4 for e in self.events())

    def fault_status(self):
        errors = [s for s in self.diagnostics if s.level == DiagnosticStatus.ERROR]
        return errors[-1] if errors else None

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(5.0)  # no callback runs on a node being destroyed
        self.driver.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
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


@pytest.mark.parametrize(
    "transition", [Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_ACTIVE_SHUTDOWN],
    ids=["deactivate", "shutdown"],
)
def test_leaving_active_vents_at_once(make_rig, transition):
    # both vent in the transition's callback: within a sample period and a stall
    rig = make_rig()
    rig.command = 2e5
    assert rig.wait(rig.driven)
    t = time.monotonic()
    rig.transition(transition)
    assert rig.wait(lambda: vented_at(rig.events(), t) is not None)
    assert vented_at(rig.events(), t) - t <= PERIOD + STALL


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
    assert rig.call(Trigger, f"{rig.ns}/driver/reset").success
    assert rig.wait(lambda: any(e.t > t and e.event == "dac" and e.pressure > 1e5
                                for e in rig.events()))


@pytest.mark.parametrize(
    "command, age, counter",
    [(float("nan"), 0.0, "commands_rejected"), (2e5, 1.0, "commands_stale")],
    ids=["nan", "stale"],
)
def test_nan_and_stale_commands_are_dropped_and_counted(make_rig, command, age, counter):
    rig = make_rig()
    rig.stamp_age = age  # 1 s: older than command_timeout by its stamp
    rig.command = command
    assert rig.wait(lambda: any(kv.key == counter for s in rig.diagnostics for kv in s.values))
    assert not rig.driven()


def test_zero_is_refused_while_the_valve_is_driven(make_rig):
    rig = make_rig()
    rig.command = 2e5
    assert rig.wait(rig.driven)
    assert not rig.call(Trigger, f"{rig.ns}/driver/zero").success


def test_zero_sets_x_zero_and_persists_the_offset(make_rig, tmp_path):
    rig = make_rig(zero_samples=50)
    assert rig.wait(lambda: len(rig.samples) > 60)
    response = rig.call(Trigger, f"{rig.ns}/driver/zero")
    assert response.success, response.message
    assert rig.wait(lambda: abs(rig.samples[-1].position[0]) < 1e-4)
    saved = rig.driver.get_parameter("sensor.offset").value
    assert load_zero(tmp_path / "zero.yaml") == saved != 0.5


def test_zero_file_is_reloaded_at_configure(make_rig, tmp_path):
    save_zero(tmp_path / "zero.yaml", 0.55)
    rig = make_rig()
    assert rig.wait(lambda: len(rig.samples) > 20)
    assert rig.driver.get_parameter("sensor.offset").value == 0.55
    assert rig.samples[-1].position[0] == pytest.approx(0.03 * (0.5 - 0.55), abs=5e-4)


def test_configure_failure_is_reported_and_leaves_it_unconfigured(make_rig):
    rig = make_rig(**{"serial.port": "/dev/ttyPMA-none"})
    assert rig.wait(lambda: rig.fault_status() is not None)
    assert "cannot open serial port /dev/ttyPMA-none" in rig.fault_status().message
    assert rig.driver.state == "unconfigured" and not rig.driven()


def set_param(rig, name, value):
    """``ros2 param set`` on the driver: the SetParametersResult."""
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return rig.call(SetParameters, f"{rig.ns}/driver/set_parameters", request).results[0]


def driven_after(rig, t):
    return any(e.t > t and e.event == "dac" and e.pressure > 1e4 for e in rig.events())


# --- latched faults ---------------------------------------------------------------------


def test_sensor_fault_survives_cleanup_and_configure_until_reset(make_rig):
    rig = make_rig()
    assert rig.wait(lambda: len(rig.samples) > 20)
    rig.transition(Transition.TRANSITION_DEACTIVATE)
    assert set_param(rig, "checks.x_max", -0.011).successful  # rest (x ~ 0) is now implausible
    assert rig.wait(lambda: rig.fault_status() is not None)
    assert "sensor: position" in rig.fault_status().message
    assert set_param(rig, "checks.x_max", 0.07).successful
    rig.transition(Transition.TRANSITION_CLEANUP)
    rig.transition(Transition.TRANSITION_CONFIGURE)
    rig.transition(Transition.TRANSITION_ACTIVATE)
    rig.command = 2e5
    t = time.monotonic()
    time.sleep(0.3)
    assert not driven_after(rig, t)
    assert rig.call(Trigger, f"{rig.ns}/driver/reset").success
    assert rig.wait(lambda: driven_after(rig, t))


# --- live parameter changes -------------------------------------------------------------


def refused_while_driving(make_rig, name, value):
    """Return a rig that refused ``name := value`` while it drove the valve, and kept the old."""
    rig = make_rig()
    rig.command = 2e5
    assert rig.wait(rig.driven)
    old = rig.driver.get_parameter(name).value
    result = set_param(rig, name, value)
    assert not result.successful and result.reason
    assert rig.driver.get_parameter(name).value == old
    return rig


@pytest.mark.parametrize(
    "name, value",
    [("sensor.gain", -0.03), ("checks.x_max", 0.1), ("command_timeout", 5.0),
     ("sensor.offset", 0.6)],
)
def test_calibration_and_watchdog_changes_are_refused_while_driving(make_rig, name, value):
    rig = refused_while_driving(make_rig, name, value)
    rig.command = None
    rig.transition(Transition.TRANSITION_DEACTIVATE)
    assert set_param(rig, name, value).successful
    assert rig.driver.get_parameter(name).value == value


@pytest.mark.parametrize(
    "name, value",
    [("limits.p_min", 4.0e4), ("limits.p_max", 4.0e5), ("limits.max_rate", 1.0e8)],
    ids=["vent_floor", "raise_p_max", "raise_max_rate"],
)
def test_live_vent_floor_change_and_raised_valve_limits_are_refused(make_rig, name, value):
    refused_while_driving(make_rig, name, value)


#: The slow rate the next tests lower ``limits.max_rate`` to: the ramps below last ~2 s [Pa/s].
SLOW_RATE = 1.0e5
#: What a ramp's lower time bound allows for stalls: more than STALL, as a long ramp spans more.
RAMP_STALL = 1.0
#: A command timeout no stall reaches, so that no ramp is cut short by a vent [s].
#: Not fault tests: watchdog and link tolerances long enough that no stall of a loaded
#: machine trips them (a pty write stalled past sample_timeout is a lost port).
PATIENT = {"command_timeout": 3.0, "serial.sample_timeout": 1.0, "serial.firmware_timeout": 4.0}
#: Settled pressures: within this of the command (a few DAC steps of ~121 Pa) [Pa].
SETTLED = 1.0e3


def settled_at(rig, pressure):
    return rig.wait(lambda: any(e.event == "dac" and abs(e.pressure - pressure) <= SETTLED
                                for e in rig.events()))


def slowed_at(make_rig, pressure):
    """
    Return a rig settled at ``pressure`` with ``limits.max_rate`` lowered, and the time then.

    The lowered rate is in force from the next write on.
    """
    rig = make_rig(**PATIENT)
    rig.command = pressure
    assert settled_at(rig, pressure)
    assert set_param(rig, "limits.max_rate", SLOW_RATE).successful
    return rig, time.monotonic()


def first_dac(rig, after, lo=-math.inf, hi=math.inf):
    """Return the first valve write after ``after`` with a pressure in ``[lo, hi]``, or None."""
    return next((e for e in rig.events()
                 if e.t > after and e.event == "dac" and lo <= e.pressure <= hi), None)


def test_lowered_p_max_brings_the_valve_down_at_max_rate_and_holds_it_there(make_rig):
    rig, t0 = slowed_at(make_rig, 2.5e5)
    assert set_param(rig, "limits.p_max", 5.0e4).successful
    # the ramp takes ~2 s; waited for up to 20 s (a loaded machine stalls, a broken one never)
    assert rig.wait(lambda: first_dac(rig, t0, hi=5.0e4) is not None, timeout=20.0)
    reached = first_dac(rig, t0, hi=5.0e4).t
    time.sleep(0.2)
    after = [e.pressure for e in rig.events() if e.t > t0 and e.event == "dac"]
    # On the driver's clock the ramp takes (2.5e5 - SETTLED - 5e4) / SLOW_RATE ~ 2 s from its
    # last write before the change, which a period or a stall may put before t0.
    assert reached - t0 >= (2.5e5 - SETTLED - 5.0e4) / SLOW_RATE - PERIOD - RAMP_STALL
    assert all(b <= a for a, b in zip(after, after[1:]))  # only ever comes down
    assert max(e.pressure for e in rig.events() if e.t >= reached and e.event == "dac") <= 5.0e4


def test_lowered_max_rate_bounds_the_next_rise(make_rig):
    rig, t0 = slowed_at(make_rig, 5.0e4)
    rig.command = 2.5e5
    assert rig.wait(lambda: first_dac(rig, t0, lo=2.5e5 - SETTLED) is not None, timeout=20.0)
    reached = first_dac(rig, t0, lo=2.5e5 - SETTLED).t
    # As above: from the driver's last write at 50 kPa, which a stall may put before t0.
    assert reached - t0 >= (2.5e5 - 2 * SETTLED - 5.0e4) / SLOW_RATE - PERIOD - RAMP_STALL


def test_the_driver_process_lets_the_sampling_thread_run_within_a_tenth_of_a_period(
        monkeypatch):
    """Python's 5 ms GIL switch interval let the executor's thread hold off the sensor checks."""
    seen = []
    monkeypatch.setattr(sys, "setswitchinterval", seen.append)
    monkeypatch.setattr(driver_node.common, "main_for", lambda *args, **kwargs: 0)
    driver_node.main([])
    assert seen and seen[-1] <= 0.1 * DriverParams().period
