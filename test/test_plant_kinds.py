"""
A second plant is one class plus one registration: the rig and every tool take it by kind.

The toy here (a linear muscle with Coulomb friction, nothing shared with the
default plant's code) is registered as ``plant.kind: toy`` and then run,
unchanged, by :class:`SimRig`, the offline closed loop, ``bench``, ``tune``,
``identify`` and the sim node over DDS.  Its ``built`` counter shows that the
tools really simulated it.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosharness import wait_for
from sensor_msgs.msg import JointState

from pma_epsmc import cli
from pma_epsmc.control.laws import make, REGISTRY
from pma_epsmc.control.model import PmaModel
from pma_epsmc.experiments.closedloop import run
from pma_epsmc.experiments.metrics import max_error
from pma_epsmc.experiments.scenarios import PAPER_REFERENCE, steady_start
from pma_epsmc.nodes.sim_node import SimNode
from pma_epsmc.params.shipped import load_gains, load_model
from pma_epsmc.params.spec import param, validate
from pma_epsmc.sim import rig
from pma_epsmc.sim.plant import equilibrium, PlantParams
from pma_epsmc.sim.rig import RigParams, SimRig

DOMAIN = 17
V2_FILE = Path(__file__).resolve().parents[1] / "config" / "rig_v2.yaml"
P_MIN = 5.0e3


@dataclass(frozen=True)
class ToyParams:
    """A linear muscle with Coulomb friction."""

    mass: float = param(0.3, 1e-3, 100.0, "moving mass", "kg")
    load: float = param(0.0, 0.0, 100.0, "mass hung on the muscle", "kg")
    g: float = param(9.81, 0.0, 20.0, "gravitational acceleration", "m/s^2")
    K: float = param(32000.0, 1.0, 1e7, "stiffness", "N/m")
    B: float = param(2500.0, 1.0, 1e6, "viscous damping", "N s/m")
    F0: float = param(-11.6, -1e4, 1e4, "contractile force at zero pressure", "N")
    F1: float = param(2.91e-3, 1e-6, 1.0, "contractile force per pressure", "N/Pa")
    friction: float = param(2.0, 0.0, 100.0, "Coulomb friction force", "N")

    def __post_init__(self) -> None:
        validate(self)


class ToyPlant:
    """Implicit Euler, one step a period; sticks while the static force is within friction."""

    built = 0

    def __init__(self, params: ToyParams) -> None:
        ToyPlant.built += 1
        self.params = params
        self.x = self.v = 0.0

    def _static(self, P: float, f_ext: float) -> float:
        p = self.params
        return p.F0 + p.F1 * P - (p.mass + p.load) * p.g + f_ext

    def equilibrium(self, P: float, f_ext: float = 0.0) -> float:
        return self._static(P, f_ext) / self.params.K

    def reset(self, x: float) -> None:
        self.x, self.v = float(x), 0.0

    def halt(self) -> None:
        self.v = 0.0

    def net_force(self, P: float, f_ext: float = 0.0) -> float:
        return self._static(P, f_ext) - self.params.K * self.x

    def step(self, P: float, f_ext: float, dt: float) -> None:
        p = self.params
        drive = self.net_force(P, f_ext)
        if self.v == 0.0 and abs(drive) <= p.friction:
            return  # static friction holds it
        m = p.mass + p.load
        fc = math.copysign(p.friction, self.v if self.v != 0.0 else drive)
        v = (self.v + dt * (drive - fc) / m) / (1.0 + dt * p.B / m + dt * dt * p.K / m)
        if v * self.v < 0.0:
            v = 0.0  # friction stops it where the velocity would reverse
        self.x += dt * v
        self.v = v


@pytest.fixture(autouse=True)
def toy_kind():
    """Register the toy (one line, as a plant module would) for the duration of a test."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(rig.PLANTS, "toy", (ToyParams, ToyPlant))
        yield


@pytest.fixture
def toy_file(tmp_path):
    path = tmp_path / "toy.yaml"
    path.write_text("/**:\n  ros__parameters:\n    name: toy-rig\n"
                    "    plant: {kind: toy, friction: 1.5}\n", encoding="utf-8")
    return path


def test_rig_file_with_kind_loads_that_kinds_parameters(toy_file):
    params = RigParams.load(toy_file)
    assert params.plant_kind == "toy" and params.plant == ToyParams(friction=1.5)
    assert params.name == "toy-rig"


def test_toy_rig_file_round_trips(tmp_path, toy_file):
    params = RigParams.load(toy_file).with_load(0.5)
    params.save(tmp_path / "again.yaml")
    assert RigParams.load(tmp_path / "again.yaml") == params


def test_unknown_kind_is_a_value_error_naming_the_known_kinds():
    with pytest.raises(ValueError, match="unknown plant kind 'nope'; known kinds: "
                                         "serres2009, hysteretic, toy"):
        RigParams.from_mapping({"plant": {"kind": "nope"}})


def test_parameters_of_another_kind_are_rejected():
    with pytest.raises(ValueError, match="unknown ToyParams parameter"):
        RigParams.from_mapping({"plant": {"kind": "toy", "K0_low": 1.0}})


