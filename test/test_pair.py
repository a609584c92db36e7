"""Antagonistic pair: rig statics and energy, pressure allocation, knee profile, a closed loop."""

import dataclasses
import math
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pma_epsmc.control.allocation import allocate, AllocationSpec, Allocator
from pma_epsmc.control.laws import make
from pma_epsmc.control.laws.epsmc import EpsmcGains
from pma_epsmc.control.reference import KneeGait, Sinusoid
from pma_epsmc.experiments import identify
from pma_epsmc.experiments.joint import angle_errors_deg, JointRig, run_joint
from pma_epsmc.params.files import load_param_file
from pma_epsmc.params.nodes import shipped_defaults
from pma_epsmc.params.spec import from_mapping
from pma_epsmc.sim.pair import PairParams, SimPair, tension

CONFIG = Path(__file__).resolve().parent.parent / "config" / "knee_pair.yaml"
SPEC = AllocationSpec()


def _pair(**joint: float) -> SimPair:
    base = PairParams()
    return SimPair(dataclasses.replace(base, joint=dataclasses.replace(base.joint, **joint)))


def _hold(pair: SimPair, p_ago: float, p_ant: float, seconds: float) -> None:
    for _ in range(int(round(seconds / pair.params.dt))):
        pair.command(p_ago, p_ant)
        pair.step()


def test_equal_pressures_without_load_rest_at_pretension_angle():
    pair = _pair(g=0.0, q_init=0.3)
    _hold(pair, 2.5e5, 2.5e5, 5.0)
    assert pair.q == pytest.approx(pair.params.joint.q0, abs=1e-4)
    assert abs(pair.w) < 1e-4


def test_gravity_pulls_towards_extension():
    pair = SimPair()
    assert pair.gravity_torque(0.5) < 0.0 < pair.gravity_torque(-0.5)
    _hold(pair, 2.5e5, 2.5e5, 5.0)
    assert pair.q < pair.params.joint.q0 - 0.05


def test_higher_agonist_pressure_flexes():
    balanced, flexing = SimPair(), SimPair()
    _hold(balanced, 2.5e5, 2.5e5, 5.0)
    _hold(flexing, 3.0e5, 2.0e5, 5.0)
    assert flexing.q > balanced.q + 0.05


def test_patient_torque_towards_extension_extends():
    free, pushed = SimPair(), SimPair()
    pushed.patient_torque = -5.0
    _hold(free, 2.5e5, 2.5e5, 5.0)
    _hold(pushed, 2.5e5, 2.5e5, 5.0)
    assert pushed.q < free.q - 0.05


def test_energy_never_grows_with_pressures_held():
    pair = SimPair()
    _hold(pair, 2.5e5, 2.5e5, 1.0)  # valves settled at the held pressures
    pair.q, pair.w = pair.params.joint.q0 + 0.2, 0.0
    p_ago, p_ant = pair.p_valve
    energies = [pair.energy()]
    for _ in range(1500):
        xa, xn = pair.lengths()
        assert tension(p_ago, xa, 0.0, True, pair.params.agonist) > 0.0
        assert tension(p_ant, xn, 0.0, True, pair.params.antagonist) > 0.0
        pair.command(p_ago, p_ant)
        pair.step()
        energies.append(pair.energy())
    assert max(energies) <= energies[0] + 1e-4  # J: the joint stores ~0.7 J here
    assert energies[-1] < energies[0] - 0.1


def test_config_file_loads_and_is_the_default_knee():
    assert PairParams.load(CONFIG) == PairParams()


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.2e6, 1.2e6), st.floats(0.0, 6.0e5))
def test_allocation_stays_in_range_and_never_slack(d, p0):
    p_ago, p_ant = allocate(d, p0, SPEC)
    for p in (p_ago, p_ant):
        assert SPEC.p_floor <= p <= SPEC.p_max


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.2e6, 1.2e6), st.floats(-1.2e6, 1.2e6), st.floats(0.0, 6.0e5))
def test_allocation_is_monotone_in_the_command(d1, d2, p0):
    lo, hi = sorted((d1, d2))
    a_lo, n_lo = allocate(lo, p0, SPEC)
    a_hi, n_hi = allocate(hi, p0, SPEC)
    ulp = 1e-9  # Pa: the mean and half-differential are rounded separately
    assert a_lo <= a_hi + ulp and n_lo >= n_hi - ulp


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.0, 1.0), st.floats(0.0, 6.0e5))
def test_allocation_delivers_the_differential_when_feasible(share, p0):
    d = share * SPEC.d_max
    p_ago, p_ant = allocate(d, p0, SPEC)
    assert p_ago - p_ant == pytest.approx(d, abs=1e-6)
    level = min(max(p0, SPEC.p_floor), SPEC.p_max)
    if abs(d) / 2 <= min(level - SPEC.p_floor, SPEC.p_max - level):
        assert 0.5 * (p_ago + p_ant) == pytest.approx(level, abs=1e-6)


