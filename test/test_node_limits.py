"""
Limits in force on every path of the controller node, over DDS (issue 7, holes 2, 3, 7).

The probe is the position sensor.  A command "after" a change answers a
sample stamped after the change was accepted (or, from the watchdog, carries
a clock stamp after it), so it was computed with the new limits in force.
Bounds in time are windows on the probe's clock that contain the controller's
own, so delivery delays on a loaded machine only widen them.
"""

import pytest
from rclpy.time import Time
from rosharness import Feed, stamp_of, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.nodes.controller_node import ControllerNode

DOMAIN = 41
NODE = "/controller"
PERIOD = 0.002  # the probe's sample period
P_MIN = 5.0e3


def start(graph, **params):
    """Start a controller driving toward a set-point far above the sensor (the command climbs)."""
    values = {"diagnostics_period": 0.05, "safety.sensor_timeout": 0.1, "controller": "pid"}
    values.update(params)
    commands = graph.collect(FluidPressure, "pressure_command", depth=100000)
    graph.start(ControllerNode, **values)
    feed = Feed(graph, 0.0, PERIOD)
    wait_for(lambda: len(commands) > 5, "samples answered")
    pub = graph.publisher(JointTrajectoryPoint, "reference")
    graph.wait_matched(pub, "reference")
    pub.publish(JointTrajectoryPoint(positions=[0.03]))
    return feed, commands


def now(graph) -> float:
    return graph.probe.get_clock().now().nanoseconds * 1e-9


def after(commands, t):
    return [m.fluid_pressure for m in list(commands) if stamp_of(m) > t]


def test_a_lowered_p_max_bounds_every_later_command(graph):
    feed, commands = start(graph)
    wait_for(lambda: commands[-1].fluid_pressure > 4.0e5, "the command near the top")
    [result] = graph.set_params(NODE, **{"loop.p_max": 1.0e5, "safety.rate_limit": 1000.0})
    assert result.successful, result.reason
    t = now(graph)
    wait_for(lambda: len(after(commands, t)) > 50, "commands after the change")
    assert max(after(commands, t)) <= 1.0e5


def test_a_lowered_p_max_bounds_the_held_command_while_the_sensor_is_silent(graph):
    feed, commands = start(graph, **{"safety.timeout_action": "hold"})
    wait_for(lambda: commands[-1].fluid_pressure > 4.0e5, "the command near the top")
    feed.stop()
    wait_for(lambda: graph.diag(NODE)["mode"] == "timeout", "the sensor fault")
    [result] = graph.set_params(NODE, **{"loop.p_max": 1.0e5})
    assert result.successful, result.reason
    t = now(graph)
    wait_for(lambda: len(after(commands, t)) > 3, "watchdog commands after the change")
    assert max(after(commands, t)) <= 1.0e5


@pytest.mark.parametrize("name, value", [
    ("loop.p_max", 6.0e5), ("safety.rate_limit", 1.0e8), ("safety.sensor_timeout", 0.5),
    ("safety.x_max", 0.05), ("safety.x_min", -0.01), ("safety.v_max", 1.0),
])
def test_a_live_change_that_loosens_a_limit_is_refused(graph, name, value):
    graph.start(ControllerNode)
    [result] = graph.set_params(NODE, **{name: value})
    assert not result.successful
    assert "may only be" in result.reason
    assert graph.get_params(NODE, name)[name] != value


def test_a_live_use_sim_time_change_is_refused_and_the_loop_keeps_running(graph):
    feed, commands = start(graph)
    [result] = graph.set_params(NODE, use_sim_time=True)
    assert not result.successful
    assert "use_sim_time" in result.reason
    t = now(graph)
    wait_for(lambda: len(after(commands, t)) > 20, "commands after the refused change")
    assert graph.diag(NODE)["mode"] == "running"
    assert graph.get_params(NODE, "use_sim_time")["use_sim_time"] is False


def test_a_sample_stamped_ahead_does_not_stretch_the_rate_limit(graph):
    """
    The rate limit is paced by the controller's own clock, not by the stamps.

    After the stream's last sample is answered, one sample arrives stamped
    0.3 s ahead (inside a raised max_stamp_lead): a limit paced by stamps lets
    the command jump by ``rate_limit`` x 0.1 s (its cap).  The controller
    handed its two commands out between the publication of the earlier sample
    and the moment the probe saw the later answer, so paced by its own clock
    the jump is at most ``rate_limit`` times that window (no slack needed).
    """
    rate, lead = 1.0e6, 0.3
    feed, commands = start(graph, **{"safety.rate_limit": rate, "safety.max_stamp_lead": 0.5})
    wait_for(lambda: commands[-1].fluid_pressure > 5.0e4, "the command ramping at the rate")
    last = feed.stop()  # settles: no tick in progress can replace the lead sample (depth 1)
    wait_for(lambda: stamp_of(commands[-1]) == last, "the last sample answered")
    before = commands[-1]
    n = len(commands)
    msg = JointState(name=["muscle"], position=[0.0])
    msg.header.stamp = Time(seconds=now(graph) + lead).to_msg()
    feed.pub.publish(msg)
    wait_for(lambda: len(commands) > n, "the lead sample answered")
    window = now(graph) - stamp_of(before)
    answer = commands[n]
    assert stamp_of(answer) == stamp_of(msg)
    assert answer.fluid_pressure - before.fluid_pressure <= rate * window
