"""The simulated muscle: eq. 1-9 with the Serres et al. fit, stops, exact stepping."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pma_epsmc.sim.plant import damping, equilibrium, force, Plant, PlantParams, stiffness, update

P_MIN = 5.0e3
DEFAULT = PlantParams()
# Underdamped (K/m > (B/2m)^2): exercises the oscillatory branch of the stepper.
UNDERDAMPED = PlantParams(B_i=10.0, B_d_low=20.0, B0_d_high=20.0, B1_d_high=0.0)


def eq1_rest(P: float, load: float) -> float:
    """Eq. 1 at rest with the published fit, written out independently."""
    K = 32700.0 - 0.0321 * P if P < 314e3 else 17000.0 + 0.0179 * P
    return (-11.6 + 2.91e-3 * P - (0.30 + load) * 9.81) / K


def energy(plant: Plant, P: float) -> float:
    """Kinetic plus spring energy about the equilibrium at ``P`` (a Lyapunov function)."""
    p = plant.params
    m = p.mass + p.load
    xe = (force(P, p) - m * p.g) / stiffness(P, p)
    return 0.5 * m * plant.v**2 + 0.5 * stiffness(P, p) * (plant.x - xe) ** 2


def profile(t: float) -> float:
    """Pressure 5-420 kPa at 1.5 Hz: crosses both breakpoints and reverses the motion."""
    return P_MIN + 207.5e3 * (1.0 - math.cos(2.0 * math.pi * 1.5 * t))


def reference(params: PlantParams, x0: float, v0: float, P, t_end: float,
              method: str = "Radau"):
    """Return a tight solution of :func:`update` (dense output), Radau unless told."""
    sol = solve_ivp(
        lambda t, y: update(t, y, [P(t), 0.0], params),
        (0.0, t_end),
        [x0, v0],
        method=method,
        rtol=1e-11,
        atol=1e-14,
        dense_output=True,
    )
    assert sol.success
    return sol.sol


def run_profile(dt: float, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """Step the plant through :func:`profile`, each step given its Simpson-averaged pressure."""
    plant = Plant(DEFAULT, equilibrium(P_MIN, DEFAULT))
    n = int(round(t_end / dt))
    xs = np.empty(n)
    for i in range(n):
        t = i * dt
        plant.step((profile(t) + 4.0 * profile(t + 0.5 * dt) + profile(t + dt)) / 6.0, 0.0, dt)
        xs[i] = plant.x
    return dt * np.arange(1, n + 1), xs


@pytest.fixture(scope="module")
def profile_reference():
    return reference(DEFAULT, equilibrium(P_MIN, DEFAULT), 0.0, profile, 1.0)


def test_rest_at_p_min_unloaded_is_zero():
    # Found: (F(5 kPa) - 0.3 kg g) / K(5 kPa) = 0.0070 N / 32540 N/m = 0.22 um.
    assert abs(equilibrium(P_MIN, DEFAULT)) < 1e-6


@pytest.mark.parametrize("load", [0.0, 0.5, 1.0, 1.5])
@pytest.mark.parametrize("P", [5e3, 1e5, 2.5e5, 3.5e5, 4.2e5])
def test_steady_state_is_eq1_in_closed_form(P, load):
    plant = Plant(PlantParams(load=load))
    for _ in range(300):
        plant.step(P, 0.0, 0.01)
    assert plant.x == pytest.approx(eq1_rest(P, load), abs=1e-9)
    assert abs(plant.v) < 1e-9


@pytest.mark.parametrize("f_ext", [-40.0, 25.0])
def test_external_force_shifts_equilibrium_by_f_over_k(f_ext):
    P = 2e5
    shift = equilibrium(P, DEFAULT, f_ext) - equilibrium(P, DEFAULT)
    assert shift == pytest.approx(f_ext / stiffness(P, DEFAULT), rel=1e-12)


def test_loads_rest_below_zero():
    assert equilibrium(P_MIN, PlantParams(load=1.5)) == pytest.approx(eq1_rest(P_MIN, 1.5))
    assert eq1_rest(P_MIN, 1.5) < 0.0


@pytest.mark.parametrize(
    "P, v, inflating, expected",
    [
        (2e5, 0.01, False, 2900.0),
        (4e5, 0.01, False, 2900.0),
        (2e5, -0.01, True, 1570.0),
        (4e5, -0.01, True, 311.0 + 3.38e-3 * 4e5),
        (2e5, 0.0, True, 2900.0),
        (2e5, 0.0, False, 1570.0),
    ],
)
def test_damping_branch_follows_eq9(P, v, inflating, expected):
    assert damping(P, v, inflating, DEFAULT) == pytest.approx(expected)


@pytest.mark.parametrize("P", [1e5, 3.2e5, 4.5e5])
@pytest.mark.parametrize("v", [-0.02, 0.0, 0.03])
def test_update_is_eq1(P, v):
    x, f_ext, m = 0.01, 3.0, 0.3
    B = 2900.0 if v > 0 else damping(P, v, False, DEFAULT)
    a = (force(P, DEFAULT) - m * 9.81 + f_ext - B * v - stiffness(P, DEFAULT) * x) / m
    assert update(0.0, [x, v], [P, f_ext], DEFAULT) == pytest.approx([v, a])


def test_update_takes_python_control_params_dict():
    a = update(0.0, [0.0, 0.0], [P_MIN], {"load": 1.0})[1]
    assert a == pytest.approx((force(P_MIN, DEFAULT) - 1.3 * 9.81) / 1.3)


@pytest.mark.parametrize("dt", [1e-2, 1e-3])
def test_energy_never_increases_with_pressure_held(dt):
    P = 2e5
    plant = Plant(DEFAULT, x=0.0, v=0.08)
    e = [energy(plant, P)]
    for _ in range(int(1.0 / dt)):
        plant.step(P, 0.0, dt)
        e.append(energy(plant, P))
    assert np.all(np.diff(e) <= 1e-15 * e[0])
    assert e[-1] < 1e-6 * e[0]


def test_energy_lost_equals_damping_work():
    P, dt = 3.9e5, 2.5e-6
    plant = Plant(DEFAULT, x=0.048, v=0.1)  # above rest, going up: reverses (both branches)
    e0, work, v_prev = energy(plant, P), 0.0, plant.v
    b_prev = damping(P, v_prev, True, DEFAULT)
    for _ in range(80000):
        plant.step(P, 0.0, dt)
        b = damping(P, plant.v, plant.inflating, DEFAULT)
        work += 0.5 * dt * (b_prev * v_prev**2 + b * plant.v**2)
        v_prev, b_prev = plant.v, b
    assert e0 - energy(plant, P) == pytest.approx(work, rel=1e-4)


@pytest.mark.parametrize("params", [DEFAULT, UNDERDAMPED], ids=["overdamped", "underdamped"])
def test_held_pressure_step_is_exact_through_reversals(params):
    P, x0, v0, t_end = 2e5, 0.03, 0.12, 0.05  # above rest, going up: reverses
    plant = Plant(params, x0, v0)
    plant.step(P, 0.0, t_end)
    # explicit 8th order: 25 times quicker than Radau here, the two within 3e-13 m, 7e-10 m/s
    x_ref, v_ref = reference(params, x0, v0, lambda t: P, t_end, "DOP853")(t_end)
    assert plant.x == pytest.approx(x_ref, abs=1e-10)
    assert plant.v == pytest.approx(v_ref, abs=1e-8)


@pytest.mark.parametrize("n", [1, 37, 5000])
def test_held_pressure_result_is_independent_of_step_size(n):
    one = Plant(DEFAULT, 0.01, -0.05)
    one.step(3e5, 0.0, 0.05)
    many = Plant(DEFAULT, 0.01, -0.05)
    for _ in range(n):
        many.step(3e5, 0.0, 0.05 / n)
    assert many.x == pytest.approx(one.x, abs=1e-13)


@pytest.mark.parametrize("dt, tol", [(1e-2, 1e-4), (1e-3, 1e-6), (1e-4, 1e-8), (1e-5, 1e-10)])
def test_converges_to_fine_reference_on_pressure_profile(profile_reference, dt, tol):
    t, x = run_profile(dt, 1.0)
    assert np.max(np.abs(x - profile_reference(t)[0])) < tol


def test_convergence_is_second_order(profile_reference):
    errs = []
    for dt in (2e-3, 2e-4):
        t, x = run_profile(dt, 1.0)
        errs.append(np.max(np.abs(x - profile_reference(t)[0])))
    assert errs[0] / errs[1] > 50.0


def test_stable_and_monotone_at_10_ms_steps():
    plant = Plant(DEFAULT, equilibrium(P_MIN, DEFAULT))
    target = equilibrium(3e5, DEFAULT)
    xs = []
    for _ in range(300):
        plant.step(3e5, 0.0, 1e-2)
        xs.append(plant.x)
    assert np.all(np.diff(xs) >= 0.0) and xs[-1] <= target + 1e-15
    assert xs[-1] == pytest.approx(target, abs=1e-9)


def test_inflating_follows_velocity_sign():
    plant = Plant(DEFAULT)
    plant.step(3e5, 0.0, 0.01)
    rising = plant.inflating
    plant.step(P_MIN, 0.0, 0.01)
    assert rising and plant.v < 0.0 and not plant.inflating


def test_branch_is_held_at_zero_velocity():
    plant = Plant(DEFAULT)
    plant.reset(DEFAULT.x_max, 0.0, inflating=False)
    plant.step(5e5, 0.0, 0.01)  # pressed against the stop: stays at v = 0
    assert plant.v == 0.0 and not plant.inflating


@pytest.mark.parametrize("P, f_ext, stop", [(5e5, 0.0, "x_max"), (P_MIN, -400.0, "x_min")])
def test_stop_holds_the_muscle(P, f_ext, stop):
    plant = Plant(DEFAULT)
    for _ in range(100):
        plant.step(P, f_ext, 1e-2)
    assert plant.x == getattr(DEFAULT, stop) and plant.v == 0.0
    assert equilibrium(P, DEFAULT, f_ext) == getattr(DEFAULT, stop)


def test_stop_is_inelastic():
    plant = Plant(DEFAULT, DEFAULT.x_max - 2e-5, 0.5)
    plant.step(5e5, 0.0, 1e-3)
    assert plant.x == DEFAULT.x_max and plant.v == 0.0


def test_muscle_leaves_stop_when_force_reverses():
    plant = Plant(DEFAULT, DEFAULT.x_max)
    plant.step(2e5, 0.0, 1e-3)
    assert plant.x < DEFAULT.x_max and plant.v < 0.0


def test_reset_outside_stops_is_rejected():
    with pytest.raises(ValueError):
        Plant(DEFAULT, DEFAULT.x_max + 1e-3)


@pytest.mark.parametrize("P, dt", [(math.nan, 1e-3), (2e5, 0.0), (math.inf, 1e-3)])
def test_bad_step_is_rejected(P, dt):
    with pytest.raises(ValueError):
        Plant(DEFAULT).step(P, 0.0, dt)


@pytest.mark.parametrize(
    "override",
    [{"K1_high": -0.1}, {"K1_low": -0.2}, {"B1_d_high": -1.0}, {"mass": 0.0}],
)
def test_unphysical_fit_is_rejected(override):
    with pytest.raises(ValueError):
        PlantParams(**override)