@given(st.floats(1.0, 1e3), st.floats(0.0, 6.0e5))
def test_allocation_saturates_symmetrically(excess, p0):
    assert allocate(SPEC.d_max * excess, p0, SPEC) == allocate(SPEC.d_max, p0, SPEC)
    p_ago, p_ant = allocate(-SPEC.d_max * excess, p0, SPEC)
    assert (p_ago, p_ant) == (SPEC.p_floor, SPEC.p_max)


def test_non_finite_command_gives_a_balanced_pair():
    assert allocate(math.nan, 2.5e5, SPEC) == (2.5e5, 2.5e5)


def test_co_contraction_change_is_rate_limited():
    alloc = Allocator(SPEC)
    dt = 1e-3
    last = alloc(0.0, 1e4)
    alloc.set_level(4.0e5)
    for k in range(1, 3000):
        now = alloc(k * dt, 1e4)
        assert max(abs(a - b) for a, b in zip(now, last)) <= SPEC.p0_rate * dt + 1e-6
        last = now
    assert alloc.level == 4.0e5 and now[0] - now[1] == pytest.approx(1e4)


def test_balanced_law_command_gives_equal_pressures_at_the_level():
    rig = JointRig(SimPair())
    rig.command(rig.u_mid)
    assert rig.p_cmd == (SPEC.p0, SPEC.p0)


def test_knee_gait_spans_its_range_with_exact_derivatives():
    ref = KneeGait()
    t = np.arange(0.0, ref.period, 1e-3)
    q = np.array([ref(s).x for s in t])
    assert q.min() == pytest.approx(ref.low, abs=1e-5)
    assert q.max() == pytest.approx(ref.high, abs=1e-5)
    h = 1e-6
    for s in (0.1, 0.9, 1.8):
        assert ref(s).v == pytest.approx((ref(s + h).x - ref(s - h).x) / (2 * h), rel=1e-5)
        assert ref(s).a == pytest.approx((ref(s + h).v - ref(s - h).v) / (2 * h), rel=1e-5)
    assert ref(0.3).x == pytest.approx(ref(0.3 + ref.period).x)


@pytest.mark.slow  # identify the knee, then a closed-loop run
def test_epsmc_on_the_identified_joint_tracks_a_slow_sine():
    rig = JointRig(SimPair())
    excitation = identify.Excitation(duration=20.0, p_low=1.2e5, p_high=3.8e5)
    model, _ = identify.fit(identify.experiment(rig, excitation))
    law = make("epsmc", None, rig.loop, model)
    rig.reset()
    ref = Sinusoid(amplitude=math.radians(10.0), frequency=0.2, offset=math.radians(30.0))
    trace = run_joint(law, rig, ref, 10.0)
    max_deg, mean_deg = angle_errors_deg(trace, 5.0)  # one period after the start transient
    assert max_deg < 0.5 and mean_deg < 0.25


def test_the_knee_files_epsmc_is_the_law_its_gains_were_tuned_as():
    # The node takes gains_file's value of every gain the file leaves out (the single
    # muscle's, with a disturbance observer); the knee was tuned from EpsmcGains' defaults.
    controller = load_param_file(CONFIG, "controller")
    node_gains = from_mapping(EpsmcGains, controller["epsmc"],
                              base=from_mapping(EpsmcGains, shipped_defaults("")["epsmc"]))
    assert node_gains == from_mapping(EpsmcGains, controller["epsmc"])
