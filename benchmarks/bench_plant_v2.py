"""
Speed and accuracy of the ``pma-bench-v2`` plant, and scipy's ``solve_ivp`` on the same run.

The run: ``config/rig_v2.yaml`` (hysteresis, guide friction, valve flow, drift,
patient) open loop under bench_plant.py's 0.3 Hz 5-405 kPa sinusoid with two
steps the valve's flow limits (to 500 kPa and back to 5 kPa).  Printed: the
cost of one 1 kHz period of the rig (``sample`` + ``command`` + ``step``) and
of the plant's step alone, the simulator against itself at dt/100 (its
convergence), and ``solve_ivp`` (LSODA, Radau) integrating the same model as
one ODE: valve lag, the muscle's pressure following it as a 10 us lag within
the flow limits, the play operators as 10 us relaxations onto their edges,
the guide's Coulomb friction as ``tanh(v / 0.1 mm/s)`` (an ODE has no stiction),
drift and patient force as the same functions of time.  Its time is compared
with the simulator's on the same run; its difference from the simulator
includes those regularisations.

Run from the repository root after ``pip install -e .`` (or with ``PYTHONPATH=.``)::

    python benchmarks/bench_plant_v2.py
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import bench_plant
from bench_plant import fine_run, run_rig, timings
import numpy as np
from scipy.integrate import solve_ivp

from pma_epsmc.params.files import SOURCE_ROOT
from pma_epsmc.params.valve import VALVE_P_MAX, VALVE_P_MIN
from pma_epsmc.sim.hysteretic import HystereticPlant, RIG_FILE_V2
from pma_epsmc.sim.rig import RigParams, SimRig

#: Time constants of the ODE's regularisations [s], and the friction's velocity scale [m/s].
TAU_PRESSURE = 1e-5
TAU_PLAY = 1e-5
V_SLIP = 1e-4


def commands(n: int, dt: float) -> list:
    """Return bench_plant.py's profile with a step up at 40 % and one down at 60 % of it."""
    cmds = bench_plant.commands(n, dt)
    for start, level in ((0.4, VALVE_P_MAX), (0.6, VALVE_P_MIN)):
        k = int(start * n)
        cmds[k:k + int(0.3 / dt)] = [level] * int(0.3 / dt)
    return cmds[:n]


def scipy_run(params: RigParams, applied: np.ndarray, method: str, rtol: float) -> tuple:
    """Integrate the v2 rig as one ODE with ``solve_ivp``; return (seconds, x at the periods)."""
    dt, valve, p = params.dt, params.valve, params.plant
    n = applied.size
    plant = HystereticPlant(p)  # its drift, patient force and flow rates, as functions
    n_ops = p.hysteresis_operators
    width = p.hysteresis_width
    r = [width * n_ops / (n_ops + 1) * (i + 1) / n_ops for i in range(n_ops)]
    bulge_up = 2.0 * width * max(p.hysteresis_asymmetry, 0.0)
    bulge_down = 2.0 * width * max(-p.hysteresis_asymmetry, 0.0)
    m = p.mass + p.load + p.patient_mass
    mg = (p.mass + p.load) * p.g

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        x, v, pv, pm = y[:4]
        k = math.floor((t - valve.dead_time) / dt + 1e-9)
        u = applied[k] if 0 <= k < n else (VALVE_P_MIN if k < 0 else applied[-1])
        want = (pv - pm) / TAU_PRESSURE
        dpm = min(want, plant.fill_rate(pm)) if want > 0 else max(want, -plant.exhaust_rate(pm))
        s = min(max((pm - VALVE_P_MIN) / (VALVE_P_MAX - VALVE_P_MIN), 0.0), 1.0)
        lo, hi = pm - bulge_down * s * (1 - s), pm + bulge_up * s * (1 - s)
        scale = 2.0 * s  # the thresholds grow with the pressure (PlayHysteresis)
        plays = [min(max(yi, lo - scale * ri), hi + scale * ri) for yi, ri in zip(y[4:], r)]
        pe = sum(plays) / n_ops
        d_f1, d_k = plant.drift(t)
        K = (p.K0_low + p.K1_low * pe if pe < p.P_K else p.K0_high + p.K1_high * pe)
        K = K * (1 + d_k) + p.patient_stiffness
        F = p.F0 + p.F1 * (1 + d_f1) * pe - mg + plant.voluntary_force(t)
        b = p.B_i if v > 0 else (p.B_d_low if pe < p.P_B else p.B0_d_high + p.B1_d_high * pe)
        b += p.patient_damping + p.friction_viscous
        a = (F - K * x - b * v - p.friction_coulomb * math.tanh(v / V_SLIP)) / m
        out = [v, a, (u - pv) / valve.tau, dpm]
        out += [(q - yi) / TAU_PLAY for q, yi in zip(plays, y[4:])]
        return np.array(out)

    x0 = SimRig(params).x
    y0 = [x0, 0.0, VALVE_P_MIN, VALVE_P_MIN] + [VALVE_P_MIN] * n_ops
    t_eval = dt * np.arange(1, n + 1)
    atol = [rtol * 1e-3, rtol * 1e-1, rtol * 1e3, rtol * 1e3] + [rtol * 1e3] * n_ops
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, n * dt), y0, method=method, t_eval=t_eval, rtol=rtol, atol=atol)
    elapsed = time.perf_counter() - t0
    if not sol.success:
        raise RuntimeError(sol.message)
    return elapsed, sol.y[0]


