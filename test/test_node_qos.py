"""
Every subscription and every output works with default QoS (``ros2 topic pub/echo``).

Default QoS is reliable, keep last 10, volatile.
"""

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rosharness import wait_for
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.reference_node import ReferenceNode
from pma_epsmc.nodes.sim_node import SimNode

DOMAIN = 15

INPUTS = [
    (JointState, "/joint_state"),
    (JointTrajectoryPoint, "/reference"),
    (JointTrajectory, "/reference_trajectory"),
    (Bool, "/estop"),
    (FluidPressure, "/pressure_command"),
]
OUTPUTS = [
    (JointState, "/joint_state"),
    (FluidPressure, "/pressure_command"),
    (JointState, "/controller/state"),
    (JointState, "/sim/true_state"),
    (JointTrajectoryPoint, "/reference"),
    (DiagnosticArray, "/diagnostics"),
]


@pytest.fixture(scope="module")
def graph(module_graph):
    g = module_graph
    g.start(ControllerNode, diagnostics_period=0.05)
    g.start(SimNode)
    g.start(ReferenceNode)
    return g


@pytest.mark.parametrize("msg_type, topic", INPUTS, ids=[t for _, t in INPUTS])
def test_subscription_matches_a_default_qos_publisher(graph, msg_type, topic):
    graph.wait_matched(graph.publisher(msg_type, topic, 10), topic)


@pytest.mark.parametrize("msg_type, topic", OUTPUTS, ids=[t for _, t in OUTPUTS])
def test_output_reaches_a_default_qos_subscriber(graph, msg_type, topic):
    received = graph.collect(msg_type, topic, depth=10)
    wait_for(lambda: received, f"a message on {topic}")
