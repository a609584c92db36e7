"""
The driver on an antagonistic pair's two-valve board, end to end: emulator, driver, DDS.

``pma-epsmc emulate --pair`` (the two-valve board's firmware on a pseudo-terminal,
running the simulated knee) and the ``driver`` node, started with the shipped
``config/knee_pair.yaml`` (its driver section: ``pair.enabled``, the revolute
joint) on the ``serial`` backend, each in its own process; a probe here
commands both valves on ``pressure_command/agonist`` and
``pressure_command/antagonist`` every 10 ms, over DDS on domain 87.  The
emulator records what each valve got, so "both driven" and "both vented" are
checked on the valves, not on what the driver believes it sent.  Bounds as in
test_driver_e2e.py: the stated time plus ``STALL`` (this shared VM stalls whole
processes now and then); waits are on conditions with generous deadlines.
"""

import os
import subprocess
import threading
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool

from pma_epsmc.driver.emulator import (
    cli_process,
    read_record,
    spawn,
    stop_process,
    VENT_CODE,
    vented_at,
    wait_until,
)
from pma_epsmc.nodes.common import PAIR_COMMANDS
from pma_epsmc.params.files import SOURCE_ROOT

DOMAIN = 87
KNEE = SOURCE_ROOT / "config" / "knee_pair.yaml"
STALL = 0.3
PERIOD = 1e-3
COMMAND_TIMEOUT = 0.5
#: What the probe commands (agonist, antagonist) [Pa], inside the driver's limit.
COMMANDS = (2.5e5, 1.5e5)
P_MAX = 3.0e5
#: The valves' DAC step is 0.12 kPa; the rate limit reaches the commands in 13 ms.
TOLERANCE = 1.0e3


class PairLoop:
    """The emulated two-valve board and the driver in their processes; a probe here."""

    def __init__(self, tmp_path):
        self.record = tmp_path / "valves.csv"
        self.emulator, port = spawn(
            "--pair", "--record", str(self.record), "--timeout-ms", "1000", "--fault-at", "inf"
        )
        self.ns = f"/driver_pair_e2e_{os.getpid()}"
        values = {
            "backend": "serial", "serial.port": port, "zero_file": str(tmp_path / "zero"),
            "command_timeout": COMMAND_TIMEOUT, "serial.firmware_timeout": 1.0,
            "serial.sample_timeout": 0.5, "limits.p_max": P_MAX,
        }
        args = [a for k, v in values.items() for a in ("-p", f"{k}:={v}")]
        self.log_path = tmp_path / "driver.log"
        self.log = open(self.log_path, "w")
        self.driver = cli_process(
            "run", "driver", "--ros-args", "--params-file", str(KNEE), "-r", f"__ns:={self.ns}",
            *args, env={"ROS_DOMAIN_ID": str(DOMAIN)}, stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=DOMAIN)
        self.probe = rclpy.create_node("probe", context=self.ctx, namespace=self.ns)
        self.pubs = [self.probe.create_publisher(FluidPressure, t, 10) for t in PAIR_COMMANDS]
        self.estop = self.probe.create_publisher(Bool, "estop", 10)
        self.states = []
        self.probe.create_subscription(JointState, "joint_state", self.states.append, 10)
        #: Which channels the probe commands (a channel left out falls silent).
        self.commanding = [True, True]
        self.probe.create_timer(0.01, self._command)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.probe)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _command(self):
        for pub, on, p in zip(self.pubs, self.commanding, COMMANDS):
            if on:
                pub.publish(FluidPressure(fluid_pressure=p))

    def events(self):
        return read_record(self.record)

    def both_driven(self):
        """Tell whether both valves have reached the probe's commands together."""
        return any(e.event == "dac" and len(e.pressures) == 2 and all(
            abs(p - c) < TOLERANCE for p, c in zip(e.pressures, COMMANDS)) for e in self.events())

    def wait(self, predicate, timeout=30.0):
        return wait_until(lambda: predicate() or self.driver.poll() is not None, timeout, 0.02) \
            and predicate()

    def driver_log(self):
        return self.log_path.read_text()

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(5.0)  # no callback runs on a node being destroyed
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        for proc in (self.driver, self.emulator):
            stop_process(proc, 10.0)
        self.log.close()


@pytest.fixture
def loop(tmp_path):
    pair = PairLoop(tmp_path)
    yield pair
    pair.close()


def test_the_driver_drives_both_valves_of_the_pair_board(loop):
    assert loop.wait(loop.both_driven), loop.driver_log()
    assert loop.wait(lambda: len(loop.states) > 10)
    state = loop.states[-1]
    assert list(state.name) == ["knee"]
    assert 0.0 < state.position[0] < 1.2  # rad: the knee's angle, not the muscle's metres
    assert max(max(e.pressures) for e in loop.events()) <= P_MAX


@pytest.mark.parametrize("cause", ["estop", "antagonist silent"])
def test_a_vent_of_the_driver_reaches_both_valves(loop, cause):
    assert loop.wait(loop.both_driven), loop.driver_log()
    if cause == "estop":
        bound = PERIOD
        t = time.monotonic()
        loop.estop.publish(Bool(data=True))
    else:
        bound = COMMAND_TIMEOUT + PERIOD
        loop.commanding[1] = False  # the agonist goes on
        t = time.monotonic()
    assert loop.wait(lambda: vented_at(loop.events(), t) is not None, bound + 10.0)
    assert vented_at(loop.events(), t) - t <= bound + STALL
    last = loop.events()[-1]
    assert last.codes == (VENT_CODE, VENT_CODE)
    assert max(max(e.pressures) for e in loop.events()) <= P_MAX
