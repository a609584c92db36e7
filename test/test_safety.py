"""The safety layer in plain Python, with injected time."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from pma_epsmc.control.reference import RefSample
from pma_epsmc.control.safety import (
    check_reference,
    check_sample,
    check_stamp,
    RateLimiter,
    SafetyConfig,
    SafetyMode,
    soft_limit,
    Supervisor,
)

CFG = SafetyConfig()
P_MIN, P_MAX = 5.0e3, 5.0e5


def running(cfg=CFG, t=0.0):
    sup = Supervisor(cfg, P_MIN, P_MAX)
    sup.sample(t)
    return sup


@pytest.mark.parametrize("y", [math.nan, math.inf, -math.inf])
def test_non_finite_sample_is_rejected(y):
    assert check_sample(CFG, y) == "non-finite sample"


@pytest.mark.parametrize("y", [CFG.y_min - 1e-6, CFG.y_max + 1e-6])
def test_sample_outside_the_plausible_range_is_rejected(y):
    assert check_sample(CFG, y) == "sample out of range"


def test_plausible_sample_is_accepted():
    assert check_sample(CFG, 0.01) is None


def test_stamp_older_than_max_age_is_rejected():
    assert check_stamp(CFG, 10.0 - CFG.max_stamp_age - 1e-3, 10.0, None) == "stamp in the past"


def test_stamp_further_ahead_than_max_lead_is_rejected():
    assert check_stamp(CFG, 10.0 + CFG.max_stamp_lead + 1e-3, 10.0, None) == "stamp in the future"


def test_stamp_not_after_the_last_one_is_rejected():
    assert check_stamp(CFG, 10.0, 10.0, 10.0) == "stamp not increasing"


def test_non_finite_stamp_is_rejected():
    assert check_stamp(CFG, math.nan, 10.0, None) == "non-finite stamp"


def test_fresh_increasing_stamp_is_accepted():
    assert check_stamp(CFG, 10.0, 10.0, 9.999) is None


def test_non_finite_reference_is_rejected():
    assert check_reference(CFG, RefSample(0.01, math.nan)) == (None, "non-finite reference")


def test_reference_outside_the_workspace_is_clamped_at_rest_on_its_boundary():
    ref, note = check_reference(CFG, RefSample(1.0, 0.1, 1.0))
    assert ref == RefSample(CFG.x_max, 0.0, 0.0) and note == "reference outside workspace"


def test_too_fast_reference_has_its_derivatives_clamped():
    ref, note = check_reference(CFG, RefSample(0.01, 10.0, -1e4))
    assert ref == RefSample(0.01, CFG.v_max, -CFG.a_max)
    assert note == "reference derivative clamped"


def test_good_reference_passes_unchanged():
    assert check_reference(CFG, RefSample(0.01, 0.01, 0.1)) == (RefSample(0.01, 0.01, 0.1), "")


def test_beyond_the_upper_limit_the_command_may_not_rise():
    y = CFG.x_max + CFG.limit_margin + 1e-3
    assert soft_limit(CFG, y, 2e5, 1e5) == 1e5
    assert soft_limit(CFG, y, 5e4, 1e5) == 5e4


def test_below_the_lower_limit_the_command_may_not_fall():
    y = CFG.x_min - CFG.limit_margin - 1e-3
    assert soft_limit(CFG, y, 5e4, 1e5) == 1e5
    assert soft_limit(CFG, y, 2e5, 1e5) == 2e5


def test_rate_limiter_moves_at_most_rate_dt():
    lim = RateLimiter(1e6, 0.0)
    assert lim.step(1e5, 0.0) == 1e3  # the first step: one period
    assert lim.step(-1e5, 1e-3) == 0.0


def test_rate_limiter_reaches_a_near_target_exactly():
    assert RateLimiter(1e6, 0.0).step(500.0, 0.0) == 500.0


def test_invalid_workspace_is_rejected():
    with pytest.raises(ValueError, match="x_min"):
        SafetyConfig(x_min=0.05, x_max=0.04)


def test_supervisor_waits_for_the_first_sample_at_p_min():
    sup = Supervisor(CFG, P_MIN, P_MAX)
    assert sup.mode(0.0) == SafetyMode.WAITING
    assert sup.command(0.0, 1e5, 0.0) == P_MIN


def test_first_sample_starts_the_law():
    assert Supervisor(CFG, P_MIN, P_MAX).sample(0.0) is True


def test_running_command_is_clamped_to_the_valve_range():
    sup = running(SafetyConfig(rate_limit=1e9))
    assert sup.command(0.0, 1e7, 0.01) == P_MAX


def test_running_command_is_rate_limited():
    sup = running()
    assert sup.command(0.0, P_MAX, 0.01) == P_MIN + CFG.rate_limit * 1e-3


def test_silence_longer_than_the_timeout_is_a_counted_sensor_fault():
    sup = running()
    assert sup.check(CFG.sensor_timeout + 1e-3) == SafetyMode.TIMEOUT
    assert sup.timeouts == 1


def test_sensor_fault_vents_at_once():
    sup = running(SafetyConfig(rate_limit=1e9))
    sup.command(0.0, 2e5, 0.01)
    assert sup.command(1.0, None, None) == P_MIN


def test_sensor_fault_with_hold_keeps_the_applied_command():
    sup = running(SafetyConfig(rate_limit=1e9, timeout_action="hold"))
    sup.command(0.0, 2e5, 0.01)
    assert sup.command(1.0, None, None) == 2e5


def test_fresh_samples_end_the_sensor_fault_and_restart_the_law():
    sup = running()
    sup.check(1.0)
    assert sup.sample(1.0) is True
    assert sup.mode(1.0) == SafetyMode.RUNNING


def test_reset_after_timeout_latches_the_fault_until_reset():
    sup = running(SafetyConfig(reset_after_timeout=True))
    sup.check(1.0)
    assert sup.sample(1.0) is False
    assert sup.mode(1.0) == SafetyMode.TIMEOUT
    sup.reset()
    assert sup.sample(1.001) is True


def test_estop_vents_at_once_and_latches():
    sup = running(SafetyConfig(rate_limit=1e9))
    sup.command(0.0, 2e5, 0.01)
    sup.estop()
    assert sup.applied == P_MIN
    sup.sample(0.001)
    assert sup.mode(0.001) == SafetyMode.ESTOP
    assert sup.command(0.001, 2e5, 0.01) == P_MIN


def test_enable_is_refused_while_the_estop_is_latched():
    sup = running()
    sup.estop()
    assert "reset" in sup.enable(True)


def test_reset_clears_the_estop():
    sup = running()
    sup.estop()
    sup.reset()
    assert sup.mode(0.0) == SafetyMode.RUNNING


def test_disabled_returns_to_p_min_at_the_rate_limit():
    sup = running(SafetyConfig(rate_limit=1e6))
    for k in range(200):
        sup.sample(k * 1e-3)
        sup.command(k * 1e-3, 1e5, 0.01)
    sup.enable(False)
    sup.sample(0.2)
    assert sup.mode(0.2) == SafetyMode.DISABLED
    high = sup.applied
    assert sup.command(0.2, None, 0.01) == pytest.approx(high - 1e3)


def test_enable_after_disable_restarts_the_law():
    sup = running()
    sup.enable(False)
    sup.sample(0.001)
    sup.enable(True)
    assert sup.sample(0.002) is True


def drive(sup, u_law, t0=0.0, duration=2.0, y=lambda t: 0.02, dt=1e-3):
    """Run the node's per-sample sequence with the law's output ``u_law(t)``; (mode, command)s."""
    out = []
    for k in range(round(duration / dt)):
        t = t0 + k * dt
        sup.sample(t, y(t))
        mode = sup.mode(t)
        out.append((mode, sup.command(t, u_law(t) if mode == SafetyMode.RUNNING else None, y(t))))
    return out


def bang_bang(freq):
    """Return the law's output of an unstable loop: the valve's limits in turn at ``freq``."""
    return lambda t: P_MAX if math.sin(2.0 * math.pi * freq * t) >= 0.0 else P_MIN


def tripped():
    sup = running()
    drive(sup, bang_bang(7.0))
    return sup


def first_trip(steps):
    """Index of the first sample answered in the oscillation mode."""
    return [mode for mode, _ in steps].index(SafetyMode.OSCILLATION)


def test_oscillation_vents_at_once_and_latches_with_a_counted_reason():
    sup = running()
    steps = drive(sup, bang_bang(7.0))
    assert sup.oscillations == 1 and "pressure command reversed" in sup.oscillation_reason
    after = steps[first_trip(steps):]
    assert after == [(SafetyMode.OSCILLATION, P_MIN)] * len(after)


def test_oscillation_trips_within_n_plus_two_half_periods():
    freq = 7.0
    steps = drive(running(), bang_bang(freq))
    # the rate limit (2e7 Pa/s) still reaches both limits within a half period at 7 Hz
    assert first_trip(steps) * 1e-3 <= (CFG.oscillation_reversals + 2) / (2.0 * freq)


def test_oscillation_latch_holds_the_vent_while_samples_continue():
    sup = tripped()
    assert drive(sup, bang_bang(7.0), t0=2.0) == [(SafetyMode.OSCILLATION, P_MIN)] * 2000
    assert sup.oscillations == 1


def test_enable_is_refused_while_the_oscillation_is_latched():
    assert "reset" in tripped().enable(True)


def test_reset_after_an_oscillation_leaves_the_law_disabled():
    sup = tripped()
    sup.reset()
    sup.sample(2.0, 0.02)
    assert sup.mode(2.0) == SafetyMode.DISABLED


def test_enable_after_the_reset_restarts_the_law():
    sup = tripped()
    sup.reset()
    assert sup.enable(True) == ""
    assert sup.sample(2.0, 0.02) is True


def test_the_detector_starts_afresh_when_the_law_restarts():
    sup = running()
    drive(sup, bang_bang(7.0), duration=0.3)  # a few reversals, not yet a trip
    sup.enable(False)
    sup.sample(0.3, 0.02)
    sup.enable(True)
    drive(sup, bang_bang(7.0), t0=0.301, duration=0.3)
    assert sup.oscillations == 0


def test_a_disabled_loop_is_not_watched_for_oscillation():
    sup = running()
    sup.enable(False)
    drive(sup, bang_bang(7.0), y=lambda t: 0.02 + 0.005 * math.sin(2.0 * math.pi * 7.0 * t))
    assert sup.mode(2.0) == SafetyMode.DISABLED and sup.oscillations == 0


def test_position_oscillation_trips_on_the_position_alone():
    sup = running()
    drive(sup, lambda t: 1.9e5, y=lambda t: 0.02 + 0.004 * math.sin(2.0 * math.pi * 5.0 * t))
    assert sup.oscillations == 1 and "position reversed" in sup.oscillation_reason


def test_a_lower_valve_maximum_scales_the_command_swing_counted():
    sup = running()
    sup.configure(CFG, P_MIN, 2.0e5)  # swings of 120 kPa: 0.24 of the old range, 0.62 of this
    drive(sup, lambda t: 1.2e5 + 6.0e4 * math.copysign(1.0, math.sin(14.0 * math.pi * t)))
    assert sup.oscillations == 1


# --- limits in force on every path (issue 7, holes 2 and 3) ----------------------------

def at_pressure(cfg, p, t_end=0.1, period=1e-3):
    """Return a running supervisor whose law has driven the applied command up to ``p``."""
    sup = running(cfg)
    t = 0.0
    while t < t_end:
        sup.sample(t)
        sup.command(t, p, 0.01)
        t += period
    assert sup.applied == p
    return sup, t


def test_a_lowered_p_max_bounds_the_next_law_command_at_once():
    sup, t = at_pressure(CFG, P_MAX)
    sup.configure(SafetyConfig(rate_limit=1e3), P_MIN, 1e5)
    sup.sample(t)
    assert sup.command(t, P_MAX, 0.01) == 1e5


def test_a_lowered_p_max_bounds_the_held_command_on_a_sensor_fault():
    sup, t = at_pressure(SafetyConfig(timeout_action="hold"), P_MAX)
    sup.configure(SafetyConfig(timeout_action="hold"), P_MIN, 1e5)
    assert sup.check(t + 1.0) == SafetyMode.TIMEOUT
    assert sup.command(t + 1.0, None, None) == 1e5


def test_a_lowered_p_max_bounds_the_disable_ramp():
    sup, t = at_pressure(SafetyConfig(rate_limit=1e3), 2e5, t_end=300.0, period=0.5)
    sup.enable(False)
    sup.configure(SafetyConfig(rate_limit=1e3), P_MIN, 1e5)
    sup.sample(t)
    assert sup.command(t, None, 0.01) == 1e5


def test_a_running_law_with_no_output_holds_inside_a_lowered_p_max():
    sup, t = at_pressure(CFG, P_MAX)
    sup.configure(CFG, P_MIN, 1e5)
    sup.sample(t)
    assert sup.command(t, None, 0.01) == 1e5


def test_the_rate_limit_is_paced_by_the_time_commands_are_handed_out():
    """Two commands 1 ms apart on the caller's clock differ by at most rate x 1 ms."""
    sup = running()
    first = sup.command(0.0, P_MIN, 0.01)
    assert sup.command(1e-3, P_MAX, 0.01) == pytest.approx(first + CFG.rate_limit * 1e-3)


