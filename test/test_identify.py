"""``pma-epsmc identify``: excitation, least-squares fit, validation and the command."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pma_epsmc.cli import main
from pma_epsmc.control.model import PmaModel
from pma_epsmc.experiments.identify import (
    Excitation,
    experiment,
    fit,
    FitOptions,
    IdData,
    lowpass,
    nrmse_fit,
    simulate,
)
from pma_epsmc.sim.rig import RigParams, SimRig

DT = 1e-3
M_EFF = 116.0
#: A plant of exactly the model's structure, with effective-model-like values.
TRUE = PmaModel(
    M=M_EFF, K0=32700.0, K1=-0.03, F0=M_EFF * 9.81 - 2.91e-3 * 5e3, F1=2.91e-3,
    B0i=4200.0, B1i=5e-3, B0d=3000.0, B1d=-4e-3,
)
BASE_TERMS = ("M", "K0", "F0", "B0i", "B0d")
PRESSURE_TERMS = (("K1", "K0"), ("B1i", "B0i"), ("B1d", "B0d"))
EXCITATION = Excitation(duration=20.0)


def _synthetic(noise: float = 0.0, quantum: float = 0.0, u=None) -> IdData:
    """Commanded pressure and measured position of the structure-matched plant."""
    u = EXCITATION.commands(DT) if u is None else u
    y = simulate(TRUE, u, DT, 0.0, 0.0)
    y = y + noise * np.random.default_rng(3).standard_normal(len(y))
    if quantum:
        y = np.round(y / quantum) * quantum
    return IdData(t=np.arange(len(u)) * DT, u=u, y=y, dt=DT, source="synthetic")


@pytest.fixture(scope="module")
def clean_fit():
    """Fit of noise-free structure-matched data, with a wide smoothing band."""
    return fit(_synthetic(), TRUE.F1, FitOptions(cutoff_hz=40.0))


@pytest.fixture(scope="module")
def noisy_fit():
    """Fit of structure-matched data with the rig's sensor noise and quantisation."""
    return fit(_synthetic(noise=2e-5, quantum=0.150 / 4096), TRUE.F1)


@pytest.fixture(scope="module")
def rig_fit():
    """Fit of a short excitation experiment on the nominal simulated rig."""
    data = experiment(SimRig(RigParams()), EXCITATION)
    return fit(data, 2.91e-3)


def test_recovers_parameters_from_noise_free_data(clean_fit):
    """Noise-free data of the model structure give its parameters back."""
    model, _ = clean_fit
    for name in BASE_TERMS + tuple(p for p, _ in PRESSURE_TERMS):
        assert getattr(model, name) == pytest.approx(getattr(TRUE, name), rel=5e-3), name


def test_noise_and_quantisation_change_parameters_by_a_few_percent(noisy_fit):
    """Sensor noise and ADC steps move the parameters by a few percent at most."""
    model, _ = noisy_fit
    for name in BASE_TERMS:
        assert getattr(model, name) == pytest.approx(getattr(TRUE, name), rel=0.03), name
    top = EXCITATION.p_high
    for slope, base in PRESSURE_TERMS:
        # the pressure-dependent part at the top of the band, relative to the base term
        deviation = abs(getattr(model, slope) - getattr(TRUE, slope)) * top
        assert deviation < 0.03 * abs(getattr(TRUE, base)), slope


def test_scale_is_fixed_by_the_declared_f1(noisy_fit):
    """F1 is the declared reference; M scales with it."""
    model, _ = noisy_fit
    assert model.F1 == TRUE.F1
    other, _ = fit(_synthetic(noise=2e-5, quantum=0.150 / 4096), 2.5e-3)
    assert other.F1 == 2.5e-3
    assert other.M / model.M == pytest.approx(2.5e-3 / TRUE.F1)


def test_control_terms_do_not_depend_on_the_scale(noisy_fit):
    """The law's f and b (eq. 7-8) are the same for any declared F1."""
    model, _ = noisy_fit
    other, _ = fit(_synthetic(noise=2e-5, quantum=0.150 / 4096), 1e-3)
    for x, v in ((0.0, 0.0), (0.01, 0.02), (0.02, -0.03)):
        for inflating in (True, False):
            assert other.f(x, v, inflating) == pytest.approx(model.f(x, v, inflating))
            assert other.b(x, v, inflating) == pytest.approx(model.b(x, v, inflating))


def test_validation_fit_is_near_perfect_when_the_structure_matches(noisy_fit):
    """Held-out simulation matches the data when the plant has the model's form."""
    _, report = noisy_fit
    assert report.fit_percent > 99.0
    assert report.n_validation == pytest.approx(0.3 * EXCITATION.duration / DT, rel=0.01)


def test_sim_rig_fit_on_held_out_data_is_high(rig_fit):
    """On the simulated rig the identified model predicts held-out data well."""
    _, report = rig_fit
    assert report.fit_percent > 95.0


def test_sim_rig_effective_mass_is_of_order_valve_lag_times_damping(rig_fit):
    """The valve lag is absorbed into an effective mass ~ tau_v B."""
    model, _ = rig_fit
    assert 30.0 < model.M < 300.0  # tau_v B = 0.04 s * 2900 N s/m = 116 kg
    assert 0.5 < model.K0 / 32700.0 < 2.0


