"""
The interaction limits in the controller node over DDS: the reaction, /diagnostics, the latch.

The probe is the position sensor and holds the joint at 0 m while a set-point at
20 mm makes PID's integral raise the pressure (the shipped extended EPSMC holds
about 50 kPa against a joint that does not move): the force beyond the load's
weight it asks for (the shipped model's, 0 N at rest at p_min there) soon passes
``TAU_MAX``.
"""

import pytest
from rosharness import Feed, settle, wait_for
from sensor_msgs.msg import FluidPressure
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.params.shipped import load_model

DOMAIN = 47
NODE = "/controller"
P_MIN = 5.0e3
TAU_MAX = 100.0  # N
MODEL = load_model()
#: The command whose tension is TAU_MAX at rest at 0 m: the top of the torque band.
P_LIMIT = (TAU_MAX + MODEL.M * MODEL.g - MODEL.F0) / MODEL.F1


def pushed(graph, reaction):
    """Start a controller with the torque limit and drive it past it; return the commands."""
    commands = graph.collect(FluidPressure, "pressure_command", depth=100000)
    graph.start(ControllerNode, diagnostics_period=0.05, controller="pid", **{
        "safety.sensor_timeout": 0.1, "interaction.tau_max": TAU_MAX,
        "interaction.reaction": reaction})
    Feed(graph, 0.0, 0.002)
    wait_for(lambda: len(commands) > 5, "samples answered")
    pub = graph.publisher(JointTrajectoryPoint, "reference")
    graph.wait_matched(pub, "reference")
    pub.publish(JointTrajectoryPoint(positions=[0.02]))
    return commands


def test_comply_holds_the_command_at_the_torque_limit_and_reports_it(graph):
    commands = pushed(graph, "comply")
    values = graph.wait_diag(NODE, lambda d: d["interaction_exceeded: torque"] == "1",
                             "the torque limit reported")
    assert values["level"] == "1" and "interaction: torque" in values["message"]  # WARN
    assert values["interaction_active"] == "torque" and values["mode"] == "running"
    settle()
    assert max(m.fluid_pressure for m in commands) <= P_LIMIT + 1e-6
    assert commands[-1].fluid_pressure == pytest.approx(P_LIMIT, abs=1.0)
    assert float(graph.diag(NODE)["interaction_torque"]) == pytest.approx(TAU_MAX)


def test_vent_vents_latches_and_needs_reset_then_enable(graph):
    commands = pushed(graph, "vent")
    values = graph.wait_diag(NODE, lambda d: d["interaction_latched"] == "true", "the vent")
    assert values["level"] == "2" and "interaction: vented" in values["message"]  # ERROR
    assert values["interaction_exceeded: torque"] == "1"
    settle()
    assert commands[-1].fluid_pressure == P_MIN
    assert max(m.fluid_pressure for m in commands) <= P_LIMIT + 1e-6
    refused = graph.call(SetBool, "controller/enable", SetBool.Request(data=True))
    assert not refused.success and "reset" in refused.message
    assert graph.call(Trigger, "controller/reset", Trigger.Request()).success
    assert graph.call(SetBool, "controller/enable", SetBool.Request(data=True)).success
    # the law runs again (the limits only see it running); the joint still held short of
    # the set-point, it asks for too much again: a second vent
    graph.wait_diag(NODE, lambda d: d["interaction_exceeded: torque"] == "2", "a second vent")
