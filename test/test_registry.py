"""
A law declares everything about itself: a sixth law is one class and one registration.

The toy law below (a proportional law) is registered for this module only;
the benchmark, the tuner and the controller node (over DDS, so run this
module under ``flock /tmp/dds.lock``) then take it like the shipped five,
with nothing else edited.
"""

from dataclasses import dataclass
import json
import math

import pytest
from rosharness import Feed, wait_for
from sensor_msgs.msg import FluidPressure

from pma_epsmc import cli
from pma_epsmc.control.laws import Controller, register, REGISTRY
from pma_epsmc.experiments.tune import TuneSettings
from pma_epsmc.nodes.controller_node import ControllerNode
from pma_epsmc.params.shipped import load_gains
from pma_epsmc.params.spec import param

DOMAIN = 44
NODE = "/controller"


@dataclass(frozen=True)
class ToyGains:
    """Gains of the toy proportional law."""

    Kp: float = param(1.0e7, 0.0, 1e10, "proportional gain", "Pa/m")
    p_bias: float = param(1.0e5, 0.0, 1.0e6, "constant pressure added to the output", "Pa")


class Toy(Controller[ToyGains]):
    """``u = p_bias + Kp (xd - x)``: a law the paper did not test."""

    name = "toy"
    Gains = ToyGains
    search = ("Kp",)

    def _reset_law(self, y):
        pass

    def _law(self, dt, y, x_hat, v, ref):
        return self.gains.p_bias + self.gains.Kp * (ref.x - y)


class Blind(Toy):
    """The toy law fed only broken positions: every sample it gets, it skips."""

    name = "blind"

    def update(self, t, y, ref, v_meas=None):
        return super().update(t, math.nan, ref, v_meas)


@pytest.fixture(scope="module")
def toy():
    """Register the toy laws for this module; the registry is as shipped afterwards."""
    shipped = dict(REGISTRY)
    register(Toy)
    register(Blind)
    yield Toy
    REGISTRY.clear()
    REGISTRY.update(shipped)


# --- registration -----------------------------------------------------------------------


def test_shipped_laws_declare_their_paper_row():
    assert {n for n, cls in REGISTRY.items() if cls.paper is not None} == {
        "epsmc", "smc", "psmc", "pid", "fuzzy"}


@pytest.mark.parametrize("attrs, why", [
    ({"name": "pid"}, "taken"),
    ({"name": "loop"}, "taken"),
    ({"name": "Toy 2"}, "identifier"),
    ({"search": ()}, "search"),
    ({"search": ("Kd",)}, "search"),  # not a gain of the law
    ({"search": ("p_bias", "Kp", "nope")}, "search"),
    ({"paper": (1e-3, 1e-4)}, "PaperRow"),
])
def test_register_refuses_an_incomplete_declaration(attrs, why):
    bad = type("Bad", (Toy,), attrs)
    before = dict(REGISTRY)
    with pytest.raises(ValueError, match=why):
        register(bad)
    assert REGISTRY == before


def test_register_refuses_a_search_over_a_gain_that_starts_at_zero():
    @dataclass(frozen=True)
    class ZeroGains(ToyGains):
        Kp: float = param(0.0, 0.0, 1e10, "proportional gain", "Pa/m")

    with pytest.raises(ValueError, match="positive"):
        register(type("Zero", (Toy,), {"name": "zero", "Gains": ZeroGains}))


# --- bench and tune ---------------------------------------------------------------------


def test_bench_runs_the_new_law_without_a_paper_column(toy, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--only", "pid", "toy", "--duration", "10", "--quiet",
                     "--no-figures", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data["table2"]) == {"pid", "toy"}
    assert all(math.isfinite(v) for v in data["table2"]["toy"].values())
    assert set(data["recovery"]) == {"pid", "toy"}
    table2 = capsys.readouterr().out.split("\n\n")[0].splitlines()
    rows = {line.split()[0]: line for line in table2[2:]}
    assert "[2.7 / 1.10]" in rows["pid"]
    assert "[" not in rows["toy"]


def test_tune_searches_the_space_the_law_declares(toy, tmp_path):
    out = tmp_path / "gains.yaml"
    assert cli.main(["tune", "--budget", "4", "--only", "toy", "--out", str(out)]) == 0
    tuned = load_gains(out)["toy"]
    assert isinstance(tuned, ToyGains)
    assert tuned.p_bias == ToyGains().p_bias  # not in the search space
    span = TuneSettings().span
    assert ToyGains().Kp / span <= tuned.Kp <= ToyGains().Kp * span


# --- the controller node ----------------------------------------------------------------


@pytest.fixture(scope="module")
def graph(toy, module_graph):
    g = module_graph
    g.commands = g.collect(FluidPressure, "pressure_command", depth=10000)
    g.start(ControllerNode, controller="toy", diagnostics_period=0.05,
            **{"safety.sensor_timeout": 10.0})
    g.feed = Feed(g, 0.0, 0.005)
    wait_for(lambda: len(g.commands) > 5, "samples answered")
    return g


def test_node_declares_the_new_law_gains(graph):
    assert graph.get_params(NODE, "toy.Kp", "toy.p_bias") == {
        "toy.Kp": ToyGains().Kp, "toy.p_bias": ToyGains().p_bias}
    [result] = graph.set_params(NODE, **{"toy.Kp": 2.0e7})
    assert result.successful


def test_node_runs_the_new_law_and_skips_no_sample(graph):
    values = graph.wait_diag(NODE, lambda d: d["controller"] == "toy" and d["mode"] == "running",
                             "the toy law running")
    assert values["skipped_samples"] == "0"  # the start sample is answered, not skipped


def test_samples_the_law_skips_are_counted_on_diagnostics(graph):
    [result] = graph.set_params(NODE, controller="blind")
    assert result.successful
    graph.wait_diag(NODE, lambda d: d["controller"] == "blind"
                    and int(d["skipped_samples"]) > 10, "skipped samples counted")
