"""
A patient pushing against the knee beyond the torque limit, over DDS: the limit reacts.

config/knee_pair.yaml on the sim (lockstep, bit-reproducible plant) and the
controller (on the sim's ``/clock``, ``interaction.tau_max`` 8 N m) in this
process, domain 88; the knee holds 30 deg for 3 s of sim time, within the limit;
then the sim's live ``patient_torque`` pushes towards extension with 15 N m for
1 s of sim time.  The limit's reaction (``comply``) is counted on ``/diagnostics`` and
no command on either valve's topic leaves the valve range.  How fast it reacts, and
what follows the release, are benchmarks/bench_interaction_dds.py's (BENCHMARKS.md
section 12), not a test's.
"""

import math

from builtin_interfaces.msg import Duration
from rosharness import wait_for
from sensor_msgs.msg import FluidPressure, JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pma_epsmc.nodes.common import EVENT_QOS, from_sec, PAIR_COMMANDS
from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.nodes.sim_node import PAIR_TRUE_FIELDS, SimNode
from pma_epsmc.params.files import require_share_file
from pma_epsmc.sim.pair import PairParams

KNEE = ["--ros-args", "--params-file", str(require_share_file("config/knee_pair.yaml"))]
DOMAIN = 88
NODE = "/controller"
TAU_MAX, PUSH = 8.0, -15.0  # N m
VALVE = PairParams().valve


def sim_time(truth):
    return truth[-1].position[PAIR_TRUE_FIELDS.index("t")] if truth else 0.0


def test_a_push_beyond_the_torque_limit_is_complied_with_inside_the_valve_range(graph):
    truth = graph.collect(JointState, "/sim/true_state", depth=100000)
    commands = [graph.collect(FluidPressure, t, depth=100000) for t in PAIR_COMMANDS]
    graph.start(ControllerNode, args=KNEE, use_sim_time=True, diagnostics_period=0.05,
                **{"interaction.tau_max": TAU_MAX})
    pub = graph.publisher(JointTrajectory, "reference_trajectory", EVENT_QOS)
    graph.wait_matched(pub, "reference_trajectory")
    pub.publish(JointTrajectory(joint_names=["knee"], points=[
        JointTrajectoryPoint(positions=[math.radians(30.0)], time_from_start=from_sec(t, Duration))
        for t in (0.0, 60.0)
    ]))
    graph.wait_diag(NODE, lambda d: d["reference"] == "trajectory", "the trajectory taken")
    graph.start(SimNode, args=KNEE, lockstep=True)
    wait_for(lambda: sim_time(truth) >= 3.0, "3 s of the loop", timeout=120.0)
    before = graph.diag(NODE)
    assert before["interaction_exceeded: torque"] == "0" and before["oscillations"] == "0"
    assert graph.set_params("/sim", patient_torque=PUSH)[0].successful
    t_push = sim_time(truth)
    values = wait_for(lambda: (graph.diag(NODE) or {}).get("interaction_exceeded: torque") == "1"
                      and graph.diag(NODE), "the torque limit's reaction", timeout=60.0)
    assert values["interaction_reaction"] == "comply"
    wait_for(lambda: sim_time(truth) >= t_push + 1.0, "1 s of the push", timeout=60.0)
    assert graph.set_params("/sim", patient_torque=0.0)[0].successful
    q, t = PAIR_TRUE_FIELDS.index("q"), PAIR_TRUE_FIELDS.index("t")
    pushed = [m.position[q] for m in list(truth) if m.position[t] > t_push]
    assert min(pushed) < math.radians(29.0)  # the knee yielded to the push (comply)
    pressures = [m.fluid_pressure for topic in commands for m in list(topic)]
    assert pressures and VALVE.p_min <= min(pressures) and max(pressures) <= VALVE.p_max
