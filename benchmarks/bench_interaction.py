"""
Interaction limits: a patient pushing against the joint beyond the torque limit (offline).

Two joints, each behind the controller node's supervisor and the interaction
limits exactly as the node runs them
(:class:`~pma_epsmc.experiments.closedloop.Supervised`, seeded, deterministic):

1. the prismatic muscle of pma-bench-v1, shipped model, the paper's law with its
   nominal gains (config/gains_nominal.yaml, as test/test_interaction_loop.py), holding
   20 mm; the patient pulls against the contraction with 300 N for 1 s;
   ``interaction.tau_max`` 150 N; ``comply`` and ``vent`` (then ``~/reset`` and
   ``~/enable`` 0.5 s after the release);
2. the antagonistic knee of config/knee_pair.yaml through
   :class:`~pma_epsmc.experiments.joint.JointRig`, holding 30 deg; the patient
   pushes towards extension with 15 N m for 1 s; ``tau_max`` 8 N m; ``comply`` only
   (the adapter reads ``p_min`` as the largest extension differential, not as both
   muscles vented: the pair's vent is its driver's, part 2); twice: EPSMC with its
   documented gains on a model identified on the pair (20 s excitation) at the
   allocation's default co-contraction, and the controller the file gives the node
   (:class:`~pma_epsmc.experiments.joint.PairController`: its EPSMC gains, model and
   co-contraction level), which bench_interaction_dds.py runs over DDS.

Printed per run: when the law first asked for more than the limit (from the push),
the reaction delay (to the first published command within the limit, or at
``p_min`` for ``vent``), the largest estimated torque the law asked for and the
largest published, the command and valve ranges, and after the release (or the
reset) the largest deviation from the hold, the time to settle within 0.2 mm or
0.5 deg, the swings beyond that band on alternate sides (two or more: an
oscillation), and oscillation trips.  Last, the cost of one limiter step.

Usage: PYTHONPATH=. python benchmarks/bench_interaction.py
"""

from __future__ import annotations

import math
from pathlib import Path
import platform
import time

import numpy as np

from pma_epsmc.control.allocation import AllocationSpec
from pma_epsmc.control.interaction import InteractionConfig, InteractionLimiter, joint_torque
from pma_epsmc.control.laws import LoopConfig, make
from pma_epsmc.control.laws.epsmc import EpsmcGains
from pma_epsmc.control.model import PmaModel
from pma_epsmc.control.reference import RefSample
from pma_epsmc.control.safety import SafetyConfig, Supervisor
from pma_epsmc.control.transmission import Transmission
from pma_epsmc.experiments import identify
from pma_epsmc.experiments.closedloop import run, Supervised
from pma_epsmc.experiments.joint import JointRig, limited, PairController, run_joint
from pma_epsmc.experiments.metrics import overshoot, swings
from pma_epsmc.params.shipped import load_gains, load_model, NOMINAL_GAINS_FILE
from pma_epsmc.sim.pair import PairParams, SimPair
from pma_epsmc.sim.rig import RigParams, SimRig

KNEE = Path(__file__).resolve().parent.parent / "config" / "knee_pair.yaml"
T_PUSH, PUSH_TIME, T_RESET_AFTER, DURATION = 2.0, 1.0, 0.5, 6.0


class Recorder:
    """Wrap a limiter's step: per period, the law's torque, the motion, the band."""

    def __init__(self, limits: InteractionLimiter, dt: float) -> None:
        self.rows: dict[int, tuple[float, float, float]] = {}
        step = limits.step

        def recording(t: float, u_law: float, applied: float, x: float, v: float):
            self.rows[round(t / dt)] = (joint_torque(limits.model, limits.joint, u_law, x, v),
                                        x, v)
            return step(t, u_law, applied, x, v)

        limits.step = recording


def report(name: str, t: np.ndarray, pos: np.ndarray, hold: float, u: np.ndarray,
           valve: tuple[float, float], rec: Recorder, limits: InteractionLimiter,
           loop: Supervised, t0: float, t_back: float, unit: str, band: float,
           scale: float) -> None:
    """Print one run's figures."""
    cfg, dt = limits.cfg, t[1] - t[0]
    k_of = {k: i for i, k in enumerate(np.round(t / dt).astype(int))}
    wanted = np.full(len(t), np.nan)
    out = np.full(len(t), np.nan)
    for k, (tau, x, v) in rec.rows.items():
        i = k_of[k]
        wanted[i] = tau
        out[i] = joint_torque(limits.model, limits.joint, u[i], x, v)
    over = np.nan_to_num(np.abs(wanted), nan=0.0) > cfg.tau_max
    i0 = int(np.argmax(over))
    if cfg.reaction == "vent":
        ok = u == limits.p_min
    else:
        ok = (np.abs(out) <= cfg.tau_max * (1 + 1e-12)) | (u == limits.p_min) | (
            u == limits.p_max)
    i1 = i0 + int(np.argmax(ok[i0:]))
    beyond = ~np.isnan(out) & (np.abs(out) > cfg.tau_max * (1 + 1e-12))
    after = t >= t_back
    back = (pos[after] - hold) * scale
    outside = np.nonzero(np.abs(back) > band)[0]
    settle = (t[after][outside[-1]] - t_back + dt) if len(outside) else 0.0
    dunit = "mm" if scale == 1e3 else "deg"
    print(f"{name}: {cfg.reaction}, limit {cfg.tau_max:g} {unit}")
    print(f"  law first over the limit {1e3 * (t[i0] - t0):.1f} ms after the push; "
          f"reaction {1e3 * (t[i1] - t[i0]):.1f} ms later (the bound: 20 ms)")
    print(f"  estimated torque: the law asked up to {np.nanmax(np.abs(wanted)):.1f} {unit}; "
          f"published commands within the limit but {np.sum(beyond[i1:])} periods, at "
          f"{'/'.join(sorted({f'{x / 1e3:g}' for x in u[i1:][beyond[i1:]]})) or '-'} kPa")
    print(f"  command {u.min() / 1e3:.1f}-{u.max() / 1e3:.1f} kPa, valve {valve[0] / 1e3:.1f}-"
          f"{valve[1] / 1e3:.1f} kPa (range {limits.p_min / 1e3:g}-{limits.p_max / 1e3:g})")
    print(f"  after {'the release' if cfg.reaction == 'comply' else 'reset + enable'}: back "
          f"within {band:g} {dunit} of the hold in {settle:.2f} s, overshoot "
          f"{overshoot(back):.2f} {dunit}, swings beyond +-{band:g} {swings(back, band)}; "
          f"oscillation trips {len(loop.trips)}; episodes "
          f"{ {k: v for k, v in limits.counts.items() if v} }")


