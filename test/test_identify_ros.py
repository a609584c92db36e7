"""
``pma-epsmc identify --rig ros``: the experiment through :class:`RosRig` over real DDS.

Against the sim node in lockstep (bit-reproducible, no wall-clock timing) on
ROS domain 53, each test in a namespace of its own.
"""

import os
import threading

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure

from pma_epsmc.experiments.identify import Excitation, experiment, fit
from pma_epsmc.nodes.common import SAMPLE_PUB
from pma_epsmc.nodes.ros_rig import ros_rig, RosRigError
from pma_epsmc.nodes.sim_node import SimNode
from pma_epsmc.params.files import share_file
from pma_epsmc.params.shipped import RIG_FILE
from pma_epsmc.sim.rig import RigParams, SimRig

DOMAIN = 53
EXCITATION = Excitation(duration=4.0, ramp_cycles=2.0, f_low=0.5, f_high=4.0, n_sines=8)


@pytest.fixture
def sim(monkeypatch, request):
    """Spin a lockstep sim node in a thread; yield its namespace and context."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN))
    namespace = f"/identify_ros_{os.getpid()}_{request.node.name[-12:]}"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = SimNode(context=ctx, namespace=namespace,
                   parameter_overrides=[Parameter("lockstep", value=True)])
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    yield namespace, ctx
    executor.shutdown(timeout_sec=2.0)
    thread.join(5.0)  # no callback runs on a node being destroyed
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def test_identify_through_ros_matches_the_simulated_rig(sim):
    namespace, _ = sim
    with ros_rig(["--ros-args", "-r", f"__ns:={namespace}"], EXCITATION.p_low) as rig:
        data = experiment(rig, EXCITATION)
        assert rig.skipped == 0
    _, report = fit(data)
    direct = experiment(SimRig(RigParams.load(share_file(RIG_FILE))), EXCITATION)
    _, reference = fit(direct)
    assert data.dt == pytest.approx(direct.dt)
    assert reference.fit_percent > 80.0
    assert report.fit_percent == pytest.approx(reference.fit_percent, abs=3.0)


def test_identify_refuses_while_another_node_commands(sim):
    namespace, ctx = sim
    other = rclpy.create_node("controller", context=ctx, namespace=namespace)
    other.create_publisher(FluidPressure, "pressure_command", SAMPLE_PUB)
    try:
        with pytest.raises(RosRigError, match=f"another publisher .*{namespace}/controller"):
            with ros_rig(["--ros-args", "-r", f"__ns:={namespace}"], EXCITATION.p_low) as rig:
                rig.reset()
    finally:
        other.destroy_node()
