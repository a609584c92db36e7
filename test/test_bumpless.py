"""
Bumpless start after a reset, whatever the law's first command.

The command starts on the applied one, and never goes beyond both it and the law's own
command while the start offset fades.

Found in a demo run over DDS (BENCHMARKS.md section 15): a 334 ms stall vented the
valve; the law restarted on a set-point that the motion limiter was pulling back at
its acceleration limit, and its first command (-1.1 MPa of feed-forward) became a
+1.1 MPa start offset that held the valve at 500 kPa for ~0.4 s and drove the muscle
into its 50 mm stop while the reference was near 0.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from pma_epsmc.control.laws import Controller, LoopConfig
from pma_epsmc.control.reference import RefSample
from pma_epsmc.experiments.scenarios import Stall, stall_run
from pma_epsmc.params.shipped import load_gains, load_model, require_share_file
from pma_epsmc.params.spec import param
from pma_epsmc.sim.rig import RigParams

DT = 1e-3
LOOP = LoopConfig()
P_MIN, P_MAX = LOOP.p_min, LOOP.p_max


@dataclass(frozen=True)
class ScriptGains:
    """No gains: the script is the law."""

    unused: float = param(0.0, 0.0, 1.0, "unused")


class Script(Controller[ScriptGains]):
    """A law that answers each period with the next command of a script [Pa]."""

    name = "script"
    Gains = ScriptGains

    def __init__(self, commands: list[float]) -> None:
        super().__init__(ScriptGains(), LOOP)
        self.commands = list(commands)

    def _reset_law(self, y: float) -> None:
        pass

    def _law(self, dt: float, y: float, x_hat: float, v_hat: float, ref: RefSample) -> float:
        return self.commands.pop(0)


def _run(law: Script, applied: float, periods: int) -> list[float]:
    law.reset(0.0, 0.0, applied)
    return [law.update(k * DT, 0.0, RefSample(0.0)) for k in range(1, periods + 1)]


def _clamp(u: float) -> float:
    return min(max(u, P_MIN), P_MAX)


def test_first_command_is_the_applied_one():
    assert _run(Script([3.0e5, 3.0e5]), 1.2e5, 2)[0] == pytest.approx(1.2e5)


def test_the_start_offset_fades_onto_the_law():
    """With the law at a constant 300 kPa, the command nears it as exp(-t / bumpless_tau)."""
    periods = 2000
    out = _run(Script([3.0e5] * periods), 1.0e5, periods)
    t = (periods - 1) * DT
    assert out[-1] == pytest.approx(3.0e5 - 2.0e5 * math.exp(-t / LOOP.bumpless_tau), rel=1e-3)


def test_a_first_command_far_below_the_range_is_no_offset_above_it():
    """The incident: a vent applied, a first command of -1.1 MPa, then the law at 100 kPa."""
    out = _run(Script([-1.1e6] + [1.0e5] * 500), P_MIN, 501)
    assert max(out) <= 1.0e5


@settings(max_examples=200, deadline=None)
@given(
    applied=st.floats(P_MIN, P_MAX),
    commands=st.lists(st.floats(-2.0e6, 2.0e6), min_size=2, max_size=60),
)
def test_the_command_stays_between_the_applied_one_and_the_laws_own(applied, commands):
    law = Script(commands)
    out = _run(law, applied, len(commands))
    for u, own in zip(out[1:], commands[1:]):
        own = _clamp(own)
        assert min(applied, own) - 1e-6 <= u <= max(applied, own) + 1e-6


def _after_restart(name: str) -> tuple[float, float]:
    """Return the muscle's highest position and the highest command [m, Pa] after the restart."""
    rig = RigParams.load(require_share_file("config/rig_nominal.yaml"))
    stall = Stall()
    trace = stall_run(name, load_gains()[name], load_model(), rig, stall).window(stall.t_end)
    return float(trace.x.max()), float(trace.u.max())


@pytest.mark.parametrize("name", ["epsmc", "smc"])
def test_a_restart_on_a_limited_set_point_does_not_drive_the_muscle_to_its_stop(name):
    """The reference tops at 20 mm; before the fix both laws held 500 kPa, x at 50 mm."""
    x_top, u_top = _after_restart(name)
    assert x_top < 0.021
    assert u_top < 0.8 * P_MAX


def test_a_law_given_its_own_command_is_not_saturated():
    """The clip onto the law's own command gives the law what it asks: no anti-windup cue."""
    law = Script([1.0e5] + [3.0e5] * 10)  # offset +1e5 from the applied 2e5
    out = _run(law, 2.0e5, 11)
    assert out[-1] == pytest.approx(3.0e5)
    assert not law.saturated


def test_a_command_cut_by_the_valve_range_is_saturated():
    law = Script([3.0e5] + [9.0e5] * 10)
    assert _run(law, 3.0e5, 11)[-1] == P_MAX
    assert law.saturated


def test_a_law_that_falls_below_the_offset_is_given_its_own_command_unsaturated():
    # applied 200 kPa, first 300 kPa (offset -100 kPa), then the law asks 15 kPa: the
    # command is the law's own 15 kPa, not the offset's -85 kPa cut by the valve.
    law = Script([3.0e5] + [1.5e4] * 10)
    assert _run(law, 2.0e5, 11)[-1] == pytest.approx(1.5e4)
    assert not law.saturated
