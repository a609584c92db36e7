"""
The driver on an antagonistic pair: two valve channels, one state machine.

The supervisor on a fake clock, then the node on a two-channel step backend
(test_driver_lockstep.py's, fed by the test) over DDS, domain 85.
"""

import pytest
from rosharness import wait_for
from std_msgs.msg import Bool
from test_driver_lockstep import COMMAND_TIMEOUT, Rig, SCALE, StepBackend, VENT_V

from pma_epsmc.control.safety import SafetyMode
from pma_epsmc.driver.chain import ValveLimits
from pma_epsmc.driver.supervisor import DriverSupervisor
from pma_epsmc.nodes.common import PAIR_COMMANDS

TIMEOUT = 0.05
LIMITS = ValveLimits()
AGO, ANT = 0, 1


def active_pair():
    sup = DriverSupervisor(TIMEOUT, channels=2)
    sup.opened()
    sup.activate()
    assert sup.arm(True)
    return sup


def test_pair_waits_for_a_command_on_both_channels():
    sup = active_pair()
    assert sup.take_command(2e5, 0.0, None, LIMITS, AGO)
    assert sup.mode(0.0) == SafetyMode.WAITING
    assert sup.take_command(1e5, 0.001, None, LIMITS, ANT)
    assert sup.mode(0.001) == SafetyMode.RUNNING
    assert sup.commands == [2e5, 1e5]


def test_one_silent_channel_times_the_pair_out():
    sup = active_pair()
    sup.take_command(2e5, 0.0, None, LIMITS, AGO)
    sup.take_command(1e5, 0.0, None, LIMITS, ANT)
    t = 0.0
    while t < 2 * TIMEOUT:  # the agonist keeps coming, the antagonist stopped
        t += 0.001
        sup.take_command(2e5, t, None, LIMITS, AGO)
    assert sup.check(t) == (SafetyMode.TIMEOUT, True)
    assert sup.vent_reason(t) == "command timeout"


def test_a_timeout_is_counted_once_per_silence_of_either_channel():
    sup = active_pair()
    sup.take_command(2e5, 0.0, None, LIMITS, AGO)
    sup.take_command(1e5, 0.0, None, LIMITS, ANT)
    late = 2 * TIMEOUT
    sup.check(late)
    sup.take_command(2e5, late, None, LIMITS, AGO)  # one channel back: still a timeout
    assert sup.check(late) == (SafetyMode.TIMEOUT, False)
    sup.take_command(1e5, late, None, LIMITS, ANT)
    assert sup.check(late)[0] == SafetyMode.RUNNING
    assert sup.counts["command_timeouts"] == 1


def test_stale_command_on_one_channel_does_not_feed_its_watchdog():
    sup = active_pair()
    sup.take_command(2e5, 0.0, None, LIMITS, AGO)
    assert not sup.take_command(1e5, 0.0, 2 * TIMEOUT, LIMITS, ANT)
    assert sup.mode(0.0) == SafetyMode.WAITING


@pytest.mark.parametrize("latch", ["estop", "fail"])
def test_a_latch_vents_the_pair_until_reset_and_fresh_commands_on_both(latch):
    sup = active_pair()
    sup.take_command(2e5, 0.0, None, LIMITS, AGO)
    sup.take_command(1e5, 0.0, None, LIMITS, ANT)
    sup.estop() if latch == "estop" else sup.fail("test")
    assert sup.mode(0.001) in (SafetyMode.ESTOP, SafetyMode.FAULT) and not sup.armed
    sup.reset(active=True)
    assert sup.commands == [None, None]
    sup.take_command(2e5, 0.002, None, LIMITS, AGO)
    assert sup.mode(0.002) == SafetyMode.WAITING


def test_a_self_vent_after_a_command_on_either_channel_is_a_fault():
    sup = active_pair()
    sup.take_command(1e5, 0.0, None, LIMITS, ANT)
    assert not sup.self_vented()


def test_three_channels_are_refused():
    with pytest.raises(ValueError):
        DriverSupervisor(TIMEOUT, channels=3)


# --- the driver node on a two-channel backend, over DDS ------------------------------------

DOMAIN = 85


class PairStepBackend(StepBackend):
    """:class:`StepBackend` with two valve outputs: each write is of both channels."""

    valve_channels = 2

    def write_valve_voltages(self, volts) -> None:
        self.events.append(("write2", tuple(volts)))


class PairRig(Rig):
    """The driver node with ``pair.enabled`` on a two-channel step backend, and a probe."""

    def __init__(self, backend_cls: type = PairStepBackend) -> None:
        super().__init__(DOMAIN, backend_cls, PAIR_COMMANDS, **{"pair.enabled": True})

    def drive(self, p_ago, p_ant, seconds):
        """Command both channels every 10 ms (within the timeout) for ``seconds`` of clock."""
        for _ in range(round(seconds / 0.01)):
            self.t += 0.01
            self.command(p_ago, channel=AGO)
            self.command(p_ant, channel=ANT)

    def writes(self):
        return [v for kind, v in self.backend.events if kind == "write2"]


@pytest.fixture
def pair_rig():
    rig = PairRig()
    yield rig
    rig.close()


def test_driver_pair_drives_both_channels_only_once_both_commanded(pair_rig):
    rig = pair_rig
    rig.sample()
    rig.command(2.0e5, channel=AGO)
    rig.sample()
    assert all(v == (VENT_V, VENT_V) for v in rig.writes()), "driven on one channel's command"
    rig.drive(2.0e5, 1.0e5, 0.3)  # the rate limit lets both reach their commands
    a, n = rig.writes()[-1]
    assert a == pytest.approx(SCALE.volts(2.0e5), abs=2e-3)
    assert n == pytest.approx(SCALE.volts(1.0e5), abs=2e-3)


def test_driver_pair_vents_both_channels_when_one_falls_silent(pair_rig):
    rig = pair_rig
    rig.sample()
    rig.drive(2.0e5, 1.0e5, 0.1)
    rig.sample()
    assert rig.writes()[-1][0] > VENT_V
    rig.t += 0.5 * COMMAND_TIMEOUT
    rig.command(2.0e5, channel=AGO)  # the agonist goes on, the antagonist stopped
    rig.t += 0.6 * COMMAND_TIMEOUT
    rig.sample()  # the command just written: this sample writes nothing, the next one does
    rig.sample()
    assert rig.writes()[-1] == (VENT_V, VENT_V)
    assert rig.driver.counts["command_timeouts"] == 1


def test_driver_pair_estop_vents_both_channels(pair_rig):
    rig = pair_rig
    rig.sample()
    rig.drive(2.0e5, 1.0e5, 0.1)
    assert rig.writes()[-1][0] > VENT_V
    pub = rig.probe.create_publisher(Bool, "estop", 10)
    wait_for(lambda: pub.get_subscription_count() > 0, "estop matched")
    since = len(rig.backend.events)
    pub.publish(Bool(data=True))
    wait_for(lambda: ("vent", VENT_V) in rig.backend.events[since:], "the e-stop's vent")
    rig.sample()
    after = rig.backend.events[since:]
    assert ("vent", VENT_V) in after  # the backend vents every channel
    assert all(kind != "write2" or v == (VENT_V, VENT_V) for kind, v in after)
    assert [c.volts for c in rig.driver._valves] == [VENT_V, VENT_V]


def test_driver_pair_refuses_a_one_channel_backend():
    rig = PairRig(backend_cls=StepBackend)
    try:
        assert rig.driver.sup.fault.startswith("configure:")
        assert "valve channel" in rig.driver.sup.fault
    finally:
        rig.close()
