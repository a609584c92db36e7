"""The plant of pma-bench-v2: hysteresis, guide friction, valve flow, drift, patient, stepping."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from pma_epsmc import cli
from pma_epsmc.control.laws import REGISTRY
from pma_epsmc.control.model import PmaModel
from pma_epsmc.params.shipped import load_gains
from pma_epsmc.sim.hysteretic import (
    header,
    HystereticParams,
    HystereticPlant,
    KIND,
    NAME,
    PlayHysteresis,
    RIG_FILE_V2,
)
from pma_epsmc.sim.plant import Plant, PlantParams
from pma_epsmc.sim.rig import RigParams, SimRig

V2_YAML = Path(__file__).resolve().parents[1] / RIG_FILE_V2
V2_MODEL_FILE = "config/model_v2.yaml"
V2_MODEL = V2_YAML.parent / "model_v2.yaml"
V2_GAINS = V2_YAML.parent / "gains_v2.yaml"
P_MIN, P_MAX = 5.0e3, 5.0e5
DT = 1e-3

#: The plant alone: no patient, no drift (the hysteresis and friction measurements).
BARE = HystereticParams(patient_mass=0.0, patient_stiffness=0.0, patient_damping=0.0,
                        patient_force=0.0, drift_F1=0.0, drift_K=0.0)


def v2_rig(**plant) -> RigParams:
    return RigParams(plant=HystereticParams(**plant), plant_kind=KIND, name=NAME)


def plant_at_rest(params: HystereticParams) -> HystereticPlant:
    plant = HystereticPlant(params)
    plant.reset(plant.equilibrium(P_MIN))
    return plant


#: The quasi-static ramps' rate: 5-500 kPa in 30 s [Pa/s].
SLOW = (P_MAX - P_MIN) / 30.0


def ramp(plant: HystereticPlant, p_from: float, p_to: float, rate: float = SLOW) -> np.ndarray:
    """Drive the plant along a pressure ramp; return ``[P, x, P_eff]`` after each step."""
    n = int(round(abs(p_to - p_from) / rate / DT))
    out = np.empty((n, 3))
    for k, P in enumerate(np.linspace(p_from, p_to, n).tolist()):
        plant.step(P, 0.0, DT)
        out[k] = P, plant.x, plant.p_effective
    return out


def quasi_static_loop(params: HystereticParams) -> tuple:
    """Return (P grid, x ascending, x descending) of a slow 5-500-5 kPa triangle."""
    plant = plant_at_rest(params)
    up = ramp(plant, P_MIN, P_MAX)
    down = ramp(plant, P_MAX, P_MIN)[::-1]
    return up[:, 0], up[:, 1], down[:, 1]


# --- the shipped rig file ---------------------------------------------------------------


def test_rig_v2_yaml_equals_the_declarations():
    doc = yaml.safe_load(V2_YAML.read_text(encoding="utf-8"))
    # If this fails: python -m pma_epsmc.sim.hysteretic, and review the diff.
    assert doc == {"/**": {"ros__parameters": v2_rig().to_mapping()}}
    assert RigParams.load(V2_YAML) == v2_rig()


def test_rig_v2_yaml_cites_a_source_for_every_added_parameter():
    text = V2_YAML.read_text(encoding="utf-8")
    assert "".join(f"# {line}\n" for line in header().splitlines()) in text
    added = set(vars(HystereticParams())) - set(vars(PlantParams()))
    assert all(f"plant.{name}" in text for name in added)


@pytest.mark.slow  # a pma-epsmc identify run on the v2 plant
def test_v2_model_file_is_what_identify_finds_on_the_v2_rig(tmp_path):
    # config/model_v2.yaml is the model EPSMC, SMC and PSMC use on v2: identified on v2
    # (seeded), so it must follow the plant
    out = tmp_path / "model.yaml"
    assert cli.main(["identify", "--plant", str(V2_YAML), "--out", str(out)]) == 0
    found, shipped = (dataclasses.asdict(PmaModel.load(p)) for p in (out, V2_MODEL))
    assert found == pytest.approx(shipped, rel=1e-9)  # the same fit up to rounding


def test_v2_gains_file_has_every_law_and_says_it_was_tuned_on_v2_with_its_model():
    text = V2_GAINS.read_text(encoding="utf-8")
    assert f"rig pma-bench-v2 ({RIG_FILE_V2}), model {V2_MODEL_FILE}" in text
    gains = load_gains(V2_GAINS)
    assert all(isinstance(gains[n], REGISTRY[n].Gains) for n in REGISTRY)


@pytest.mark.slow  # a tuning run on the v2 plant
def test_tune_runs_on_the_v2_rig_file(tmp_path):
    out = tmp_path / "gains.yaml"
    assert cli.main(["tune", "--plant", str(V2_YAML), "--budget", "4", "--only", "pid",
                     "--out", str(out)]) == 0
    assert isinstance(load_gains(out)["pid"], REGISTRY["pid"].Gains)


def test_sim_rig_simulates_the_v2_plant_from_its_file():
    rig = SimRig(RigParams.load(V2_YAML))
    assert isinstance(rig._plant, HystereticPlant) and rig.params.name == "pma-bench-v2"


# --- hysteresis -------------------------------------------------------------------------


def test_quasi_static_loop_width_at_no_load_is_10_to_20_percent_of_the_stroke():
    p, x_up, x_down = quasi_static_loop(BARE)
    stroke = max(x_up.max(), x_down.max()) - min(x_up.min(), x_down.min())
    width = float(np.max(x_down - x_up))
    print(f"\nquasi-static loop at no load: width {width * 1e3:.2f} mm of a "
          f"{stroke * 1e3:.2f} mm stroke = {100 * width / stroke:.1f} % "
          f"(widest at {p[np.argmax(x_down - x_up)] / 1e3:.0f} kPa)")
    assert 0.10 <= width / stroke <= 0.20


@pytest.mark.parametrize("p_turn", [P_MAX, 300e3, 100e3])
def test_vented_to_the_valve_minimum_the_muscle_rests_at_zero_on_either_branch(p_turn):
    # x = 0 is the fully deflated position at no load (the package's definition, v1's
    # rest at P_min): after an excursion to p_turn and back, the descending branch ends
    # there too, within the guide's stiction band friction_static / K(P_min)
    plant = plant_at_rest(BARE)
    ramp(plant, P_MIN, p_turn)
    ramp(plant, p_turn, P_MIN)
    for _ in range(2000):  # settle
        plant.step(P_MIN, 0.0, DT)
    band = BARE.friction_static / (BARE.K0_low + BARE.K1_low * P_MIN)
    assert plant.p_effective == pytest.approx(P_MIN, rel=0, abs=1e-6)
    assert abs(plant.x) <= band + 1e-9


def test_a_reversal_inside_the_loop_stays_inside_it():
    p, x_up, x_down = quasi_static_loop(BARE)
    plant = plant_at_rest(BARE)
    ramp(plant, P_MIN, 300e3)
    minor = np.vstack([ramp(plant, 300e3, 150e3), ramp(plant, 150e3, 300e3)])
    lower = np.interp(minor[:, 0], p, x_up)
    upper = np.interp(minor[:, 0], p, x_down)
    slack = 1e-7  # the same lag on every branch at the same rate; interpolation between steps
    assert np.all(minor[:, 1] >= lower - slack) and np.all(minor[:, 1] <= upper + slack)
    assert np.ptp(minor[:, 1]) > 1e-3  # a real minor loop, not a stuck muscle


def test_hysteresis_output_is_rate_independent():
    path = [5e3, 400e3, 120e3, 330e3, 60e3, 250e3]
    slow, fast = (PlayHysteresis(35e3, 0.5, 8, 5e3) for _ in range(2))
    at_corners_slow, at_corners_fast = [], []
    for a, b in zip(path, path[1:]):
        for P in np.linspace(a, b, 500)[1:].tolist():
            slow.update(P)
        at_corners_slow.append(slow.output)
        fast.update(b)  # the same path in one sample per leg
        at_corners_fast.append(fast.output)
    assert at_corners_slow == pytest.approx(at_corners_fast, rel=0, abs=1e-9)


def test_loop_is_asymmetric():
    params = dataclasses.replace(BARE, friction_coulomb=0.0, friction_static=0.0)
    plant = plant_at_rest(params)
    rise = ramp(plant, P_MIN, P_MAX)
    fall = ramp(plant, P_MAX, P_MIN)
    mid = 0.5 * (P_MIN + P_MAX)
    below = mid - np.interp(mid, rise[:, 0], rise[:, 2])  # how far the ascending branch lags
    above = np.interp(mid, fall[::-1, 0], fall[::-1, 2]) - mid  # ... the descending one leads
    assert above > 1.2 * below > 0.0


# --- guide friction ---------------------------------------------------------------------


def test_static_friction_holds_the_joint_under_a_small_force():
    plant = plant_at_rest(BARE)
    x0 = plant.x
    for _ in range(100):
        plant.step(P_MIN, 0.9 * BARE.friction_static, DT)
    assert plant.x == x0 and plant.v == 0.0


def test_a_force_above_static_friction_moves_the_joint():
    plant = plant_at_rest(BARE)
    x0 = plant.x
    for _ in range(100):
        plant.step(P_MIN, 1.1 * BARE.friction_static, DT)
    assert plant.x > x0


# --- valve flow -------------------------------------------------------------------------


@pytest.mark.parametrize("p_from, p_to", [(P_MIN, P_MAX), (P_MAX, P_MIN)])
def test_flow_bounds_the_muscle_pressure_rate(p_from, p_to):
    plant = HystereticPlant(BARE)
    plant.reset(plant.equilibrium(P_MIN))
    while plant.pressure != p_from:
        plant.step(p_from, 0.0, DT)
    bound = plant.fill_rate if p_to > p_from else plant.exhaust_rate
    rates, bounds = [], []
    for _ in range(1000):
        before = plant.pressure
        plant.step(p_to, 0.0, DT)
        rates.append(abs(plant.pressure - before) / DT)
        bounds.append(bound(before))
    assert all(r <= b * (1 + 1e-12) for r, b in zip(rates, bounds))
    assert max(r / b for r, b in zip(rates, bounds)) > 0.95  # the limit binds on this step
    assert plant.pressure == p_to


def test_fill_and_exhaust_take_different_times():
    plant = HystereticPlant(BARE)
    plant.reset(plant.equilibrium(P_MIN))
    times = []
    for target in (400e3, P_MIN):
        k = 0
        while plant.pressure != target:
            plant.step(target, 0.0, DT)
            k += 1
        times.append(k * DT)
    print(f"\nfill 5 -> 400 kPa {times[0] * 1e3:.0f} ms, exhaust 400 -> 5 kPa "
          f"{times[1] * 1e3:.0f} ms")
    assert abs(times[0] - times[1]) > 0.2 * min(times)


# --- drift ------------------------------------------------------------------------------


def drifts(params: HystereticParams, seconds: float, every: float = 1.0) -> np.ndarray:
    plant = HystereticPlant(params)
    return np.array([plant.drift(t) for t in np.arange(0.0, seconds, every)])


def test_drift_is_seeded_and_reproducible():
    a = drifts(HystereticParams(drift_seed=3), 600.0)
    assert np.array_equal(a, drifts(HystereticParams(drift_seed=3), 600.0))
    assert not np.allclose(a, drifts(HystereticParams(drift_seed=4), 600.0))


def test_drift_over_ten_minutes_is_within_its_stated_amount_and_slow():
    params = HystereticParams()
    d = drifts(params, 600.0)
    bound = np.array([params.drift_F1, params.drift_K])
    print(f"\ndrift over 10 min: F1 {100 * np.max(np.abs(d[:, 0])):.2f} %, "
          f"K {100 * np.max(np.abs(d[:, 1])):.2f} % (bound {100 * bound[0]:.0f} %)")
    assert np.all(np.abs(d) <= bound) and np.all(np.max(np.abs(d), axis=0) > 0.1 * bound)
    assert np.max(np.abs(np.diff(d, axis=0))) < 1e-3  # per second: slow


def test_drift_changes_the_plant():
    plant, still = (HystereticPlant(dataclasses.replace(BARE, drift_F1=f, drift_K=f))
                    for f in (0.05, 0.0))
    for p in (plant, still):
        p.reset(p.equilibrium(P_MIN))
        for _ in range(60000):
            p.step(300e3, 0.0, DT)
    assert abs(plant.x - still.x) > 1e-4


# --- patient ----------------------------------------------------------------------------


def voluntary(seed: int, seconds: float = 60.0) -> np.ndarray:
    plant = HystereticPlant(HystereticParams(patient_seed=seed))
    return np.array([plant.voluntary_force(t) for t in np.arange(0.0, seconds, 0.01)])


def test_patient_force_is_seeded_and_reproducible():
    assert np.array_equal(voluntary(1), voluntary(1))
    assert not np.allclose(voluntary(1), voluntary(2))


def test_patient_force_is_slow_and_of_its_stated_size():
    f = voluntary(0, 600.0)
    sigma = HystereticParams().patient_force
    assert 0.5 * sigma < np.std(f) < 1.5 * sigma
    assert np.max(np.abs(np.diff(f))) / 0.01 < 20 * sigma  # no jumps: < 20 sigma per second


def test_patient_moves_with_the_joint():
    light, heavy = (HystereticPlant(dataclasses.replace(BARE, patient_mass=m))
                    for m in (0.0, 29.5))
    for p in (light, heavy):
        p.reset(p.equilibrium(P_MIN))
        for _ in range(20):
            p.step(300e3, 0.0, DT)
    assert heavy.x < light.x  # more mass, slower rise


# --- stepping ---------------------------------------------------------------------------


def open_loop(params: RigParams, commands: list, sub: int = 1) -> np.ndarray:
    """Return x at the end of each command period, simulated at ``dt / sub``."""
    rig = SimRig(dataclasses.replace(params, dt=params.dt / sub))
    x = np.empty(len(commands))
    for k, u in enumerate(commands):
        rig.command(u)
        for _ in range(sub):
            rig.step()
        x[k] = rig.x
    return x


@pytest.mark.slow  # 400 000 plant steps: bench_plant_v2.py's figure, with its bound
def test_converges_to_a_much_finer_step():
    params = v2_rig()
    n = 4000  # more than a period of the sine (its whole range), and the step
    cmds = [205e3 + 200e3 * math.sin(2 * math.pi * 0.3 * k * DT) for k in range(n)]
    cmds[3000:3400] = [P_MAX] * 400  # a step the flow limits
    x = open_loop(params, cmds)
    x_fine = open_loop(params, cmds, 100)
    error = float(np.max(np.abs(x - x_fine)))
    print(f"\nv2 at dt vs dt/100: max |dx| = {error * 1e6:.3f} um")
    assert error < 5e-6  # well inside the sensor's 37 um quantum


def test_full_range_pressure_staircase_stays_physical():
    rig = SimRig(v2_rig())
    levels = [P_MIN + i * 49.5e3 for i in range(11)]
    plant = rig.params.plant
    for level in levels + levels[::-1] + [P_MAX, P_MIN] * 3:
        for _ in range(300):
            rig.command(level)
            rig.step()
            assert plant.x_min <= rig.x <= plant.x_max and abs(rig.v) < 1.0
            assert 0.0 <= rig._plant.pressure <= plant.supply_pressure


def test_with_every_addition_off_it_is_v1():
    off = HystereticParams(
        hysteresis_width=0.0, friction_coulomb=0.0, friction_static=0.0, friction_viscous=0.0,
        fill_conductance=1e-3, exhaust_conductance=1e-3, drift_F1=0.0, drift_K=0.0,
        patient_mass=0.0, patient_stiffness=0.0, patient_damping=0.0, patient_force=0.0)
    v2, v1 = HystereticPlant(off), Plant(PlantParams())
    v2.reset(0.0)
    for k in range(3000):
        P = 205e3 + 200e3 * math.sin(2 * math.pi * 0.3 * k * DT)
        v2.step(P, -2.0, DT)
        v1.step(P, -2.0, DT)
        assert (v2.x, v2.v) == (v1.x, v1.v)
