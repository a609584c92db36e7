"""
Timing on wall time over DDS: sample stamps, delayed set-points, the garbage collector.

- The real-time sim stamps a sample with the instant its state belongs to,
  however late the tick that publishes it, and samples on a thread of its
  own, not from the executor.
- The controller extrapolates a streamed set-point from the time it was
  taken (its ``time_from_start``), not from when it arrived.
- A node run by ``main_for`` freezes what start-up allocated out of the
  garbage collector's view.

Domains 60 and 61 of this test file.
"""

import gc
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.node import Node
from rosharness import Graph, stamp_of, wait_for
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from pma_epsmc.control.trajectory import StreamClock
from pma_epsmc.nodes.common import from_sec, main_for
from pma_epsmc.nodes.controller_node import ControllerNode, STATE_FIELDS
from pma_epsmc.nodes.sim_node import SimNode, TRUE_FIELDS


@pytest.fixture
def graph_60():
    graph = Graph(60)
    yield graph
    graph.close()


def test_real_time_sim_stamps_each_sample_with_the_time_of_its_state(graph_60) -> None:
    """``stamp - rig time`` is one constant: timer wake-up jitter does not move stamps."""
    truth = graph_60.collect(JointState, "sim/true_state", depth=1000)
    graph_60.start(SimNode)
    wait_for(lambda: len(truth) >= 300, "300 samples")
    t_rig = TRUE_FIELDS.index("t")
    offsets = [stamp_of(m) - m.position[t_rig] for m in truth[-300:]]
    assert max(offsets) - min(offsets) < 1e-6


def test_real_time_sim_samples_on_its_own_thread_and_stops_when_destroyed(graph_60) -> None:
    """Never spun by an executor, the sim still steps and publishes; destroyed, it stops."""
    samples = graph_60.collect(JointState, "joint_state", depth=1000)
    sim = SimNode(context=graph_60.ctx)
    try:
        wait_for(lambda: len(samples) >= 100, "100 samples from a sim no executor spins")
    finally:
        sim.destroy_node()
    assert not sim.sampling


def test_a_sim_whose_sampling_fails_reports_it_as_an_error(graph_60) -> None:
    """A tick that raises stops sampling, and ``/diagnostics`` says so (not a silent stop)."""
    sim = graph_60.start(SimNode, diagnostics_period=0.1)
    samples = graph_60.collect(JointState, "joint_state", depth=1000)
    wait_for(lambda: samples, "a first sample")

    def broken_step() -> None:
        raise RuntimeError("plant broke")

    sim.rig.step = broken_step
    values = graph_60.wait_diag("/sim", lambda v: "plant broke" in v["message"],
                                "the failure reported")
    assert values["level"] == str(ord(DiagnosticStatus.ERROR))
    wait_for(lambda: not sim.sampling, "the sampling thread ended")


def test_a_delayed_set_point_is_extrapolated_from_its_own_time(graph_60) -> None:
    """A ramp point that arrives 40 ms late still gives the ramp's position at the sample."""
    states = graph_60.collect(JointState, "controller/state", depth=1000)
    graph_60.start(ControllerNode, **{"safety.sensor_timeout": 10.0})
    points = graph_60.publisher(JointTrajectoryPoint, "reference")
    samples = graph_60.publisher(JointState, "joint_state")
    for pub, what in ((points, "reference"), (samples, "joint_state")):
        graph_60.wait_matched(pub, what)
    clock = graph_60.probe.get_clock()
    x0, v, period, delay = 0.01, 0.02, 0.01, 0.04

    def ramp_point(k: int) -> JointTrajectoryPoint:
        tau = k * period
        return JointTrajectoryPoint(positions=[x0 + v * tau], velocities=[v],
                                    accelerations=[0.0],
                                    time_from_start=from_sec(tau, Duration))

    start = clock.now().nanoseconds * 1e-9
    for k in range(31):  # on time, at 100 Hz
        while clock.now().nanoseconds * 1e-9 < start + k * period:
            time.sleep(0.0005)
        points.publish(ramp_point(k))
    time.sleep(period + delay)
    points.publish(ramp_point(32))  # taken 40 ms before it is sent
    time.sleep(0.005)
    sample = JointState(name=["muscle"], position=[x0])
    sample.header.stamp = clock.now().to_msg()
    samples.publish(sample)
    stamp = stamp_of(sample)
    state = wait_for(lambda: [m for m in states if stamp_of(m) == stamp], "the sample answered")
    xd = dict(zip(STATE_FIELDS, state[0].position))["xd"]
    # arrival time would give the ramp 40 ms back: 0.8 mm behind
    assert xd == pytest.approx(x0 + v * (stamp - start), abs=0.1e-3)


def test_stream_clock_takes_the_arrival_of_an_untimed_or_restarted_source() -> None:
    """Source time 0 every time (``ros2 topic pub``), or a source time going back."""
    clock = StreamClock()
    assert clock.place(10.0, 0.0) == 10.0
    assert clock.place(10.5, 0.0) == 10.5
    assert clock.place(11.0, 5.0) == 11.0
    assert clock.place(11.2, 5.1) == pytest.approx(11.1)  # 0.1 s late: from its own time
    assert clock.place(12.0, 1.0) == 12.0  # restarted


def test_node_main_freezes_start_up_objects_out_of_the_collector(monkeypatch) -> None:
    """By the first callback, the objects of start-up are frozen (``gc.get_freeze_count``)."""
    monkeypatch.setenv("ROS_DOMAIN_ID", "61")
    frozen: list[int] = []

    class Probe(Node):
        def __init__(self) -> None:
            super().__init__("freeze_probe")
            self.create_timer(0.01, self._once)

        def _once(self) -> None:
            frozen.append(gc.get_freeze_count())
            self.context.try_shutdown()

    try:
        assert main_for(Probe, []) == 0
    finally:
        gc.unfreeze()
    assert frozen and frozen[0] > 1000
