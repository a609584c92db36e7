"""Tracking, chattering and return metrics (eq. 25, the package's chattering index, swings)."""

from __future__ import annotations

import math

import numpy as np


def _errors(xd: np.ndarray, x: np.ndarray) -> np.ndarray:
    xd, x = np.asarray(xd, float), np.asarray(x, float)
    if xd.shape != x.shape or xd.size == 0:
        raise ValueError("xd and x must be non-empty arrays of the same shape")
    return np.abs(xd - x)


def max_error(xd: np.ndarray, x: np.ndarray) -> float:
    """Return MaxERROR of eq. 25: ``max |xd - x|`` [m]."""
    return float(np.max(_errors(xd, x)))


def mean_abs_error(xd: np.ndarray, x: np.ndarray) -> float:
    """Return InteERROR of eq. 25: ``(1/n) sum |xd - x|`` [m]."""
    return float(np.mean(_errors(xd, x)))


def total_variation(u: np.ndarray) -> float:
    """Sum of the absolute sample-to-sample changes of ``u``."""
    return float(np.sum(np.abs(np.diff(np.asarray(u, float)))))


def overshoot(e: np.ndarray) -> float:
    """Return how far the error ``e`` goes past zero on the side opposite ``e[0]`` (>= 0)."""
    e = np.asarray(e, float)
    return max(0.0, float(np.max(-np.sign(e[0]) * e))) if e.size else math.nan


def swings(e: np.ndarray, band: float) -> int:
    """
    Return how many times the error ``e`` changes side beyond ``+-band``.

    Only the samples outside the band count: a return from one side that ends
    inside the band is 0, one that overshoots past it 1, one that comes back
    past it again 2 (an oscillation, as the interaction benchmarks judge it).
    """
    e = np.asarray(e, float)
    sides = np.sign(e[np.abs(e) > band])
    return int(np.count_nonzero(sides[1:] != sides[:-1]))


Biquad = tuple[tuple[float, float, float], tuple[float, float]]


def _butter2(cutoff_hz: float, dt: float) -> Biquad:
    """Second-order Butterworth low-pass by the bilinear transform (prewarped)."""
    if not 0.0 < cutoff_hz < 0.5 / dt:
        raise ValueError("cutoff must lie between 0 and the Nyquist frequency")
    k = math.tan(math.pi * cutoff_hz * dt)
    q = math.sqrt(2.0)
    norm = 1.0 / (1.0 + q * k + k * k)
    b0 = k * k * norm
    return (b0, 2.0 * b0, b0), (2.0 * (k * k - 1.0) * norm, (1.0 - q * k + k * k) * norm)


def _biquad(u: np.ndarray, b: tuple[float, float, float], a: tuple[float, float]) -> np.ndarray:
    """Run the biquad over ``u`` starting at rest on ``u[0]`` (no start-up transient)."""
    b0, b1, b2 = b
    a1, a2 = a
    out = np.empty_like(u)
    x1 = x2 = y1 = y2 = float(u[0])
    for i, x0 in enumerate(u.tolist()):
        y0 = b0 * x0 + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
        out[i] = y0
        x2, x1, y2, y1 = x1, x0, y1, y0
    return out


def lowpass_zero_phase(u: np.ndarray, dt: float, cutoff_hz: float = 5.0) -> np.ndarray:
    """
    Zero-phase (forward-backward) 2nd-order Butterworth low-pass of ``u``.

    The ends are padded by odd reflection so the filter starts in steady state.
    """
    u = np.asarray(u, float)
    if u.size < 2:
        return u.copy()
    b, a = _butter2(cutoff_hz, dt)
    pad = min(u.size - 1, int(3.0 / (cutoff_hz * dt)))
    ext = np.concatenate(
        [2.0 * u[0] - u[pad:0:-1], u, 2.0 * u[-1] - u[-2:-pad - 2:-1]]
    )
    y = _biquad(ext, b, a)
    y = _biquad(y[::-1], b, a)[::-1]
    return y[pad:pad + u.size]


def chattering_index(u: np.ndarray, dt: float, cutoff_hz: float = 5.0) -> float:
    """
    Total variation of ``u`` over that of its zero-phase 5 Hz low-pass copy.

    1.0 means no content above the cutoff; a chattering command scores high.
    A constant command scores 1.0.
    """
    u = np.asarray(u, float)
    smooth = total_variation(lowpass_zero_phase(u, dt, cutoff_hz))
    raw = total_variation(u)
    if smooth <= 1e-12 * max(1.0, float(np.max(np.abs(u)))):
        return 1.0 if raw <= 1e-12 * max(1.0, float(np.max(np.abs(u)))) else math.inf
    return raw / smooth
