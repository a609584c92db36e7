"""
``pma-epsmc demo`` over real DDS, and the recording it writes, read by ``rosbags``.

The end-to-end tests run the command as a user does (separate node processes,
domains 30 and 31 of this test file) and check the bag with rosbags' own
reader, not with the package's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
import yaml

from pma_epsmc.nodes.recording import (
    message_definition,
    plain,
    read_bag,
    reference_start_ns,
    write_bag,
)

pytestmark = pytest.mark.ros  # starts nodes as processes over DDS

DURATION = 6.0
TOPICS = {
    "/joint_state": "sensor_msgs/msg/JointState",
    "/sim/true_state": "sensor_msgs/msg/JointState",
    "/pressure_command": "sensor_msgs/msg/FluidPressure",
    "/controller/state": "sensor_msgs/msg/JointState",
    "/reference": "trajectory_msgs/msg/JointTrajectoryPoint",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def _demo(out: Path, domain: int, *extra: str, timeout: float = 150.0):
    return subprocess.run(
        [sys.executable, "-m", "pma_epsmc.cli", "demo", "--out", str(out),
         "--domain-id", str(domain), "--progress", "1", *extra],
        capture_output=True, text=True, timeout=timeout,
    )


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory):
    """One short demo run shared by the checks below."""
    out = tmp_path_factory.mktemp("demo_out")
    return _demo(out, 30, "--duration", str(DURATION)), out


def test_demo_exits_zero_and_prints_its_figures(demo_run) -> None:
    """Exit code 0, progress lines, MaxERROR / InteERROR and latency lines."""
    proc, _ = demo_run
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ROS_DOMAIN_ID=30" in proc.stdout
    assert sum(line.strip().startswith("t =") for line in proc.stdout.splitlines()) >= 2
    for text in ("MaxERROR", "InteERROR", "p50", "p99", "late by more than one period"):
        assert text in proc.stdout


def test_demo_bag_opens_in_rosbags_with_the_loop_topics(demo_run) -> None:
    """The bag opens in rosbags, with every loop topic and plausible counts."""
    proc, out = demo_run
    assert proc.returncode == 0, proc.stderr
    bag = out / "bag"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    with AnyReader([bag], default_typestore=get_typestore(Stores.EMPTY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        decoded, stamps = {}, {}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            decoded.setdefault(conn.topic, msg)
            if conn.topic in ("/joint_state", "/pressure_command"):
                stamps.setdefault(conn.topic, []).append(
                    (msg.header.stamp.sec, msg.header.stamp.nanosec))
    for topic, msgtype in TOPICS.items():
        assert types.get(topic) == msgtype, (topic, counts)
    # 1 kHz samples, 100 Hz reference, 1 Hz diagnostics, over at least DURATION s;
    # loose lower bounds (a loaded machine misses periods), upper bounds from the wall time.
    assert 0.3 * 1000 * DURATION <= counts["/joint_state"] <= 1000 * (DURATION + 60)
    assert 0.3 * 1000 * DURATION <= counts["/pressure_command"] <= 1000 * (DURATION + 60)
    assert 0.3 * 100 * DURATION <= counts["/reference"] <= 100 * (DURATION + 60)
    assert counts["/diagnostics"] >= 2
    assert sum(t["message_count"] for t in meta["topics_with_message_count"]) == sum(
        counts.values()) == meta["message_count"]
    # Each command is stamped with the sample it answers (the last second: both recorded).
    samples = set(stamps["/joint_state"])
    answers = stamps["/pressure_command"][-1000:]
    matched = sum(a in samples for a in answers)
    assert matched >= 0.8 * len(answers), f"{matched} of {len(answers)}"  # the recorder drops some
    assert list(decoded["/sim/true_state"].name)[:2] == ["x", "v"]
    assert decoded["/controller/state"].name[0] == "xd"
    assert len(decoded["/reference"].positions) == 1


def test_demo_metrics_are_finite_and_loosely_bounded(demo_run) -> None:
    """Figures in metrics.json: finite; tracking within a few mm; the plot is a PNG."""
    proc, out = demo_run
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    for key in ("max_error_m", "mean_abs_error_m", "latency_p50_s", "latency_p99_s"):
        assert math.isfinite(m[key]) and m[key] > 0.0, key
    # Loose: tracking is some 0.05 mm on average, but a stall of a loaded machine makes
    # spikes; an open or broken loop is off by up to 20 mm (the reference's full swing).
    assert m["mean_abs_error_m"] < 1e-3, proc.stdout
    assert m["mean_abs_error_m"] <= m["max_error_m"] < 8e-3, proc.stdout
    assert m["latency_p50_s"] <= m["latency_p99_s"]
    assert m["samples_in_window"] > 100, proc.stdout
    assert set(m["cpu_per_wall_second"]) == {"sim", "controller", "reference", "recorder"}
    assert (out / "tracking.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "logs" / "sim.log").is_file()


def test_demo_fails_clearly_when_a_node_does_not_start(tmp_path: Path) -> None:
    """An invalid controller parameter: the node exits, the demo says which, exit 1."""
    proc = _demo(tmp_path, 31, "--duration", "4", "--controller", "no_such_law",
                 "--startup-timeout", "60", timeout=100.0)
    assert proc.returncode == 1
    assert "node controller exited" in proc.stderr
    assert not (tmp_path / "bag").exists()


def test_demo_rejects_a_duration_shorter_than_the_transient(tmp_path: Path) -> None:
    """The steady window starts at 1/f = 3.3 s: a shorter run is a usage error."""
    proc = _demo(tmp_path, 31, "--duration", "2", timeout=60.0)
    assert proc.returncode == 2
    assert "--duration" in proc.stderr


def test_message_definition_is_the_installed_msg_text_with_dependencies() -> None:
    """The schema is the .msg file itself, then each nested type once, as rosbag2 writes."""
    text = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    parts = text.split("=" * 80 + "\n")
    assert parts[0].lstrip().startswith("#")  # the file's own comments are kept
    names = [p.splitlines()[0] for p in parts[1:]]
    assert names == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time",
                     "MSG: diagnostic_msgs/DiagnosticStatus", "MSG: diagnostic_msgs/KeyValue"]
    with pytest.raises(FileNotFoundError):
        message_definition("sensor_msgs/msg/NoSuchMessage")


def test_bag_round_trip_keeps_values(tmp_path: Path) -> None:
    """Messages from rclpy (byte fields, arrays) written by mcap_ros2, read by rosbags."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from sensor_msgs.msg import JointState

    js = JointState(name=["x", "v"], position=[0.25, -1.5])
    js.header.stamp.sec, js.header.stamp.nanosec = 7, 123
    diag = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.ERROR, name="n", values=[KeyValue(key="k", value="v")])])
    assert plain(diag)["status"][0]["level"] == 2
    rec = {"/a": [(10, js), (30, js)], "/d": [(20, diag)], "/empty": []}
    types = {"/a": "sensor_msgs/msg/JointState", "/d": "diagnostic_msgs/msg/DiagnosticArray",
             "/empty": "std_msgs/msg/Bool"}
    back, back_types = read_bag(write_bag(tmp_path / "b", rec, types))
    assert back_types == {"/a": types["/a"], "/d": types["/d"]}
    assert [t for t, _ in back["/a"]] == [10, 30]
    msg = back["/a"][0][1]
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (7, 123)
    assert list(msg.name) == ["x", "v"] and list(msg.position) == [0.25, -1.5]
    status = back["/d"][0][1].status[0]
    assert status.level == 2 and status.values[0].value == "v"
    with pytest.raises(FileExistsError):
        write_bag(tmp_path / "b", rec, types)  # never overwrites a recording


