"""
The four comparison laws: SMC, PSMC, PID and fuzzy.

The closed-loop tests use the controllers' own model as the plant,
``x'' = f + b u`` with the identified-style coefficients (an effective mass of
116 kg that absorbs the valve lag; ``F0 = g = 0`` so the model's weight term
stays physical and the muscle rests near zero), integrated with sub-steps.
"""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest

from pma_epsmc.control.laws import LoopConfig, make, PidGains, PsmcGains, REGISTRY, SmcGains
from pma_epsmc.control.laws.fuzzy import infer, RULES
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import RefSample, Sinusoid, Step
from pma_epsmc.params.spec import specs

LAWS = ("smc", "psmc", "pid", "fuzzy")
MODEL = PmaModel(M=116.0, K0=3.0e4, F1=2.9e-3, B0i=4100.0, B0d=4100.0, F0=0.0, g=0.0)
DT = 1e-3
FAST = LoopConfig(bumpless_tau=1e-3)  # start offsets gone within a few periods


def build(name: str, gains=None, loop=None):
    return make(name, gains, loop, MODEL)


def closed_loop(law, reference, duration: float, sub: int = 10) -> dict:
    """Run ``law`` on the model plant from rest; return arrays per period."""
    x, v, h = 0.0, 0.0, DT / sub
    law.reset(0.0, x, law.loop.p_min)
    n = int(round(duration / DT))
    out = {k: np.empty(n) for k in ("t", "x", "xd", "u", "proxy", "force")}
    for k in range(n):
        t = (k + 1) * DT
        ref = reference(t)
        u = law.update(t, x, ref)
        for _ in range(sub):
            inflating = v >= 0.0
            v += h * (MODEL.f(x, v, inflating) + MODEL.b(x, v, inflating) * u)
            x += h * v
        for key, val in (("t", t), ("x", x), ("xd", ref.x), ("u", u),
                         ("proxy", law.proxy), ("force", getattr(law, "force", 0.0))):
            out[key][k] = val
    return out


@pytest.mark.parametrize("name", LAWS)
def test_registered(name):
    assert REGISTRY[name].name == name


@pytest.mark.parametrize("name", LAWS)
def test_update_stays_within_limits_under_jitter_and_wild_inputs(name):
    law = build(name)
    rnd = random.Random(7)
    t = 0.0
    law.reset(t, 0.0)
    for _ in range(3000):
        t += rnd.choice((1e-3, 0.2e-3, 5e-3, 1e-6, 0.05))
        y = rnd.choice((rnd.uniform(-0.05, 0.2), 1.0, -1.0, 0.0))
        ref = RefSample(rnd.uniform(-0.1, 0.1), rnd.uniform(-5, 5), rnd.uniform(-500, 500))
        u = law.update(t, y, ref)
        assert law.loop.p_min <= u <= law.loop.p_max


@pytest.mark.parametrize("name", LAWS)
def test_nan_sample_gives_a_valid_command(name):
    law = build(name)
    law.reset(0.0, 0.01, 1e5)
    law.update(1e-3, 0.01, RefSample(0.01))
    u = law.update(2e-3, math.nan, RefSample(0.01))
    assert law.loop.p_min <= u <= law.loop.p_max


@pytest.mark.parametrize("name", LAWS)
def test_first_command_after_reset_is_the_applied_one(name):
    law = build(name)
    law.reset(0.0, 0.004, 123.0e3)
    u = law.update(1e-3, 0.0041, RefSample(0.01, 0.02, 0.1))
    assert u == pytest.approx(123.0e3, rel=1e-9)


@pytest.mark.parametrize("name", LAWS)
def test_invalid_gains_raise_and_keep_the_old_ones(name):
    law = build(name)
    old = law.gains
    spec = next(s for s in specs(old) if s.type is float and math.isfinite(s.lo))
    bad = dataclasses.replace(old, **{spec.name: spec.lo - 1.0})
    with pytest.raises(ValueError):
        law.set_gains(bad)
    assert law.gains is old


@pytest.mark.parametrize("name", LAWS)
def test_closed_loop_tracks_a_slow_sine(name):
    ref = Sinusoid(amplitude=0.005, frequency=0.2, offset=0.01)
    run = closed_loop(build(name), ref, 5.0)
    steady = run["t"] >= 2.5
    assert np.max(np.abs(run["x"] - run["xd"])[steady]) < 2e-3


def test_smc_needs_a_model():
    with pytest.raises(ValueError):
        make("smc")


# --- PID ------------------------------------------------------------------------


def saturating_pid(anti_windup: str, steps: int, error: float = 0.02) -> list[float]:
    """u_unsat per period with a constant error that holds the command at p_max."""
    loop = LoopConfig(p_max=5.0e4, bumpless_tau=1e-3)
    law = build("pid", PidGains(anti_windup=anti_windup), loop)
    law.reset(0.0, 0.0, loop.p_max)
    out = []
    for k in range(1, steps + 1):
        law.update(k * DT, 0.0, RefSample(error))
        out.append(law.u_unsat)
    return out


