"""
The knee of config/knee_pair.yaml pushed beyond the torque limit and let go, offline (lockstep).

The controller node's law as the file sets it (EPSMC with the file's gains on its
identified model, the file's co-contraction level) behind the node's supervisor and
the interaction limits (:func:`~pma_epsmc.experiments.joint.limited` on
:class:`~pma_epsmc.experiments.joint.JointRig`, seeded, deterministic) holds 30 deg;
from ``T_PUSH`` for ``PUSH_TIME`` the patient pushes with ``PUSH`` N m, beyond what
``TAU_MAX`` lets the knee answer (BENCHMARKS.md section 12), and lets go.  The
acceptance's "no oscillation after release" as the benchmarks judge it: swings of the
angle beyond ``BAND`` of the hold on alternate sides, two or more an oscillation.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from pma_epsmc.control.interaction import InteractionConfig
from pma_epsmc.control.laws import make
from pma_epsmc.control.reference import RefSample
from pma_epsmc.experiments.joint import JointRig, limited, PairController, run_joint
from pma_epsmc.experiments.metrics import overshoot, swings
from pma_epsmc.sim.pair import PairParams, SimPair

CONFIG = Path(__file__).resolve().parent.parent / "config" / "knee_pair.yaml"
HOLD = math.radians(30.0)
TAU_MAX = 8.0  # N m: holding 30 deg against gravity takes 5.9 N m
PUSH = 15.0  # N m
T_PUSH, PUSH_TIME, AFTER = 2.0, 1.0, 2.0  # s
BAND = math.radians(0.5)  # the benchmarks' settle band around the hold


@pytest.fixture(scope="module", params=[-1.0, 1.0], ids=["extension", "flexion"])
def pushed(request):
    ctrl = PairController.load(CONFIG)
    rig = JointRig(SimPair(PairParams.load(CONFIG)), ctrl.allocation)
    law = make("epsmc", ctrl.epsmc, rig.loop, ctrl.model)
    rig.reset()
    loop = limited(law, rig, ctrl.model, InteractionConfig(tau_max=TAU_MAX))
    start = rig.t

    def event(t, r):
        on = T_PUSH <= t - start < T_PUSH + PUSH_TIME
        r.pair.patient_torque = request.param * PUSH if on else 0.0

    trace = run_joint(loop, rig, lambda t: RefSample(HOLD), T_PUSH + PUSH_TIME + AFTER, event)
    return loop, trace, trace.t - start


def test_the_push_takes_the_knee_beyond_the_torque_limit_and_away(pushed):
    loop, trace, t = pushed
    assert loop.interaction.counts["torque"] >= 1
    during = (t >= T_PUSH) & (t < T_PUSH + PUSH_TIME)
    assert np.abs(trace.q[during] - HOLD).max() > 10 * BAND  # the knee yielded


def test_after_the_release_the_knee_returns_without_oscillation(pushed):
    loop, trace, t = pushed
    e = trace.q[t >= T_PUSH + PUSH_TIME] - HOLD
    assert swings(e, BAND) < 2
    assert overshoot(e) <= BAND  # not even one swing past the hold
    assert np.abs(e[-int(0.5 / (t[1] - t[0])):]).max() <= BAND  # settled
    assert loop.trips == []


def test_nothing_goes_above_the_valve_range(pushed):
    loop, trace, _ = pushed
    p_min, p_max = loop.supervisor.p_min, loop.supervisor.p_max
    assert trace.u.min() >= p_min and trace.u.max() <= p_max
    for p in (trace.p_ago, trace.p_ant):
        assert p.min() >= p_min and p.max() <= p_max


def test_the_knee_files_manifold_is_not_underdamped():
    # Eq. 11 in eq. 6: e'' + H e' + I e = -Kp (p - x) - d; with the proxy dragged along by a
    # large error the coupling is small, and with H < 2 sqrt(I) the return passes zero.
    gains = PairController.load(CONFIG).epsmc
    assert gains.H ** 2 >= 4.0 * gains.I