def test_experiment_records_commands_and_samples_only():
    """The experiment sends the excitation and keeps what the rig measured."""
    class Recorder:
        """A rig with nothing but the rig API: position = 1e-6 m per period."""

        def __init__(self) -> None:
            self.t, self.k, self.sent = 0.0, 0, []

        def reset(self) -> None:
            self.t, self.k, self.sent = 0.0, 0, []

        def sample(self) -> float:
            return 1e-6 * self.k

        def command(self, p: float) -> None:
            self.sent.append(p)

        def step(self) -> None:
            self.k += 1
            self.t = self.k * DT

    rig = Recorder()
    excitation = Excitation(duration=2.0)
    data = experiment(rig, excitation)
    assert data.dt == pytest.approx(DT)
    np.testing.assert_allclose(data.u, excitation.commands(DT))
    np.testing.assert_allclose(rig.sent, data.u)
    np.testing.assert_allclose(data.y, 1e-6 * np.arange(1, len(data.u) + 1))


def test_excitation_stays_in_band_and_covers_it():
    """The command stays inside the pressure band and reaches both ends."""
    u = EXCITATION.commands(DT)
    band = EXCITATION.p_high - EXCITATION.p_low
    assert u.min() >= EXCITATION.p_low and u.max() <= EXCITATION.p_high
    assert u.min() < EXCITATION.p_low + 0.1 * band and u.max() > EXCITATION.p_high - 0.1 * band


def test_excitation_is_reproducible_per_seed():
    """One seed, one signal; another seed, another signal."""
    other = dataclasses.replace(EXCITATION, seed=1)
    np.testing.assert_array_equal(EXCITATION.commands(DT), EXCITATION.commands(DT))
    assert not np.allclose(EXCITATION.commands(DT), other.commands(DT))


def test_too_short_data_is_rejected():
    """A record too short for the smoothing and the fit is a clear error."""
    data = _synthetic()
    short = IdData(t=data.t[:300], u=data.u[:300], y=data.y[:300], dt=DT)
    with pytest.raises(ValueError, match="too little data"):
        fit(short)


def test_constant_pressure_is_rank_deficient():
    """Without pressure variation the regressors are collinear: a clear error."""
    data = _synthetic(noise=2e-5, u=np.full(5000, 1.0e5))
    with pytest.raises(ValueError, match="collinear|zero"):
        fit(data)


def test_lowpass_passes_slow_signals_and_halves_power_at_cutoff():
    """Unity gain well below the cut-off, -3 dB at it."""
    t = np.arange(4000) * DT
    for freq, gain in ((1.0, 1.0), (10.0, 1.0 / math.sqrt(2.0))):
        out = lowpass(np.sin(2.0 * math.pi * freq * t), 10.0, DT)
        assert np.max(np.abs(out)) == pytest.approx(gain, rel=0.01)


def test_nrmse_fit_is_100_for_a_perfect_and_0_for_the_mean_prediction():
    """The fit measure's two anchors."""
    y = np.sin(np.linspace(0.0, 6.0, 100))
    assert nrmse_fit(y, y) == pytest.approx(100.0)
    assert nrmse_fit(y, np.full_like(y, y.mean())) == pytest.approx(0.0)


@pytest.mark.slow  # a whole pma-epsmc identify run and its plot
def test_command_writes_a_loadable_model_with_fit_in_header(tmp_path, capsys):
    """``pma-epsmc identify`` writes a model file the controllers can load."""
    out, png = tmp_path / "model.yaml", tmp_path / "val.png"
    assert main(["identify", "--duration", "12", "--out", str(out), "--plot", str(png)]) == 0
    model = PmaModel.load(out)
    assert model.F1 == FitOptions().f1_reference
    assert "validation fit" in out.read_text().splitlines()[2]
    assert png.stat().st_size > 0
    assert str(out) in capsys.readouterr().err


@pytest.mark.slow  # two whole pma-epsmc identify runs
def test_a_rig_in_joint_units_gives_the_muscle_model(tmp_path):
    """Through a revolute transmission (rad on joint_state) identify fits the same model."""
    plain, revolute = tmp_path / "plain.yaml", tmp_path / "revolute.yaml"
    assert main(["identify", "--duration", "12", "--out", str(plain)]) == 0
    assert main(["identify", "--duration", "12", "--out", str(revolute),
                 "--joint", "kind=revolute", "--joint", "radius=0.025",
                 "--joint", "direction=-1", "--joint", "offset=0.01"]) == 0
    a, b = PmaModel.load(plain), PmaModel.load(revolute)
    for name in BASE_TERMS:
        assert getattr(b, name) == pytest.approx(getattr(a, name), rel=1e-6), name


def test_a_bad_joint_option_is_refused(capsys):
    """A misspelt transmission parameter stops identify before it excites anything."""
    assert main(["identify", "--joint", "radius"]) == 2
    assert main(["identify", "--joint", "radus=0.02"]) == 2
    assert "radus" in capsys.readouterr().err
