"""
Two joints side by side, ``/left`` and ``/right``, each a real-time sim and a controller.

Every topic and service is relative, so the namespace moves it; only
``/diagnostics`` is shared, with the node's full name in each status.  (Lockstep
is one joint per domain: its ``/clock`` is global.)
"""

import pytest
from rosharness import Graph, settle, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.sim_node import SimNode

DOMAIN = 14
DT = 0.004  # a slower rig than the nominal 1 kHz: four real-time nodes in one process
SETPOINTS = {"/left": 0.006, "/right": 0.024}
P_MIN = 5.0e3


@pytest.fixture(scope="module")
def joints():
    graph = Graph(DOMAIN)
    graph.truth, graph.commands = {}, {}
    for ns, x in SETPOINTS.items():
        graph.truth[ns] = graph.collect(JointState, f"{ns}/sim/true_state")
        graph.commands[ns] = graph.collect(FluidPressure, f"{ns}/pressure_command")
        graph.start(SimNode, namespace=ns, dt=DT, diagnostics_period=0.05)
        graph.start(ControllerNode, namespace=ns, diagnostics_period=0.05,
                    **{"loop.nominal_dt": DT, "safety.sensor_timeout": 0.5})
        pub = graph.publisher(JointTrajectoryPoint, f"{ns}/reference")
        # streamed: one set-point on the best-effort, keep-last-1 topic can be lost while the
        # controller's side of the match is still being made (the probe sees it first)
        graph.probe.create_timer(
            0.02, lambda pub=pub, x=x: pub.publish(JointTrajectoryPoint(positions=[x])))
    yield graph
    graph.close()


@pytest.mark.parametrize("ns", SETPOINTS)
def test_each_joint_tracks_its_own_setpoint(joints, ns):
    truth = joints.truth[ns]
    wait_for(lambda: truth and abs(truth[-1].position[0] - SETPOINTS[ns]) < 2e-3,
             f"{ns} at its set-point")


def test_estop_of_one_joint_leaves_the_other_running(joints):
    pub = joints.publisher(Bool, "/left/estop")
    joints.wait_matched(pub, "/left/estop")
    pub.publish(Bool(data=True))
    joints.wait_diag("/left/controller", lambda d: d["mode"] == "estop", "left e-stopped")
    settle()
    assert joints.diag("/right/controller")["mode"] == "running"
    assert joints.commands["/left"][-1].fluid_pressure == P_MIN
    assert joints.commands["/right"][-1].fluid_pressure > P_MIN
