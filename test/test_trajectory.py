"""Trajectories and set-point streams from messages, in plain Python."""

import math

import numpy as np
import pytest

from pma_epsmc.control.estimators import ChainObserver
from pma_epsmc.control.reference import RefSample, Sinusoid
from pma_epsmc.control.trajectory import SetpointStream, Trajectory

SINE = Sinusoid(amplitude=0.01, frequency=1.0, offset=0.01)
KNOTS = np.linspace(0.0, 2.0, 41)


def sampled(with_v=True, with_a=True):
    refs = [SINE(t) for t in KNOTS]
    return Trajectory(KNOTS, [r.x for r in refs], [r.v for r in refs] if with_v else None,
                      [r.a for r in refs] if with_a else None)


def test_trajectory_passes_through_its_knots():
    traj = sampled()
    for t in KNOTS[:-1]:
        assert traj(t).x == pytest.approx(SINE(t).x, abs=1e-15)


def test_quintic_trajectory_matches_the_exact_derivatives_between_knots():
    traj = sampled()
    assert traj.quintic
    for t in np.linspace(0.01, 1.99, 97):
        got, want = traj(t), SINE(t)
        assert got.x == pytest.approx(want.x, abs=1e-8)
        assert got.v == pytest.approx(want.v, abs=1e-6)
        assert got.a == pytest.approx(want.a, abs=1e-3)


def test_cubic_trajectory_from_positions_and_velocities_is_close():
    traj = sampled(with_a=False)
    assert not traj.quintic
    assert max(abs(traj(t).x - SINE(t).x) for t in np.linspace(0.01, 1.99, 97)) < 1e-6


def test_spline_from_positions_alone_has_continuous_acceleration():
    traj = sampled(with_v=False, with_a=False)
    for t in KNOTS[1:-1]:
        assert traj(t - 1e-9).a == pytest.approx(traj(t + 1e-9).a, abs=1e-4)


def test_trajectory_holds_its_ends_at_rest():
    traj = sampled()
    assert traj(-1.0) == RefSample(SINE(0.0).x)
    assert traj(5.0) == RefSample(traj(2.0).x)


def test_trajectory_can_be_sampled_out_of_order():
    traj = sampled()
    forward = [traj(t) for t in (0.3, 1.7)]
    assert [traj(t) for t in (1.7, 0.3)] == forward[::-1]


@pytest.mark.parametrize("times, positions, match", [
    ([], [], "non-empty"),
    ([0.0, 1.0], [0.0], "same length"),
    ([0.0, 1.0, 1.0], [0.0, 0.0, 0.0], "strictly increasing"),
    ([0.0, 1.0], [0.0, math.nan], "non-finite"),
])
def test_bad_trajectory_is_rejected(times, positions, match):
    with pytest.raises(ValueError, match=match):
        Trajectory(times, positions)


def test_accelerations_without_velocities_are_rejected():
    with pytest.raises(ValueError, match="need velocities"):
        Trajectory([0.0, 1.0], [0.0, 0.0], None, [0.0, 0.0])


def test_derivatives_of_the_wrong_length_are_rejected():
    with pytest.raises(ValueError, match="one value per knot"):
        Trajectory([0.0, 1.0], [0.0, 0.0], [0.0])


def test_non_finite_velocity_is_rejected():
    with pytest.raises(ValueError, match="non-finite"):
        Trajectory([0.0, 1.0], [0.0, 0.0], [0.0, math.inf])


def test_stream_starts_at_rest_where_it_is_reset():
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(0.012)
    assert stream.sample(0.0) == pytest.approx(RefSample(0.012))


def test_stream_of_positions_alone_settles_on_the_setpoint():
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(0.0)
    stream.push(0.0, 0.02)
    xs = [stream.sample(k * 1e-3) for k in range(5000)]
    assert xs[-1].x == pytest.approx(0.02, abs=1e-4)
    assert xs[-1].v == pytest.approx(0.0, abs=1e-4)


def test_stream_of_positions_alone_moves_by_a_fraction_of_a_step_per_period():
    # the observer's direct gain: about 7 % of a step in the first period at 2 Hz
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(0.0)
    stream.push(0.0, 0.02)
    xs = [stream.sample(k * 1e-3).x for k in range(5000)]
    assert max(abs(b - a) for a, b in zip([0.0] + xs, xs)) < 0.1 * 0.02


def test_stream_with_derivatives_extrapolates_them_exactly():
    stream = SetpointStream(2.0, 1e-3)
    stream.push(1.0, 0.01, 0.1, 2.0)
    assert stream.sample(1.01) == pytest.approx(RefSample(0.01 + 0.001 + 1e-4, 0.12, 2.0))


def test_stream_holds_where_the_extrapolation_ends_after_the_horizon():
    stream = SetpointStream(2.0, 1e-3, horizon=0.1)
    stream.push(0.0, 0.01, 0.1, 0.0)
    assert stream.sample(5.0) == pytest.approx(RefSample(0.02))


def test_stream_differentiates_given_velocities_for_a_missing_acceleration():
    stream = SetpointStream(2.0, 1e-3)
    stream.push(0.0, 0.0, 0.0)
    stream.push(0.1, 0.0, 0.01)
    assert stream.sample(0.1).a == pytest.approx(0.1)


