"""Families of rigs: seeded draws within the documented ranges, and the shipped family file."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pma_epsmc.experiments.family import Family, load_family, Variation
from pma_epsmc.params.files import SOURCE_ROOT
from pma_epsmc.params.shipped import FAMILY_FILE
from pma_epsmc.sim.rig import RigParams

SHIPPED = SOURCE_ROOT / FAMILY_FILE


def _family() -> Family:
    return load_family(SHIPPED)


def _draw_factor(family: Family, variation: Variation, values: dict) -> float:
    """Return the number a draw used for ``variation`` (a factor on the base, or the value)."""
    key = variation.keys[0]
    base = family.base.to_mapping()
    for part in key.split("."):
        base = base[part]
    return values[key] / base if variation.relative else values[key]


def test_the_shipped_family_is_the_nominal_rig_with_the_issue_ranges():
    family = _family()
    assert family.name == "pma-bench-v1" and family.base == RigParams()
    ranges = {v.keys[0]: (v.lo, v.hi, v.relative) for v in family.variations}
    assert ranges["plant.K0_low"] == (0.8, 1.2, True)
    assert ranges["plant.F1"] == (0.8, 1.2, True) and ranges["plant.B_i"] == (0.8, 1.2, True)
    assert ranges["plant.load"] == (0.0, 2.0, False)
    assert ranges["valve.tau"] == (0.03, 0.08, False)
    assert ranges["valve.dead_time"] == (0.003, 0.010, False)
    assert ranges["sensor.noise_std"] == (1e-5, 5e-5, False)


def test_draws_lie_within_their_ranges():
    family = _family()
    for values in family.values(40, 3):
        for v in family.variations:
            assert v.lo <= _draw_factor(family, v, values) <= v.hi


@pytest.mark.parametrize("n", [1, 8, 50])
def test_n_draws_hold_one_in_each_nth_of_every_range(n):
    family = _family()
    draws = family.values(n, 1000)
    for v in family.variations:
        slices = sorted(int((_draw_factor(family, v, d) - v.lo) / (v.hi - v.lo) * n)
                        for d in draws)
        assert slices == list(range(n)), v.keys


def test_one_factor_moves_all_the_keys_of_a_variation():
    family = _family()
    stiffness = next(v for v in family.variations if "plant.K0_high" in v.keys)
    rig = family.draw(1, 5)[0]
    base = family.base.plant
    factors = {getattr(rig.plant, k.split(".")[1]) / getattr(base, k.split(".")[1])
               for k in stiffness.keys}
    assert max(factors) - min(factors) < 1e-12


def test_draws_are_seeded():
    family = _family()
    assert family.draw(4, 11) == family.draw(4, 11)
    assert family.draw(4, 11) != family.draw(4, 12)


def test_draws_are_distinct_per_sample_and_have_their_own_noise_seed():
    rigs = _family().draw(20, 0)
    assert len({r.plant for r in rigs}) == 20
    assert len({r.valve for r in rigs}) == 20
    assert len({r.seed for r in rigs}) == 20
    assert len({r.name for r in rigs}) == 20


def test_a_draw_is_a_valid_rig_of_the_base_kind():
    for rig in _family().draw(10, 1):
        assert isinstance(rig, RigParams) and rig.plant_kind == RigParams().plant_kind


@pytest.mark.parametrize("name", sorted(yaml.safe_load(SHIPPED.read_text())["families"]))
def test_every_shipped_family_with_its_rig_file_draws_valid_rigs(name):
    entry = yaml.safe_load(SHIPPED.read_text())["families"][name]
    rig_file = SHIPPED.parent / entry["rig"]
    if not rig_file.is_file():
        pytest.skip(f"{rig_file.name} is not shipped (yet)")
    family = load_family(SHIPPED, RigParams.load(rig_file))
    assert family.name == name and len(family.draw(5, 0)) == 5


def _write(tmp_path: Path, families: dict) -> Path:
    path = tmp_path / "family.yaml"
    path.write_text(yaml.safe_dump({"families": families}))
    return path


def test_the_family_named_after_a_given_rig_is_chosen(tmp_path):
    rig = RigParams(name="toy")
    path = _write(tmp_path, {
        "first": {"rig": "missing.yaml", "vary": []},
        "toy": {"vary": [{"keys": ["valve.tau"], "value": [0.05, 0.06]}]},
    })
    family = load_family(path, rig)
    assert family.base == rig and 0.05 <= family.draw(1, 0)[0].valve.tau <= 0.06


def test_a_rig_without_a_family_is_an_error(tmp_path):
    path = _write(tmp_path, {"first": {"rig": "x.yaml", "vary": []}})
    with pytest.raises(ValueError, match="no family for rig"):
        load_family(path, RigParams(name="other"))


@pytest.mark.parametrize("key", ["plant.K9", "valve.dac_bits", "seed"],
                         ids=["unknown", "integer", "drawn"])
def test_a_key_that_cannot_be_drawn_is_refused_on_load(tmp_path, key):
    path = _write(tmp_path, {"toy": {"vary": [{"keys": [key], "scale": [0.9, 1.1]}]}})
    with pytest.raises(ValueError, match="family toy"):
        load_family(path, RigParams(name="toy"))


@pytest.mark.parametrize("entry", [
    {"keys": ["valve.tau"]},
    {"keys": ["valve.tau"], "scale": [0.9, 1.1], "value": [0.03, 0.04]},
    {"keys": ["valve.tau"], "value": [0.03]},
    {"keys": ["valve.tau"], "value": [0.04, 0.03]},
    {"keys": ["valve.tau"], "scale": [0.9, 1.1], "typo": 1},
], ids=["no-range", "two-ranges", "one-bound", "reversed", "unknown-field"])
def test_a_malformed_variation_is_refused(tmp_path, entry):
    path = _write(tmp_path, {"toy": {"vary": [entry]}})
    with pytest.raises(ValueError):
        load_family(path, RigParams(name="toy"))


def test_a_draw_outside_the_rigs_declared_range_is_refused(tmp_path):
    path = _write(tmp_path, {"toy": {"vary": [{"keys": ["valve.tau"], "value": [20.0, 30.0]}]}})
    with pytest.raises(ValueError, match="tau"):
        load_family(path, RigParams(name="toy")).draw(1, 0)


def test_a_corner_sets_each_variation_at_its_place_in_the_range(tmp_path):
    path = _write(tmp_path, {"toy": {
        "vary": [{"keys": ["valve.tau"], "value": [0.03, 0.08]},
                 {"keys": ["plant.F1"], "scale": [0.8, 1.2]}],
        "corners": [{"at": [1, 0], "what": "slow valve, weak muscle"}, {"at": [0.5, 1]}],
    }})
    family = load_family(path, RigParams(name="toy"))
    slow, mid = family.corner_rigs(1000)
    f1 = RigParams().plant.F1
    assert slow.valve.tau == pytest.approx(0.08) and slow.plant.F1 == pytest.approx(0.8 * f1)
    assert mid.valve.tau == pytest.approx(0.055) and mid.plant.F1 == pytest.approx(1.2 * f1)
    assert slow.seed != mid.seed and family.corner_rigs(1000) == [slow, mid]


@pytest.mark.parametrize("at", [[1], [0, 1.5], "high"], ids=["short", "beyond", "not-a-list"])
def test_a_malformed_corner_is_refused(tmp_path, at):
    path = _write(tmp_path, {"toy": {
        "vary": [{"keys": ["valve.tau"], "value": [0.03, 0.08]},
                 {"keys": ["plant.F1"], "scale": [0.8, 1.2]}],
        "corners": [{"at": at}],
    }})
    with pytest.raises(ValueError, match="corner"):
        load_family(path, RigParams(name="toy"))


def test_the_shipped_corners_lie_at_the_ends_of_the_shipped_ranges():
    family = _family()
    assert len(family.corners) == 3
    for values in family.corner_values(1000):
        for v in family.variations:
            assert _draw_factor(family, v, values) in (pytest.approx(v.lo), pytest.approx(v.hi))
