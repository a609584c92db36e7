"""The benchmark's and the tuner's contracts (small runs; the full ones are benchmarks)."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from pma_epsmc import cli
from pma_epsmc.control.laws import REGISTRY
from pma_epsmc.experiments.bench import robustness, ROBUSTNESS_METRICS, ROBUSTNESS_REFERENCES
from pma_epsmc.experiments.family import load_family
from pma_epsmc.experiments.parallel import worker_pool
from pma_epsmc.experiments.scenarios import (
    Recovery,
    recovery_metrics,
    steady_start,
    track,
    tracking_metrics,
)
from pma_epsmc.experiments.tune import (
    cost,
    family_cost,
    fast_cost,
    nelder_mead_bounded,
    qmc_nelder_mead,
    rig_cost,
    tune_one,
    TuneSettings,
)
from pma_epsmc.params.files import SOURCE_ROOT
from pma_epsmc.params.shipped import (
    FAMILY_FILE,
    GAINS_FILE,
    load_gains,
    load_model,
    MODEL_FILE,
    NOMINAL_GAINS_FILE,
    save_gains,
)
from pma_epsmc.sim.rig import RigParams


def test_shipped_gains_cover_every_law():
    gains = load_gains()
    assert set(gains) == set(REGISTRY)
    for name, g in gains.items():
        assert isinstance(g, REGISTRY[name].Gains)


def test_shipped_epsmc_is_the_extended_law_and_the_nominal_gains_the_papers():
    assert load_gains()["epsmc"].disturbance == "eso"
    assert load_gains(None, NOMINAL_GAINS_FILE)["epsmc"].disturbance == "none"


def test_optimiser_finds_minimum_of_a_bowl_within_budget():
    rng = np.random.default_rng(0)
    lo, hi = np.full(3, -5.0), np.full(3, 5.0)
    target = np.array([1.0, -2.0, 0.5])
    calls = []

    def f(z):
        calls.append(z)
        return float(np.sum((z - target) ** 2))

    best, value, history = nelder_mead_bounded(f, lo, hi, 150, rng, np.zeros(3))
    assert len(calls) == 150 == len(history)
    assert value < 1e-3 and np.allclose(best, target, atol=0.05)


def test_optimiser_stays_inside_bounds():
    rng = np.random.default_rng(1)
    seen = []

    def f(z):
        seen.append(z)
        return float(-z.sum())  # pushes every coordinate to its upper bound

    nelder_mead_bounded(f, np.zeros(2), np.ones(2), 60, rng)
    assert np.all(np.array(seen) >= 0.0) and np.all(np.array(seen) <= 1.0)


def test_scipy_optimiser_finds_minimum_of_a_bowl_with_exactly_its_budget():
    lo, hi = np.full(3, -5.0), np.full(3, 5.0)
    target = np.array([1.0, -2.0, 0.5])
    batches = []

    def fs(points):
        batches.append(len(points))
        return [float(np.sum((z - target) ** 2)) for z in points]

    best, value, history = qmc_nelder_mead(fs, lo, hi, 150, 0, np.zeros(3))
    assert sum(batches) == 150 == len(history)
    assert batches[0] == 150 // 4  # the design is one batch (run in parallel)
    assert value == min(history) < 1e-3 and np.allclose(best, target, atol=0.05)


def test_scipy_optimiser_stays_inside_bounds():
    seen = []

    def fs(points):
        seen.extend(points)
        return [float(-z.sum()) for z in points]  # pushes every coordinate to its upper bound

    best, _, _ = qmc_nelder_mead(fs, np.zeros(2), np.ones(2), 60, 1)
    assert np.all(np.array(seen) >= 0.0) and np.all(np.array(seen) <= 1.0)
    assert np.allclose(best, 1.0, atol=1e-3)


def test_scipy_optimiser_is_seeded():
    def fs(points):
        return [float(np.sum(np.cos(3.0 * z))) for z in points]

    runs = [qmc_nelder_mead(fs, np.zeros(2), np.ones(2), 40, seed)[2] for seed in (3, 3, 4)]
    assert runs[0] == runs[1] != runs[2]


def test_family_cost_is_the_mean_plus_the_weighted_mean_of_the_worst_quarter():
    costs = [3.0, 1.0, 8.0, 2.0, 5.0, 7.0, 4.0, 6.0]
    settings = TuneSettings(tail_weight=0.5, tail_level=0.75)
    assert family_cost(costs, settings) == pytest.approx(4.5 + 0.5 * (8.0 + 7.0) / 2)


@pytest.mark.parametrize("costs, level, tail", [
    ([9.0, 6.0], 0.75, 9.0),  # 1 - level of 2 rigs is half a rig: the worst one
    ([9.0, 6.0, 1.0, 2.0, 8.0, 7.0, 3.0, 4.0], 0.9, 9.0),
    ([9.0, 6.0, 1.0, 2.0], 0.5, 7.5),
])
def test_family_cost_tail_has_at_least_the_worst_rig(costs, level, tail):
    settings = TuneSettings(tail_weight=1.0, tail_level=level)
    assert family_cost(costs, settings) == pytest.approx(np.mean(costs) + tail)


@pytest.mark.parametrize("corners, excess", [
    ([], 0.0),
    ([0.005, 0.02], 0.0),  # below or at the cap: a corner adds nothing
    ([0.05, 0.01, 1.02], 0.03 + 1.0),  # above it: its excess over the cap
])
def test_family_cost_holds_the_corners_under_the_cap(corners, excess):
    costs = [1e-3, 2e-3, 3e-3, 4e-3]  # the drawn rigs: mean 2.5e-3, worst quarter 4e-3
    settings = TuneSettings(tail_weight=1.0, tail_level=0.75, corner_cap=0.02)
    assert family_cost(costs, settings, corners) == pytest.approx(2.5e-3 + 4e-3 + excess)


@pytest.mark.parametrize("optimise", [
    lambda f, lo, hi, x0, also: nelder_mead_bounded(
        lambda z: f([z])[0], lo, hi, 20, np.random.default_rng(0), x0, also),
    lambda f, lo, hi, x0, also: qmc_nelder_mead(f, lo, hi, 20, 0, x0, also),
])
def test_optimisers_evaluate_the_start_then_the_extra_starts_first(optimise):
    seen = []

    def fs(points):
        seen.extend(points)
        return [float(np.sum(z ** 2)) for z in points]

    lo, hi = np.zeros(2), np.ones(2)
    x0, also = np.array([0.5, 0.5]), [np.array([0.2, 0.9]), np.array([3.0, 0.1])]
    _, _, history = optimise(fs, lo, hi, x0, also)
    assert np.allclose(seen[:3], [x0, also[0], [1.0, 0.1]])  # clipped to the box
    assert history[:3] == pytest.approx([0.5, 0.85, 1.01])


def test_tuning_over_a_family_evaluates_the_extra_start_and_caps_the_corners():
    settings = TuneSettings(budget=4, optimiser="scipy", corner_cap=0.02)
    rigs = [RigParams(seed=1), RigParams(seed=2)]
    corners = [RigParams(seed=3)]
    start = REGISTRY["pid"].Gains()
    other = dataclasses.replace(start, Kp=2.0 * start.Kp)

    def mapper(_, tasks):  # a rig's cost: from its gains' Kp, 0.03 m more on the corner
        return [g.Kp / start.Kp * 1e-3 + (0.03 if rig is corners[0] else 0.0)
                for _, g, _, rig, _ in tasks]

    _, _, history = tune_one("pid", start, load_model(), RigParams(), settings, rigs, mapper,
                             corners=corners, also=[other])
    assert history[:2] == pytest.approx([1e-3 + 1e-3 + 0.01 + 1e-3, 2e-3 + 2e-3 + 0.01 + 2e-3])


def test_family_cost_without_tail_weight_is_the_mean():
    assert family_cost([1.0, 2.0, 6.0], TuneSettings(tail_weight=0.0)) == pytest.approx(3.0)


def test_cost_penalises_only_overshoot_beyond_limit():
    settings = TuneSettings()
    track_m = {"mean_abs_error_m": 1e-4, "max_error_m": 2e-4, "chattering_index": 1.0}
    below = cost(track_m, {"overshoot_m": 0.5 * settings.overshoot_limit}, settings)
    above = cost(track_m, {"overshoot_m": settings.overshoot_limit + 1e-3}, settings)
    assert below == pytest.approx(1e-4 + settings.w_max * 2e-4)
    assert above == pytest.approx(below + settings.w_overshoot * 1e-3)


def test_cost_adds_the_trip_penalty_for_each_run_that_tripped():
    settings = TuneSettings()
    track_m = {"mean_abs_error_m": 1e-4, "max_error_m": 2e-4, "chattering_index": 1.0}
    calm = cost(track_m, {"overshoot_m": 0.0}, settings)
    assert cost(track_m, {"overshoot_m": 0.0}, settings, 1) == pytest.approx(
        calm + settings.w_trip)
    assert cost(track_m, {"overshoot_m": 0.0}, settings, 2) == pytest.approx(
        calm + 2 * settings.w_trip)
    assert settings.w_trip >= 1.0  # as bad as a diverged run: no stable run costs that


#: SMC's boundary layer as the first tuning over the corners left it: from rest it trips
#: the oscillation supervisor on the nominal rig (BENCHMARKS.md section 14).
TRIPPING_SMC_PHI = 0.00365215


def test_gains_that_trip_the_oscillation_supervisor_pay_the_penalty():
    gains = dataclasses.replace(load_gains()["smc"], phi=TRIPPING_SMC_PHI)
    task = ("smc", gains, load_model(), RigParams())
    settings = TuneSettings()
    penalised = rig_cost((*task, settings))
    plain = rig_cost((*task, dataclasses.replace(settings, w_trip=0.0)))
    assert plain < 0.1  # finite and small without the penalty: the trip is what costs
    # one to all three runs: tracking, hold and release, the fast sine
    runs_tripped = (penalised - plain) / settings.w_trip
    assert round(runs_tripped) in (1, 2, 3) and runs_tripped == pytest.approx(round(runs_tripped))


def test_the_shipped_gains_pay_no_trip_penalty():
    settings = TuneSettings()
    for name in REGISTRY:
        task = (name, load_gains()[name], load_model(), RigParams())
        assert rig_cost((*task, settings)) == rig_cost(
            (*task, dataclasses.replace(settings, w_trip=0.0))), name


def test_cost_of_a_diverged_run_is_large_and_finite():
    bad = {"mean_abs_error_m": math.inf, "max_error_m": math.inf, "chattering_index": 1.0}
    assert cost(bad, {"overshoot_m": 0.0}, TuneSettings()) == 1.0


@pytest.mark.parametrize("fast_error", [math.inf, math.nan, 5.0001e-3, 0.05])
def test_a_fast_run_that_lost_the_reference_costs_as_a_lost_run(fast_error):
    settings = TuneSettings()
    track_m = {"mean_abs_error_m": 1e-4, "max_error_m": 2e-4, "chattering_index": 1.0}
    plain = cost(track_m, {"overshoot_m": 0.0}, settings)
    lost = cost(track_m, {"overshoot_m": 0.0}, settings, fast={"max_error_m": fast_error})
    assert lost == pytest.approx(plain + 1.0)


def test_a_tracked_fast_run_adds_its_weighted_max_error():
    settings = TuneSettings()
    assert settings.w_fast > 0.0
    track_m = {"mean_abs_error_m": 1e-4, "max_error_m": 2e-4, "chattering_index": 1.0}
    plain = cost(track_m, {"overshoot_m": 0.0}, settings)
    for error in (1e-3, settings.fast_lost_above):
        assert fast_cost({"max_error_m": error}, settings) == pytest.approx(
            settings.w_fast * error)
        assert cost(track_m, {"overshoot_m": 0.0}, settings, fast={"max_error_m": error}) == (
            pytest.approx(plain + settings.w_fast * error))


#: SMC's robust gains before the tuning had a fast run (commit 0348d86): on the family's
#: first corner (weak, stiff, 2 kg, slowest valve) they track the paper's 0.3 Hz reference
#: but lose the 1 Hz sine (7 mm steady MaxERROR; BENCHMARKS.md section 14).
SMC_LOSING_1HZ = {"lam": 30.7247, "k": 2.55816, "phi": 0.0832604, "anti_windup": "conditional"}


def test_a_law_that_loses_the_fast_sine_on_a_rig_pays_a_lost_run():
    rig = load_family(SOURCE_ROOT / FAMILY_FILE).corner_rigs(TuneSettings.noise_seed)[0]
    gains = dataclasses.replace(REGISTRY["smc"].Gains(), **SMC_LOSING_1HZ)
    task = ("smc", gains, load_model(), rig)
    settings = TuneSettings()
    without = rig_cost((*task, dataclasses.replace(settings, w_fast=0.0)))
    assert without < 0.1
    assert rig_cost((*task, settings)) - without >= 1.0


def test_without_the_fast_run_the_nominal_cost_is_what_the_nominal_gains_file_records():
    # The nominal tuning (w_fast 0, w_trip 0) still costs the nominal gains as when they were
    # tuned: each law's "cost A -> B" line, B at the file's 4 decimals (mm-equivalent).
    text = (SOURCE_ROOT / NOMINAL_GAINS_FILE).read_text()
    line = re.compile(r"^# (\w+): cost \S+ -> (\S+) mm", re.M)
    recorded = {m[1]: float(m[2]) for m in line.finditer(text)}
    assert set(recorded) == set(REGISTRY)
    settings = TuneSettings(w_fast=0.0, w_trip=0.0)
    rig = RigParams(seed=settings.noise_seed)
    for name, gains in load_gains(NOMINAL_GAINS_FILE).items():
        value = rig_cost((name, gains, load_model(), rig, settings))
        assert value * 1e3 == pytest.approx(recorded[name], abs=5e-5), name
        with_fast = rig_cost((name, gains, load_model(), rig, TuneSettings(w_trip=0.0)))
        assert with_fast > value, name  # the fast run is what w_fast 0 leaves out


def test_recovery_metrics_measure_overshoot_past_reference():
    rec = Recovery(t_hold=1.0, hold_duration=1.0, window=1.0)
    trace = track("pid", load_gains()["pid"], load_model(), RigParams(), 3.0,
                  event=rec.event())
    held = trace.window(1.01, 2.0)
    assert np.ptp(held.x) < 1e-9  # held still
    m = recovery_metrics(trace, rec)
    after = trace.window(2.0, 3.0)
    e0 = after.xd[0] - after.x[0]  # the error at release
    # Past the reference: the error has turned to the other sign than at release.
    past = [abs(x - xd) for x, xd in zip(after.x, after.xd) if (xd - x) * e0 < 0.0]
    assert past and max(past) > 1e-4  # the PID passes the reference (0.2 mm): not vacuous
    assert m["overshoot_m"] == pytest.approx(max(past))


@pytest.mark.slow  # a whole pma-epsmc tune run
def test_tune_smoke_writes_loadable_gains(tmp_path, capsys):
    out = tmp_path / "gains.yaml"
    assert cli.main(["tune", "--budget", "4", "--only", "pid", "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Tuned by pma-epsmc tune")
    gains = load_gains(out)
    assert set(gains) == set(REGISTRY)


@pytest.mark.slow  # a whole pma-epsmc tune run
def test_tune_header_names_the_rig_model_and_start_it_tuned_on(tmp_path):
    out = tmp_path / "gains.yaml"
    assert cli.main(["tune", "--budget", "4", "--only", "pid", "--start", GAINS_FILE,
                     "--out", str(out)]) == 0
    assert (f"rig pma-bench-v1 (default), model {MODEL_FILE}, start {GAINS_FILE}\n"
            in out.read_text())


@pytest.mark.slow  # a whole pma-epsmc tune run
def test_tune_of_some_laws_keeps_the_cost_lines_of_the_others(tmp_path):
    out = tmp_path / "gains.yaml"
    save_gains(out, load_gains(), "Tuned before\nepsmc: cost 2 -> 1 mm-equivalent\n"
                                  "pid: cost 9 -> 8 mm-equivalent")
    assert cli.main(["tune", "--budget", "4", "--only", "pid", "--out", str(out)]) == 0
    text = out.read_text()
    assert "# epsmc: cost 2 -> 1 mm-equivalent\n" in text
    assert "pid: cost 9" not in text and text.count("# pid: cost ") == 1


@pytest.mark.slow  # a whole tune --family run
def test_tune_family_smoke_writes_loadable_gains_tuned_over_the_family(tmp_path, capsys):
    out = tmp_path / "gains.yaml"
    assert cli.main(["tune", "--family", "--samples", "2", "--budget", "4", "--only", "pid",
                     "--jobs", "1", "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Tuned by pma-epsmc tune --family")
    assert "same 2 rigs drawn with seed 1000 from family pma-bench-v1" in text
    assert "optimiser scipy" in text
    assert "pid: 4/4 evaluations" in capsys.readouterr().err  # progress
    assert set(load_gains(out)) == set(REGISTRY)


@pytest.mark.slow  # a tuning over two rigs and their costs
def test_tuning_over_a_family_costs_each_gain_vector_over_the_same_rigs():
    settings = TuneSettings(budget=4, duration=5.0, optimiser="scipy")
    rigs = load_family(SOURCE_ROOT / FAMILY_FILE).draw(2, 9)
    start, model = REGISTRY["pid"].Gains(), load_model()
    _, _, history = tune_one("pid", start, model, RigParams(), settings, rigs)
    each = [rig_cost(("pid", start, model, rig, settings)) for rig in rigs]
    assert len(history) == 4
    assert history[0] == family_cost(each, settings)  # the start is the first point


@pytest.mark.slow  # starts worker processes
def test_runs_in_worker_processes_give_what_runs_in_this_one():
    rigs = load_family(SOURCE_ROOT / FAMILY_FILE).draw(2, 2)
    args = (load_gains(), load_model(), rigs, ["pid"], 4.0)
    here = robustness(*args)
    with worker_pool(2) as mapper:
        there = robustness(*args, mapper=mapper)
    assert here == there


@pytest.mark.slow  # the whole benchmark (27 runs) and its 13 figures
def test_bench_json_has_the_documented_shape(tmp_path):
    out = tmp_path / "bench.json"
    figs = tmp_path / "figs"
    assert cli.main(["bench", "--duration", "10", "--quiet", "--json", str(out),
                     "--figures", str(figs)]) == 0
    data = json.loads(out.read_text())
    names = set(REGISTRY)
    assert set(data["table2"]) == names
    assert set(data["table3"]) == {"0.5", "1.0", "1.5"}
    assert all(set(v) == names for v in data["table3"].values())
    assert set(data["recovery"]) == names
    for row in data["table2"].values():
        assert {"max_error_m", "mean_abs_error_m", "chattering_index"} <= set(row)
        assert 0.0 < row["mean_abs_error_m"] <= row["max_error_m"] < 2e-3  # tracks (mm)
    for row in data["recovery"].values():
        assert {"overshoot_m", "peak_speed_m_s"} <= set(row)
        assert row["overshoot_m"] >= 0.0 and row["peak_speed_m_s"] > 0.0
    # The numbers are the experiments' own, with the nominally tuned gains (the paper's
    # reproduction, not the shipped robust ones): one row recomputed directly.
    trace = track("epsmc", load_gains(None, NOMINAL_GAINS_FILE)["epsmc"], load_model(),
                  RigParams(), 10.0)
    assert data["table2"]["epsmc"] == pytest.approx(
        tracking_metrics(trace, steady_start()), rel=0, abs=0)
    assert (figs / "fig4-5_controllers_tracking.png").stat().st_size > 10_000


@pytest.mark.slow  # the family benchmark and its figures
def test_bench_family_json_has_the_documented_shape(tmp_path):
    out = tmp_path / "bench.json"
    figs = tmp_path / "figs"
    assert cli.main(["bench", "--family", "--samples", "2", "--seed", "5", "--duration", "5",
                     "--only", "epsmc", "pid", "--jobs", "1", "--quiet", "--json", str(out),
                     "--figures", str(figs)]) == 0
    data = json.loads(out.read_text())
    names = {"epsmc", "pid"}
    assert set(data["robustness"]) == set(ROBUSTNESS_REFERENCES) >= {"paper"}
    assert len(ROBUSTNESS_REFERENCES) >= 4
    for by_law in data["robustness"].values():
        assert set(by_law) == names
        for row in by_law.values():
            assert set(row) == {*ROBUSTNESS_METRICS, "diverged"}
            assert isinstance(row["diverged"], int) and 0 <= row["diverged"] <= 2
            for metric in ROBUSTNESS_METRICS:
                spread = row[metric]
                assert set(spread) == {"median", "p90", "worst"}
                assert 0.0 < spread["median"] <= spread["p90"] <= spread["worst"] < math.inf
    for label in ("nominal", "shipped"):
        tables = data["tables"][label]
        assert set(tables["table2"]) == names and set(tables["table3"]) == {"0.5", "1.0", "1.5"}
    assert data["family"]["samples"] == 2 and data["family"]["seed"] == 5
    # The worst is the worse of the two rigs' own runs, with the shipped gains.
    rigs = load_family(SOURCE_ROOT / FAMILY_FILE).draw(2, 5)
    direct = [tracking_metrics(track("epsmc", load_gains()["epsmc"], load_model(), rig, 5.0),
                               steady_start()) for rig in rigs]
    assert data["robustness"]["paper"]["epsmc"]["max_error_m"]["worst"] == max(
        d["max_error_m"] for d in direct)
    assert sorted(p.name for p in figs.iterdir()) == sorted(
        f"robustness_{ref}.png" for ref in ROBUSTNESS_REFERENCES)


def test_bench_rejects_runs_shorter_than_the_recovery_experiment():
    with pytest.raises(SystemExit):
        cli.main(["bench", "--duration", "5", "--quiet", "--no-figures"])


def test_cli_without_command_prints_help(capsys):
    assert cli.main([]) == 2
    assert "bench" in capsys.readouterr().out


def test_cli_unknown_command_is_an_error():
    with pytest.raises(SystemExit):
        cli.main(["frobnicate"])


def test_epsmc_with_the_observer_searches_its_bandwidth_the_paper_law_not():
    epsmc = REGISTRY["epsmc"]
    paper = epsmc.Gains()
    extended = epsmc.Gains(disturbance="eso")
    assert epsmc.searched(paper) == epsmc.search
    assert epsmc.searched(extended) == epsmc.search + ("eso_bandwidth_hz",)


def test_smc_searches_its_boundary_layer_and_integral_only_where_switched_on():
    smc = REGISTRY["smc"]
    assert smc.searched(smc.Gains()) == smc.search  # phi = lam_i = 0: the conventional SMC
    assert smc.searched(smc.Gains(phi=0.03, lam_i=500.0)) == smc.search + ("phi", "lam_i")


def test_tune_varies_the_gain_a_selected_variant_brings():
    seen = []

    def fake_mapper(fn, tasks):
        tasks = list(tasks)
        seen.extend(t[1].eso_bandwidth_hz for t in tasks)
        return [1e-3] * len(tasks)

    start = REGISTRY["epsmc"].Gains(disturbance="eso")
    tune_one("epsmc", start, load_model(), RigParams(), TuneSettings(budget=8), None,
             fake_mapper)
    assert len(set(seen)) > 1
