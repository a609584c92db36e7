"""
Property: no code path of the signal chain writes a valve voltage outside the configured limits.

Random valve scales, limits (changed live between commands, as a parameter
update does), DACs of any resolution and range that can reach the vent
voltage, and command streams of anything a float can be (NaN, +-inf, huge,
negative), interleaved with vents.  What is checked is the voltage of the
DAC code a backend puts on the wire (:meth:`Dac.code` then :meth:`Dac.volts`,
as the serial and NI-DAQmx backends do; comedi's own rounding is checked in
``test_driver_backends.py``).
"""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from pma_epsmc.driver.chain import Dac, ValveChain, ValveLimits, ValveScale

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def scales(draw):
    p_lo = draw(st.floats(0.0, 2e5))
    v_lo = draw(st.floats(-5.0, 5.0))
    return ValveScale(
        p_lo=p_lo, p_hi=draw(st.floats(p_lo + 1e3, 1e6)),
        v_lo=v_lo, v_hi=draw(st.floats(v_lo + 0.1, 10.0)),
    )


@st.composite
def limits_within(draw, scale):
    p_min = draw(st.floats(scale.p_lo, scale.p_hi - 1.0))
    return ValveLimits(
        p_min=p_min, p_max=draw(st.floats(p_min + 0.5, scale.p_hi)),
        max_rate=draw(st.floats(1e3, 1e9)),
    )


@st.composite
def dacs_reaching(draw, scale):
    """Draw a DAC whose range holds the vent voltage (others are refused)."""
    v_min = draw(st.floats(-10.0, scale.v_lo))
    v_max = draw(st.floats(max(scale.v_lo, v_min + 0.01), 12.0))
    return Dac(v_min, v_max, (1 << draw(st.integers(1, 16))) - 1)


@st.composite
def scenarios(draw):
    scale = draw(scales())
    steps = draw(st.lists(
        st.one_of(
            st.tuples(st.just("command"), ANY_FLOAT, st.floats(0.0, 0.2)),
            st.tuples(st.just("vent")),
            st.tuples(st.just("limits"), limits_within(scale)),
        ),
        min_size=1, max_size=40,
    ))
    return scale, draw(limits_within(scale)), draw(dacs_reaching(scale)), steps


@settings(max_examples=400, deadline=None)
@given(scenarios())
def test_no_path_writes_a_valve_voltage_outside_the_configured_limits(scenario):
    scale, limits, dac, steps = scenario
    chain = ValveChain(scale, limits, dac)
    tol = 1e-9 * max(dac.lsb, 1.0)
    t = 0.0
    for step in steps:
        if step[0] == "limits":
            limits = step[1]
            chain.set_limits(limits)
            continue
        if step[0] == "vent":
            volts = chain.vent()
        else:
            t += step[2]
            volts = chain.command(step[1], t)
        wire = dac.volts(dac.code(volts))  # what a backend puts on the wire
        assert math.isfinite(wire)
        assert wire <= scale.volts(limits.p_max) + tol
        assert wire <= volts + tol  # quantisation never rounds the valve up
        assert dac.v_min - tol <= wire <= dac.v_max + tol
        assert wire >= scale.v_lo - dac.lsb - tol
        assert chain.pressure <= limits.p_max + 1e-6 * scale.p_hi


@settings(max_examples=200, deadline=None)
@given(scale=scales(), gap=st.floats(1e-3, 5.0), above=st.booleans())
def test_a_dac_that_cannot_reach_the_vent_voltage_is_refused(scale, gap, above):
    dac = Dac(scale.v_lo + gap, 20.0, 4095) if above else Dac(-20.0, scale.v_lo - gap, 4095)
    with pytest.raises(ValueError, match="cannot vent"):
        ValveChain(scale, ValveLimits(p_min=scale.p_lo, p_max=scale.p_hi), dac)
