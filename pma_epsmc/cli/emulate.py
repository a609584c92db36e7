"""``pma-epsmc emulate``: the serial rig's board emulated on a pseudo-terminal."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import signal
from typing import Union

from pma_epsmc.driver.emulator import BoardRig, Emulator, FAULTS, PairBoardRig
from pma_epsmc.sim.pair import PairParams, SimPair
from pma_epsmc.sim.rig import RigParams, SimRig


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``pma-epsmc emulate``."""
    parser.add_argument("--rig", type=Path, help="rig parameter file (default: pma-bench-v1)")
    parser.add_argument(
        "--pair", nargs="?", const="", default=None, metavar="FILE",
        help="a two-valve board on an antagonistic pair (FILE: its parameters, e.g. "
             "config/knee_pair.yaml; none: the shipped knee)",
    )
    parser.add_argument("--seed", type=int, default=None, help="seed of the sensor noise")
    parser.add_argument(
        "--timeout-ms", type=int, default=100, help="firmware command timeout [ms] (default 100)"
    )
    parser.add_argument("--record", type=Path, help="CSV record of what reached the valve")
    parser.add_argument("--duration", type=float, default=math.inf, help="stop after [s]")
    parser.add_argument("--link", type=Path, help="also make this symlink to the port")
    parser.add_argument("--fault", choices=FAULTS, help="fault to inject (tests, benchmarks)")
    parser.add_argument(
        "--fault-at", type=float, default=1.0,
        help="seconds after the first ARM (default 1; inf: only on SIGUSR1)",
    )
    parser.add_argument(
        "--fault-duration", type=float, default=math.inf, help="how long it lasts [s]"
    )
    parser.add_argument(
        "--parent", type=int, default=None,
        help="stop (valve vented) when process PARENT is gone (the driver's own emulator)",
    )


def run(args: argparse.Namespace) -> int:
    """
    Start the emulator, print the port path, run until SIGINT/SIGTERM or ``--duration``.

    SIGUSR1 starts the ``--fault`` at once (tests start it when the loop runs).
    """
    sim: Union[SimPair, SimRig]
    rig: BoardRig
    if args.pair is not None:
        sim = SimPair(PairParams.load(args.pair) if args.pair else PairParams())
        rig, valves = PairBoardRig(sim), 2
    else:
        sim = rig = SimRig(RigParams.load(args.rig) if args.rig else RigParams())
        valves = 1
    if args.seed is not None:
        sim.reset(args.seed)
    record = open(args.record, "w", encoding="utf-8") if args.record else None
    emu = Emulator(
        rig, args.timeout_ms, record, args.fault, args.fault_at, args.fault_duration,
        valves=valves,
    )
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: emu.stop())
    signal.signal(signal.SIGUSR1, lambda *_: emu.trigger_fault())
    if args.link:
        args.link.unlink(missing_ok=True)
        args.link.symlink_to(emu.port)
    print(emu.port, flush=True)
    try:
        emu.run(args.duration, args.parent)
    finally:
        if args.link:
            args.link.unlink(missing_ok=True)
        if record is not None:
            record.close()
    return 0
