"""Tracking metrics of eq. 25, total variation, zero-phase low-pass, chattering, return."""

import math

import numpy as np
import pytest

from pma_epsmc.experiments.metrics import (
    chattering_index,
    lowpass_zero_phase,
    max_error,
    mean_abs_error,
    overshoot,
    swings,
    total_variation,
)

DT = 1e-3
T = np.arange(0.0, 5.0, DT)
EDGE = 500  # samples dropped at each end where a reflection-padded filter is checked


def sine(freq_hz: float, amplitude: float = 1.0) -> np.ndarray:
    return amplitude * np.sin(2.0 * math.pi * freq_hz * T)


# --- eq. 25 -----------------------------------------------------------------------------

XD = [0.0, 1.0, 2.0, -1.0]
X = [0.0, 2.0, 0.5, -1.5]  # errors 0, 1, 1.5, 0.5


def test_max_error():
    assert max_error(np.array(XD), np.array(X)) == pytest.approx(1.5)


def test_mean_abs_error():
    assert mean_abs_error(np.array(XD), np.array(X)) == pytest.approx(0.75)


@pytest.mark.parametrize("metric", [max_error, mean_abs_error])
def test_error_metrics_are_symmetric(metric):
    assert metric(X, XD) == metric(XD, X)


@pytest.mark.parametrize("metric", [max_error, mean_abs_error])
def test_error_metrics_accept_sequences(metric):
    assert metric(XD, X) == metric(np.array(XD), np.array(X))


@pytest.mark.parametrize("metric", [max_error, mean_abs_error])
def test_error_metrics_zero_on_perfect_tracking(metric):
    assert metric(XD, XD) == 0.0


@pytest.mark.parametrize("metric", [max_error, mean_abs_error])
@pytest.mark.parametrize(
    "xd, x", [([0.0, 1.0], [0.0, 1.0, 2.0]), ([[0.0, 1.0]], [0.0, 1.0]), ([], [])],
    ids=["length", "shape", "empty"],
)
def test_error_metrics_reject_mismatch(metric, xd, x):
    with pytest.raises(ValueError, match="same shape"):
        metric(xd, x)


@pytest.mark.parametrize("metric", [max_error, mean_abs_error])
def test_error_metrics_return_float(metric):
    assert type(metric(XD, X)) is float


# --- total variation --------------------------------------------------------------------


@pytest.mark.parametrize(
    "u, tv", [([1.0], 0.0), ([1.0, 1.0], 0.0), ([0.0, 2.0, -1.0, -1.0, 3.0], 9.0)]
)
def test_total_variation(u, tv):
    assert total_variation(u) == pytest.approx(tv)


# --- zero-phase low-pass ----------------------------------------------------------------


def test_lowpass_has_no_lag_on_slow_sine():
    # One sample of lag would show as an error of 2 pi 0.5 Hz * 1 ms = 3e-3.
    u = sine(0.5)
    assert np.max(np.abs(lowpass_zero_phase(u, DT) - u)) < 3e-4


def test_lowpass_attenuates_50_hz():
    y = lowpass_zero_phase(sine(50.0), DT)
    assert np.max(np.abs(y[EDGE:-EDGE])) < 1e-3


def test_lowpass_keeps_straight_line():
    u = 2.0 + 0.3 * T
    assert np.allclose(lowpass_zero_phase(u, DT), u, rtol=0.0, atol=1e-6)


def test_lowpass_keeps_constant():
    assert np.allclose(lowpass_zero_phase(np.full(300, 4.2), DT), 4.2, rtol=0.0, atol=1e-12)


def test_lowpass_keeps_length():
    assert lowpass_zero_phase(np.zeros(37), DT).shape == (37,)


def test_lowpass_of_single_sample_is_a_copy():
    u = np.array([3.0])
    y = lowpass_zero_phase(u, DT)
    y[0] = 0.0
    assert u[0] == 3.0


@pytest.mark.parametrize("cutoff_hz", [-1.0, 500.0, 800.0])
def test_lowpass_rejects_cutoff_outside_nyquist(cutoff_hz):
    with pytest.raises(ValueError, match="Nyquist"):
        lowpass_zero_phase(sine(1.0), DT, cutoff_hz)


@pytest.mark.parametrize("cutoff_hz", [2.0, 5.0, 20.0])
def test_lowpass_cutoff_is_the_half_power_point(cutoff_hz):
    # Butterworth: -3 dB per pass at the cutoff, so forward-backward gives 1/2 in amplitude.
    y = lowpass_zero_phase(sine(cutoff_hz), DT, cutoff_hz)
    assert np.max(np.abs(y[EDGE:-EDGE])) == pytest.approx(0.5, abs=0.01)


# --- chattering index -------------------------------------------------------------------

PRESSURE = 2.0e5 + sine(0.3, 1.0e5)  # a smooth pressure command [Pa]


def test_chattering_index_of_smooth_command_is_one():
    assert chattering_index(PRESSURE, DT) == pytest.approx(1.0, abs=1e-3)


def test_chattering_index_of_square_wave_ripple_is_large():
    ripple = 1.0e4 * np.sign(np.sin(2.0 * math.pi * 200.0 * T + 0.1))
    assert chattering_index(PRESSURE + ripple, DT) > 10.0


@pytest.mark.parametrize("value", [0.0, 1.0, 3.0e5])
def test_chattering_index_of_constant_is_one(value):
    assert chattering_index(np.full(200, value), DT) == 1.0


def test_chattering_index_grows_with_ripple():
    ripple = np.sign(np.sin(2.0 * math.pi * 200.0 * T + 0.1))
    small, large = (chattering_index(PRESSURE + a * ripple, DT) for a in (1e3, 1e4))
    assert 1.0 < small < large


@pytest.mark.parametrize("scale, shift", [(10.0, 0.0), (1.0, 5.0e4), (0.01, -3.0)])
def test_chattering_index_ignores_units_and_offset(scale, shift):
    u = PRESSURE + 1.0e3 * np.sign(np.sin(2.0 * math.pi * 200.0 * T + 0.1))
    assert chattering_index(scale * u + shift, DT) == pytest.approx(chattering_index(u, DT))


def test_chattering_index_cutoff_matters():
    u = PRESSURE + sine(10.0, 1.0e4)
    assert chattering_index(u, DT, cutoff_hz=50.0) < chattering_index(u, DT, cutoff_hz=2.0)


# --- a return to zero: overshoot and swings -------------------------------------------------


@pytest.mark.parametrize("e, past", [
    ([-3.0, -1.0, 0.0], 0.0),  # ends on zero
    ([-3.0, -1.0, 0.4, 0.1], 0.4),  # past it by 0.4
    ([2.0, 0.5, -0.7, 0.2], 0.7),  # from above
    ([-3.0, -4.0, -2.0], 0.0),  # never reaches it
])
def test_overshoot_is_how_far_past_zero_the_return_goes(e, past):
    assert overshoot(np.array(e)) == pytest.approx(past)


@pytest.mark.parametrize("e, n", [
    ([-3.0, -1.0, 0.4, 0.1], 0),  # past zero, inside the band: no swing
    ([-3.0, 0.6, 0.2], 1),  # once past the band
    ([-3.0, 0.6, -0.2, -0.7, 0.0], 2),  # back past it again: an oscillation
    ([3.0, -0.6, 0.7, -0.9, 0.3], 3),
    ([0.1, -0.2, 0.3], 0),  # never outside the band
])
def test_swings_count_side_changes_beyond_the_band(e, n):
    assert swings(np.array(e), 0.5) == n