def prismatic(reaction: str) -> None:
    """Print the run of the muscle of pma-bench-v1 held at 20 mm, pulled on with 300 N."""
    gains, model = load_gains(shipped=NOMINAL_GAINS_FILE), load_model()
    loop_cfg, rig_params = LoopConfig(), RigParams()
    law = make("epsmc", gains["epsmc"], loop_cfg, model)
    cfg = InteractionConfig(tau_max=150.0, reaction=reaction)
    limits = InteractionLimiter(cfg, model, Transmission(), loop_cfg.p_min, loop_cfg.p_max,
                                loop_cfg.nominal_dt)
    loop = Supervised(law, Supervisor(SafetyConfig(), loop_cfg.p_min, loop_cfg.p_max), limits)
    rec = Recorder(limits, rig_params.dt)
    t_release = T_PUSH + PUSH_TIME
    t_reset = t_release + T_RESET_AFTER

    def event(t: float, rig: SimRig) -> None:
        rig.external_force = -300.0 if T_PUSH <= t < t_release else 0.0
        if reaction == "vent" and abs(t - t_reset) < 0.5 * rig_params.dt:
            limits.reset()
            loop.supervisor.enable(True)

    rig = SimRig(rig_params)
    rig.reset()
    tr = run(loop, rig, lambda t: RefSample(0.02), DURATION, event)
    back = t_release if reaction == "comply" else t_reset
    report("prismatic, 300 N pull", tr.t, tr.x, 0.02, tr.u, (tr.p_valve.min(), tr.p_valve.max()),
           rec, limits, loop, T_PUSH, back, "N", 0.2, 1e3)


def identified_knee() -> tuple[PmaModel, EpsmcGains, AllocationSpec]:
    """Return a model identified on the knee, EPSMC's documented gains, the default allocation."""
    model, fit = identify.fit(identify.experiment(
        JointRig(SimPair(PairParams.load(KNEE))),
        identify.Excitation(duration=20.0, p_low=1.2e5, p_high=3.8e5)))
    print(f"(knee model identified on the pair: validation fit {fit.fit_percent:.1f} %)")
    return model, EpsmcGains(), AllocationSpec()


def knee(name: str, model: PmaModel, gains: EpsmcGains, allocation: AllocationSpec) -> None:
    """Print the run of the knee held at 30 deg, pushed towards extension with 15 N m."""
    pair = SimPair(PairParams.load(KNEE))
    rig = JointRig(pair, allocation)
    law = make("epsmc", gains, rig.loop, model)
    rig.reset()
    loop = limited(law, rig, model, InteractionConfig(tau_max=8.0))
    limits = loop.interaction
    rec = Recorder(limits, pair.params.dt)
    start = rig.t

    def event(t: float, r: JointRig) -> None:
        r.pair.patient_torque = -15.0 if T_PUSH <= t - start < T_PUSH + PUSH_TIME else 0.0

    tr = run_joint(loop, rig, lambda t: RefSample(math.radians(30.0)), DURATION, event)
    pressures = np.concatenate((tr.p_ago, tr.p_ant))
    report(f"knee ({name}), 15 N m push", tr.t, tr.q, math.radians(30.0), tr.u,
           (pressures.min(), pressures.max()), rec, limits, loop, start + T_PUSH,
           start + T_PUSH + PUSH_TIME, "N m", 0.5, 180.0 / math.pi)


def step_cost() -> float:
    """Return the cost of one limiter step [us] (in limits, shipped model)."""
    model, loop_cfg = load_model(), LoopConfig()
    limits = InteractionLimiter(InteractionConfig(), model, Transmission(), loop_cfg.p_min,
                                loop_cfg.p_max)
    n = 100000
    t0 = time.perf_counter()
    for k in range(n):
        limits.step(k * 1e-3, 2e5, 2e5, 0.02, 0.01)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    """Run the three pushes and print their figures."""
    t0 = time.perf_counter()
    prismatic("comply")
    prismatic("vent")
    knee("documented gains", *identified_knee())
    ctrl = PairController.load(KNEE)
    knee("config/knee_pair.yaml", ctrl.model, ctrl.epsmc, ctrl.allocation)
    print(f"one limiter step: {step_cost():.2f} us; total {time.perf_counter() - t0:.1f} s "
          f"({platform.python_implementation()} {platform.python_version()})")


if __name__ == "__main__":
    main()
