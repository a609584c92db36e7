"""
The controller node's safety behaviour over DDS, with the probe as its position sensor.

Sensor dropout, e-stop latch and reset, enable/disable and start-up, as
observed on ``pressure_command``, ``~/state``, ``/diagnostics`` and the
services.  Bounds in time are the documented ones plus :data:`STALL` for a
shared, loaded machine that stalls whole processes now and then.
"""

import pytest
from rclpy.parameter import Parameter
from rclpy.time import Time
from rosharness import Feed, settle, stamp_of, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS
from pma_epsmc.nodes.sim_node import SimNode, TRUE_FIELDS

DOMAIN = 11
P_MIN = 5.0e3
PERIOD = 0.002  # the probe's sample period
TIMEOUT = 0.1  # safety.sensor_timeout in these tests
STALL = 0.3
NODE = "/controller"


def start(graph, y=0.0, **params):
    """Start a controller and a sensor feed at ``y``; wait for answers; return both and records."""
    values = {"diagnostics_period": 0.05, "safety.sensor_timeout": TIMEOUT}
    values.update(params)
    commands = graph.collect(FluidPressure, "pressure_command", depth=10000)
    states = graph.collect(JointState, "controller/state", depth=10000)
    node = graph.start(ControllerNode, **values)
    feed = Feed(graph, y, PERIOD)
    wait_for(lambda: len(commands) > 5, "samples answered")
    return node, feed, commands, states


def push_reference(graph, x):
    """Send a set-point well above the measured position: the law raises the pressure."""
    pub = graph.publisher(JointTrajectoryPoint, "reference")
    graph.wait_matched(pub, "reference")
    pub.publish(JointTrajectoryPoint(positions=[x]))


def wait_pressure_above(commands, p):
    """Wait until the law has raised the command above ``p``."""
    wait_for(lambda: commands and commands[-1].fluid_pressure > p, f"a command above {p} Pa")


def lockstep_loop(graph):
    """Start a controller and a lockstep sim on sim time; return the commands, a time reader."""
    commands = graph.collect(FluidPressure, "pressure_command", depth=100000)
    truth = graph.collect(JointState, "/sim/true_state", depth=100000)
    graph.start(ControllerNode, use_sim_time=True, diagnostics_period=0.05)
    graph.start(SimNode, lockstep=True)

    def now():
        return truth[-1].position[TRUE_FIELDS.index("t")] if truth else 0.0

    return commands, now


def test_the_issue_gains_set_live_vent_and_latch_an_oscillation_error(graph):
    """Issue 7: EPSMC Kp=1e7, H=1e4, I=1e6, Gamma=1e6 shook the joint 15.7-25.7 mm."""
    commands, now = lockstep_loop(graph)
    wait_for(lambda: now() >= 0.2, "the loop running", timeout=60.0)
    push_reference(graph, 0.02)
    wait_for(lambda: now() >= 1.5, "the joint at the set-point", timeout=60.0)
    t_change = now()
    assert graph.set_params(NODE, **{"epsmc.Kp": 1e7, "epsmc.H": 1e4, "epsmc.I": 1e6,
                                     "epsmc.Gamma": 1e6})[0].successful
    values = graph.wait_diag(NODE, lambda d: d["mode"] == "oscillation", "the oscillation")
    assert values["level"] == "2"  # ERROR
    assert values["oscillations"] == "1" and values["oscillation_latched"] == "true"
    assert "pressure command reversed" in values["message"]
    seen = now()
    wait_for(lambda: now() >= seen + 0.5, "sim time going on", timeout=60.0)
    after = [(stamp_of(m), m.fluid_pressure) for m in commands if stamp_of(m) > t_change]
    last_live = max(t for t, p in after if p != P_MIN)  # the vent starts after it
    assert after[-1][0] - last_live >= 0.4  # and lasts: the law no longer commands
    # measured 0.29-0.38 s; the offline twin trips 0.31 s after it at 20 mm, at most 1.0 s
    # after it anywhere on the paper's reference
    assert last_live - t_change <= 1.5
    assert graph.diag(NODE)["mode"] == "oscillation"


def test_sensor_dropout_vents_within_the_timeout_and_one_period(graph):
    _, feed, commands, _ = start(graph)
    push_reference(graph, 0.02)
    wait_pressure_above(commands, 2 * P_MIN)
    last = feed.stop()
    safe = wait_for(lambda: [m for m in commands if stamp_of(m) > last], "the safe command")[0]
    assert safe.fluid_pressure == P_MIN
    assert TIMEOUT <= stamp_of(safe) - last <= TIMEOUT + PERIOD + STALL


