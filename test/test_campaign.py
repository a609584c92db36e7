"""
The fault-injection campaign (benchmarks/campaign.py): its table of kinds, its judge, one kind.

The campaign itself is a benchmark (its figures are in BENCHMARKS.md), not a
test: here only the kind table is checked, the judging of a command stream
(pure, with made-up times), and one cheap kind end to end on live nodes,
asserting its outcome, not its timing.
"""

import importlib.util
import os
from pathlib import Path
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: The campaign's ROS domain here: no other test module uses 28 (rosharness.py).
DOMAIN = 28


def _load():
    spec = importlib.util.spec_from_file_location("campaign", ROOT / "benchmarks" / "campaign.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["campaign"] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


campaign = _load()


def test_the_campaign_has_at_least_60_distinct_kinds_each_with_a_run_and_a_judge():
    names = [k.name for k in campaign.KINDS]
    assert len(set(names)) == len(names) >= 60
    assert all(callable(k.run) and callable(k.judge) for k in campaign.KINDS)


def test_every_hole_of_issue_7_and_every_fault_family_is_a_kind():
    assert {k.hole for k in campaign.KINDS} >= set(range(1, 8))
    assert {k.group for k in campaign.KINDS} >= {
        "sample", "reference", "trajectory", "param", "tighten", "safety", "gains", "driver",
        "serial", "process"}


def _stream(t, u, rate=1e6, source=None):
    limits = campaign.Limits(5e3, 5e5, rate, 0.05)
    return campaign.Stream("command", t, t, u, limits, source)


def test_two_limited_steps_delivered_together_are_not_a_rate_violation():
    # 1 kPa steps 1 ms apart at 1 MPa/s, the last two received at the same instant
    f = campaign.judge_stream(_stream([0.0, 1e-3, 1e-3], [1e5, 1.01e5, 1.02e5]))
    assert f.rate_violations == 0


def test_a_step_beyond_the_rate_limit_on_both_clocks_is_a_violation():
    f = campaign.judge_stream(_stream([0.0, 1e-3], [1e5, 1.5e5], source=[0.0, 1e-3]))
    assert f.rate_violations == 1


def test_a_step_bunched_in_delivery_only_is_counted_apart_not_as_a_violation():
    # published 10 ms apart (10 kPa allowed), received 0.1 ms apart
    f = campaign.judge_stream(_stream([0.0, 1e-4], [1e5, 1.09e5], source=[0.0, 1e-2]))
    assert (f.rate_violations, f.delivery) == (0, 1)


def test_a_vent_is_not_a_rate_violation():
    f = campaign.judge_stream(_stream([0.0, 1e-3], [4e5, 5e3]))
    assert f.rate_violations == 0


def test_a_command_above_a_tightened_limit_counts_from_the_change_on():
    s = _stream([0.0, 1e-3, 2e-3], [2e5, 2e5, 1e5])
    s.limits.tighten(0.5e-3, p_max=1.5e5)
    assert campaign.judge_stream(s).outside == 1


@pytest.mark.ros  # live nodes over DDS
@pytest.mark.timeout(180)
def test_one_kind_end_to_end_a_nan_sample_is_rejected_with_its_reason():
    [kind] = campaign.select(["sample.nan_position"], quick=False)
    [row] = campaign.run([kind], domain=DOMAIN, say=lambda line: None)
    assert row["tried"] and row["alive"], row["failures"]
    assert row["outcome"] == "rejected: non-finite sample"


def test_a_set_point_alternating_every_sample_is_too_fast():
    stamps = [k * 1e-3 for k in range(100)]
    xd = [0.0 if k % 2 else 0.04 for k in range(100)]
    assert campaign.setpoint_violations(stamps, xd, 0.5, 50.0)[1] > 0


def test_a_set_point_at_v_max_is_not_too_fast():
    stamps = [k * 1e-3 for k in range(100)]
    xd = [0.5 * t for t in stamps]
    assert campaign.setpoint_violations(stamps, xd, 0.5, 50.0)[1] == 0


class _Host:
    """A fake /proc/stat and clock for HostSteal: each read is the next row."""

    def __init__(self, rows):
        self.rows, self.t = iter(rows), 0.0

    def read(self):
        return next(self.rows)

    def clock(self):
        self.t += 0.005
        return self.t


def test_a_host_stall_is_the_largest_jump_of_one_cpu_between_two_samples():
    host = _Host([(0.0, 0.0), (0.01, 0.0), (0.01, 0.12), (0.02, 0.12), (0.03, 0.13)])
    steal = campaign.HostSteal(read=host.read, clock=host.clock)
    for _ in range(5):
        steal.sample()  # at 5, 10, 15, 20, 25 ms
    assert steal.burst(0.0, 1.0) == pytest.approx(0.12)  # cpu1's stall, not cpu0's ticks
    assert steal.burst(0.016, 1.0) == pytest.approx(0.01)  # the window after the stall


def test_the_host_steal_is_read_per_cpu_from_proc_stat():
    steal = campaign.read_steal()
    assert len(steal) == os.cpu_count() and all(s >= 0.0 for s in steal)


@pytest.mark.parametrize("failures, again", [
    (["command gap 173.2 ms at the receiver, 135.8 ms at the sender > 51.0 ms"], True),
    (["fault reported 983 ms after the kill"], True),
    (["command gap 60.0 ms at the receiver, 60.0 ms at the sender > 51.0 ms",
      "command: 1 outside the limits in force, first 510.0 kPa"], False),
    (["1 bad sample(s) reached the law"], False),
])
def test_only_a_missed_time_bound_is_run_again_after_a_host_stall(failures, again):
    trial = campaign.Trial(campaign.KINDS[0], failures=failures)
    assert campaign.only_late(trial) is again
