"""The interaction limiter on a fake clock: the torque estimate, each limit, each reaction."""

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from pma_epsmc.control.interaction import (
    check_workspace,
    InteractionConfig,
    InteractionLimiter,
    joint_torque,
)
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.safety import SafetyConfig
from pma_epsmc.control.transmission import Transmission

DT = 1e-3
P_MIN, P_MAX = 5.0e3, 5.0e5
#: The shipped model's kind of numbers: F1 = 2.5 mN/Pa, the load's weight M g 883 N.
MODEL = PmaModel(M=90.0, K0=2.8e4, K1=-0.03, F0=890.0, F1=2.5e-3, B0i=3600.0, B1i=-1.3e-3,
                 B0d=2600.0, B1d=-1.5e-3)
PRISMATIC = Transmission()
PULLEY = Transmission(kind="revolute", radius=0.02)
X = 0.02  # contraction of the samples below [m]


def limiter(joint=PRISMATIC, **values):
    return InteractionLimiter(InteractionConfig(**values), MODEL, joint, P_MIN, P_MAX, DT)


def tension(p, x=X, v=0.0):
    """Return the force beyond the load's weight [N] at command ``p``."""
    b0, b1 = MODEL.damping(v >= 0.0)
    return (MODEL.F0 + MODEL.F1 * p - (MODEL.K0 + MODEL.K1 * p) * x - (b0 + b1 * p) * v
            - MODEL.M * MODEL.g)


def command_for(tau, x=X):
    """Return the command whose force beyond the weight at rest at ``x`` is ``tau`` [N]."""
    return (tau + MODEL.M * MODEL.g - MODEL.F0 + MODEL.K0 * x) / (MODEL.F1 - MODEL.K1 * x)


# --- the estimate ------------------------------------------------------------------------


@pytest.mark.parametrize("v", [-0.05, 0.0, 0.05])
def test_prismatic_torque_is_the_force_beyond_the_weight_in_newtons(v):
    assert joint_torque(MODEL, PRISMATIC, 2e5, X, v) == pytest.approx(tension(2e5, v=v))


def test_pulley_torque_is_the_force_times_the_radius():
    assert joint_torque(MODEL, PULLEY, 2e5, X, 0.01) == pytest.approx(
        0.02 * tension(2e5, v=0.01))


def test_lever_torque_is_the_force_over_the_jacobian():
    lever = Transmission(kind="revolute", lever_c1=40.0, lever_c3=2000.0, direction=-1)
    assert joint_torque(MODEL, lever, 2e5, X, 0.0) == pytest.approx(
        tension(2e5) / lever.jacobian(X))


# --- in limits: unchanged ----------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(u=st.floats(P_MIN, P_MAX), applied=st.floats(P_MIN, P_MAX), x=st.floats(-0.01, 0.16),
       v=st.floats(-1.0, 1.0))
def test_defaults_pass_every_command_unchanged(u, applied, x, v):
    lim = limiter()
    out = lim.step(0.0, u, applied, x, v)
    assert out.u is u and (out.lo, out.hi) == (P_MIN, P_MAX)
    assert lim.events == 0


# --- comply ------------------------------------------------------------------------------


def test_comply_holds_the_torque_at_its_limit():
    lim = limiter(tau_max=100.0)
    out = lim.step(0.0, 3e5, 3e5, X, 0.0)
    assert out.u == pytest.approx(command_for(100.0))
    assert out.tau == pytest.approx(100.0)
    assert out.hi == pytest.approx(command_for(100.0))
    assert lim.counts["torque"] == 1 and lim.active == ("torque",)


def test_comply_gives_the_band_within_the_torque_limit_either_way():
    out = limiter(tau_max=100.0).step(0.0, 3e5, 3e5, X, 0.0)
    assert tension(out.lo) == pytest.approx(-100.0)  # less would drop the load on the person
    assert tension(out.hi) == pytest.approx(100.0)


def test_comply_too_little_support_raises_the_command():
    out = limiter(tau_max=100.0).step(0.0, 1e5, 1e5, X, 0.0)
    assert out.u == pytest.approx(command_for(-100.0))


def test_a_band_beyond_the_valve_range_leaves_its_nearer_end():
    # stretched to 100 mm even p_max leaves the person more than 10 N of the weight
    out = limiter(tau_max=10.0).step(0.0, 3e5, 3e5, 0.1, 0.0)
    assert out.u == out.lo == out.hi == P_MAX


