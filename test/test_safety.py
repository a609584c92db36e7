"""The safety layer in plain Python, with injected time."""

import math

import pytest

from pma_epsmc.reference import RefSample
from pma_epsmc.safety import (
    check_reference,
    check_sample,
    check_stamp,
    DISABLED,
    ESTOP,
    RateLimiter,
    RUNNING,
    SafetyConfig,
    soft_limit,
    Supervisor,
    TIMEOUT,
    WAITING,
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
    assert lim.step(1e5, 1e-3) == 1e3
    assert lim.step(-1e5, 1e-3) == 0.0


def test_rate_limiter_reaches_a_near_target_exactly():
    assert RateLimiter(1e6, 0.0).step(500.0, 1e-3) == 500.0


def test_invalid_workspace_is_rejected():
    with pytest.raises(ValueError, match="x_min"):
        SafetyConfig(x_min=0.05, x_max=0.04)


def test_supervisor_waits_for_the_first_sample_at_p_min():
    sup = Supervisor(CFG, P_MIN, P_MAX)
    assert sup.mode(0.0) == WAITING
    assert sup.command(0.0, 1e5, 0.0, 1e-3) == P_MIN


def test_first_sample_starts_the_law():
    assert Supervisor(CFG, P_MIN, P_MAX).sample(0.0) is True


def test_running_command_is_clamped_to_the_valve_range():
    sup = running(SafetyConfig(rate_limit=1e9))
    assert sup.command(0.0, 1e7, 0.01, 1.0) == P_MAX


def test_running_command_is_rate_limited():
    sup = running()
    assert sup.command(0.0, P_MAX, 0.01, 1e-3) == P_MIN + CFG.rate_limit * 1e-3


def test_silence_longer_than_the_timeout_is_a_counted_sensor_fault():
    sup = running()
    assert sup.check(CFG.sensor_timeout + 1e-3) == TIMEOUT
    assert sup.timeouts == 1


def test_sensor_fault_vents_at_once():
    sup = running(SafetyConfig(rate_limit=1e9))
    sup.command(0.0, 2e5, 0.01, 1e-3)
    assert sup.command(1.0, None, None, 1e-3) == P_MIN


def test_sensor_fault_with_hold_keeps_the_applied_command():
    sup = running(SafetyConfig(rate_limit=1e9, timeout_action="hold"))
    sup.command(0.0, 2e5, 0.01, 1e-3)
    assert sup.command(1.0, None, None, 1e-3) == 2e5


def test_fresh_samples_end_the_sensor_fault_and_restart_the_law():
    sup = running()
    sup.check(1.0)
    assert sup.sample(1.0) is True
    assert sup.mode(1.0) == RUNNING


def test_reset_after_timeout_latches_the_fault_until_reset():
    sup = running(SafetyConfig(reset_after_timeout=True))
    sup.check(1.0)
    assert sup.sample(1.0) is False
    assert sup.mode(1.0) == TIMEOUT
    sup.reset()
    assert sup.sample(1.001) is True


def test_estop_vents_at_once_and_latches():
    sup = running(SafetyConfig(rate_limit=1e9))
    sup.command(0.0, 2e5, 0.01, 1e-3)
    sup.estop()
    assert sup.applied == P_MIN
    sup.sample(0.001)
    assert sup.mode(0.001) == ESTOP
    assert sup.command(0.001, 2e5, 0.01, 1e-3) == P_MIN


def test_enable_is_refused_while_the_estop_is_latched():
    sup = running()
    sup.estop()
    assert "reset" in sup.enable(True)


def test_reset_clears_the_estop():
    sup = running()
    sup.estop()
    sup.reset()
    assert sup.mode(0.0) == RUNNING


def test_disabled_returns_to_p_min_at_the_rate_limit():
    sup = running(SafetyConfig(rate_limit=1e6))
    for k in range(200):
        sup.sample(k * 1e-3)
        sup.command(k * 1e-3, 1e5, 0.01, 1e-3)
    sup.enable(False)
    sup.sample(0.2)
    assert sup.mode(0.2) == DISABLED
    high = sup.applied
    assert sup.command(0.2, None, 0.01, 1e-3) == high - 1e3


def test_enable_after_disable_restarts_the_law():
    sup = running()
    sup.enable(False)
    sup.sample(0.001)
    sup.enable(True)
    assert sup.sample(0.002) is True
