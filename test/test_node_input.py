"""
Bad input of every kind over DDS: rejected or clamped, counted, never passed to the law.

One controller (and one sim, for bad commands) for the whole module; the
probe publishes one message at a time with default QoS.  A sample reaches
the law if and only if a ``pressure_command`` and a ``~/state`` carry its
stamp.
"""

import math

from builtin_interfaces.msg import Duration
import pytest
from rosharness import Graph, settle, stamp_of, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.nodes.common import from_sec
from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS
from pma_epsmc.nodes.sim_node import SimNode

DOMAIN = 12
NODE = "/controller"
X_MAX = 0.04  # safety.x_max default


class Loop:
    """The controller under test, with probe publishers and recorders."""

    def __init__(self, graph):
        self.graph = graph
        self.commands = graph.collect(FluidPressure, "pressure_command", depth=1000)
        self.states = graph.collect(JointState, "controller/state", depth=1000)
        graph.start(ControllerNode, diagnostics_period=0.05,
                    **{"safety.sensor_timeout": 10.0})
        # a sim of its own, idle in lockstep (no controller answers it)
        graph.start(SimNode, namespace="/idle", lockstep=True, diagnostics_period=0.05)
        self.samples = graph.publisher(JointState, "joint_state")
        self.points = graph.publisher(JointTrajectoryPoint, "reference")
        self.trajectories = graph.publisher(JointTrajectory, "reference_trajectory")
        self.pressure = graph.publisher(FluidPressure, "/idle/pressure_command")
        for pub, what in ((self.samples, "joint_state"), (self.points, "reference"),
                          (self.trajectories, "reference_trajectory")):
            graph.wait_matched(pub, what)
        self.graph.wait_matched(self.pressure, "/idle/pressure_command")
        self.sample(0.0)
        graph.wait_diag(NODE, lambda d: d["mode"] == "running", "the law running")

    def now(self):
        return self.graph.probe.get_clock().now().nanoseconds * 1e-9

    def sample(self, y=0.0, stamp=None, **fields):
        """Publish one sample; return its stamp."""
        msg = JointState(name=["muscle"], position=[y])
        for key, value in fields.items():
            setattr(msg, key, value)
        msg.header.stamp = from_sec(self.now() if stamp is None else stamp)
        self.samples.publish(msg)
        return stamp_of(msg)

    def count(self, reason, node=NODE, key=None):
        values = self.graph.diag(node) or {}
        return int(values.get(key or f"rejected: {reason}", "0"))

    def wait_count(self, reason, n, node=NODE, key=None):
        self.graph.wait_diag(
            node, lambda d: int(d.get(key or f"rejected: {reason}", "0")) >= n,
            f"{reason} counted {n} times",
        )

    def reached_law(self, stamp):
        return (any(stamp_of(m) == stamp for m in self.commands)
                or any(stamp_of(m) == stamp for m in self.states))

    def answered(self, stamp):
        """Wait for the answer to the sample stamped ``stamp``; return its ~/state values."""
        state = wait_for(lambda: [m for m in self.states if stamp_of(m) == stamp],
                         "the sample answered")[0]
        return dict(zip(STATE_FIELDS, state.position))


@pytest.fixture(scope="module")
def loop():
    graph = Graph(DOMAIN)
    yield Loop(graph)
    graph.close()


BAD_SAMPLES = {
    "nan position": ("non-finite sample", {"position": [math.nan]}),
    "inf position": ("non-finite sample", {"position": [math.inf]}),
    "position beyond the sensor range": ("sample out of range", {"position": [0.5]}),
    "two positions for one name": ("wrong-length arrays", {"position": [0.0, 0.0]}),
    "no position": ("wrong-length arrays", {"position": []}),
    "two velocities for one position": ("wrong-length arrays", {"velocity": [0.0, 0.0]}),
    "nan velocity": ("non-finite velocity", {"velocity": [math.nan]}),
}


@pytest.mark.parametrize("kind", BAD_SAMPLES)
def test_bad_sample_is_rejected_counted_and_kept_from_the_law(loop, kind):
    reason, fields = BAD_SAMPLES[kind]
    before = loop.count(reason)
    stamp = loop.sample(**fields)
    loop.wait_count(reason, before + 1)
    settle(0.1)
    assert not loop.reached_law(stamp)


@pytest.mark.parametrize("offset, reason", [(-2.0, "stamp in the past"),
                                            (2.0, "stamp in the future")])
def test_sample_with_a_stale_or_future_stamp_is_rejected(loop, offset, reason):
    before = loop.count(reason)
    stamp = loop.sample(stamp=loop.now() + offset)
    loop.wait_count(reason, before + 1)
    settle(0.1)
    assert not loop.reached_law(stamp)