def test_pid_integral_keeps_growing_without_anti_windup():
    u = saturating_pid("none", 2000)
    growth = u[-1] - u[999]
    assert growth == pytest.approx(PidGains().Ki * 0.02 * 1.0, rel=0.01)


def test_pid_conditional_integration_stops_while_saturated():
    u = saturating_pid("conditional", 2000)
    assert u[-1] == pytest.approx(u[999], abs=1.0)


def test_pid_conditional_integration_unwinds_when_the_error_turns():
    loop = LoopConfig(p_max=5.0e4, bumpless_tau=1e-3)
    law = build("pid", PidGains(anti_windup="conditional", Kp=0.0, Kd=0.0, p_bias=6e4), loop)
    law.reset(0.0, 0.0, loop.p_max)
    for k in range(1, 500):
        law.update(k * DT, 0.0, RefSample(0.02))
    held = law.u_unsat
    law.update(0.5, 0.0, RefSample(-0.02))
    assert law.u_unsat < held


def test_pid_back_calculation_holds_the_excess_at_the_tracking_level():
    u = saturating_pid("back_calculation", 2000)
    g = PidGains()
    expected = g.tracking_tau * g.Ki * 0.02  # steady state of I' = Ki e + (u - v)/Tt
    assert u[-1] - 5.0e4 == pytest.approx(expected, rel=0.02)


def test_pid_integral_follows_time_not_sample_count():
    gains = PidGains(Kp=0.0, Kd=0.0, anti_windup="none")
    rnd = random.Random(3)
    law = build("pid", gains, FAST)
    law.reset(0.0, 0.0, gains.p_bias)
    t = 0.0
    while t < 0.5:
        t += rnd.uniform(0.2e-3, 3e-3)
        law.update(t, 0.0, RefSample(1e-4))
    assert law.u_unsat - gains.p_bias == pytest.approx(gains.Ki * 1e-4 * t, rel=1e-6)


# --- SMC ------------------------------------------------------------------------


def test_smc_sign_switching_varies_the_command_far_more_than_a_boundary_layer():
    ref = Sinusoid(amplitude=0.005, frequency=0.2, offset=0.01)

    def variation(phi: float) -> float:
        run = closed_loop(build("smc", SmcGains(phi=phi)), ref, 3.0)
        return float(np.sum(np.abs(np.diff(run["u"][run["t"] >= 1.5]))))

    assert variation(0.0) > 10.0 * variation(0.02)


# --- fuzzy ----------------------------------------------------------------------

GRID = np.linspace(-1.5, 1.5, 31)


def test_fuzzy_rule_base_is_odd():
    for e in GRID:
        for de in GRID:
            assert infer(-e, -de) == pytest.approx(-infer(e, de), abs=1e-12)


def test_fuzzy_rule_table_is_symmetric_in_its_inputs():
    assert all(RULES[i][j] == RULES[j][i] for i in range(7) for j in range(7))


def test_fuzzy_output_is_monotone_in_the_error():
    for de in GRID:
        row = [infer(e, de) for e in GRID]
        assert all(b >= a - 1e-12 for a, b in zip(row, row[1:]))


def test_fuzzy_output_is_linear_near_the_origin():
    assert infer(0.1, 0.25) == pytest.approx(0.35)


def test_fuzzy_settles_without_steady_state_offset():
    run = closed_loop(build("fuzzy"), Step(0.0, 0.012, 0.1, 0.2), 3.0)
    assert run["x"][-1] == pytest.approx(0.012, abs=1e-6)


# --- PSMC -----------------------------------------------------------------------


def test_psmc_coupling_force_stays_within_its_limit():
    gains = PsmcGains(F=2.0e4)
    run = closed_loop(build("psmc", gains, FAST), Step(0.0, 0.01, 0.1, 0.0), 1.0)
    assert np.max(np.abs(run["force"])) <= gains.F
    assert np.max(np.abs(run["force"])) == pytest.approx(gains.F)  # the limit was reached


def test_psmc_proxy_follows_a_step_overdamped():
    run = closed_loop(build("psmc", PsmcGains(F=5.0e4), FAST), Step(0.0, 0.01, 0.1, 0.0), 2.0)
    proxy = run["proxy"]
    assert np.all(np.diff(proxy) >= -1e-12)
    assert proxy.max() <= 0.01 + 1e-9
    assert proxy[-1] == pytest.approx(0.01, abs=1e-5)


