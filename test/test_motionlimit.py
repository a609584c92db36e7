"""The set-point's motion limiter in plain Python: properties over random raw references."""

import math

from hypothesis import example, given, settings
from hypothesis import strategies as st
import pytest

from pma_epsmc.control.motionlimit import MotionLimiter, SETTLE_TIME
from pma_epsmc.control.reference import RefSample, Sinusoid
from pma_epsmc.control.safety import SafetyConfig
from pma_epsmc.experiments.scenarios import PAPER_REFERENCE

CFG = SafetyConfig()
#: Rounding allowance: relative to a bound, plus a few ulps of a position in the workspace.
REL, ABS = 1e-12, 1e-16
#: The slowest and the quickest limits drawn (the longest and the coarsest moves).
SLOWEST, QUICKEST = SafetyConfig(v_max=0.01, a_max=0.5), SafetyConfig(v_max=2.0, a_max=500.0)
#: Examples of the long-run properties below: each is a run of up to 1e5 samples, so
#: fewer than the 200 of the one-step properties, and their corners given explicitly.
LONG_RUNS = 50


def within(value, bound, scale=0.0):
    """Whether ``value <= bound`` up to rounding of quantities of size ``bound`` and ``scale``."""
    return value <= bound + REL * (bound + scale) + ABS


def step_scale(cfg, dt):
    """Return the size of a position step, for rounding allowances on one."""
    return cfg.v_max * dt + cfg.a_max * dt * dt


limits = st.builds(
    lambda v, a: SafetyConfig(v_max=v, a_max=a),
    st.floats(0.01, 2.0), st.floats(0.5, 500.0),
)
positions = st.one_of(st.sampled_from([CFG.x_min, CFG.x_max, 0.0, 0.02]),
                      st.floats(-0.05, 0.1))
raw_samples = st.tuples(
    st.floats(1e-4, CFG.sensor_timeout),  # dt
    positions,
    st.one_of(st.just(0.0), st.floats(-50.0, 50.0)),  # declared velocity
    st.one_of(st.just(0.0), st.floats(-1e3, 1e3)),  # declared acceleration
)


def run(cfg, samples, t=0.0, limiter=None):
    """Feed ``(dt, x, v, a)`` samples; return ``[(t, raw, out)]`` per step."""
    limiter = limiter or MotionLimiter()
    rows = []
    for dt, x, v, a in samples:
        t += dt
        raw = RefSample(x, v, a)
        rows.append((t, raw, limiter.step(t, raw, cfg)))
    return rows


def steps(rows):
    """Consecutive output pairs with their interval: ``(dt, before, after)``."""
    return [(t1 - t0, a, b) for (t0, _, a), (t1, _, b) in zip(rows, rows[1:])]


@settings(max_examples=200, deadline=None)
@given(limits, st.lists(raw_samples, min_size=2, max_size=150))
def test_the_set_point_moves_at_most_v_max_dt_a_sample(cfg, samples):
    for dt, a, b in steps(run(cfg, samples)):
        assert within(abs(b.x - a.x), cfg.v_max * dt)


@settings(max_examples=200, deadline=None)
@given(limits, st.lists(raw_samples, min_size=2, max_size=150))
def test_the_set_point_velocity_changes_at_most_a_max_dt_a_sample(cfg, samples):
    for dt, a, b in steps(run(cfg, samples)):
        assert within(abs(b.v - a.v), cfg.a_max * dt, cfg.v_max)


@settings(max_examples=200, deadline=None)
@given(limits, st.lists(raw_samples, min_size=1, max_size=150))
def test_the_set_point_fields_stay_within_the_limits_and_the_workspace(cfg, samples):
    rows = run(cfg, samples)
    for (t0, _, _), (t1, _, out) in zip([(0.0, None, None)] + rows, rows):
        assert within(abs(out.v), cfg.v_max)
        assert within(abs(out.a), cfg.a_max, cfg.v_max / (t1 - t0))  # a velocity step over dt
        assert cfg.x_min <= out.x <= cfg.x_max