def test_revolute_torque_limit_is_in_newton_metres():
    lim = limiter(PULLEY, tau_max=10.0)
    out = lim.step(0.0, 4e5, 4e5, X, 0.0)
    assert out.tau == pytest.approx(10.0)
    assert 0.02 * tension(out.u) == pytest.approx(10.0)


def test_comply_limits_the_commands_share_of_the_torque_rate():
    lim = limiter(tau_rate_max=100.0)  # N/s: 0.1 N a period, 40 Pa of command
    out = lim.step(0.0, 2e5, 1e5, X, 0.0)
    assert tension(out.u) - tension(1e5) == pytest.approx(100.0 * DT)
    assert lim.counts["torque_rate"] == 1


def test_torque_rate_is_paced_by_the_callers_clock():
    lim = limiter(tau_rate_max=100.0)
    lim.step(0.0, 1e5, 1e5, X, 0.0)
    out = lim.step(0.005, 2e5, 1e5, X, 0.0)  # 5 ms later
    assert tension(out.u) - tension(1e5) == pytest.approx(100.0 * 0.005)


def test_a_step_on_a_clock_that_has_not_advanced_exceeds_no_limit():
    # lockstep: a sample handled before the /clock that stamps it; defaults out of reach
    lim = limiter()
    lim.step(0.0, 1e5, 1e5, X, 0.0)
    lim.step(0.0, 2e5, 1e5, X, 0.0)
    assert lim.events == 0 and lim.active == ()


def test_a_step_on_a_clock_that_has_not_advanced_keeps_the_command_in_force():
    lim = limiter(tau_rate_max=100.0)  # no time passed: no torque change allowed
    lim.step(0.0, 1e5, 1e5, X, 0.0)
    assert lim.step(0.0, 2e5, 1e5, X, 0.0).u == 1e5


def test_after_a_step_on_a_clock_that_has_not_advanced_the_command_is_the_laws():
    # no release offset to fade: it would lag the law by release_tau on every such step
    lim = limiter()
    lim.step(0.0, 1e5, 1e5, X, 0.0)
    lim.step(0.0, 2e5, 1e5, X, 0.0)
    u = 2.1e5
    assert lim.step(DT, u, 1e5, X, 0.0).u is u


def test_the_motions_share_of_the_torque_change_is_not_limited():
    lim = limiter(tau_rate_max=100.0)
    lim.step(0.0, 1e5, 1e5, X, 0.0)
    out = lim.step(DT, 1e5, 1e5, X - 0.001, 0.0)  # the person stretched the muscle by 1 mm
    assert out.u == 1e5 and lim.events == 0


@pytest.mark.parametrize("v, allowed, refused", [(0.2, 0.9e5, 1.1e5), (-0.2, 1.1e5, 0.9e5)])
def test_comply_above_the_speed_limit_may_not_push_further(v, allowed, refused):
    lim = limiter(qd_max=0.1)
    assert lim.step(0.0, refused, 1e5, X, v).u == 1e5
    assert lim.counts["velocity"] == 1
    assert limiter(qd_max=0.1).step(0.0, allowed, 1e5, X, v).u == allowed


@pytest.mark.parametrize("x, allowed, refused", [(0.05, 0.9e5, 1.1e5), (-0.01, 1.1e5, 0.9e5)])
def test_comply_beyond_a_soft_limit_may_only_push_back(x, allowed, refused):
    lim = limiter(q_min=-0.005, q_max=0.045)
    assert lim.step(0.0, refused, 1e5, x, 0.0).u == 1e5
    assert lim.counts["position"] == 1
    assert limiter(q_min=-0.005, q_max=0.045).step(0.0, allowed, 1e5, x, 0.0).u == allowed


def test_soft_limits_know_a_reversed_transmission():
    joint = Transmission(kind="revolute", radius=0.02, direction=-1)  # q = -50 x
    # x = 0.03: q = -1.5, beyond q_min; pressure (contraction) turns the joint further negative
    assert limiter(joint, q_min=-1.0, q_max=2.0).step(0.0, 1.1e5, 1e5, 0.03, 0.0).u == 1e5
    assert limiter(joint, q_min=-1.0, q_max=2.0).step(0.0, 0.9e5, 1e5, 0.03, 0.0).u == 0.9e5