def test_the_rate_limit_counts_from_when_the_last_command_left():
    """A publish that returned 0.8 ms late leaves the next command 0.2 ms of rate, not 1 ms."""
    sup = running()
    first = sup.command(0.0, P_MIN, 0.01)
    sup.handed_out(0.8e-3)
    assert sup.command(1e-3, P_MAX, 0.01) == pytest.approx(first + CFG.rate_limit * 0.2e-3)


def test_commands_handed_out_at_the_same_instant_do_not_move():
    sup = running()
    first = sup.command(0.0, P_MAX, 0.01)
    assert sup.command(0.0, P_MAX, 0.01) == first


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(
        st.tuples(
            st.floats(0.0, 5e-3),  # time to the next command on the supervisor's clock
            st.floats(-1e6, 2e6),  # what the law asks for (anything the stamps drove it to)
            st.sampled_from(["law", "none", "p_max", "rate", "gap"]),
        ),
        min_size=2, max_size=60,
    )
)
def test_consecutive_commands_respect_the_rate_and_the_limits_in_force(steps):
    """
    Property: whatever the law asks (stamps, gains) and whatever is tightened when.

    Consecutive commands differ by at most the rate limit in force times the
    time between them on the supervisor's clock, except a fall forced by a
    lowered ``p_max`` or a vent; every command lies inside the limits in force.
    """
    cfg, p_max = SafetyConfig(rate_limit=1e7), P_MAX
    sup = running(cfg)
    t, t_prev = 0.0, 0.0
    prev = sup.command(t, P_MIN, 0.01)  # the first command has none before it
    for gap, u, event in steps:
        t += gap
        if event == "p_max":
            p_max = max(P_MIN + 1.0, p_max * 0.7)
            sup.configure(cfg, P_MIN, p_max)
        elif event == "rate":
            cfg = SafetyConfig(rate_limit=max(1e3, cfg.rate_limit * 0.5))
            sup.configure(cfg, P_MIN, p_max)
        if event != "gap":
            sup.sample(t)
        out = sup.command(t, None if event == "none" else u, 0.01)
        assert P_MIN <= out <= p_max
        vented = sup.mode(t) == SafetyMode.TIMEOUT and out == P_MIN
        forced_down = out == p_max and prev > p_max
        if not (vented or forced_down):
            assert abs(out - prev) <= cfg.rate_limit * (t - t_prev) * (1 + 1e-9) + 1e-6
        prev, t_prev = out, t


def test_soft_limit_of_a_reversed_joint_keeps_pressure_from_falling_past_the_upper_limit():
    # q falls as the muscle contracts: past x_max only more pressure brings it back
    y = CFG.x_max + CFG.limit_margin + 1e-3
    assert soft_limit(CFG, y, 1.0e5, 2.0e5, rising=False) == 2.0e5
    assert soft_limit(CFG, y, 3.0e5, 2.0e5, rising=False) == 3.0e5


def test_soft_limit_of_a_reversed_joint_keeps_pressure_from_rising_past_the_lower_limit():
    y = CFG.x_min - CFG.limit_margin - 1e-3
    assert soft_limit(CFG, y, 3.0e5, 2.0e5, rising=False) == 2.0e5
    assert soft_limit(CFG, y, 1.0e5, 2.0e5, rising=False) == 1.0e5
