"""
A trajectory message of any size cannot hold the controller's loop (issue 7, hole 4).

The controller runs as a process of its own (``pma-epsmc run controller``) on
a 1 kHz feed from the probe; the message comes from another process, as from
another node of the system (published from the probe, converting and copying
it would stall the probe's feed instead).  What the controller published is
read on its own clock: the source timestamps of its commands (the rmw's
message info, :class:`~pma_epsmc.nodes.recorder.Recorder`).
"""

import os
import subprocess
import sys
import time

import pytest
from rosharness import Feed, Graph, read_steal, wait_for

from pma_epsmc.driver.emulator import cli_process
from pma_epsmc.nodes.recorder import Recorder

#: The ROS domain of this file (no other test file uses 66: grep test/ for DOMAIN).
DOMAIN = 66
NS = "/intake"
NODE = f"{NS}/controller"
PERIOD = 1e-3
#: The controller's sensor timeout here: a 20 ms stall of the loaded test machine is not a
#: sensor fault (as in benchmarks/campaign.py).
SENSOR_TIMEOUT = 0.05
#: The bound on every gap between two commands: the sensor watchdog vents after
#: ``sensor_timeout`` of silence, within one period more (docs/ros-interface.md).  On the
#: 2-core test machine at load 8: taken in the controller's process, this message held the
#: loop 237-463 ms; taken by the intake process, the longest gaps were 5-24 ms (the probe's
#: own feed stalled for the 24 ms one).
BOUND = SENSOR_TIMEOUT + PERIOD
#: The message: one point of 12 million positions, 96 MB serialized.
POSITIONS = 12_000_000

SENDER = """
import array, os, sys, time
os.nice(19)  # the test's load: the machine's own is what the bound must survive
import rclpy
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
msg = JointTrajectory(points=[JointTrajectoryPoint(
    positions=array.array("d", bytes(8 * int(sys.argv[2]))))])
data = serialize_message(msg)
del msg
rclpy.init()
node = rclpy.create_node("big_trajectory_sender")
pub = node.create_publisher(JointTrajectory, sys.argv[1], 10)
while pub.get_subscription_count() == 0:
    time.sleep(0.01)
print("ready", flush=True)
sys.stdin.readline()
pub.publish(data)
sys.stdin.read()  # a reliable sample lives with its writer
"""


@pytest.fixture
def rig(tmp_path):
    graph = Graph(DOMAIN)
    recorder = Recorder(DOMAIN, {f"{NS}/pressure_command": "sensor_msgs/msg/FluidPressure"},
                        discover=False)
    feed = Feed(graph, 0.01, PERIOD, f"{NS}/joint_state")
    with open(tmp_path / "controller.log", "wb") as log:
        proc = cli_process("run", "controller", "--ros-args", "-r", f"__ns:={NS}", "-p",
                           f"safety.sensor_timeout:={SENSOR_TIMEOUT}", "-p",
                           "diagnostics_period:=0.1", env={"ROS_DOMAIN_ID": str(DOMAIN)},
                           stdout=log, stderr=subprocess.STDOUT)
    try:
        wait_for(lambda: len(recorder.publish_ns[f"{NS}/pressure_command"]) > 100,
                 "the controller's commands", timeout=60.0)
        yield graph, recorder, feed
    finally:
        proc.terminate()
        proc.wait(20.0)
        recorder.close()
        graph.close()


def sent_times(recorder):
    """Return when the controller published each of its commands so far [s, its clock]."""
    return sorted(t * 1e-9 for t in recorder.publish_ns[f"{NS}/pressure_command"])


def send_and_measure(graph, recorder, n):
    """
    Send the message (the ``n``-th); return the longest command gap meanwhile [s].

    And the most time the host took from one CPU meanwhile [s] (``steal``):
    this VM's host stops a CPU for 100 ms now and then (BENCHMARKS.md
    section 10), and the node on it with it, which no code of the node closes.
    """
    sender = subprocess.Popen(
        [sys.executable, "-c", SENDER, f"{NS}/reference_trajectory", str(POSITIONS)],
        env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN)),
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert sender.stdout.readline().strip() == "ready"
        t0, steal0 = time.time(), read_steal()
        sender.stdin.write("\n")
        sender.stdin.flush()
        key = "rejected: bad trajectory: too large"
        graph.wait_diag(NODE, lambda d: d.get(key) == str(n), "the trajectory rejected")
        time.sleep(0.2)
        stolen = max(b - a for a, b in zip(steal0, read_steal()))
    finally:
        sender.stdin.close()
        sender.wait(20.0)
    times = [t for t in sent_times(recorder) if t >= t0 - 0.1]
    return max(b - a for a, b in zip(times, times[1:])), stolen


def test_a_96_mb_trajectory_leaves_no_command_gap_above_the_watchdog_bound(rig):
    """A gap that a stop of the host's explains (its steal covers the excess) is measured again."""
    graph, recorder, _ = rig
    gap, stolen = send_and_measure(graph, recorder, 1)
    if gap > BOUND and stolen >= gap - BOUND:
        gap, stolen = send_and_measure(graph, recorder, 2)
    assert gap <= BOUND, f"the host took {stolen * 1e3:.0f} ms of one CPU meanwhile"