@settings(max_examples=200, deadline=None)
@given(limits, st.lists(raw_samples, min_size=2, max_size=150))
def test_each_step_is_a_motion_with_bounded_acceleration(cfg, samples):
    # the declared velocities are those of the motion: some |acceleration| <= a_max path
    # joins consecutive (x, v) within dt
    for dt, a, b in steps(run(cfg, samples)):
        dv = b.v - a.v
        slack = b.x - a.x - 0.5 * dt * (a.v + b.v)
        room = max((cfg.a_max * dt) ** 2 - dv * dv, 0.0) / (4.0 * cfg.a_max)
        assert abs(slack) <= room + REL * step_scale(cfg, dt) + ABS


@settings(max_examples=100, deadline=None)  # also: the paper's reference below, and bench
@given(
    limits,
    st.floats(0.0, 1.0),  # amplitude, as a fraction of what the limits and workspace allow
    st.floats(0.01, 5.0),  # frequency [Hz]
    st.floats(-10.0, 10.0),  # phase
    st.floats(1e-4, 5e-3),  # control period
)
def test_a_reference_within_the_limits_passes_through_unchanged(cfg, frac, freq, phase, dt):
    w = 2.0 * math.pi * freq
    half = 0.5 * (cfg.x_max - cfg.x_min)
    amplitude = frac * min(half * 0.99, 0.9 * cfg.v_max / w, 0.9 * cfg.a_max / (w * w))
    ref = Sinusoid(amplitude, freq, cfg.x_min + half, phase)
    limiter = MotionLimiter()
    for k in range(2000):
        raw = ref(k * dt)
        assert limiter.step(k * dt, raw, cfg) is raw


def test_the_papers_reference_passes_through_at_one_kilohertz():
    limiter = MotionLimiter()
    for k in range(20000):
        raw = PAPER_REFERENCE(k * 1e-3)
        assert limiter.step(k * 1e-3, raw, CFG) is raw


def settle_bound(cfg, distance, speed):
    """
    Return a bound on the time to settle ``distance`` away, starting at ``speed``.

    The longest time-optimal move (stop from ``speed``, go back ``distance``
    and more, stop), plus the critically damped final approach: within
    a few SETTLE_TIME down to a step's rounding (5.3 of them at most in 3000
    random cases; 8 allowed).
    """
    v, a = cfg.v_max, cfg.a_max
    reach = distance + speed * speed / (2.0 * a)
    return speed / a + reach / v + 2.0 * v / a + 2.0 * math.sqrt(reach / a) + 8 * SETTLE_TIME


@settings(max_examples=LONG_RUNS, deadline=None)
@given(limits, st.lists(raw_samples, max_size=50),
       st.floats(CFG.x_min, CFG.x_max), st.floats(1e-4, 5e-3))
@example(SLOWEST, [], CFG.x_max, 1e-4)
@example(QUICKEST, [(1e-4, CFG.x_min, -50.0, -1e3)], CFG.x_max, 5e-3)
def test_the_set_point_settles_exactly_on_a_target_that_holds_still(cfg, before, target, dt):
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(0.01), cfg)
    rows = run(cfg, before, limiter=limiter)
    t = rows[-1][0] if rows else 0.0
    start = limiter.output
    bound = settle_bound(cfg, abs(target - start.x), abs(start.v))
    n = int(math.ceil(bound / dt)) + 3
    raw = RefSample(target)
    outs = [limiter.step(t + (k + 1) * dt, raw, cfg) for k in range(n + 20)]
    assert all(out is raw for out in outs[n:])


@settings(max_examples=LONG_RUNS, deadline=None)
@given(limits, st.floats(CFG.x_min, CFG.x_max), st.floats(CFG.x_min, CFG.x_max),
       st.floats(1e-4, 5e-3))
@example(SLOWEST, CFG.x_min, CFG.x_max, 1e-4)
@example(QUICKEST, CFG.x_max, CFG.x_min, 5e-3)
def test_from_rest_the_set_point_goes_to_a_jumped_target_without_passing_it(cfg, x0, x1, dt):
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(x0), cfg)
    n = int(math.ceil(settle_bound(cfg, abs(x1 - x0), 0.0) / dt)) + 3
    xs = [limiter.step((k + 1) * dt, RefSample(x1), cfg).x for k in range(n)]
    lo, hi = min(x0, x1), max(x0, x1)
    assert all(lo - ABS <= x <= hi + ABS for x in xs)