def main() -> None:
    """Print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated duration [s]")
    ap.add_argument("--ivp-seconds", type=float, default=5.0,
                    help="duration of the solve_ivp comparison run [s] (it is slow)")
    ap.add_argument("--repeat", type=int, default=5, help="timings per figure (median)")
    args = ap.parse_args()

    params = RigParams.load(SOURCE_ROOT / RIG_FILE_V2)
    print(f"machine: {os.cpu_count()} cpus, Python {platform.python_version()}, "
          f"{platform.machine()}, load average {os.getloadavg()[0]:.2f}")
    n = int(round(args.seconds / params.dt))
    cmds = commands(n, params.dt)
    rig = SimRig(params)
    best, t_run = timings(lambda: run_rig(rig, cmds), args.repeat)
    print(f"{params.name} SimRig sample+command+step at 1 kHz: {t_run / n * 1e6:.2f} us per "
          f"period (median of {args.repeat}; best {best / n * 1e6:.2f} us)")
    print(f"{args.seconds:g} s run at 1 kHz (full rig): {t_run * 1e3:.1f} ms "
          f"(best {best * 1e3:.1f} ms)")

    rig.reset()
    run = rig.run_open_loop(np.array(cmds))
    plant = HystereticPlant(params.plant)
    pressures = run["p_valve"].tolist()

    def plant_only() -> float:
        plant.reset(run["x"][0])
        t0 = time.perf_counter()
        for P in pressures:
            plant.step(P, 0.0, params.dt)
        return time.perf_counter() - t0

    print(f"HystereticPlant.step alone: {timings(plant_only, args.repeat)[1] / n * 1e6:.2f}"
          " us per step (median)")

    x_ours = np.append(run["x"][1:], rig.x)
    x_ref = fine_run(params, run["u"], 100)
    print(f"this simulator vs itself at dt/100: max |dx| = "
          f"{np.max(np.abs(x_ours - x_ref)) * 1e6:.3f} um")

    m = int(round(args.ivp_seconds / params.dt))
    t_short = timings(lambda: run_rig(rig, cmds[:m]), args.repeat)[1]
    for method, rtol in (("LSODA", 1e-6), ("Radau", 1e-6)):
        t_ivp, x_ivp = scipy_run(params, run["u"][:m], method, rtol)
        print(f"solve_ivp {method} (rtol {rtol:g}) on the first {args.ivp_seconds:g} s: "
              f"{t_ivp:.2f} s, {t_ivp / t_short:.0f}x the simulator's median "
              f"({t_short * 1e3:.1f} ms); max |x_sim - x_ivp| = "
              f"{np.max(np.abs(x_ours[:m] - x_ivp)) * 1e6:.3f} um")


if __name__ == "__main__":
    main()