def test_sensor_dropout_is_an_error_on_diagnostics(graph):
    _, feed, _, _ = start(graph)
    feed.stop()
    values = graph.wait_diag(NODE, lambda d: d["mode"] == "timeout", "a timeout status")
    assert values["level"] == "2"  # ERROR
    assert int(values["sensor_timeouts"]) == 1


def test_sensor_dropout_with_hold_keeps_the_applied_command(graph):
    _, feed, commands, _ = start(graph, **{"safety.timeout_action": "hold"})
    push_reference(graph, 0.02)
    wait_pressure_above(commands, 2 * P_MIN)
    last = feed.stop()
    held = [m for m in commands if stamp_of(m) <= last][-1].fluid_pressure
    safe = wait_for(lambda: [m for m in commands if stamp_of(m) > last], "the safe command")[0]
    assert safe.fluid_pressure == held


def test_samples_resuming_end_the_sensor_fault(graph):
    _, feed, _, states = start(graph)
    feed.stop()
    graph.wait_diag(NODE, lambda d: d["mode"] == "timeout", "a timeout status")
    n = len(states)
    feed.running = True
    graph.wait_diag(NODE, lambda d: d["mode"] == "running", "running again")
    wait_for(lambda: len(states) > n, "the law running again")


def test_a_sample_queued_before_the_fault_does_not_end_it(graph):
    """After the timeout vent, a sample stamped before the fault is rejected, not resumed on."""
    _, feed, commands, _ = start(graph)
    last = feed.stop()
    graph.wait_diag(NODE, lambda d: d["mode"] == "timeout", "the sensor fault")
    old = JointState(name=["muscle"], position=[feed.position])  # newer than the last one
    old.header.stamp = Time(seconds=last + 0.001).to_msg()
    feed.pub.publish(old)
    graph.wait_diag(NODE, lambda d: d.get("rejected: sample older than the sensor fault") == "1",
                    "the old sample rejected")
    assert graph.diag(NODE)["mode"] == "timeout"
    assert commands[-1].fluid_pressure == P_MIN


def test_reset_after_timeout_keeps_the_fault_latched_until_reset(graph):
    _, feed, commands, states = start(graph, **{"safety.reset_after_timeout": True})
    feed.stop()
    graph.wait_diag(NODE, lambda d: d["mode"] == "timeout", "a timeout status")
    feed.running = True
    wait_for(lambda: len(feed.stamps) > 50, "samples flowing again")
    settle()
    n = len(states)
    assert graph.diag(NODE)["mode"] == "timeout"
    assert commands[-1].fluid_pressure == P_MIN
    response = graph.call(Trigger, "controller/reset", Trigger.Request())
    assert response.success
    wait_for(lambda: len(states) > n, "the law running after the reset")


def test_estop_vents_at_once(graph):
    _, _, commands, _ = start(graph)
    push_reference(graph, 0.02)
    wait_pressure_above(commands, 2 * P_MIN)
    pub = graph.publisher(Bool, "estop")
    graph.wait_matched(pub, "estop")
    n = len(commands)
    pub.publish(Bool(data=True))
    wait_for(lambda: any(m.fluid_pressure == P_MIN for m in commands[n:]), "the vent")
    settle()
    after = [m.fluid_pressure for m in commands[n:]]
    vent = after.index(P_MIN)
    assert after[vent:] == [P_MIN] * (len(after) - vent)  # no ramp: p_min from the first


def test_resent_sample_after_an_estop_is_answered_with_the_vent(graph):
    """A resend of the last sample (same stamp) must not bring back the pre-e-stop command."""
    _, feed, commands, _ = start(graph)
    push_reference(graph, 0.02)
    wait_pressure_above(commands, 2 * P_MIN)
    last = feed.stop()
    estop = graph.publisher(Bool, "estop")
    graph.wait_matched(estop, "estop")
    estop.publish(Bool(data=True))
    wait_for(lambda: commands[-1].fluid_pressure == P_MIN, "the vent")
    n = len(commands)
    resend = JointState(name=["muscle"], position=[feed.position])
    resend.header.stamp.sec = int(last)
    resend.header.stamp.nanosec = round((last - int(last)) * 1e9)
    feed.pub.publish(resend)
    wait_for(lambda: any(stamp_of(m) == stamp_of(resend) for m in commands[n:]),
             "the answer to the resent sample")
    answers = [m for m in commands[n:] if stamp_of(m) == stamp_of(resend)]
    assert all(m.fluid_pressure == P_MIN for m in answers)


