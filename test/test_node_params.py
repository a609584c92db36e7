"""
Live parameters over the parameter services: atomic, validated, bumpless.

The module's controller runs on a probe sensor feed; the switching test runs
a lockstep loop of its own under ``/sw`` tracking the paper's reference.
"""

import numpy as np
import pytest
from rosharness import Feed, stamp_of, wait_for
from sensor_msgs.msg import FluidPressure, JointState
from test_node_loop import paper_trajectory, WHOLE_RUN
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.nodes.common import EVENT_QOS
from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.sim_node import SimNode, TRUE_FIELDS

DOMAIN = 13
NODE = "/controller"


@pytest.fixture(scope="module")
def graph(module_graph):
    g = module_graph
    g.commands = g.collect(FluidPressure, "pressure_command", depth=10000)
    g.start(ControllerNode, diagnostics_period=0.05, **{"safety.sensor_timeout": 10.0})
    g.feed = Feed(g, 0.0, 0.005)
    wait_for(lambda: len(g.commands) > 5, "samples answered")
    return g


def test_valid_batch_is_accepted_and_read_back(graph):
    [result] = graph.set_params(NODE, **{"epsmc.H": 25.0, "epsmc.Kp": 900.0})
    assert result.successful
    assert graph.get_params(NODE, "epsmc.H", "epsmc.Kp") == {"epsmc.H": 25.0, "epsmc.Kp": 900.0}


def test_new_limit_applies_to_the_next_commands(graph):
    pub = graph.publisher(JointTrajectoryPoint, "reference")
    graph.wait_matched(pub, "reference")
    pub.publish(JointTrajectoryPoint(positions=[0.04]))  # far above y = 0: full pressure
    wait_for(lambda: graph.commands[-1].fluid_pressure > 1.5e5, "a high command")
    [result] = graph.set_params(NODE, **{"loop.p_max": 1.0e5})
    assert result.successful
    n = len(graph.commands)
    wait_for(lambda: len(graph.commands) > n + 20, "more commands")
    assert max(m.fluid_pressure for m in graph.commands[n + 1:]) <= 1.0e5
    assert not graph.set_params(NODE, **{"loop.p_max": 5.0e5})[0].successful  # tighten only


def test_value_outside_its_range_is_rejected_with_a_reason(graph):
    [result] = graph.set_params(NODE, **{"epsmc.H": -1.0})
    assert not result.successful
    assert "H" in result.reason


def test_batch_with_one_invalid_value_changes_nothing(graph):
    before = graph.get_params(NODE, "epsmc.Kp", "epsmc.H")
    [result] = graph.set_params(NODE, **{"epsmc.Kp": 500.0, "epsmc.H": float("nan")})
    assert not result.successful and result.reason
    assert graph.get_params(NODE, "epsmc.Kp", "epsmc.H") == before


def test_cross_field_rule_is_rejected_with_a_reason(graph):
    [result] = graph.set_params(NODE, **{"loop.p_max": 4.0e3})  # below p_min
    assert not result.successful
    assert "p_min" in result.reason


def test_vent_pressure_cannot_be_changed_live(graph):
    # loop.p_min is what a vent (e-stop, sensor timeout) commands: fixed at start-up.
    [result] = graph.set_params(NODE, **{"loop.p_min": 1.0e4})
    assert not result.successful
    assert graph.get_params(NODE, "loop.p_min") == {"loop.p_min": 5.0e3}


def test_read_only_parameter_is_rejected(graph):
    [result] = graph.set_params(NODE, **{"loop.nominal_dt": 0.002})
    assert not result.successful


def test_value_of_the_wrong_type_is_rejected(graph):
    [result] = graph.set_params(NODE, **{"epsmc.H": 30})
    assert not result.successful


def test_unknown_controller_is_rejected(graph):
    [result] = graph.set_params(NODE, controller="mpc")
    assert not result.successful
    assert "mpc" in result.reason


def test_switching_epsmc_pid_epsmc_keeps_the_command_continuous(graph):
    commands = graph.collect(FluidPressure, "/sw/pressure_command", depth=100000)
    truth = graph.collect(JointState, "/sw/sim/true_state", depth=100000)
    graph.start(ControllerNode, namespace="/sw", use_sim_time=True, diagnostics_period=0.05,
                **WHOLE_RUN)
    pub = graph.publisher(JointTrajectory, "/sw/reference_trajectory", EVENT_QOS)
    graph.wait_matched(pub, "reference_trajectory")
    pub.publish(paper_trajectory(3.0))
    graph.wait_diag("/sw/controller", lambda d: d["reference"] == "trajectory",
                    "the trajectory taken")
    graph.start(SimNode, namespace="/sw", lockstep=True)

    def now():
        return truth[-1].position[TRUE_FIELDS.index("t")] if truth else 0.0

    def reach(t):
        wait_for(lambda: now() >= t, f"sim time {t} s", timeout=60.0)

    windows = []
    for t_switch, law in ((0.5, "pid"), (1.5, "epsmc")):
        reach(t_switch)
        start = now()
        assert graph.set_params("/sw/controller", controller=law)[0].successful
        windows.append((start, now() + 0.05))
        graph.wait_diag("/sw/controller", lambda d: d["controller"] == law, f"{law} running")
    reach(2.5)
    got = list(commands)  # one snapshot: the spin thread goes on appending
    t = np.array([stamp_of(m) for m in got])
    du = np.abs(np.diff([m.fluid_pressure for m in got]))
    t = t[1:]
    # consecutive samples after the start-up transient
    keep = np.isclose(np.diff(np.r_[t[0] - 1e-3, t]), 1e-3) & (t > 0.2)
    near = np.zeros_like(keep)
    for lo, hi in windows:
        near |= (t >= lo) & (t <= hi)
    assert np.any(keep & near)
    # a bump would run into the rate limit (2e4 Pa a period), far above the laws' own steps
    assert du[keep & near].max() <= 1.5 * du[keep & ~near].max()