@settings(max_examples=LONG_RUNS, deadline=None)
@given(limits, st.floats(1e-4, 5e-3))
@example(SafetyConfig(v_max=2.0, a_max=0.5), 1e-4)
@example(QUICKEST, 5e-3)
def test_a_jump_back_while_moving_overshoots_by_the_braking_distance_at_most(cfg, dt):
    # full speed toward x_max, then the raw reference jumps back to where the move started:
    # braking at a_max, then the final approach (its velocity settling in SETTLE_TIME / 4)
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(CFG.x_min), cfg)
    k = 0
    while abs(limiter.output.v) < cfg.v_max and limiter.output.x < 0.5 * CFG.x_max:
        k += 1
        limiter.step(k * dt, RefSample(CFG.x_max), cfg)
    turn = limiter.output
    peak = max(limiter.step((k + j) * dt, RefSample(CFG.x_min), cfg).x for j in range(1, 2000))
    brake = turn.v ** 2 / (2.0 * cfg.a_max) + turn.v * dt
    assert peak <= turn.x + brake + turn.v * SETTLE_TIME / 4 + ABS


def test_an_alternating_workspace_stream_is_slowed_to_the_limits():
    limiter = MotionLimiter()
    outs = [limiter.step(k * 2e-3, RefSample(CFG.x_max if k % 2 else CFG.x_min), CFG)
            for k in range(500)]
    assert max(abs(b.x - a.x) for a, b in zip(outs, outs[1:])) <= CFG.v_max * 2e-3
    assert max(abs(b.x - a.x) for a, b in zip(outs, outs[1:])) < 0.01 * (CFG.x_max - CFG.x_min)


def test_a_restart_starts_on_the_raw_reference():
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(0.0), CFG)
    limiter.restart()
    raw = RefSample(0.03, 0.1, 1.0)
    assert limiter.step(1e-3, raw, CFG) is raw


def test_a_restart_pulls_a_raw_reference_into_the_limits():
    limiter = MotionLimiter()
    out = limiter.step(0.0, RefSample(0.5, 3.0, 900.0), CFG)
    assert out == RefSample(CFG.x_max, 0.0, CFG.a_max)  # at the bound: only at rest


def test_a_tightened_speed_limit_applies_at_the_next_sample():
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(CFG.x_min), CFG)
    for k in range(1, 40):
        limiter.step(k * 1e-3, RefSample(CFG.x_max), CFG)
    assert limiter.output.v == pytest.approx(CFG.v_max)
    slow = SafetyConfig(v_max=0.1)
    out = limiter.step(40e-3, RefSample(CFG.x_max), slow)
    assert abs(out.v) <= 0.1
    assert abs(out.x - limiter.step(40e-3, RefSample(0.0), slow).x) == 0.0  # same time: held


def test_with_no_speed_allowed_the_set_point_holds_still():
    limiter = MotionLimiter()
    frozen = SafetyConfig(v_max=0.0)
    first = limiter.step(0.0, RefSample(0.01), frozen)
    outs = [limiter.step(k * 1e-3, RefSample(0.03), frozen) for k in range(1, 100)]
    assert all(out == RefSample(first.x) for out in outs)


def test_a_long_silence_counts_as_one_sensor_timeout():
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(0.0), CFG)
    out = limiter.step(5.0, RefSample(CFG.x_max), CFG)
    assert out.x <= 0.5 * CFG.a_max * CFG.sensor_timeout ** 2 + ABS


@pytest.mark.parametrize("v0, dt, target", [
    (-0.3249123305806121, 0.0010283474765220063, "x_max"),  # gave 50.00000000000003
    (-0.29250860471007906, 0.0018474337369372327, "x_min"),  # gave -50.00000000000001
])
def test_the_reported_acceleration_is_within_a_max_exactly(v0, dt, target):
    """A step of exactly ``a_max dt`` in velocity reports ``a_max``, not a rounding past it."""
    cfg = SafetyConfig()
    limiter = MotionLimiter()
    limiter.step(0.0, RefSample(0.01, v0, 0.0), cfg)
    out = limiter.step(dt, RefSample(getattr(cfg, target), 0.0, 0.0), cfg)
    assert abs(out.a) <= cfg.a_max