def test_sample_older_than_the_last_accepted_one_is_rejected(loop):
    first = loop.sample()
    loop.answered(first)
    before = loop.count("stamp not increasing")
    stamp = loop.sample(stamp=first - 0.01)
    loop.wait_count("stamp not increasing", before + 1)
    settle(0.1)
    assert not loop.reached_law(stamp)


def test_good_sample_reaches_the_law(loop):
    stamp = loop.sample(0.003)
    state = loop.answered(stamp)
    assert state["xd"] - state["error"] == pytest.approx(0.003)  # the law saw y = 3 mm


BAD_POINTS = {
    "nan position": ("non-finite reference", {"positions": [math.nan]}),
    "inf velocity": ("non-finite reference", {"positions": [0.01], "velocities": [math.inf]}),
    "two positions": ("wrong-length arrays", {"positions": [0.01, 0.02]}),
    "no position": ("wrong-length arrays", {"positions": []}),
    "acceleration without velocity": (
        "wrong-length arrays", {"positions": [0.01], "accelerations": [0.0]}),
}


@pytest.mark.parametrize("kind", BAD_POINTS)
def test_bad_reference_point_is_rejected_and_counted(loop, kind):
    reason, fields = BAD_POINTS[kind]
    loop.points.publish(JointTrajectoryPoint(positions=[0.01]))
    stamp = loop.sample()
    loop.wait_count(reason, 0)
    before = loop.count(reason)
    loop.points.publish(JointTrajectoryPoint(**fields))
    loop.wait_count(reason, before + 1)
    stamp = loop.sample()
    assert math.isfinite(loop.answered(stamp)["xd"])


def test_reference_outside_the_workspace_is_clamped_to_it_and_counted(loop):
    before = loop.count("reference outside workspace")
    loop.points.publish(JointTrajectoryPoint(positions=[0.5]))
    loop.wait_count("reference outside workspace", before + 1)
    settle(0.05)
    xd = loop.answered(loop.sample())["xd"]
    assert xd <= X_MAX


def _trajectory(times, positions, stamp=0.0, velocities=None):
    msg = JointTrajectory()
    msg.header.stamp = from_sec(stamp)
    for i, (t, x) in enumerate(zip(times, positions)):
        point = JointTrajectoryPoint(positions=x if isinstance(x, list) else [x],
                                     time_from_start=from_sec(t, Duration))
        if velocities is not None:
            point.velocities = velocities[i]
        msg.points.append(point)
    return msg


BAD_TRAJECTORIES = {
    "no points": lambda now: _trajectory([], []),
    "times not increasing": lambda now: _trajectory([0.0, 1.0, 1.0], [0.0, 0.01, 0.02]),
    "outside the workspace": lambda now: _trajectory([0.0, 1.0], [0.0, 0.5]),
    "nan position": lambda now: _trajectory([0.0, 1.0], [0.0, math.nan]),
    "two positions a point": lambda now: _trajectory([0.0, 1.0], [[0.0, 0.0], [0.0, 0.0]]),
    "velocities of the wrong length": lambda now: _trajectory(
        [0.0, 1.0], [0.0, 0.01], velocities=[[0.0, 0.0], [0.0, 0.0]]),
    "ended in the past": lambda now: _trajectory([0.0, 1.0], [0.0, 0.01], stamp=now - 10.0),
    "starts an hour ahead": lambda now: _trajectory([0.0, 1.0], [0.0, 0.01],
                                                    stamp=now + 3600.0),
}


@pytest.mark.parametrize("kind", BAD_TRAJECTORIES)
def test_bad_trajectory_is_rejected_and_counted(loop, kind):
    def total():
        values = loop.graph.diag(NODE) or {}
        return sum(int(v) for k, v in values.items() if k.startswith("rejected: bad trajectory"))

    before = total()
    loop.trajectories.publish(BAD_TRAJECTORIES[kind](loop.now()))
    loop.graph.wait_diag(NODE, lambda d: total() > before, "the trajectory rejected")
    assert loop.graph.diag(NODE)["reference"] == "stream"


def test_non_finite_pressure_command_is_rejected_by_the_sim(loop):
    key = "rejected_commands"
    loop.graph.wait_diag("/idle/sim", lambda d: True, "sim diagnostics")
    before = loop.count("", node="/idle/sim", key=key)
    loop.pressure.publish(FluidPressure(fluid_pressure=math.nan))
    loop.wait_count("nan command", before + 1, node="/idle/sim", key=key)