def test_rig_params_refuse_parameters_of_another_kind():
    with pytest.raises(TypeError, match="ToyParams for plant kind 'toy'"):
        RigParams(plant=PlantParams(), plant_kind="toy")


def test_another_kind_starts_from_its_own_defaults():
    params = RigParams(dt=2e-3).with_plant_kind("toy")
    assert params.plant == ToyParams() and params.dt == 2e-3


def test_sim_rig_simulates_the_registered_plant(toy_file):
    sim = SimRig(RigParams.load(toy_file))
    toy = sim.params.plant
    assert sim.x == pytest.approx((toy.F0 + toy.F1 * P_MIN - toy.mass * toy.g) / toy.K)
    for _ in range(2000):
        sim.command(3e5)
        sim.step()
    rest = (toy.F0 + toy.F1 * sim.p_valve - toy.mass * toy.g) / toy.K
    assert sim.x == pytest.approx(rest - toy.friction / toy.K, abs=1e-8)  # friction holds it
    assert abs(sim.x - equilibrium(sim.p_valve, PlantParams())) > 1e-3  # not the default


def test_hold_stops_the_toy_and_reports_its_force(toy_file):
    sim = SimRig(RigParams.load(toy_file))
    sim.command(3e5)
    for _ in range(100):
        sim.step()
    sim.hold = True
    x = sim.x
    for _ in range(100):
        sim.step()
    assert sim.x == x and sim.v == 0.0
    toy = sim.params.plant
    static = toy.F0 + toy.F1 * sim.p_valve - toy.mass * toy.g - toy.K * x
    assert sim.holding_force == pytest.approx(-static)


def test_closed_loop_tracks_on_the_toy(toy_file):
    params = RigParams.load(toy_file)
    law = make("epsmc", load_gains()["epsmc"], None, load_model())
    trace = run(law, SimRig(params), PAPER_REFERENCE, 4.0).window(steady_start(PAPER_REFERENCE))
    assert max_error(trace.xd, trace.x) < 2e-3


def test_bench_runs_on_the_toy(tmp_path, toy_file):
    built = ToyPlant.built
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--plant", str(toy_file), "--duration", "10", "--only", "epsmc",
                     "--quiet", "--no-figures", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert ToyPlant.built - built == data["setup"]["runs"] == 6
    assert data["setup"]["rig"] == "toy-rig"
    assert set(data["table3"]) == {"0.5", "1.0", "1.5"}
    # the physical-model variant needs the published fit's coefficients: not this plant's
    assert set(data["variants"]) == {"epsmc_explicit_sgn"}
    assert math.isfinite(data["table2"]["epsmc"]["max_error_m"])


def test_tune_runs_on_the_toy(tmp_path, toy_file):
    built = ToyPlant.built
    out = tmp_path / "gains.yaml"
    assert cli.main(["tune", "--plant", str(toy_file), "--budget", "4", "--only", "pid",
                     "--out", str(out)]) == 0
    assert ToyPlant.built - built == 2 * 4  # a tracking and a hold run per evaluation
    assert isinstance(load_gains(out)["pid"], REGISTRY["pid"].Gains)


def test_identify_runs_on_the_toy(tmp_path, toy_file):
    built = ToyPlant.built
    out = tmp_path / "model.yaml"
    assert cli.main(["identify", "--plant", str(toy_file), "--duration", "12",
                     "--out", str(out)]) == 0
    assert ToyPlant.built - built == 1
    model = PmaModel.load(out)
    assert np.isfinite([model.M, model.K0, model.B0i]).all()


# --- the sim node over DDS --------------------------------------------------------------


def test_sim_node_starts_with_a_toy_rig_file_and_publishes(module_graph, toy_file):
    samples = module_graph.collect(JointState, "/toy/joint_state")
    node = module_graph.start(SimNode, namespace="/toy", rig_file=str(toy_file))
    wait_for(lambda: samples, "a joint_state sample")
    assert node.rig.params.plant == ToyParams(friction=1.5)
    got = module_graph.get_params("/toy/sim", "plant.kind", "plant.friction")
    assert got == {"plant.kind": "toy", "plant.friction": 1.5}


def test_sim_node_runs_the_shipped_v2_rig_file(module_graph):
    samples = module_graph.collect(JointState, "/v2/joint_state")
    node = module_graph.start(SimNode, namespace="/v2", rig_file=str(V2_FILE))
    wait_for(lambda: samples, "a joint_state sample")
    assert node.rig.params == RigParams.load(V2_FILE)
    got = module_graph.get_params("/v2/sim", "plant.kind", "plant.hysteresis_width")
    assert got == {"plant.kind": "hysteretic", "plant.hysteresis_width": 35e3}


def test_sim_node_kind_override_starts_from_that_kinds_defaults(module_graph):
    node = module_graph.start(SimNode, namespace="/override", **{"plant.kind": "toy"})
    assert node.rig.params.plant_kind == "toy" and node.rig.params.plant == ToyParams()


def test_sim_node_refuses_an_unknown_kind(module_graph):
    with pytest.raises(ValueError, match="known kinds: serres2009, hysteretic, toy"):
        SimNode(context=module_graph.ctx, namespace="/unknown",
                parameter_overrides=[Parameter("plant.kind", value="nope")])
