"""
The oscillation supervisor in the offline closed loop: the node's Supervisor on the simulated rig.

:class:`~pma_epsmc.experiments.closedloop.Supervised` runs a law behind the controller
node's supervisor (rate limit, latches, oscillation detector) on the seeded
rig, so these runs are deterministic; the trip times below are measured on
them, and their bounds are stated with the measurement.
"""

import dataclasses
import functools

import numpy as np
import pytest

from pma_epsmc.control.laws import LoopConfig, make, REGISTRY
from pma_epsmc.control.reference import RefSample
from pma_epsmc.control.safety import SafetyConfig, SafetyMode, Supervisor
from pma_epsmc.experiments.closedloop import run, Supervised
from pma_epsmc.experiments.scenarios import oscillation_trip, PAPER_REFERENCE, Recovery, track
from pma_epsmc.params.shipped import load_gains, load_model
from pma_epsmc.sim.rig import RigParams, SimRig

#: The gains of issue 7 that make the loop oscillate over the whole valve range.
ISSUE_GAINS = {
    "epsmc": {"Kp": 1e7, "H": 1e4, "I": 1e6, "Gamma": 1e6},
    "pid": {"Kp": 1e10, "Kd": 1e9},
}
T_CHANGE = 3.0  # the issue's gains are set live then, the joint resting at the set-point
#: Trip bound after the change: measured 0.31 s (EPSMC) and 0.19 s (PID) on this rig.
TRIP_BOUND = 0.5
GAINS, MODEL, RIG = load_gains(), load_model(), RigParams()
LOOP = LoopConfig()


def supervised(name, gains):
    law = make(name, gains, LOOP, MODEL if REGISTRY[name].uses_model else None)
    return Supervised(law, Supervisor(SafetyConfig(), LOOP.p_min, LOOP.p_max))


def run_from_rest(loop, reference, duration, event=None):
    rig = SimRig(RIG)
    rig.reset()
    return run(loop, rig, reference, duration, event)


@functools.cache  # a seeded run, read by two tests each
def issue_gains_set_live(name):
    """Hold 20 mm with the shipped gains, set the issue's at T_CHANGE; the loop and trace."""
    loop = supervised(name, GAINS[name])
    bad = dataclasses.replace(GAINS[name], **ISSUE_GAINS[name])

    def change(t, rig):
        if abs(t - T_CHANGE) < 0.5 * RIG.dt:
            loop.law.set_gains(bad)

    return loop, run_from_rest(loop, lambda t: RefSample(0.02), T_CHANGE + 2.0, change)


@pytest.mark.parametrize("name", sorted(ISSUE_GAINS))
def test_the_issue_gains_set_live_trip_the_supervisor_within_the_bound(name):
    loop, _ = issue_gains_set_live(name)
    assert len(loop.trips) == 1
    assert 0.0 < loop.trips[0] - T_CHANGE <= TRIP_BOUND
    assert loop.supervisor.mode(T_CHANGE + 2.0) == SafetyMode.OSCILLATION


@pytest.mark.parametrize("name", sorted(ISSUE_GAINS))
def test_after_the_trip_the_valve_stays_vented(name):
    loop, trace = issue_gains_set_live(name)
    assert np.all(trace.u[trace.t >= loop.trips[0]] == LOOP.p_min)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_the_shipped_gains_on_the_paper_reference_do_not_trip(name):
    loop = supervised(name, GAINS[name])
    run_from_rest(loop, PAPER_REFERENCE, 20.0)
    assert loop.trips == []


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_release_after_a_hold_does_not_trip(name):
    """PID and fuzzy ring after the release: the closest legitimate run to the thresholds."""
    loop = supervised(name, GAINS[name])
    spec = Recovery()
    run_from_rest(loop, PAPER_REFERENCE, spec.t_release + spec.window + 1.0, spec.event())
    assert loop.trips == []


def test_the_supervised_paper_run_is_the_bench_run():
    """The rate limit never acts there, so the bench's numbers are the node's."""
    loop = supervised("epsmc", GAINS["epsmc"])
    trace = run_from_rest(loop, PAPER_REFERENCE, 10.0)
    bench = track("epsmc", GAINS["epsmc"], MODEL, RIG, 10.0)
    assert np.array_equal(trace.x, bench.x)


@pytest.mark.parametrize("old, new", [("epsmc", "pid"), ("pid", "epsmc"), ("smc", "fuzzy"),
                                      ("fuzzy", "psmc"), ("psmc", "smc")])
def test_a_switch_of_law_does_not_trip(old, new):
    loop = supervised(old, GAINS[old])
    fresh = supervised(new, GAINS[new]).law

    def switch(t, rig):
        if abs(t - 4.0) < 0.5 * RIG.dt:  # mid-rise of the paper's reference
            loop.switch(t, rig.sample(), fresh)

    run_from_rest(loop, PAPER_REFERENCE, 8.0, switch)
    assert loop.law is fresh and loop.trips == []


@pytest.mark.parametrize("phi, trips", [(0.00365215, True), (None, False)])
def test_the_tuning_replay_trips_where_the_supervised_loop_does(phi, trips):
    """The tuner's trip check on a bare run (SMC's first tuned boundary layer trips)."""
    gains = GAINS["smc"] if phi is None else dataclasses.replace(GAINS["smc"], phi=phi)
    loop = supervised("smc", gains)
    run_from_rest(loop, PAPER_REFERENCE, 5.0)
    bare = track("smc", gains, MODEL, RIG, 5.0)
    assert bool(loop.trips) is trips
    assert bool(oscillation_trip(bare, LOOP)) is trips
