"""
The antagonistic pair over DDS: the sim's pair, the controller's two valve commands.

The sim (``pair.enabled``) publishes the knee's angle in rad and takes one
FluidPressure per valve; the controller splits its law's command into the two
pressures (docs/ros-interface.md, "Antagonistic pair").
"""

import math

from builtin_interfaces.msg import Duration
import pytest
from rosharness import Feed, settle, stamp_of, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.control.allocation import AllocationSpec
from pma_epsmc.nodes.common import EVENT_QOS, from_sec, PAIR_COMMANDS
from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.sim_node import PAIR_TRUE_FIELDS, SimNode
from pma_epsmc.params.files import require_share_file
from pma_epsmc.sim.pair import PairParams

KNEE = ["--ros-args", "--params-file", str(require_share_file("config/knee_pair.yaml"))]

DOMAIN = 83
PAIR = {"pair.enabled": True}
NODE = "/controller"
P_MIN = 5.0e3
#: Both muscles well above the vent (ten times it): the law holds them at about 103 / 397 kPa.
CHARGED = 5.0e4


def _true(msg, field):
    return msg.position[PAIR_TRUE_FIELDS.index(field)]


def test_sim_pair_publishes_the_angle_in_rad_with_the_joint_name(graph):
    samples = graph.collect(JointState, "joint_state")
    graph.start(SimNode, joint_name="knee", lockstep=True, **PAIR)
    msg = wait_for(lambda: samples and samples[-1], "a joint_state sample")
    assert list(msg.name) == ["knee"]
    q_init = PairParams().joint.q_init
    assert msg.position[0] == pytest.approx(q_init, abs=2.0 * math.pi / 2**14)


def test_sim_pair_lockstep_steps_only_when_both_valves_answered(graph):
    truth = graph.collect(JointState, "/sim/true_state", depth=1000)
    graph.start(SimNode, lockstep=True, resend_period=0.05, **PAIR)
    ago, ant = (graph.publisher(FluidPressure, topic) for topic in PAIR_COMMANDS)
    for pub, topic in ((ago, PAIR_COMMANDS[0]), (ant, PAIR_COMMANDS[1])):
        graph.wait_matched(pub, topic)
    first = wait_for(lambda: truth and truth[-1], "the first true state")
    answer = FluidPressure(fluid_pressure=3.0e5)
    answer.header.stamp = first.header.stamp
    ago.publish(answer)
    settle()
    assert all(_true(m, "t") == 0.0 for m in truth), "stepped on one valve's answer"
    assert _true(truth[-1], "p_command_agonist") == pytest.approx(3.0e5, abs=200.0)
    answer.fluid_pressure = 1.0e5
    ant.publish(answer)
    stepped = wait_for(lambda: [m for m in truth if _true(m, "t") > 0.0], "a step")[0]
    assert _true(stepped, "t") == pytest.approx(PairParams().dt)
    assert _true(stepped, "p_command_antagonist") == pytest.approx(1.0e5, abs=200.0)


def test_sim_pair_ignores_the_single_muscle_topic(graph):
    truth = graph.collect(JointState, "/sim/true_state", depth=1000)
    graph.start(SimNode, lockstep=True, resend_period=0.05, **PAIR)
    single = graph.publisher(FluidPressure, "pressure_command")
    first = wait_for(lambda: truth and truth[-1], "the first true state")
    settle(0.2)
    assert single.get_subscription_count() == 0
    assert _true(first, "p_command_agonist") == PairParams().valve.p_min


class PairController:
    """A pair controller fed at 0.01 (muscle units: the default transmission), answers kept."""

    def __init__(self, graph, **params):
        self.graph = graph
        self.single = graph.collect(FluidPressure, "pressure_command", depth=10000)
        self.ago, self.ant = (graph.collect(FluidPressure, t, depth=10000)
                              for t in PAIR_COMMANDS)
        # The paper's law: against this still feed it settles (about 103 / 397 kPa); the
        # shipped observer (disturbance: eso) takes the feed's stillness for a disturbance
        # and winds the pair to the valve's top and the floor within a second, so a wait
        # on a transient of it failed on a loaded machine (CI, one core busy).
        values = {"diagnostics_period": 0.05, "safety.sensor_timeout": 0.1,
                  "epsmc.disturbance": "none", **PAIR}
        values.update(params)
        self.node = graph.start(ControllerNode, **values)
        self.feed = Feed(graph, 0.01, 0.002)
        wait_for(lambda: len(self.ago) > 20 and len(self.ant) > 20, "both valves answered")

    def pairs(self):
        """Answers of both valves to the same sample: ``[(stamp, p_ago, p_ant)]``."""
        ant = {stamp_of(m): m.fluid_pressure for m in list(self.ant)}
        return [(stamp_of(m), m.fluid_pressure, ant[stamp_of(m)]) for m in list(self.ago)
                if stamp_of(m) in ant]


def test_controller_pair_answers_each_sample_on_both_valves_only(graph):
    c = PairController(graph)
    answered = {stamp_of(m) for m in c.ago} & {stamp_of(m) for m in c.ant}
    assert answered and answered <= set(c.feed.stamps)
    settle(0.1)
    assert not c.single, "a pair must not command pressure_command"
    assert all(P_MIN <= p <= 5.0e5 for _, a, n in c.pairs() for p in (a, n))


