"""
The whole serial path end to end: emulator, driver and controller in three processes.

``pma-epsmc emulate`` (the board's firmware on a pseudo-terminal, running the
simulated rig) and the ``driver`` node each run in their own process, as on a
real rig; the ``controller`` and ``reference`` nodes and a probe run here,
over real DDS on a private ROS domain.  The emulator records every change of
its valve (:func:`~pma_epsmc.driver.emulator.read_record`), so "vented" and
"never above p_max" are checked on what the valve got, not on what the
driver believes it sent.

Faults are started by SIGUSR1 to the emulator once the controller drives
the valve, host stalls by SIGSTOP (then SIGCONT) to the driver process.
Stated times (docs/serial-protocol.md): sensor at a rail, one period;
corrupted link, late replies, ``serial.sample_timeout`` + one period;
unplugged port or killed driver (nobody can send VENT),
``serial.firmware_timeout`` + one period; SIGINT/SIGTERM, at once.  The
bounds are checked with ``STALL`` added: this shared VM stalls whole
processes now and then.  Waits are on conditions with generous deadlines.
"""

import itertools
import math
import os
import signal
import subprocess
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from pma_epsmc.driver.emulator import (
    cli_process,
    read_record,
    spawn,
    stop_process,
    vented_at,
    wait_until,
)
from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS
from pma_epsmc.nodes.reference_node import ReferenceNode

STALL = 0.3
PERIOD = 1e-3
FIRMWARE_TIMEOUT = 1.0
SAMPLE_TIMEOUT = 0.5
COMMAND_TIMEOUT = 0.5
#: Below what the controller asks for on the paper's reference, so the driver's limit acts.
P_MAX = 1.5e5
DRIVER = {
    "backend": "serial", "autostart": True, "command_timeout": COMMAND_TIMEOUT,
    "serial.sample_timeout": SAMPLE_TIMEOUT, "limits.p_max": P_MAX,
}
#: ROS domains of this file (40-44 are test_driver_node.py's); and a namespace per loop, so
#: that another run of this suite on the machine (same domains) never crosses this one.
_DOMAINS = itertools.cycle(range(45, 50))
_NAMESPACES = (f"/driver_e2e_{os.getpid()}_{k}" for k in itertools.count())
ERROR_AT = STATE_FIELDS.index("error")


def ros_value(value):
    """Format a parameter value as ``--ros-args -p name:=value`` takes it."""
    return str(value).lower() if isinstance(value, bool) else str(value)


