"""
The reference path of the controller node over DDS (issue 7, holes 4 and 5).

- The set-point the law follows (``xd vd ad`` on ``~/state``) moves within
  ``safety.v_max`` and ``safety.a_max`` whatever the reference does.
- A trajectory is read between two samples, so its size is bounded: the
  largest accepted one leaves no gap between commands above one
  ``sensor_timeout``, and larger ones are rejected with a reason.
- The process that takes trajectories off DDS for the controller (its
  intake), killed, is restarted and takes them again.

Trajectories are serialized before the measured window and published as
bytes: the probe shares the process (and its GIL) with the controller, so
building the message there would stall the controller too.
"""

import os
import signal
import time

from builtin_interfaces.msg import Duration
from rclpy.serialization import serialize_message
from rosharness import Feed, settle, stamp_of, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.control.safety import SafetyConfig
from pma_epsmc.nodes.common import EVENT_QOS, from_sec
from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS

DOMAIN = 44
NODE = "/controller"
PERIOD = 0.002  # the probe's sample period
CFG = SafetyConfig()
LIMIT = CFG.max_trajectory_points
#: Rounding of the node's float arithmetic on stamps and positions.
TOL = 1e-9


#: Where the probe holds the joint (and so the stream's set-point).
HOME = 0.01
#: A constant trajectory there: it moves the set-point off HOME once taken.
AWAY = 0.012


def start(graph, **params):
    """Start a controller on a 2 ms feed at HOME; return its commands and states, timed."""
    values = {"diagnostics_period": 0.05}
    values.update(params)
    commands = graph.collect_timed(FluidPressure, "pressure_command", depth=100000)
    states = graph.collect_timed(JointState, "controller/state", depth=100000)
    graph.start(ControllerNode, **values)
    Feed(graph, HOME, PERIOD)
    wait_for(lambda: len(states) > 5, "the law running")
    return commands, states


def trajectory(n, x=None, velocities=False):
    """``n`` single-joint knots 1 ms apart from now on (stamp zero), at ``x(k)`` or AWAY."""
    msg = JointTrajectory()
    for k in range(n):
        point = JointTrajectoryPoint(positions=[AWAY if x is None else x(k)],
                                     time_from_start=from_sec(k * 1e-3, Duration))
        if velocities:
            point.velocities = [0.0]
        msg.points.append(point)
    return msg


def send(graph, commands, *msgs):
    """Publish ``msgs`` in order as bytes serialized beforehand; return when they went out."""
    data = [serialize_message(msg) for msg in msgs]
    pub = graph.publisher(JointTrajectory, "reference_trajectory", EVENT_QOS)
    graph.wait_matched(pub, "reference_trajectory")
    ready = time.monotonic()  # the stall of serializing is over once a command follows it
    wait_for(lambda: commands[-1][0] > ready, "a command after serializing")
    t = time.monotonic()
    for d in data:
        pub.publish(d)
    return t


def rejected(graph, reason):
    return int((graph.diag(NODE) or {}).get(f"rejected: {reason}", "0"))


def taken(commands, states, since):
    """Arrival of the first command computed with the trajectory (the set-point off HOME)."""
    assert all(m.position[0] == HOME for t, m in list(states) if t < since)
    first = wait_for(lambda: next(
        (m for t, m in list(states) if t > since and m.position[0] != HOME), None
    ), "a set-point off HOME")
    return wait_for(lambda: next(
        (t for t, m in list(commands) if stamp_of(m) == stamp_of(first)), None
    ), "its command")


def largest_gap(commands, t0, t1):
    """Longest interval between consecutive command arrivals from the last before t0 to t1."""
    times = [t for t, _ in list(commands)]
    window = [t for t in times if t <= t1][-(1 + sum(t0 <= t <= t1 for t in times)):]
    return max(b - a for a, b in zip(window, window[1:]))


def set_points(states, since):
    """``(stamp, xd, vd, ad)`` of every state stamped after ``since``, in order."""
    rows = sorted((stamp_of(m), *m.position[:3]) for _, m in list(states)
                  if stamp_of(m) > since)
    assert [STATE_FIELDS[i] for i in range(3)] == ["xd", "vd", "ad"]
    return rows


def assert_within_limits(rows):
    """Check that the set-point moves no faster than v_max nor speeds up beyond a_max."""
    assert len(rows) > 50
    for (t0, x0, v0, _), (t1, x1, v1, a1) in zip(rows, rows[1:]):
        dt = t1 - t0
        assert abs(x1 - x0) <= CFG.v_max * dt + TOL
        assert abs(v1 - v0) <= CFG.a_max * dt + TOL
        assert abs(v1) <= CFG.v_max + TOL and abs(a1) <= CFG.a_max + TOL


# --- hole 5: the set-point's motion ----------------------------------------------------