def test_estop_stays_latched_until_reset(graph):
    _, _, commands, states = start(graph)
    pub = graph.publisher(Bool, "estop")
    graph.wait_matched(pub, "estop")
    pub.publish(Bool(data=True))
    graph.wait_diag(NODE, lambda d: d["mode"] == "estop", "an e-stop status")
    pub.publish(Bool(data=False))  # releasing the button is not a reset
    refused = graph.call(SetBool, "controller/enable", SetBool.Request(data=True))
    assert not refused.success and "reset" in refused.message
    settle()
    assert graph.diag(NODE)["mode"] == "estop"
    assert all(m.fluid_pressure == P_MIN for m in commands[-20:])
    assert graph.call(Trigger, "controller/reset", Trigger.Request()).success
    n = len(states)
    assert graph.call(SetBool, "controller/enable", SetBool.Request(data=True)).success
    wait_for(lambda: len(states) > n, "the law running after reset and enable")


def test_disable_ramps_the_command_down_without_a_jump(graph):
    """
    Judged on the receiver's clock, the only one a rate limit on our own clock answers to.

    Delivery may bunch or spread two commands by up to ``JITTER``, so each
    step is bounded by the rate times the arrival gap plus that, and the whole
    ramp by its length at the rate less that.
    """
    rate, high, jitter = 1.0e6, 1.5e5, 0.02
    timed = graph.collect_timed(FluidPressure, "pressure_command", depth=10000)
    # PID: its integral winds the command up against the still feed, whatever the gains
    # (the shipped extended EPSMC holds ~50 kPa against a joint that does not move)
    _, _, commands, _ = start(graph, controller="pid", **{"safety.rate_limit": rate})
    push_reference(graph, 0.04)  # far enough for a steady command above ``high``
    wait_pressure_above(commands, high)
    n = len(timed)
    assert graph.call(SetBool, "controller/enable", SetBool.Request(data=False)).success
    wait_for(lambda: timed[-1][1].fluid_pressure == P_MIN, "the command back at p_min")
    ramp = timed[n - 1:]
    for (ta, a), (tb, b) in zip(ramp, ramp[1:]):
        assert abs(b.fluid_pressure - a.fluid_pressure) <= rate * (tb - ta + jitter)
    top = max(i for i, (_, m) in enumerate(ramp) if m.fluid_pressure >= high)
    assert ramp[-1][0] - ramp[top][0] >= (high - P_MIN) / rate - jitter


def test_enable_starts_from_the_applied_command_and_the_measured_position(graph):
    _, feed, commands, states = start(graph, 0.012, enable_on_start=False)
    settle(0.1)
    n = len(states)
    assert n == 0  # disabled: the law does not run
    assert graph.call(SetBool, "controller/enable", SetBool.Request(data=True)).success
    wait_for(lambda: len(states) > n, "the law running")
    first = dict(zip(STATE_FIELDS, states[n].position))
    assert first["proxy"] == pytest.approx(0.012)
    assert first["xd"] == pytest.approx(0.012)  # no reference yet: hold where it is
    answered = [m for m in commands if stamp_of(m) == stamp_of(states[n])]
    assert answered and answered[0].fluid_pressure == P_MIN


# --- no input can hold the watchdog off -----------------------------------------------
# The executor runs callbacks in the order their messages came: a flood queues the
# watchdog's timer (and the samples) behind it. These tests call the node's callbacks
# directly, on sim time set by hand and with the node not spun, so nothing but the input's
# own callback can run: the vent (or the sample's answer) must come from it.

T0 = 100.0  # sim time of the last good sample [s]


@pytest.fixture
def unspun(graph):
    """Yield a controller on hand-set sim time, not spun, and its published commands."""
    node = ControllerNode(context=graph.ctx, parameter_overrides=[
        Parameter("use_sim_time", value=True),
        Parameter("safety.sensor_timeout", value=TIMEOUT)])
    sent = []
    node.pub_commands[0].publish = sent.append
    node._on_point(JointTrajectoryPoint(positions=[0.02]))
    for k in range(10, -1, -1):  # 1 ms apart up to T0: the law raises the pressure
        node.get_clock().set_ros_time_override(Time(seconds=T0 - k * 0.001))
        node._on_sample(sample_at(T0 - k * 0.001, 0.0))
    assert sent[-1].fluid_pressure > P_MIN
    yield node, sent
    node.destroy_node()


def sample_at(t, y):
    msg = JointState(name=["muscle"], position=[y])
    msg.header.stamp = Time(seconds=t).to_msg()
    return msg


