"""
A patient pushing against the joint beyond the torque limit, offline (seeded rig, deterministic).

The shipped EPSMC holds the prismatic muscle of pma-bench-v1 at 20 mm behind the
node's supervisor and the interaction limits
(:class:`~pma_epsmc.experiments.closedloop.Supervised`); from ``T_PUSH`` for
``PUSH_TIME`` a patient pulls against the contraction with ``PUSH`` N: holding the
joint against that asks for a force beyond the load's weight of more than ``TAU_MAX``.  With
``vent`` (which disables the law) the operator calls ``~/reset`` and ``~/enable`` at
``T_RESET``.
"""

import numpy as np
import pytest

from pma_epsmc.control.interaction import InteractionConfig, InteractionLimiter, joint_torque
from pma_epsmc.control.laws import LoopConfig, make
from pma_epsmc.control.reference import RefSample
from pma_epsmc.control.safety import SafetyConfig, Supervisor
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.experiments.closedloop import run, Supervised
from pma_epsmc.experiments.metrics import overshoot, swings
from pma_epsmc.params.shipped import load_gains, load_model, NOMINAL_GAINS_FILE
from pma_epsmc.sim.rig import RigParams, SimRig

#: The paper's law, nominally tuned: what these reactions were measured with (the shipped
#: extended law, tuned over the family, comes back from a vent more slowly).
GAINS = load_gains(shipped=NOMINAL_GAINS_FILE)
MODEL, LOOP, RIG = load_model(), LoopConfig(), RigParams()
JOINT = Transmission()
HOLD = 0.02  # m
TAU_MAX = 150.0  # N: lifting the load to 20 mm takes up to 102 N
PUSH = -300.0  # N, against the contraction
T_PUSH, PUSH_TIME = 2.0, 1.0
T_RELEASE = T_PUSH + PUSH_TIME
T_RESET = T_RELEASE + 0.5
DURATION = 6.0
REACTION = 0.02  # s: the acceptance bound (measured: the sample of the excess itself)
#: Settled after the release (comply) or the reset (vent): 1.5 s, measured 0.5 s.
SETTLE = 1.5
#: Settled means within this of the hold [m] (bench_interaction.py's band too).
BAND = 2e-4


class Run:
    """The hold with the push: trace, and per period the law's torque and the motion."""

    def __init__(self, cfg=None, gains=GAINS["epsmc"]):
        law = make("epsmc", gains, LOOP, MODEL)
        self.limits = limits = None if cfg is None else InteractionLimiter(
            cfg, MODEL, JOINT, LOOP.p_min, LOOP.p_max, LOOP.nominal_dt)
        self.loop = Supervised(law, Supervisor(SafetyConfig(), LOOP.p_min, LOOP.p_max), limits)
        rows = {}  # period -> (the law's torque, x, v), where the law ran
        if limits is not None:
            step = limits.step

            def recording(t, u_law, applied, x, v):
                rows[round(t / RIG.dt)] = (joint_torque(MODEL, JOINT, u_law, x, v), x, v)
                return step(t, u_law, applied, x, v)

            limits.step = recording

        def event(t, rig):
            rig.external_force = PUSH if T_PUSH <= t < T_RELEASE else 0.0
            if limits is not None and abs(t - T_RESET) < 0.5 * RIG.dt:
                limits.reset()  # the operator's ~/reset and ~/enable (no-ops for comply)
                self.loop.supervisor.enable(True)

        rig = SimRig(RIG)
        rig.reset()
        self.trace = tr = run(self.loop, rig, lambda t: RefSample(HOLD), DURATION, event)
        self.ran = np.zeros(len(tr.t), bool)
        self.wanted = np.full(len(tr.t), np.nan)
        self.out = np.full(len(tr.t), np.nan)  # each published command's torque, at its motion
        for k, (tau, x, v) in rows.items():
            self.ran[k], self.wanted[k] = True, tau
            self.out[k] = joint_torque(MODEL, JOINT, tr.u[k], x, v)


@pytest.fixture(scope="module", params=["comply", "vent"])
def pushed(request):
    return request.param, Run(InteractionConfig(tau_max=TAU_MAX, reaction=request.param))


def test_wide_limits_change_nothing():
    plain, limited = Run(), Run(InteractionConfig())
    for name in ("x", "u", "p_valve"):
        assert np.array_equal(getattr(plain.trace, name), getattr(limited.trace, name))
    assert limited.limits.events == 0


def test_the_push_asks_for_more_than_the_torque_limit(pushed):
    _, r = pushed
    assert r.ran[r.trace.t < T_PUSH].all()  # the law held the joint within the limit
    assert np.nanmax(r.wanted[r.trace.t < T_PUSH]) < TAU_MAX
    assert np.nanmax(r.wanted) > TAU_MAX
    assert r.limits.counts["torque"] >= 1


def test_the_reaction_comes_within_20_ms_and_holds(pushed):
    reaction, r = pushed
    u = r.trace.u
    k0 = np.argmax(r.wanted > TAU_MAX)  # the first period the law asks for too much (NaN: no)
    if reaction == "vent":
        ok = u == LOOP.p_min
        end = np.searchsorted(r.trace.t, T_RESET - 1e-9)
    else:  # within the torque limit, or at p_min when even that is beyond it
        ok = (r.out <= TAU_MAX * (1.0 + 1e-12)) | (u == LOOP.p_min)
        end = len(u)
    k1 = k0 + np.argmax(ok[k0:])
    assert r.trace.t[k1] - r.trace.t[k0] <= REACTION
    assert ok[k1:end].all()


def test_nothing_goes_above_the_valve_range(pushed):
    _, r = pushed
    assert r.trace.u.min() >= LOOP.p_min and r.trace.u.max() <= LOOP.p_max
    assert r.trace.p_valve.max() <= LOOP.p_max


def test_after_the_release_the_hold_returns_without_oscillation(pushed):
    reaction, r = pushed
    assert r.loop.trips == []  # the oscillation supervisor saw none
    after = r.trace.window((T_RELEASE if reaction == "comply" else T_RESET) + SETTLE)
    assert np.abs(after.x - HOLD).max() < BAND
    assert np.ptp(after.u) < 0.02 * (LOOP.p_max - LOOP.p_min)
    assert r.limits.active == () and not r.limits.latched


def test_the_shipped_law_winds_nothing_up_while_the_limit_holds_the_joint():
    """
    The shipped extended law (its observer on) told what the valve got: no rebound.

    While the limit complies the law's command is not what the muscle gets; an
    observer fed the law's own command took the held push for a disturbance and
    came back 9.6 mm past the hold.
    """
    r = Run(InteractionConfig(tau_max=TAU_MAX, reaction="comply"), gains=load_gains()["epsmc"])
    assert r.limits.counts["torque"] >= 1
    back = r.trace.window(T_RELEASE).x - HOLD
    assert overshoot(back) < BAND
    assert swings(back, BAND) < 2
    assert r.loop.trips == []