def test_stream_reset_in_motion_moves_on_from_that_motion():
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(0.01, 0.05)
    first = stream.sample(0.0)
    assert first.x > 0.01 and first.v > 0.0


def _positions(stream: SetpointStream, dt: float, duration: float,
               pushes: dict[int, float]) -> np.ndarray:
    """Sample ``stream`` every ``dt``, pushing ``pushes[k]`` (positions alone) at period k."""
    out = []
    for k in range(int(round(duration / dt))):
        if k in pushes:
            stream.push(k * dt, pushes[k])
        out.append(stream.sample(k * dt).x)
    return np.array(out)


@pytest.mark.parametrize("bandwidth", [2.0, 10.0])
@pytest.mark.parametrize("repeated", [False, True])
def test_a_step_of_positions_alone_is_approached_and_never_passed(bandwidth, repeated):
    # The observer alone peaks ~20 % past a step (28.5 mm for this 24 mm one).
    stream = SetpointStream(bandwidth, 1e-3)
    stream.reset(0.0)
    pushes = dict.fromkeys(range(0, 2000, 20 if repeated else 2000), 0.024)
    x = _positions(stream, 1e-3, 2.0, pushes)
    assert x.max() <= 0.024
    assert x[-1] == pytest.approx(0.024)


def test_a_lone_step_after_a_silence_is_approached_and_never_passed():
    # 10 mm streamed at 100 Hz for 1 s, silence, then 24 mm once: a step of 14 mm.
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(0.0)
    pushes = {**dict.fromkeys(range(0, 1000, 10), 0.01), 2000: 0.024}
    x = _positions(stream, 1e-3, 4.0, pushes)
    assert x[2000:].max() <= 0.024
    assert x[-1] == pytest.approx(0.024)


def test_a_stream_of_positions_that_stops_stops_on_its_last_point_without_a_jump():
    # A ramp streamed at 100 Hz to 20 mm, then nothing: the observer swings past 20 mm as
    # it did (to 21.05 mm) and, the stream silent, stops on 20 mm where it comes back.
    stream = SetpointStream(2.0, 1e-3, horizon=0.1)
    stream.reset(0.0)
    pushes = {k: 0.02 * k / 400 for k in range(0, 401, 10)}
    x = _positions(stream, 1e-3, 2.0, pushes)
    on = np.nonzero(x == 0.02)[0]
    assert on.size and np.all(x[on[0]:] == 0.02)
    # no jump onto it: no step larger than the observer alone takes on the same points
    assert np.abs(np.diff(x)).max() <= np.abs(np.diff(_plain(2.0, 1e-3, pushes, 2000))).max()


def test_a_step_inside_a_stream_of_positions_is_not_passed():
    # 10 mm streamed at 50 Hz, then 24 mm at 50 Hz: held from its third arrival on (40 ms),
    # before the observer (2 Hz, the default) reaches it.
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(0.01)
    pushes = {k: 0.01 if k < 1000 else 0.024 for k in range(0, 3000, 20)}
    x = _positions(stream, 1e-3, 3.0, pushes)
    assert x.max() <= 0.024
    assert x[-1] == pytest.approx(0.024)


def _plain(bandwidth: float, dt: float, pushes: dict[int, float], n: int) -> np.ndarray:
    """Return the chain observer alone on the zero-order hold of ``pushes``, from the first."""
    observer, held, out = ChainObserver(3, bandwidth, dt), pushes[0], []
    observer.reset([held])
    for k in range(n):
        held = pushes.get(k, held)
        out.append(observer.update(held)[0])
    return np.array(out)


def _sine(every: int, twice: bool = False) -> dict[int, float]:
    """Return a 0.5 Hz cosine of 10 mm sampled every ``every`` ms (each sent twice over)."""
    def at(k: int) -> float:
        return 0.01 * math.cos(2 * math.pi * 0.5 * (k - k % (2 * every) if twice else k) * 1e-3)

    return {k: at(k) for k in range(0, 4000, every)}


@pytest.mark.parametrize("twice", [False, True])
def test_a_smooth_stream_of_positions_is_smoothed_as_before(twice):
    """A sine at 100 Hz, and at 50 Hz sent twice over (never three times running)."""
    pushes = _sine(10, twice)
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(pushes[0])
    assert np.array_equal(_positions(stream, 1e-3, 4.0, pushes), _plain(2.0, 1e-3, pushes, 4000))


def test_a_stream_slower_than_the_horizon_is_not_held_once_its_rate_is_known():
    # 5 Hz: every interval (0.2 s) is longer than the horizon (0.1 s), but not than three
    # of its own; from the third point on the smoothing never stops (a stop leaves v = 0).
    pushes = _sine(200)
    stream = SetpointStream(2.0, 1e-3)
    stream.reset(pushes[0])
    v = []
    for k in range(4000):
        if k in pushes:
            stream.push(k * 1e-3, pushes[k])
        v.append(stream.sample(k * 1e-3).v)
    assert all(value != 0.0 for value in v[400:])