def after_the_timeout(node):
    """Move sim time past the sensor timeout since the last sample (the timer never runs)."""
    t = T0 + TIMEOUT + 0.002
    node.get_clock().set_ros_time_override(Time(seconds=t))
    return t


def test_a_bad_sample_after_the_sensor_timeout_vents_in_its_own_callback(unspun):
    node, sent = unspun
    t = after_the_timeout(node)
    n = len(sent)
    node._on_sample(sample_at(t, float("nan")))  # one of a NaN flood
    assert [m.fluid_pressure for m in sent[n:]] == [P_MIN]


def test_a_reference_after_the_sensor_timeout_vents_in_its_own_callback(unspun):
    node, sent = unspun
    after_the_timeout(node)
    n = len(sent)
    node._on_point(JointTrajectoryPoint(positions=[0.01]))  # one of a reference flood
    assert [m.fluid_pressure for m in sent[n:]] == [P_MIN]


def test_the_vent_reports_how_long_after_the_timeout_it_went_out(unspun):
    """The sensor-loss vent's lateness, on ``/diagnostics``: from the timeout, not its tick."""
    node, sent = unspun
    after_the_timeout(node)  # 2 ms past the timeout
    node._on_point(JointTrajectoryPoint(positions=[0.01]))
    assert sent[-1].fluid_pressure == P_MIN
    assert node.vent_late == pytest.approx(0.002, abs=1e-8)
    node.get_clock().set_ros_time_override(Time(seconds=T0 + 2 * TIMEOUT))
    node._on_point(JointTrajectoryPoint(positions=[0.01]))  # the fault goes on: no new vent
    assert sent[-1].fluid_pressure == P_MIN
    assert node.vent_late_max == pytest.approx(0.002, abs=1e-8)


def test_the_watchdog_does_not_vent_again_before_half_a_timeout(unspun):
    node, sent = unspun
    t = after_the_timeout(node)
    node._on_sample(sample_at(t, float("nan")))
    n = len(sent)
    node.get_clock().set_ros_time_override(Time(seconds=t + 0.4 * TIMEOUT))
    node._on_sample(sample_at(t + 0.4 * TIMEOUT, float("nan")))
    assert len(sent) == n
    node.get_clock().set_ros_time_override(Time(seconds=t + 0.6 * TIMEOUT))
    node._on_sample(sample_at(t + 0.6 * TIMEOUT, float("nan")))
    assert [m.fluid_pressure for m in sent[n:]] == [P_MIN]


class FakeClock:
    """Stand-in for the watchdog's steady clock: ``step`` s pass a reading, up to ``end``."""

    def __init__(self, t: float) -> None:
        self.t, self.step, self.end = t, 0.0, t
        self.moving = lambda: True  # time stands still while this says False

    def now(self) -> Time:
        if self.moving():
            self.t = min(self.t + self.step, self.end)
        return Time(seconds=self.t)


def on_steady_time(graph, step):
    """Return a controller on a fake steady clock, unspun, one sample answered, and its sends."""
    node = ControllerNode(context=graph.ctx, parameter_overrides=[
        Parameter("safety.sensor_timeout", value=TIMEOUT)])
    sent = []
    node.pub_commands[0].publish = sent.append
    clock = node.watch_clock = FakeClock(T0)
    node._on_point(JointTrajectoryPoint(positions=[0.02]))
    node._on_sample(sample_at(node.get_clock().now().nanoseconds * 1e-9, 0.0))
    assert len(sent) == 1
    clock.t = T0 + TIMEOUT - 0.003  # the watchdog's tick, 3 ms early
    clock.step, clock.end = step, T0 + TIMEOUT + 0.0005  # time stops 0.5 ms after the timeout
    return node, sent


def test_a_slow_publish_does_not_let_the_next_command_out_faster_than_the_rate(graph):
    """
    The rate limit holds between the publishes, whatever stamped them.

    Each command's publish takes 0.9 ms on the supervisor's clock (a write held in the
    middleware), and the next sample is handled 0.1 ms after it returns: two commands
    0.1 ms apart may differ by the rate times 0.1 ms, not times the 1 ms between the
    samples (a campaign run saw 41.7 kPa in 0.92 ms of the sender's stamps, 20.9 allowed).
    """
    node = ControllerNode(context=graph.ctx, parameter_overrides=[
        Parameter("safety.sensor_timeout", value=TIMEOUT)])
    clock = node.watch_clock = FakeClock(T0)
    sent = []  # (command, clock when the publish began, when it returned)

    def publish(msg):
        start = clock.t
        clock.t = clock.end = clock.t + 0.9e-3
        sent.append((msg.fluid_pressure, start, clock.t))

    node.pub_commands[0].publish = publish
    node._on_point(JointTrajectoryPoint(positions=[0.02]))  # far off: the command ramps
    for _ in range(20):
        clock.t = clock.end = clock.t + 0.1e-3
        node._on_sample(sample_at(node.get_clock().now().nanoseconds * 1e-9, 0.0))
    rate = node.safety.rate_limit
    steps = [(b[0] - a[0], b[1] - a[2]) for a, b in zip(sent, sent[1:])]
    assert max(du for du, _ in steps) > 0.0  # it ramps: the bound below is not vacuous
    assert all(abs(du) <= rate * gap + 1e-6 for du, gap in steps), steps
    node.destroy_node()