def test_one_episode_is_counted_once():
    lim = limiter(tau_max=100.0)
    hi = command_for(100.0)
    for k in range(20):  # the law's command flickers around the limit
        lim.step(k * DT, hi + (1e3 if k % 2 else -1e3), hi, X, 0.0)
    assert lim.counts["torque"] == 1


# --- release -----------------------------------------------------------------------------


def limited_then_released(law_after, steps=800):
    """Limit a 3e5 Pa law to 100 N, then run the law's commands ``law_after(k)``."""
    lim = limiter(tau_max=100.0)
    out = [lim.step(0.0, 3e5, 3e5, X, 0.0).u]
    law = [3e5] + [law_after(k) for k in range(1, steps)]
    for k, u in enumerate(law[1:], 1):
        out.append(lim.step(k * DT, u, out[-1], X, 0.0).u)
    return lim, out, law


def test_release_is_bumpless():
    _, out, law = limited_then_released(lambda k: 3e5 - 2e3 * k)  # the law turns back
    steps = [abs(b - a) for a, b in zip(out[1:], out[2:])]
    # no faster than the law: its step, plus the fading offset's (at most one law step)
    # share dt / release_tau = 2 % of it
    assert max(steps) <= 2e3 * (1.0 + DT / 0.05) + 1e-6


@pytest.mark.parametrize("final", [1.6e5, 2.0e5])  # within the band, 1.46e5-2.11e5
def test_release_returns_to_the_law_without_overshoot(final):
    lim, out, law = limited_then_released(lambda k: final)
    assert out[1] == out[0]  # goes on from the limited command
    diff = [u - final for u in out[1:]]
    assert all(d >= 0.0 for d in diff)  # never crosses the law's command: no oscillation
    assert all(b <= a for a, b in zip(diff, diff[1:]))  # and approaches it monotonically
    assert out[-1] == final and lim.active == ()  # bit for bit the law's again


# --- vent --------------------------------------------------------------------------------


def test_vent_falls_to_p_min_at_once():
    lim = limiter(tau_max=100.0, reaction="vent")
    out = lim.step(0.0, 3e5, 3e5, X, 0.0)
    assert (out.u, out.lo, out.hi) == (P_MIN, P_MIN, P_MIN) and lim.latched


def test_vent_stays_latched_until_reset():
    lim = limiter(tau_max=100.0, reaction="vent")
    lim.step(0.0, 3e5, 3e5, X, 0.0)
    # the joint down at rest at 0 m, the law's command back within the limits
    outs = [lim.step(k * DT, 2e4, P_MIN, 0.0, 0.0).u for k in range(1, 100)]
    assert set(outs) == {P_MIN} and lim.latched


def test_vent_reset_returns_to_the_law_bumplessly():
    lim = limiter(tau_max=100.0, reaction="vent")
    lim.step(0.0, 3e5, 3e5, X, 0.0)
    lim.step(DT, 2e4, P_MIN, 0.0, 0.0)  # the joint down at rest at 0 m
    lim.reset()
    out = [lim.step(k * DT, 2e4, P_MIN, 0.0, 0.0).u for k in range(2, 600)]
    assert out[0] == P_MIN  # from the vent...
    assert all(a <= b <= 2e4 for a, b in zip(out, out[1:]))  # ...smoothly to the law's
    assert out[-1] == 2e4


def test_vent_is_also_the_reaction_to_the_speed_limit():
    lim = limiter(qd_max=0.1, reaction="vent")
    assert lim.step(0.0, 1e5, 1e5, X, 0.5).u == P_MIN
    assert lim.counts["velocity"] == 1


# --- configuration -----------------------------------------------------------------------


def test_soft_limits_must_be_ordered():
    with pytest.raises(ValueError, match="q_min"):
        InteractionConfig(q_min=0.1, q_max=0.0)


def test_soft_limits_must_contain_the_workspace():
    check_workspace(InteractionConfig(q_min=-0.01, q_max=0.05), SafetyConfig())
    with pytest.raises(ValueError, match="workspace"):
        check_workspace(InteractionConfig(q_max=0.03), SafetyConfig())  # x_max is 0.04


def test_diagnostics_count_each_limit():
    lim = limiter(tau_max=100.0)
    lim.step(0.0, 3e5, 3e5, X, 0.0)
    values = lim.diagnostics()
    assert values["interaction_exceeded: torque"] == "1"
    assert values["interaction_exceeded: velocity"] == "0"
    assert values["interaction_active"] == "torque" and values["interaction_torque"] == "100"