class Loop:
    """Emulator and driver processes; controller, reference and probe nodes in this one."""

    def __init__(self, tmp_path, emulate=(), firmware_timeout=FIRMWARE_TIMEOUT, **driver):
        self.record = tmp_path / "valve.csv"
        self.domain = next(_DOMAINS)
        self.ns = next(_NAMESPACES)
        self.emulator, port = spawn(
            "--record", str(self.record), "--timeout-ms", str(round(firmware_timeout * 1e3)),
            "--fault-at", "inf", *emulate,
        )
        values = dict(DRIVER, **{
            "serial.port": port, "zero_file": str(tmp_path / "zero"),
            "serial.firmware_timeout": firmware_timeout,
        })
        values.update(driver)
        args = [a for k, v in values.items() for a in ("-p", f"{k}:={ros_value(v)}")]
        self.driver_log_path = tmp_path / "driver.log"
        self.driver_log = open(self.driver_log_path, "w")
        self.driver = cli_process(
            "run", "driver", "--ros-args", "-r", f"__ns:={self.ns}", *args,
            env={"ROS_DOMAIN_ID": str(self.domain)}, stdout=self.driver_log,
            stderr=subprocess.STDOUT,
        )
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=self.domain)
        self.controller = ControllerNode(
            context=self.ctx, namespace=self.ns,
            parameter_overrides=[Parameter("state_decimation", value=10)],
        )
        self.reference = ReferenceNode(context=self.ctx, namespace=self.ns)
        self.probe = rclpy.create_node("probe", context=self.ctx, namespace=self.ns)
        self.diagnostics = []
        self.errors = []
        self.samples = 0
        self.probe.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        self.probe.create_subscription(JointState, "controller/state", self._on_state, 100)
        self.probe.create_subscription(JointState, "joint_state", self._on_sample, 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        for node in (self.controller, self.reference, self.probe):
            self.executor.add_node(node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def stall_driver(self, seconds):
        """Stop the whole driver process for ``seconds`` (SIGSTOP), as a blocked DDS call does."""
        self.driver.send_signal(signal.SIGSTOP)
        try:
            time.sleep(seconds)
        finally:
            self.driver.send_signal(signal.SIGCONT)

    def _on_diag(self, msg):
        self.diagnostics.extend((time.monotonic(), s) for s in msg.status)

    def _on_state(self, msg):
        self.errors.append((time.monotonic(), msg.position[ERROR_AT]))

    def _on_sample(self, msg):
        self.samples += 1

    def wait(self, predicate, timeout=20.0):
        """Wait for ``predicate``; give up early if the driver exits (unless it was killed)."""
        def done():
            return predicate() or self.driver.poll() not in (None, -signal.SIGKILL)

        return wait_until(done, timeout, 0.02) and predicate()

    def period_rms(self, span=1.0 / 0.3):
        """Return the RMS error [m] over the last ``span`` s (inf before there is one)."""
        if not self.errors or self.errors[-1][0] - self.errors[0][0] < span:
            return math.inf
        last = [e for t, e in self.errors if t >= self.errors[-1][0] - span]
        return math.sqrt(sum(e * e for e in last) / len(last))

    def log(self):
        """Return the driver process's output so far (for assertion messages)."""
        return self.driver_log_path.read_text()

    def events(self):
        return read_record(self.record)

    def driven(self, above=1e5):
        """Tell whether the controller has pushed the valve above ``above`` [Pa]."""
        return any(e.event == "dac" and e.pressure > above for e in self.events())

    def status(self, node, level=None):
        """Return the newest diagnostics of ``node`` (at ``level``, if given), or None."""
        found = [s for _, s in self.diagnostics
                 if s.name.startswith(f"{self.ns}/{node}:") and level in (None, s.level)]
        return found[-1] if found else None

    def values(self, node):
        status = self.status(node)
        return {kv.key: kv.value for kv in status.values} if status else {}

    def fault(self):
        """Trigger the emulator's ``--fault`` now; return when the record says it began."""
        self.emulator.send_signal(signal.SIGUSR1)
        assert self.wait(lambda: any(e.event == "fault" for e in self.events()), 5.0)
        return next(e.t for e in self.events() if e.event == "fault")

    def vented_within(self, t, bound):
        """Tell whether the valve vented within ``bound`` + STALL of ``t``, and stayed so."""
        assert self.wait(lambda: vented_at(self.events(), t) is not None, bound + 10.0)
        return vented_at(self.events(), t) - t <= bound + STALL

    def max_pressure(self):
        return max(e.pressure for e in self.events())

    def close(self):
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(5.0)  # no callback runs on a node being destroyed
        for node in (self.controller, self.reference, self.probe):
            node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)
        for proc in (self.driver, self.emulator):
            stop_process(proc, 10.0)
        self.driver_log.close()


@pytest.fixture
def make_loop(tmp_path):
    loops = []

    def make(**kwargs):
        loop = Loop(tmp_path, **kwargs)
        loops.append(loop)
        return loop

    yield make
    for loop in loops:
        loop.close()


def test_epsmc_tracks_the_papers_reference_through_the_driver(make_loop):
    """
    Over one whole period of the reference (3.3 s), RMS error within 2 mm.

    The reference swings 20 mm (RMS 7 mm about its mean); the sim node tracks
    it to a fraction of a millimetre.  Waited for, up to 40 s: a starved CPU
    spoils some periods, a broken path spoils all.
    """
    # Not a fault test: link tolerances long enough that no stall of this machine trips them.
    loop = make_loop(firmware_timeout=4.0, **{"limits.p_max": 5.0e5, "serial.sample_timeout": 1.0})
    assert loop.wait(loop.driven), loop.log()
    assert loop.wait(lambda: loop.period_rms() < 2.0e-3, 40.0), (
        f"RMS {loop.period_rms() * 1e3:.2f} mm; driver {loop.values('driver')}"
    )
    values = loop.values("driver")
    assert values["state"] == "active" and values["valve"] == "driven"
    # The board paces the samples at 1 kHz; how close the median comes to 1 ms is the
    # machine's load (bench_driver.py measures it). Its bound here: the link's timeout.
    assert 0.0 < float(values["period_p50_ms"]) < 1.0e3
    assert "jitter_p99_us" in values


def test_the_drivers_limit_holds_whatever_the_controller_asks(make_loop):
    loop = make_loop()
    assert loop.wait(lambda: int(loop.values("driver").get("commands_clamped", "0")) > 0)
    assert loop.driven(0.9 * P_MAX) and loop.max_pressure() <= P_MAX


@pytest.mark.parametrize(
    "fault, words, bound",
    [
        ("rail_hi", "rail", PERIOD),
        ("rail_lo", "rail", PERIOD),
        ("garbage", "corrupted", SAMPLE_TIMEOUT + PERIOD),
        ("crc", "corrupted", SAMPLE_TIMEOUT + PERIOD),
        ("late", "no sample", SAMPLE_TIMEOUT + PERIOD),
        ("unplug", "lost", FIRMWARE_TIMEOUT + PERIOD),
    ],
)
def test_fault_vents_in_time_never_above_p_max_and_is_reported(make_loop, fault, words, bound):
    loop = make_loop(emulate=("--fault", fault))
    assert loop.wait(lambda: loop.driven(0.9 * P_MAX))
    t_fault = loop.fault()
    assert loop.vented_within(t_fault, bound)
    assert loop.wait(lambda: loop.status("driver", DiagnosticStatus.ERROR) is not None)
    assert words in loop.status("driver", DiagnosticStatus.ERROR).message
    assert loop.max_pressure() <= P_MAX


def test_killed_driver_is_vented_by_the_firmware_timeout(make_loop):
    loop = make_loop()
    assert loop.wait(lambda: loop.driven(0.9 * P_MAX))
    loop.driver.send_signal(signal.SIGKILL)
    t_kill = time.monotonic()
    assert loop.vented_within(t_kill, FIRMWARE_TIMEOUT + PERIOD)
    assert any(e.event == "timeout" and e.t >= t_kill for e in loop.events())
    assert loop.max_pressure() <= P_MAX
    # The driver cannot report any more; the controller reports the silence.
    assert loop.wait(lambda: "timeout" in getattr(
        loop.status("controller", DiagnosticStatus.ERROR), "message", ""))


#: A driver stall the board's own timeout (FIRMWARE_TIMEOUT) ends well before it is over [s].
STALL_PAST_FIRMWARE_TIMEOUT = FIRMWARE_TIMEOUT + 0.5


def test_host_stall_while_driving_is_vented_by_the_board_and_latches(make_loop):
    """
    The board vents on its own timeout; the driver, resumed, latches a backend fault.

    Which error of the link reports it depends on where the stall caught the
    driver: the board's timeout flag in the next sample (``own command
    timeout``), or a write the stall made late (``Write timeout``); the
    wiring of each is tested in lockstep (test_driver_lockstep.py).
    """
    loop = make_loop()
    assert loop.wait(lambda: loop.driven(0.9 * P_MAX))
    t_stall = time.monotonic()
    loop.stall_driver(STALL_PAST_FIRMWARE_TIMEOUT)
    assert any(e.event == "timeout" and e.t >= t_stall for e in loop.events())
    assert loop.wait(lambda: loop.status("driver", DiagnosticStatus.ERROR) is not None)
    assert "vented: backend: " in loop.status("driver", DiagnosticStatus.ERROR).message
    assert vented_at(loop.events(), t_stall) is not None  # and stayed vented since
    assert loop.max_pressure() <= P_MAX


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupted_driver_vents_at_once(make_loop, sig):
    loop = make_loop()
    assert loop.wait(lambda: loop.driven(0.9 * P_MAX))
    t_sig = time.monotonic()  # before the signal: the driver may vent before this process runs on
    loop.driver.send_signal(sig)
    assert loop.driver.wait(10.0) == 0, loop.log()
    assert loop.vented_within(t_sig, PERIOD)
    # The driver vented (commands in flight may land first), not the firmware's timeout.  The
    # emulator records the frames the driver wrote before it exited as it reads them, maybe
    # after the driver is gone: waited for, up to the firmware's own timeout and a margin.

    def after_signal():
        return [e.event for e in loop.events() if e.t >= t_sig and e.event != "dac"]

    assert wait_until(after_signal, FIRMWARE_TIMEOUT + 10.0, 0.02)
    assert after_signal()[:1] == ["vent"]
    assert loop.max_pressure() <= P_MAX


def test_controller_stopping_vents_within_command_timeout(make_loop):
    loop = make_loop()
    assert loop.wait(lambda: loop.driven(0.9 * P_MAX))
    loop.executor.remove_node(loop.controller)
    t_stop = time.monotonic()
    assert loop.vented_within(t_stop, COMMAND_TIMEOUT + PERIOD)
    assert loop.wait(lambda: loop.values("driver").get("vent_reason") == "command timeout")
    assert loop.status("driver").level == DiagnosticStatus.WARN