def test_controller_pair_starts_balanced_at_the_co_contraction_level(graph):
    c = PairController(graph, **{"safety.sensor_timeout": 10.0})
    level = AllocationSpec().p0
    graph.wait_diag(NODE, lambda d: float(d["co_contraction_pa"]) == level, "the level")
    # both rise together from the vent: some answer has both at half the level or more
    wait_for(lambda: any(min(a, n) > 0.5 * level for _, a, n in c.pairs()),
             "both muscles charged")


def test_controller_pair_estop_vents_both_valves(graph):
    c = PairController(graph)
    wait_for(lambda: min(c.pairs()[-1][1:]) > CHARGED, "both muscles charged")
    pub = graph.publisher(Bool, "estop", EVENT_QOS)
    graph.wait_matched(pub, "estop")
    pub.publish(Bool(data=True))
    wait_for(lambda: c.ago[-1].fluid_pressure == P_MIN and c.ant[-1].fluid_pressure == P_MIN,
             "both valves vented")
    settle(0.1)
    assert c.ago[-1].fluid_pressure == P_MIN and c.ant[-1].fluid_pressure == P_MIN


def test_controller_pair_sensor_timeout_vents_both_valves(graph):
    c = PairController(graph)
    wait_for(lambda: min(c.pairs()[-1][1:]) > CHARGED, "both muscles charged")
    c.feed.stop()
    wait_for(lambda: c.ago[-1].fluid_pressure == P_MIN and c.ant[-1].fluid_pressure == P_MIN,
             "both valves vented on the timeout")


def test_controller_pair_co_contraction_topic_sets_the_level(graph):
    c = PairController(graph, **{"safety.sensor_timeout": 10.0})
    pub = graph.publisher(FluidPressure, "co_contraction", EVENT_QOS)
    graph.wait_matched(pub, "co_contraction")
    pub.publish(FluidPressure(fluid_pressure=1.5e5))
    graph.wait_diag(NODE, lambda d: float(d["co_contraction_target_pa"]) == 1.5e5,
                    "the new target")
    graph.wait_diag(NODE, lambda d: float(d["co_contraction_pa"]) == 1.5e5,
                    "the level in force there")
    assert c.node.split.allocator.level == 1.5e5


def test_controller_pair_co_contraction_parameter_sets_the_level(graph):
    PairController(graph, **{"safety.sensor_timeout": 10.0})
    assert graph.set_params(NODE, **{"pair.p0": 2.0e5})[0].successful
    graph.wait_diag(NODE, lambda d: float(d["co_contraction_pa"]) == 2.0e5, "the new level")


def test_controller_pair_co_contraction_moves_at_its_rate(graph):
    c = PairController(graph, **{"safety.sensor_timeout": 10.0, "pair.p0_rate": 1.0e5})
    wait_for(lambda: min(c.pairs()[-1][1:]) > CHARGED, "both muscles charged")
    pub = graph.publisher(FluidPressure, "co_contraction", EVENT_QOS)
    graph.wait_matched(pub, "co_contraction")
    pub.publish(FluidPressure(fluid_pressure=1.0e5))
    graph.wait_diag(NODE, lambda d: float(d["co_contraction_pa"]) == 1.0e5, "the new level")
    rows = c.pairs()
    # the law holds the pair near balance (same sample): the mean moves with the level only,
    # at most p0_rate per second of the node's clock; samples come every 2 ms, so a gap
    # between two answers of 50 ms (a stalled machine) bounds the step at 5 kPa
    means = [0.5 * (a + n) for _, a, n in rows[-300:]]
    assert max(abs(b - a) for a, b in zip(means, means[1:])) < 1.0e5 * 0.05 + 2e4


def test_controller_pair_refuses_a_range_outside_the_valve_limits(graph):
    PairController(graph, **{"safety.sensor_timeout": 10.0})
    result = graph.set_params(NODE, **{"pair.p_floor": 4.9e5, "pair.p_max": 5.0e5,
                                       "loop.p_max": 4.0e5})
    assert not result[0].successful and "pair.p_floor" in result[0].reason


def test_knee_file_closes_the_loop_over_dds_and_holds_a_set_point(graph):
    """config/knee_pair.yaml on both nodes, lockstep: the knee settles at 30 deg, both taut."""
    truth = graph.collect(JointState, "/sim/true_state", depth=100000)
    graph.start(ControllerNode, args=KNEE, use_sim_time=True, diagnostics_period=0.05)
    pub = graph.publisher(JointTrajectory, "reference_trajectory", EVENT_QOS)
    graph.wait_matched(pub, "reference_trajectory")
    target = math.radians(30.0)
    pub.publish(JointTrajectory(joint_names=["knee"], points=[
        JointTrajectoryPoint(positions=[target], time_from_start=from_sec(t, Duration))
        for t in (0.0, 60.0)
    ]))
    graph.wait_diag(NODE, lambda d: d["reference"] == "trajectory", "the trajectory taken")
    graph.start(SimNode, args=KNEE, lockstep=True)

    def t_sim():
        return _true(truth[-1], "t") if truth else 0.0

    wait_for(lambda: t_sim() >= 4.0, "4 s of the loop", timeout=120.0)
    last = [m for m in list(truth) if _true(m, "t") >= 3.0]
    assert max(abs(_true(m, "q") - target) for m in last) < math.radians(1.0)
    floor = AllocationSpec().p_floor
    assert min(min(_true(m, "p_valve_agonist"), _true(m, "p_valve_antagonist"))
               for m in last) >= 0.9 * floor
