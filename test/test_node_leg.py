"""
A 2-joint leg over DDS: ``multi_sim`` and ``multi_controller`` processes on config/leg.yaml.

Both processes run under ``/left_leg`` (as a launch file's ``namespace`` puts
them) on ROS domain :data:`DOMAIN`; the probe (rosharness) reads the graph,
the parameters of each joint's node, ``/diagnostics``, each sim's true
state and each law's set-point, and streams a set-point to each joint.
"""

import signal
import subprocess
import time

from builtin_interfaces.msg import Duration
import pytest
from rosharness import Graph, wait_for
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.driver.emulator import cli_process
from pma_epsmc.nodes import joints
from pma_epsmc.nodes.common import from_sec
from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS
from pma_epsmc.nodes.sim_node import SimNode, TRUE_FIELDS
from pma_epsmc.params.files import load_param_file, SOURCE_ROOT

#: The ROS domain of this file (no other test file uses 62: grep test/ for DOMAIN).
DOMAIN = 62
LEG = SOURCE_ROOT / "config" / "leg.yaml"
NS = "/left_leg"
JOINTS = ("hip", "knee")
#: A set-point per joint [rad], and where its muscle then is [m] (angle * pulley radius).
SETPOINTS = {"hip": 0.5, "knee": 1.0}
#: How often the probe sends each set-point [s]: ``reference`` is a stream (below).
STREAM_PERIOD = 0.01
#: The speed [rad/s] at which the streamed set-point moves from rest at 0 to SETPOINTS
#: (the knee: 12.5 mm/s of the muscle, 2 s).  Not a step: the stream's observer overshoots
#: a 25 mm position-only step by 20 % and the shipped law answers with up to 433 kPa
#: (offline, no delay); with a loaded machine's delays (5 ms command latency p99, a quarter
#: of the sim's periods late) it swung between p_min and p_max and the oscillation detector
#: vented (1 in 10 runs with one core busy), as it must on a limit cycle.  On this ramp the
#: command stays below 240 kPa (offline).
RAMP_SPEED = 0.5
#: The controllers publish ``~/state`` every this many samples (50 Hz: for failure reports).
STATE_DECIMATION = 20
STOP_TIMEOUT = 10.0


def file_params(joint, node):
    """Return the parameters config/leg.yaml gives node ``node`` of ``joint`` under NS."""
    return load_param_file(LEG, node, f"{NS}/{joint}")


def start(name, log):
    """Start ``pma-epsmc run NAME`` on the leg's file, under NS, on DOMAIN; output to ``log``."""
    return cli_process("run", name, "--ros-args", "-r", f"__ns:={NS}", "--params-file",
                       str(LEG), "-p", "diagnostics_period:=0.1", "-p",
                       f"state_decimation:={STATE_DECIMATION}",
                       env={"ROS_DOMAIN_ID": str(DOMAIN)}, stdout=log,
                       stderr=subprocess.STDOUT)


@pytest.fixture(scope="module")
def leg(tmp_path_factory):
    graph = Graph(DOMAIN)
    graph.truth = {j: graph.collect(JointState, f"{NS}/{j}/sim/true_state") for j in JOINTS}
    graph.samples = {j: graph.collect(JointState, f"{NS}/{j}/joint_state") for j in JOINTS}
    graph.states = {j: graph.collect(JointState, f"{NS}/{j}/controller/state") for j in JOINTS}
    # ``reference`` is a stream (best effort, keep last 1: docs/ros-interface.md), so the probe
    # sends each joint's set-point every STREAM_PERIOD, as a source does: one message alone
    # may be lost (the probe's publisher matches the controller's process before that
    # process matches it: 3 in 10 runs with one core busy lost one so, the joint never moved)
    graph.setpoints = {}  # joint -> (set-point, monotonic time its ramp started)
    pubs = {j: graph.publisher(JointTrajectoryPoint, f"{NS}/{j}/reference") for j in JOINTS}

    def send():
        for j, (q, t0) in list(graph.setpoints.items()):
            t = time.monotonic() - t0
            x, v = (RAMP_SPEED * t, RAMP_SPEED) if RAMP_SPEED * t < q else (q, 0.0)
            pubs[j].publish(JointTrajectoryPoint(positions=[x], velocities=[v],
                                                 time_from_start=from_sec(t, Duration)))
    graph.probe.create_timer(STREAM_PERIOD, send)
    logs = graph.logs = tmp_path_factory.mktemp("leg")
    procs = []
    try:
        for name in ("multi_sim", "multi_controller"):
            with open(logs / f"{name}.log", "wb") as log:
                procs.append(start(name, log))
        yield graph
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            try:
                proc.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        graph.close()