#: No sensor fault (and so no restart of the set-point) however loaded the machine.
PATIENT = {"safety.sensor_timeout": 10.0}


def test_an_alternating_workspace_stream_moves_the_set_point_within_the_limits(graph):
    _, states = start(graph, **PATIENT)
    pub = graph.publisher(JointTrajectoryPoint, "reference")
    graph.wait_matched(pub, "reference")
    since = stamp_of(states[-1][1])
    for k in range(250):  # zero-velocity set-points, x_min <-> x_max, about one per sample
        pub.publish(JointTrajectoryPoint(positions=[CFG.x_max if k % 2 else CFG.x_min],
                                         velocities=[0.0]))
        time.sleep(PERIOD)
    assert_within_limits(set_points(states, since))


def test_a_45_m_s_zigzag_trajectory_moves_the_set_point_within_the_limits(graph):
    commands, states = start(graph, **PATIENT)
    # knots 1 ms apart alternating x_min <-> x_max at rest: 45 m/s
    msg = trajectory(LIMIT, lambda k: CFG.x_max if k % 2 else CFG.x_min, velocities=True)
    since = stamp_of(states[-1][1])
    send(graph, commands, msg)
    graph.wait_diag(NODE, lambda d: d["reference"] == "trajectory", "the trajectory taken")
    settle(LIMIT * 1e-3)
    assert_within_limits(set_points(states, since))
    assert rejected(graph, "reference motion limited") > 0


# --- hole 4: trajectory size -----------------------------------------------------------

#: The default sensor timeout, the bound on every gap between commands.  The largest
#: accepted trajectory costs about 3 ms of the loop on the 2-core test machine under load
#: (benchmarks/bench_trajectory.py); the rest is the 2 ms feed period and scheduling.  The
#: window measured ends with the first command computed with the trajectory, so it holds
#: only a few periods: the machine's own rare stalls seldom fall in it.
TIMEOUT = CFG.sensor_timeout


def sensor_timeouts(graph):
    """Return the controller's sensor timeouts in a status published from now on."""
    n = len(graph.statuses)
    wait_for(lambda: len(graph.statuses) > n + 1, "a new status")  # not one in flight
    return graph.diag(NODE)["sensor_timeouts"]


def test_the_largest_accepted_trajectory_leaves_no_command_gap_above_a_sensor_timeout(graph):
    commands, states = start(graph)
    # the intake process up (its start-up is not the trajectory's cost), then the count
    graph.wait_matched(graph.publisher(JointTrajectory, "reference_trajectory", EVENT_QOS),
                       "reference_trajectory")
    before = sensor_timeouts(graph)
    # positions alone (a natural spline): the costliest points to prepare
    t0 = send(graph, commands, trajectory(LIMIT))
    t1 = taken(commands, states, t0)
    assert largest_gap(commands, t0, t1) <= TIMEOUT
    # a watchdog vent fills a gap with commands: no sensor timeout while it was taken
    assert sensor_timeouts(graph) == before


def test_a_trajectory_one_point_over_the_limit_is_rejected_with_the_reason(graph):
    commands, _ = start(graph)
    send(graph, commands, trajectory(LIMIT + 1, velocities=True))
    graph.wait_diag(NODE, lambda d: d.get("rejected: bad trajectory: too many points") == "1",
                    "the trajectory rejected")
    assert graph.diag(NODE)["reference"] == "stream"


def test_a_far_larger_trajectory_is_rejected_unread_without_a_command_gap(graph):
    commands, states = start(graph)
    # reading it would stall the loop ~20 times as long; a small one after it marks the end
    t0 = send(graph, commands, trajectory(20 * LIMIT, velocities=True), trajectory(2))
    t1 = taken(commands, states, t0)
    assert largest_gap(commands, t0, t1) <= TIMEOUT
    graph.wait_diag(NODE, lambda d: d.get("rejected: bad trajectory: too large") == "1",
                    "the trajectory rejected")


def test_a_killed_trajectory_intake_is_restarted_and_takes_trajectories_again(graph):
    start(graph)
    node = graph._nodes[-1]
    graph.wait_diag(NODE, lambda d: d.get("trajectory_intake_restarts") == "0", "a status")
    os.kill(node.intake._proc.pid, signal.SIGKILL)
    graph.wait_diag(NODE, lambda d: d.get("trajectory_intake_restarts") == "1",
                    "the intake restarted")
    pub = graph.publisher(JointTrajectory, "reference_trajectory", EVENT_QOS)
    data = serialize_message(trajectory(LIMIT))

    def taken():
        # resent: the publisher may have matched the killed intake's endpoint first
        pub.publish(data)
        return graph.wait_diag(NODE, lambda d: True, "a status")["reference"] == "trajectory"
    wait_for(lambda: taken() or time.sleep(0.5), "a trajectory taken by the new intake")