def test_reference_start_is_where_the_set_point_leaves_the_hold() -> None:
    """The first ~/state whose set-point differs from the initial hold; None while held."""
    from types import SimpleNamespace

    def state(ns: int, xd: float, vd: float = 0.0) -> tuple[int, SimpleNamespace]:
        stamp = SimpleNamespace(sec=ns // 10**9, nanosec=ns % 10**9)
        return ns, SimpleNamespace(header=SimpleNamespace(stamp=stamp),
                                   name=["xd", "vd", "ad"], position=[xd, vd, 0.0])

    held = [state(k * 10**6, 0.001) for k in range(5)]
    assert reference_start_ns(held) is None
    assert reference_start_ns(held + [state(5 * 10**6, 0.01, 0.02), state(6 * 10**6, 0.011)]) \
        == 5 * 10**6


def test_a_recorder_restart_forgets_what_it_had_and_records_on() -> None:
    """What the demo's window starts with after its settle: only what came after."""
    from rosharness import Graph, wait_for
    from sensor_msgs.msg import FluidPressure

    from pma_epsmc.nodes.recorder import Recorder

    graph = Graph(71)
    rec = Recorder(71, {"/probe": "sensor_msgs/msg/FluidPressure"}, discover=False)
    try:
        pub = graph.publisher(FluidPressure, "/probe")
        count = [0]

        def send() -> None:
            count[0] += 1
            pub.publish(FluidPressure(fluid_pressure=float(count[0])))

        timer = graph.probe.create_timer(0.01, send)
        wait_for(lambda: rec.count("/probe") > 5, "messages recorded")
        timer.cancel()
        wait_for(lambda: rec.messages("/probe", 1)[0][1].fluid_pressure == count[0],
                 "the last one sent recorded")
        rec.restart()
        assert rec.count("/probe") == 0 and not rec.publish_ns["/probe"]
        before = count[0]
        graph.probe.create_timer(0.01, send)
        wait_for(lambda: rec.count("/probe") > 5, "messages recorded after the restart")
        values = [m.fluid_pressure for _, m in rec.messages("/probe")]
        assert min(values) > before
        assert len(rec.publish_ns["/probe"]) == rec.count("/probe")
    finally:
        rec.close()
        graph.close()
