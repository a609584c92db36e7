"""
Theorems 1 and 2 of the paper, checked along simulated trajectories of the code's law.

The plant is the exact model ``x'' = f + b u + d`` (the controller's own
PmaModel), the law gets the exact position and velocity, and the command never
saturates, as the theorems assume.  With the disturbance observer
(``disturbance: eso``, beyond the paper) eq. 12 holds with ``d - d_hat`` in
place of ``d``: Theorem 2 is checked for that residual, and the steady error
under a constant ``d``, ``-d / (Kp + I)`` for the paper's law, against zero.
"""

from __future__ import annotations

import dataclasses
import math

from hypothesis import example, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from pma_epsmc.control.laws import Epsmc, EpsmcGains, LoopConfig
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import Reference, Sinusoid

MODEL = PmaModel(M=116.0, K0=3.0e4, K1=-1.0e-2, F0=116.0 * 9.81 - 200.0, F1=2.9e-3,
                 B0i=4.1e3, B1i=0.0, B0d=4.1e3, B1d=0.0, g=9.81)
DT = 1e-4


def _simulate(gains: EpsmcGains, x0: float, v0: float, phase: float,
              duration: float, disturbance=None, dt: float = DT, ref: Reference = None):
    """
    Return arrays of V and of the supply y*(d - d_hat), one per period, the commands, the law.

    ``ref`` defaults to a 5 mm, 0.5 Hz sine of phase ``phase``.
    """
    DT = dt  # noqa: N806 - the period of this run
    law = Epsmc(gains, _loop(dt), MODEL)
    ref = ref or Sinusoid(amplitude=0.005, frequency=0.5, offset=0.01, phase=phase)
    x, v = x0, v0
    law.reset(0.0, x)
    n = int(duration / DT)
    vs, yd, us = [], [], []
    h = DT  # one RK4 step a period: 4 steps a period give the same figures to 9 digits

    def acc(xx: float, vv: float, u: float, d: float) -> float:
        return MODEL.f(xx, vv, vv >= 0.0) + MODEL.b(xx, vv, vv >= 0.0) * u + d

    for k in range(1, n + 1):
        t = k * DT
        u = law.update(t, x, ref(t), v_meas=v)
        vs.append(law.lyapunov())
        us.append(u)
        d = disturbance(t) if disturbance else 0.0
        yd.append(-law.s_x * (d - law.d_hat))  # d_hat = 0: the paper's law
        # RK4 of the exact model with u held
        k1x, k1v = v, acc(x, v, u, d)
        k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v, u, d)
        k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v, u, d)
        k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v, u, d)
        x += h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        v += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    return np.array(vs), np.array(yd), np.array(us), law


def _loop(dt: float) -> LoopConfig:
    """Output range wide enough that the command never saturates."""
    return LoopConfig(p_min=0.0, p_max=1.0e6, nominal_dt=dt)


def _rise(vs: np.ndarray) -> float:
    """Largest amount V ever climbs above its lowest earlier value."""
    return float(np.max(vs - np.minimum.accumulate(vs)))


gains_st = st.builds(
    EpsmcGains,
    H=st.floats(2.0, 40.0),
    I=st.floats(0.0, 200.0),
    Kp=st.floats(10.0, 500.0),
    Gamma=st.floats(1e-4, 0.1),
    m_p=st.floats(0.005, 0.5),
    anti_windup=st.just("none"),  # the law exactly as written: no integrator freezing
)


@settings(max_examples=10, deadline=None)
@given(gains=gains_st, x0=st.floats(0.0, 0.02), v0=st.floats(-0.02, 0.02),
       phase=st.floats(0.0, 2 * math.pi))
@example(gains=EpsmcGains(H=2.0, I=4.0, Kp=10.0, Gamma=1e-4, m_p=0.5, anti_windup="none"),
         x0=0.0, v0=0.0, phase=4.0)  # lightly damped: V climbs 1.1 % of V(0) at DT
def test_theorem1_lyapunov_non_increasing(gains, x0, v0, phase):
    """
    With d = 0 and the exact model, V climbs only by discretisation error.

    What it climbs at least halves when the period is halved (in the example
    above 1.1 % of V(0) at DT, 0.05 % at DT / 2, nothing at DT / 4): no fixed
    fraction of V(0) bounds it, since it grows as the dissipation
    (``Gamma``, ``Kp H``) shrinks.
    """
    vs, _, us, _ = _simulate(gains, x0, v0, phase, duration=0.3)
    assert np.all(us > 0.0) and np.all(us < 1.0e6)
    coarse = _rise(vs)
    fine = _rise(_simulate(gains, x0, v0, phase, duration=0.3, dt=DT / 2)[0])
    assert fine <= 0.5 * coarse + 1e-9 * vs[0] + 1e-15