def test_psmc_is_kikuuwe_discrete_algorithm():
    """With backward-difference velocities the law is the paper's recursion in ``a``."""
    g = PsmcGains(K=4e7, B=3e5, L=8e8, H=0.04, F=3e4, p_bias=5e5)
    law = build("psmc", g, LoopConfig(p_min=0.0, p_max=1e6))
    T, K, B, L, H, F = DT, g.K, g.B, g.L, g.H, g.F
    law.reset(0.0, 0.0)
    a, da, x_prev, xd_prev = 0.0, 0.0, 0.0, 0.0
    rnd = random.Random(11)
    x = 0.0
    for k in range(1, 400):
        xd = 0.01 if k > 20 else 0.0
        x += rnd.uniform(-2e-5, 6e-5)
        ref = RefSample(xd, (xd - xd_prev) / T)
        law.update(k * T, x, ref, v_meas=(x - x_prev) / T)
        sigma = (xd - x) + H * ((xd - xd_prev) - (x - x_prev)) / T
        f_star = ((B + K * T + L * T * T) / (H + T) * sigma + L * a
                  + (K * H + L * T * H - B) / (H * T + T * T) * da)
        f = min(max(f_star, -F), F)
        a_new = ((B + K * T) * a + B * da + T * T * f) / (B + K * T + L * T * T)
        a, da = a_new, a_new - a
        assert law.force == pytest.approx(f, rel=1e-7, abs=1e-3)
        assert law.proxy == pytest.approx(x + da / T, abs=1e-10)
        x_prev, xd_prev = x, xd


def test_psmc_rejects_a_bias_outside_the_valve_range():
    with pytest.raises(ValueError):
        build("psmc", PsmcGains(p_bias=1.0))


def test_psmc_rejects_a_coupling_with_no_stiffness_damping_or_integral():
    """All three in their declared ranges, but the proxy's equation then divides by zero."""
    with pytest.raises(ValueError, match="all be zero"):
        build("psmc", PsmcGains(K=0.0, B=0.0, L=0.0))


def test_a_vent_pressure_above_50_kpa_is_refused():
    # p_min is what every vent commands: a parameter file must not make it a pressure.
    with pytest.raises(ValueError, match="p_min"):
        LoopConfig(p_min=4.5e5)


# --- the update contract, for every law -------------------------------------------------

SHIPPED = tuple(REGISTRY)


def started(name: str):
    """Return a law reset at t = 0 and run for one period, and its command."""
    law = build(name)
    law.reset(0.0, 0.01, 1e5)
    return law, law.update(1e-3, 0.0101, RefSample(0.01))


@pytest.mark.parametrize("name", SHIPPED)
def test_a_sample_older_than_the_last_raises(name):
    law, _ = started(name)
    with pytest.raises(ValueError, match="before the last"):
        law.update(0.5e-3, 0.0101, RefSample(0.01))


@pytest.mark.parametrize("name", SHIPPED)
def test_non_finite_samples_are_skipped_and_counted(name):
    law, u = started(name)
    assert law.update(2e-3, math.nan, RefSample(0.01)) == u
    assert law.update(math.inf, 0.0101, RefSample(0.01)) == u
    assert law.skipped == 2


@pytest.mark.parametrize("name", SHIPPED)
def test_a_repeated_sample_time_is_skipped_and_counted(name):
    law, u = started(name)
    assert law.update(1e-3, 0.02, RefSample(0.01)) == u
    assert law.skipped == 1


@pytest.mark.parametrize("name", SHIPPED)
def test_the_sample_a_law_starts_on_is_answered_not_skipped(name):
    law = build(name)
    law.reset(0.0, 0.01, 123.0e3)
    assert law.update(0.0, 0.01, RefSample(0.01)) == 123.0e3  # reset, then its own sample
    fresh = build(name)
    fresh.update(0.0, 0.01, RefSample(0.01))  # the first update resets on its sample
    assert law.skipped == fresh.skipped == 0


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_a_skipped_sample_keeps_the_command_the_valve_got(name):
    law = make(name, None, FAST, MODEL)
    law.reset(0.0, 0.0, law.loop.p_min)
    u = law.update(DT, 0.0, RefSample(0.01))
    law.applied(u - 1000.0)  # shaped after the law (rate limit, interaction limits)
    assert law.update(2 * DT, math.nan, RefSample(0.01)) == u - 1000.0


def test_pid_integral_tracks_the_applied_command_not_its_own():
    """Back-calculation on what the valve got: a held command winds the integral down."""
    told, untold = build("pid", loop=FAST), build("pid", loop=FAST)
    for law in (told, untold):
        law.reset(0.0, 0.0, law.loop.p_min)
    for k in range(1, 200):
        for law in (told, untold):
            law.update(k * DT, 0.0, RefSample(0.01))
        told.applied(told.loop.p_min)  # the limits hold the valve vented
    assert told.u_unsat < untold.u_unsat - 1e3
