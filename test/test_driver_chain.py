"""The driver's signal chain: valve conversion and limits, sensor calibration and checks."""

import math

import pytest

from pma_epsmc.driver.chain import (
    Dac,
    load_zero,
    save_zero,
    SensorCalibration,
    SensorChain,
    SensorChecks,
    ValveChain,
    ValveLimits,
    ValveScale,
)

DAC_0_5 = Dac(0.0, 5.0, 4095)  # the serial rig's 12-bit DAC
DAC_PCI6025E = Dac(-10.0, 10.0, 4095)  # PCI-6025E AO, +-10 V, 12 bit


def chain(dac=DAC_0_5, **limits):
    return ValveChain(ValveScale(), ValveLimits(**limits), dac)


def test_valve_scale_maps_5_to_500_kpa_onto_0_to_5_v():
    s = ValveScale()
    assert (s.volts(5e3), s.volts(252.5e3), s.volts(5e5)) == pytest.approx((0.0, 2.5, 5.0))


def test_valve_scale_clamps_outside_its_range():
    s = ValveScale()
    assert (s.volts(-1e6), s.volts(1e7)) == (0.0, 5.0)


def test_valve_scale_pressure_inverts_volts():
    s = ValveScale()
    assert s.pressure(s.volts(123e3)) == pytest.approx(123e3)


def test_dac_code_never_rounds_up():
    v = DAC_0_5.volts(100) - 1e-6
    assert DAC_0_5.code(v) == 99


def test_dac_code_keeps_an_exact_code():
    assert DAC_0_5.code(DAC_0_5.volts(1234)) == 1234


def test_dac_code_of_nan_is_the_lowest():
    assert DAC_0_5.code(math.nan) == 0


def test_command_is_clamped_to_p_max():
    c = chain(p_max=3e5, max_rate=1e9)
    c.command(1e5, 0.0)
    c.command(6e5, 1.0)
    assert c.pressure <= 3e5 and c.volts <= ValveScale().volts(3e5)


def test_command_is_clamped_to_p_min():
    c = chain(p_min=2e4)
    c.command(0.0, 0.0)
    assert c.pressure >= 2e4 - ValveScale().p_hi * DAC_0_5.lsb / 5.0


def test_first_command_after_vent_starts_from_p_min():
    c = chain(p_min=1e4, max_rate=1e6)
    c.command(4e5, 0.0)
    assert c.pressure == pytest.approx(1e4, abs=200.0)


def test_rate_limit_bounds_the_rise():
    c = chain(max_rate=1e6)
    c.command(5e3, 0.0)
    c.command(4e5, 0.01)
    assert c.pressure == pytest.approx(5e3 + 1e4, abs=200.0)


def test_nan_command_vents():
    c = chain()
    c.command(2e5, 0.0)
    assert c.command(math.nan, 0.001) == c.vent_volts


def test_vent_writes_the_lowest_voltage():
    c = chain()
    c.command(2e5, 0.0)
    assert c.vent() == 0.0


def test_new_limits_apply_to_the_next_command():
    c = chain(max_rate=1e9)
    c.command(4e5, 0.0)
    c.set_limits(ValveLimits(p_max=1e5))
    c.command(4e5, 0.001)
    assert c.pressure <= 1e5


def test_limits_reject_p_min_above_p_max():
    with pytest.raises(ValueError):
        ValveLimits(p_min=3e5, p_max=2e5)


def test_sensor_position_is_gain_times_volts_from_offset():
    cal = SensorCalibration(gain=0.03, offset=0.5)
    assert cal.position(1.5) == pytest.approx(0.03)


def test_sensor_volts_inverts_position():
    cal = SensorCalibration(gain=-0.03, offset=2.0)
    assert cal.position(cal.volts(0.012)) == pytest.approx(0.012)


def test_sensor_gain_zero_is_rejected():
    with pytest.raises(ValueError):
        SensorCalibration(gain=0.0)


def sensor():
    return SensorChain(SensorCalibration(), SensorChecks())


def test_healthy_sample_passes():
    assert sensor().check(0.0, 1.0, 5e3) is None


def test_nan_sample_fails():
    assert "nan" in sensor().check(0.0, math.nan, 5e3)


@pytest.mark.parametrize("volts", [0.0, 0.01, 4.99, 5.0])
def test_sample_at_a_rail_fails(volts):
    assert "rail" in sensor().check(0.0, volts, 5e3)


def test_position_out_of_range_fails():
    assert "outside" in sensor().check(0.0, 4.0, 5e3)  # 105 mm


def test_value_stuck_while_pressure_moves_fails():
    s = sensor()
    results = [s.check(k * 0.01, 1.0, 5e3 + k * 5e3) for k in range(80)]
    assert "stuck" in (results[-1] or "")


def test_value_unchanged_at_constant_pressure_is_not_stuck():
    s = sensor()
    results = [s.check(k * 0.01, 1.0, 2e5) for k in range(200)]
    assert results[-1] is None


def test_zeroed_calibration_puts_x_zero_at_the_rest_voltage():
    s = sensor()
    assert s.zeroed(0.731).position(0.731) == 0.0


def test_zero_file_round_trips(tmp_path):
    path = tmp_path / "sub" / "zero.yaml"
    save_zero(path, 0.6125, "test")
    assert load_zero(path) == 0.6125


def test_missing_zero_file_is_none(tmp_path):
    assert load_zero(tmp_path / "none.yaml") is None


def test_corrupt_zero_file_is_an_error(tmp_path):
    path = tmp_path / "zero.yaml"
    path.write_text("sensor_offset: .nan\n")
    with pytest.raises(ValueError):
        load_zero(path)