def test_theorem1_residual_rise_is_discretisation_error():
    """What V climbs at all vanishes as the period shrinks (here faster than linearly)."""
    gains = EpsmcGains(H=2.0, I=119.0, Kp=10.0, Gamma=0.0625, m_p=0.5,  # lightly damped
                       anti_windup="none")
    rises = [_rise(_simulate(gains, 0.0, 0.0, 0.0, 0.5, dt=dt)[0]) for dt in (2e-4, 1e-4, 5e-5)]
    assert rises[1] < 0.5 * rises[0] and rises[2] < 0.5 * rises[1]


def test_theorem1_dissipation_is_real():
    """
    The check above is not vacuous: V falls by the dissipated amount, the error vanishes.

    V need not reach zero: with p = x and s_p = 0 the dissipation stops while
    s_x keeps the constant ``I int(xd - x)`` accumulated during the transient.
    """
    vs, _, _, _ = _simulate(EpsmcGains(H=20.0, I=50.0, Kp=200.0, Gamma=0.05, m_p=0.05,
                                       anti_windup="none"),
                            x0=0.0, v0=0.0, phase=0.0, duration=1.0)
    assert vs[-1] < 0.7 * vs[0]
    assert np.diff(vs).min() < -1e-3 * vs[0] * DT / 1.0


def _passivity_excess(gains: EpsmcGains, amp: float, freq: float, x0: float) -> None:
    """
    Assert V(T) - V(0) <= integral of the supply, within the discretisation error.

    Where the storage ever exceeds the supply by more than 1 % of V, that
    excess must shrink when the period is halved.
    """

    def excess(dt: float) -> tuple[float, float]:
        vs, yd, _, _ = _simulate(gains, x0, 0.0, 0.0, duration=0.5, dt=dt,
                                 disturbance=lambda t: amp * math.sin(2 * math.pi * freq * t))
        supplied = np.cumsum(yd) * dt
        return float(np.max(vs[1:] - vs[0] - supplied[:-1])), float(vs.max())

    coarse, v_max = excess(DT)
    fine = excess(DT / 2)[0]
    within_one_percent = coarse <= 1e-2 * v_max + 1e-12
    shrinks_with_the_period = fine <= 0.5 * coarse
    assert within_one_percent or shrinks_with_the_period, (coarse, fine, v_max)


@settings(max_examples=8, deadline=None)
@given(gains=gains_st, amp=st.floats(0.01, 0.5), freq=st.floats(0.5, 20.0),
       x0=st.floats(0.0, 0.02))
def test_theorem2_passive_from_d_to_minus_sx(gains, amp, freq, x0):
    """With a bounded disturbance, V(T) - V(0) <= integral of y d, y = -s_x."""
    _passivity_excess(gains, amp, freq, x0)


@settings(max_examples=8, deadline=None)
@given(gains=gains_st, bandwidth=st.floats(1.0, 20.0), amp=st.floats(0.01, 0.5),
       freq=st.floats(0.5, 20.0), x0=st.floats(0.0, 0.02))
def test_theorem2_with_the_estimator_passive_from_the_residual(gains, bandwidth, amp, freq, x0):
    """With d estimated, V(T) - V(0) <= integral of y (d - d_hat): eq. 12 with the residual."""
    robust = dataclasses.replace(gains, disturbance="eso", eso_bandwidth_hz=bandwidth)
    _passivity_excess(robust, amp, freq, x0)


STEADY_GAINS = EpsmcGains(H=20.0, I=50.0, Kp=200.0, Gamma=1.0, m_p=0.05, anti_windup="none")


def _steady_error(gains: EpsmcGains, d: float) -> float:
    """Tracking error after 6 s on a constant reference under the constant disturbance d."""
    hold_still = Sinusoid(amplitude=0.0, offset=0.01)
    _, _, us, law = _simulate(gains, 0.01, 0.0, 0.0, duration=6.0, dt=1e-3,
                              disturbance=lambda t: d, ref=hold_still)
    assert np.all(us > 0.0) and np.all(us < 1.0e6)
    return law.error


@pytest.mark.parametrize("d", [0.5, -0.3])
def test_paper_law_leaves_the_closed_form_steady_error_under_a_constant_d(d):
    """Eq. 12 at rest: (Kp + I)(xd - x) + d = 0 (the proxy's integral acts on the proxy only)."""
    g = STEADY_GAINS
    assert _steady_error(g, d) == pytest.approx(-d / (g.Kp + g.I), rel=1e-4)


@pytest.mark.parametrize("d", [0.5, -0.3])
def test_estimator_removes_the_steady_error_of_a_constant_d(d):
    """With d_hat -> d the residual of eq. 12 vanishes, and so does the error."""
    g = STEADY_GAINS
    robust = dataclasses.replace(g, disturbance="eso", eso_bandwidth_hz=3.0)
    assert abs(_steady_error(robust, d)) < 1e-4 * abs(d / (g.Kp + g.I))