def test_the_watchdogs_early_tick_waits_for_the_timeout_then_vents(graph):
    node, sent = on_steady_time(graph, step=0.0005)
    node._on_watchdog()
    assert [m.fluid_pressure for m in sent[1:]] == [P_MIN]
    assert node.vent_late == pytest.approx(0.0005, abs=1e-9)  # measured from the timeout
    node.destroy_node()


def test_a_sample_during_the_watchdogs_wait_is_answered_and_nothing_vents(graph):
    node, sent = on_steady_time(graph, step=1e-9)  # the wait outlasts the delivery below
    pub = graph.publisher(JointState, "joint_state")
    graph.wait_matched(pub, "joint_state")
    sample = sample_at(node.get_clock().now().nanoseconds * 1e-9, 0.0)
    pub.publish(sample)
    node._on_watchdog()
    assert [m.header.stamp for m in sent[1:]] == [sample.header.stamp]  # its answer only
    assert node.sup.timeouts == 0
    node.destroy_node()


def test_the_watchdogs_wait_answers_the_other_joints_of_its_process(graph):
    """In a multi-joint process (``peers``) the wait does not hold the other joints up."""
    node, sent = on_steady_time(graph, step=0.0005)
    knee = ControllerNode(context=graph.ctx, cli_args=["--ros-args", "-r", "__ns:=/knee"])
    knee_sent = []
    knee.pub_commands[0].publish = knee_sent.append
    node.peers = [knee]
    node.watch_clock.moving = lambda: bool(knee_sent)  # no time passes until the knee answers
    pub = graph.publisher(JointState, "/knee/joint_state")
    graph.wait_matched(pub, "/knee/joint_state")
    pub.publish(sample_at(knee.get_clock().now().nanoseconds * 1e-9, 0.0))
    node._on_watchdog()
    assert len(knee_sent) == 1
    assert [m.fluid_pressure for m in sent[1:]] == [P_MIN]
    knee.destroy_node()
    node.destroy_node()


def test_a_reference_callback_first_answers_the_sample_waiting(graph, unspun):
    """Under a reference flood the samples wait behind it: each reference takes one first."""
    node, sent = unspun
    pub = graph.publisher(JointState, "joint_state")
    graph.wait_matched(pub, "joint_state")
    t = T0 + 0.001
    node.get_clock().set_ros_time_override(Time(seconds=t))
    pub.publish(sample_at(t, 0.0))

    def answered():
        node._on_point(JointTrajectoryPoint(positions=[0.01]))
        return any(stamp_of(m) == t for m in sent)
    wait_for(answered, "the waiting sample answered from a reference's callback")


def test_holding_a_stale_reference_counts_no_rejection_for_a_reference_within_the_limits(graph):
    """
    The reference watchdog's hold takes the sample's reference once, not twice.

    A set-point within the limits, on hand-set sim time 1 ms apart: each
    sample's reference passes the checks and the motion limiter unchanged,
    so no sample, the hold's included, counts a rejection.
    """
    node = ControllerNode(context=graph.ctx, parameter_overrides=[
        Parameter("use_sim_time", value=True), Parameter("reference_timeout", value=0.05),
        Parameter("safety.sensor_timeout", value=10.0)])
    node.pub_commands[0].publish = lambda msg: None
    node.get_clock().set_ros_time_override(Time(seconds=T0))
    node._on_point(JointTrajectoryPoint(positions=[0.01]))
    try:
        for k in range(100):  # 0.1 s: the reference goes stale at 0.05 s
            t = T0 + k * 0.001
            node.get_clock().set_ros_time_override(Time(seconds=t))
            node._on_sample(sample_at(t, 0.0))
        assert node.ref_watch.timeouts == 1
        assert node.rejected == {}
    finally:
        node.destroy_node()
