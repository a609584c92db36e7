"""The wall-clock stepping schedule of the sim node (pure, with a fake clock)."""

import pytest

from pma_epsmc.sim.schedule import PeriodSchedule

DT = 1e-3


def test_a_tick_owes_the_periods_elapsed_since_the_last():
    sched = PeriodSchedule(DT, t0=10.0)
    assert sched.advance(10.0 + 5.5 * DT) == 5
    assert sched.state_time == pytest.approx(10.0 + 5 * DT)


@pytest.mark.parametrize("t0", [2.0, 3.7e5, 1e7])  # uptimes: seconds, days, months
def test_a_tick_just_after_the_next_due_time_owes_one_period(t0):
    sched = PeriodSchedule(DT, t0=t0)
    assert sched.next_due == pytest.approx(t0 + DT, abs=1e-12 * t0)
    for _ in range(1000):
        assert sched.advance(sched.next_due + 1e-9) == 1
    assert sched.k == 1000 and sched.late == 0


def test_after_a_stall_the_next_due_time_is_the_period_after_the_catch_up():
    sched = PeriodSchedule(DT, t0=0.0, max_catch_up=5)
    sched.advance(50.5 * DT)
    assert sched.next_due == pytest.approx(51 * DT)


def test_a_second_tick_in_the_same_period_owes_nothing():
    sched = PeriodSchedule(DT, t0=0.0)
    sched.advance(5.5 * DT)
    assert sched.advance(5.9 * DT) == 0
    assert sched.advance(6.2 * DT) == 1


def test_periods_stepped_more_than_one_period_late_are_counted():
    sched = PeriodSchedule(DT, t0=0.0)
    sched.advance(1.5 * DT)  # on time
    sched.advance(5.5 * DT)  # periods 2, 3, 4 were due more than one period before it
    assert (sched.periods, sched.late) == (5, 3)


def test_a_stall_is_caught_up_only_up_to_the_limit_and_the_rest_dropped():
    sched = PeriodSchedule(DT, t0=0.0, max_catch_up=20)
    assert sched.advance(100.5 * DT) == 20
    assert sched.k == 100 and sched.periods == 100 and sched.late >= 80


@pytest.mark.parametrize("dt, catch_up", [(0.0, 20), (-DT, 20), (DT, 0)])
def test_bad_period_or_catch_up_rejected(dt, catch_up):
    with pytest.raises(ValueError):
        PeriodSchedule(dt, 0.0, catch_up)