def what_happened(leg, joint, start):
    """Why a joint missed its set-point: its true states since ``start``, diagnostics, logs."""
    states = leg.truth[joint][start:]
    rows = [f"{TRUE_FIELDS}"] + [
        ", ".join(f"{v:.6g}" for v in m.position) for m in states[::max(len(states) // 40, 1)]
    ]
    if states:
        rows.append(", ".join(f"{v:.6g}" for v in states[-1].position))
    laws = leg.states[joint]
    rows.append(f"the law's set-point xd [m] and command [Pa], every {STATE_DECIMATION} samples:")
    rows += [f"{m.position[STATE_FIELDS.index('xd')]:.6g}, "
             f"{m.position[STATE_FIELDS.index('command')]:.6g}" for m in laws[-40:]]
    diags = [f"{node}: {leg.diag(f'{NS}/{joint}/{node}')}" for node in ("controller", "sim")]
    logs = [f"--- {log.name}\n{log.read_text(errors='replace')[-4000:]}"
            for log in sorted(leg.logs.iterdir())]
    return "\n".join([f"true states of {joint} since the set-point:", *rows, *diags, *logs])


def test_each_joint_is_a_node_in_its_namespace(leg):
    def nodes():
        found = set(leg.probe.get_node_names_and_namespaces())
        want = {(n, f"{NS}/{j}") for j in JOINTS for n in ("sim", "controller")}
        want |= {("multi_sim", NS), ("multi_controller", NS)}
        return want <= found
    wait_for(nodes, "sim and controller of each joint, and the two hosts, in the graph")


@pytest.mark.parametrize("joint", JOINTS)
@pytest.mark.parametrize("node", ("controller", "sim"))
def test_each_joint_takes_its_own_parameters_from_the_file(leg, joint, node):
    expected = file_params(joint, node)
    names = ["joint_name", "joint.kind", "joint.radius"]
    got = leg.get_params(f"{NS}/{joint}/{node}", *names)
    assert got == {"joint_name": expected["joint_name"], "joint.kind": "revolute",
                   "joint.radius": expected["joint"]["radius"]}


@pytest.mark.parametrize("joint", JOINTS)
def test_both_joints_run_and_each_follows_its_own_setpoint(leg, joint):
    fqn = f"{NS}/{joint}/controller"
    leg.wait_diag(fqn, lambda d: d["mode"] == "running" and int(d["samples"]) > 500,
                  f"{joint}: the law running on samples")
    name = file_params(joint, "sim")["joint_name"]
    # the controller's status says nothing of the probe's own subscription: wait for it too
    samples = wait_for(lambda: leg.samples[joint], f"{joint}: a sample on the probe")
    assert list(samples[-1].name) == [name]
    q = SETPOINTS[joint]
    leg.setpoints[joint] = (q, time.monotonic())
    x = q * file_params(joint, "sim")["joint"]["radius"]
    truth = leg.truth[joint]
    at = TRUE_FIELDS.index("x")
    start = len(truth)
    # The ramp takes q / RAMP_SPEED (2 s for the knee; safety.v_max is 32 times that speed
    # or more, so the motion limiter passes it unchanged) and the law follows it within 1 mm
    # from 1.92 s on (offline): wait_for's 20 s leaves 18 s for a loaded machine.
    try:
        wait_for(lambda: truth and abs(truth[-1].position[at] - x) < 1e-3,
                 f"{joint} at its set-point ({q} rad, muscle at {x * 1e3:.1f} mm)")
    except AssertionError as exc:
        raise AssertionError(f"{exc}\n{what_happened(leg, joint, start)}") from None


def test_a_joint_named_twice_is_refused_with_exit_code_2():
    proc = cli_process("run", "multi_controller", "--ros-args", "-p", "joints:=[hip, hip]",
                       env={"ROS_DOMAIN_ID": str(DOMAIN)}, stdout=subprocess.PIPE,
                       stderr=subprocess.STDOUT, text=True)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "given more than once" in out


def test_a_joint_with_a_refused_parameter_stops_the_whole_process_with_exit_code_2(tmp_path):
    """The knee's law is refused: the hip (built first) must not run alone."""
    bad = tmp_path / "bad_knee.yaml"
    bad.write_text("/**/knee/controller:\n  ros__parameters:\n    controller: no_such_law\n")
    proc = cli_process("run", "multi_controller", "--ros-args", "--params-file", str(LEG),
                       "--params-file", str(bad), env={"ROS_DOMAIN_ID": str(DOMAIN)},
                       stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    assert "/knee/controller: invalid ControllerNodeConfig: controller: 'no_such_law'" in out


def test_each_hosted_controller_has_the_other_joints_as_its_peers():
    """The watchdog's wait answers the other joints (test_node_safety) of the ones built here."""
    graph = Graph(DOMAIN)
    try:
        nodes = joints.build("multi_controller", ControllerNode, "controller", context=graph.ctx)
        try:
            _, hip, knee = nodes
            assert (hip.get_namespace(), knee.get_namespace()) == ("/hip", "/knee")
            assert hip.peers == [knee] and knee.peers == [hip]
        finally:
            for node in nodes:
                node.destroy_node()
    finally:
        graph.close()


def test_the_hosted_sims_sample_at_instants_spread_over_the_period():
    """``multi_sim``'s two joints sample half a period apart on the steady clock."""
    graph = Graph(DOMAIN)
    try:
        joint, name, own = joints.HOSTS["multi_sim"]
        nodes = joints.build("multi_sim", joint, name, context=graph.ctx, own=own)
        try:
            _, hip, knee = nodes
            dt = hip.dt
            assert knee.dt == dt
            assert (knee.schedule.t0 - hip.schedule.t0) % dt == pytest.approx(dt / 2, abs=1e-9)
        finally:
            for node in nodes:
                node.destroy_node()
    finally:
        graph.close()


@pytest.mark.parametrize("phase", [-0.1, 1.0, float("nan")])
def test_a_sampling_phase_outside_the_period_is_refused(phase):
    with pytest.raises(ValueError, match="phase"):
        SimNode(phase=phase)  # refused before any node (or context) is needed
