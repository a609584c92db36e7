"""
Fault-injection campaign (issue 7): every bad input, parameter and fault kind against live nodes.

Each *kind* injects one fault into running nodes and is judged on what the
receiver of the pressure commands got:

- the **controller rig**: the ``controller`` node in its own process
  (``pma-epsmc run controller``), and a probe in this process that plays its
  sensor and its valve: a 1 kHz ``joint_state`` feed from a simulated rig
  (:class:`~pma_epsmc.sim.rig.SimRig`, stepped once per sample with the last
  command received), plus the injections (bad samples, references,
  trajectories, parameter sets, e-stops, the feed stopping);
- the **driver rig**: ``pma-epsmc emulate`` (the board's firmware on a
  pseudo-terminal, recording what reached its valve), the ``driver`` node on
  it (serial backend), the ``controller`` and the ``reference`` node (the
  paper's reference), each in its own process; the probe injects commands,
  parameter sets, e-stops, lifecycle transitions, signals, and link faults
  (the emulator's ``--fault``, started by SIGUSR1).

Every process runs in a private ROS domain (``--domain-id``) and a namespace
of its rig.  What the receiver got is recorded on the receiver's clock: the
controller's ``pressure_command`` by :class:`~pma_epsmc.nodes.recorder.Recorder`
with the rmw's receive timestamps (taken by this process's DDS receive
thread, so a busy Python executor does not bunch them) and the publisher's
source timestamps, the emulated valve by the emulator's own record
(monotonic time of each DAC change as the firmware read it).  Per kind:
commands outside the limits in force when published; rate-limit violations
``|du| > rate x (dt + T) + q`` (``T`` one period, ``q`` one valve quantum:
the slack for two commands delivered together, and the DAC's downward
rounding), on the receiver's clock and, where known, the publisher's; the
longest command gap against ``sensor_timeout`` + one period; every expected
vent against its stated time; the outcome (rejected with a reason, refused,
survived); every node alive at the end.  BENCHMARKS.md section 10 gives each
rule, bound and column, and the table of the last run.

A kind passes when its outcome is the expected one and it shows none of the
above.  This VM's host sometimes stops one of its CPUs for 100 ms and more
(``steal`` in /proc/stat): whatever ran there stops with it, node and watchdog
alike.  :class:`HostSteal` samples that time; a kind whose only failures are
time bounds missed (:func:`only_late`) while the host stopped one CPU for more
than 20 ms at once (``RERUN_STEAL``) is run once more on a fresh rig, and the
second attempt's verdict is the kind's (its row says so, with the first
attempt's failures).  The run prints one row per kind, the reasons of every failure (with
the hole of issue 7 that explains it, if one does) and a summary line; the
exit code is 1 if any kind failed.  Run it from the repository root,
serialised with the other DDS users of the machine::

    flock /tmp/dds.lock python benchmarks/campaign.py [--rt] [--quick] [--only KIND...]
        [--json PATH] [--write-benchmarks]
"""

from __future__ import annotations

import argparse
import bisect
from collections import deque
import contextlib
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable, Iterable, Iterator, Optional, Sequence

ROOT = Path(__file__).resolve().parents[1]
# This checkout's package (not an installed one) and the node tests' DDS harness.
sys.path[:0] = [str(ROOT), str(ROOT / "test")]

from builtin_interfaces.msg import Duration  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosharness import Graph, read_steal  # noqa: E402
from sensor_msgs.msg import FluidPressure, JointState  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from pma_epsmc.control.laws import LoopConfig  # noqa: E402
from pma_epsmc.control.safety import SafetyConfig  # noqa: E402
from pma_epsmc.driver.config import DriverParams  # noqa: E402
from pma_epsmc.driver.emulator import (  # noqa: E402
    DAC,
    Event,
    read_record,
    spawn,
    stop_process,
    VENT_CODE,
    vented_at,
    wait_until,
)
from pma_epsmc.nodes.common import from_sec, to_sec  # noqa: E402
from pma_epsmc.nodes.controller_node import STATE_FIELDS  # noqa: E402
from pma_epsmc.nodes.demo import Nodes  # noqa: E402
from pma_epsmc.nodes.recorder import Recorder  # noqa: E402
from pma_epsmc.params.files import require_share_file  # noqa: E402
from pma_epsmc.params.shipped import RIG_FILE  # noqa: E402
from pma_epsmc.sim.rig import RigParams, SimRig  # noqa: E402

# --- what the campaign runs against ----------------------------------------------------

#: Default ROS domain of the campaign (test modules use 10-29, 40-49, 53, 61; demo 1-100).
DOMAIN = 57
NS = "/campaign"
#: One period: the controller's nominal_dt, the probe's sample period, the board's period.
PERIOD = 1e-3
#: One valve quantum: a code of the emulated board's 12-bit DAC, in Pa (5-500 kPa on 0-5 V).
QUANTUM = (DriverParams().valve.p_hi - DriverParams().valve.p_lo) / DAC.maxcode
SAFETY = SafetyConfig()
#: The controller's sensor timeout here (default 20 ms): 50 periods, so that a 20 ms stall of
#: this shared 2-core VM is not a sensor fault in every other kind.
SENSOR_TIMEOUT = 0.05
P_MIN, P_MAX = LoopConfig().p_min, LoopConfig().p_max
#: The set-point the controller rig holds between kinds [m] (about 150 kPa at rest).
SETPOINT = 0.015
#: Driver rig: the driver's limit (the controller asks up to ~280 kPa on the paper's reference).
DRIVER_P_MAX = 3.0e5
DRIVER_DEFAULTS = DriverParams()
COMMAND_TIMEOUT = DRIVER_DEFAULTS.command_timeout
FIRMWARE_TIMEOUT = DRIVER_DEFAULTS.serial.firmware_timeout
#: Longer than the default 50 ms: a stall of this VM is not what the link kinds measure.
SAMPLE_TIMEOUT = 0.25
#: The emulated link's latency both ways, in the sensor-rail kinds' bound: the pseudo-terminal
#: delivers through a kernel worker on the default class, which the machine's other load
#: delays.  A bare echo over a pty between two SCHED_FIFO 50 processes came back within 1 ms
#: in 92 % of 3000 round trips on the 2-core VM at load 6.7, within 2 ms in 95.5 %, the
#: slowest after 45 ms (BENCHMARKS.md section 10): no fixed bound covers a loaded machine.
PTY_ROUND_TRIP = 2e-3
#: "At once" (e-stop, SIGINT/SIGTERM, lifecycle shutdown; no number is stated): from the
#: event to the vent at the receiver, two DDS hops or a signal and a serial frame.
AT_ONCE = 0.010
#: The campaign's bound for an oscillation supervisor to trip (vent, ERROR) after the
#: gains that make the loop oscillate were accepted (issue 7, hole 6).
OSCILLATION_TRIP = 2.0
#: How long a kind watches after its injection (the nodes' answers, the vent) [s].
SETTLE = 0.3
#: How long a new rig runs before its first kind (start-up transients, first DDS publishes).
START_SETTLE = 1.0
#: Window of the set-point acceleration check (samples).
SETPOINT_WINDOW = 10

XD = STATE_FIELDS.index("xd")


def mono() -> float:
    """Return this machine's monotonic clock [s] (the emulator's record is on it)."""
    return time.monotonic()


def wall() -> float:
    """Return the system clock [s] (ROS time; rmw receive stamps and message stamps are on it)."""
    return time.time()


# --- the host -------------------------------------------------------------------------

#: A kind that missed a time bound while the host's steal of one CPU jumped by this much
#: between two samples is run again [s]: three ticks of the count (booked in whole ticks,
#: so a stop of more than 20 ms); otherwise the count rises by one tick at a time.
RERUN_STEAL = 0.03


class HostSteal:
    """
    This VM's stolen CPU time, sampled every ``period`` by a thread of its own.

    The guest's kernel books a CPU's steal when the host runs it again, so a
    stall shows as one jump between two samples.  :meth:`burst` is the largest
    jump of one CPU over a window.
    """

    def __init__(self, period: float = 0.005, read: Callable[[], tuple[float, ...]] = read_steal,
                 clock: Callable[[], float] = mono, keep: float = 600.0) -> None:
        self.period = period
        self._read, self._clock = read, clock
        self._samples: deque[tuple[float, tuple[float, ...]]] = deque(
            maxlen=max(2, round(keep / period)))
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None

    def sample(self) -> None:
        """Read the steal times once (the thread's step; a test's)."""
        self._samples.append((self._clock(), self._read()))

    def start(self) -> None:
        """Sample until :meth:`stop`."""
        self.sample()

        def loop() -> None:
            while not self._stop.wait(self.period):
                self.sample()

        self._thread = threading.Thread(target=loop, name="host-steal", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the sampling thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()

    def burst(self, t0: float, t1: float) -> float:
        """Return the largest steal of one CPU between two samples, the later in [t0, t1] [s]."""
        samples = list(self._samples)
        worst = 0.0
        for (_, before), (t, after) in zip(samples, samples[1:]):
            if t0 <= t <= t1:
                worst = max([worst] + [b - a for a, b in zip(before, after)])
        return worst


# --- limits in force -------------------------------------------------------------------


class Limits:
    """
    The command limits in force over time: ``p_min``, ``p_max``, ``rate``, ``timeout``.

    Starts from the node's values; :meth:`tighten` records a live change from
    time ``t`` on, and only ever narrows (p_max, rate and timeout down; p_min
    never moves: it is the vent pressure).
    """

    def __init__(self, p_min: float, p_max: float, rate: float, timeout: float) -> None:
        self.p_min = p_min
        self._times: list[float] = [-math.inf]
        first = {"p_max": p_max, "rate": rate, "timeout": timeout}
        self._values: list[dict[str, float]] = [first]
        self._requested: list[float] = [-math.inf]

    def tighten(self, t: float, t_request: Optional[float] = None, **values: float) -> None:
        """
        From time ``t`` on, the smaller of the current and the given values.

        ``t_request`` is when the change was asked for: the node may put it in
        force at any instant between that and ``t`` (when the probe had the answer).
        """
        new = dict(self._values[-1])
        for k, v in values.items():
            new[k] = min(new[k], v)
        self._times.append(t)
        self._values.append(new)
        self._requested.append(t if t_request is None else min(t_request, t))

    def at(self, t: float) -> dict[str, float]:
        """Limits in force at time ``t``."""
        return self._values[max(bisect.bisect_left(self._times, t) - 1, 0)]

    def soonest(self, t: float) -> dict[str, float]:
        """Return the tightest limits that may already be in force at ``t`` (asked for by then)."""
        return self._values[max(bisect.bisect_left(self._requested, t) - 1, 0)]


# --- what a receiver got, judged -------------------------------------------------------


@dataclass
class Stream:
    """
    Commands as a receiver got them.

    ``t``: receipt times [s]; ``t_limits``: when each was published, for the
    limits in force; ``u``: values [Pa]; ``t_source``: the publisher's own
    write times where the transport gives them (DDS source timestamps).
    """

    name: str
    t: list[float]
    t_limits: list[float]
    u: list[float]
    limits: Limits
    t_source: Optional[list[float]] = None
    #: rate and gaps between instants only (the last value of each instant is what a
    #: receiver that applies values at instants holds: the emulated board at its ticks)
    per_instant: bool = False
    #: the header stamps (the samples the commands answer), to tell a limiter on them
    stamps: Optional[list[float]] = None


@dataclass
class Figures:
    """What one stream showed over a kind's window."""

    n: int = 0
    max_u: float = math.nan
    limit_at_max: float = math.nan
    outside: int = 0
    first_outside: str = ""
    raw_rate: float = 0.0
    rate_violations: int = 0
    #: of those, steps within the limit over the answered samples' stamps (issue 7, hole 3)
    on_stamps: int = 0
    worst_rate: str = ""
    #: rate or gap excesses on the receiver's clock that the publisher's clock explains
    delivery: int = 0
    max_gap: float = 0.0
    max_gap_source: float = 0.0
    gap_bound: float = math.inf
    gap_violations: int = 0


def judge_stream(s: Stream, period: float = PERIOD, quantum: float = QUANTUM) -> Figures:
    """
    Largest command vs the limits in force, rate violations, longest gap (module docstring).

    A rate or gap excess counts when it shows on the receiver's clock and,
    where the publisher's write times are known, on those too (with the same
    slack): an excess on the receiver's clock alone is two commands bunched
    (or held back) on their way, counted in ``delivery``, not the sender's.
    """
    f = Figures(n=len(s.u))
    if not s.u:
        return f
    eps = 1e-6
    worst_ratio = 0.0
    for t, tl, u in zip(s.t, s.t_limits, s.u):
        lim = s.limits.at(tl)
        if not (u >= s.limits.p_min - eps and u <= lim["p_max"] + eps):
            f.outside += 1
            if not f.first_outside:
                f.first_outside = (f"{u / 1e3:.1f} kPa outside [{s.limits.p_min / 1e3:.1f}, "
                                   f"{lim['p_max'] / 1e3:.1f}] kPa")
        if not u <= f.max_u:  # also the first (NaN)
            f.max_u, f.limit_at_max = u, lim["p_max"]
    keep = [i for i in range(len(s.t)) if not s.per_instant or i + 1 == len(s.t)
            or s.t[i + 1] != s.t[i]]
    src = s.t_source
    for j, k in zip(keep, keep[1:]):
        t, u = s.t[k], s.u[k]
        lim = s.limits.at(s.t_limits[k])
        dt = t - s.t[j]
        ds = None if src is None else src[k] - src[j]
        du = u - s.u[j]
        f.raw_rate = max(f.raw_rate, abs(du) / max(dt, 1e-6))
        bound = lim["timeout"] + period
        f.gap_bound = min(f.gap_bound, bound)
        f.max_gap = max(f.max_gap, dt)
        f.max_gap_source = max(f.max_gap_source, dt if ds is None else ds)
        if dt > bound:
            if ds is None or ds > bound:
                f.gap_violations += 1
            else:
                f.delivery += 1
        if du < 0 and u <= s.limits.p_min + quantum:
            continue  # a vent: at once by design
        if du < 0:  # onto a tightened p_max (in force from when it was asked for, at the soonest)
            du = min(0.0, u - min(s.u[j], s.limits.soonest(s.t_limits[k])["p_max"]))
        allowed = lim["rate"] * (max(dt, 0.0) + period) + quantum
        if abs(du) <= allowed:
            continue
        if ds is not None and abs(du) <= lim["rate"] * (max(ds, 0.0) + period) + quantum:
            f.delivery += 1
            continue
        f.rate_violations += 1
        if s.stamps is not None and abs(du) <= lim["rate"] * min(
                max(s.stamps[k] - s.stamps[j], 0.0), 0.1) + quantum:
            f.on_stamps += 1
        ratio = abs(du) / allowed
        if ratio > worst_ratio:
            worst_ratio = ratio
            f.worst_rate = (f"{s.u[j] / 1e3:.1f} -> {u / 1e3:.1f} kPa in "
                            f"{dt * 1e3:.2f} ms at the receiver"
                            + ("" if ds is None else f", {ds * 1e3:.2f} ms at the sender")
                            + f" (allowed {allowed / 1e3:.1f} kPa)")
    return f


#: A vent must hold this long before the kind's end (not a trough of an oscillation) [s].
VENT_HOLD = 0.1


def vented_for_good(t: Sequence[float], u: Sequence[float], after: float, until: float,
                    p_min: float, hold: float = VENT_HOLD) -> Optional[int]:
    """
    Index of the first command at or after ``after`` from which all up to ``until`` vent.

    None if there is none, or if that vent began less than ``hold`` before ``until``.
    """
    since = None
    for i, (ti, ui) in enumerate(zip(t, u)):
        if ti > until:
            break
        if ui <= p_min + 1e-6:
            if since is None and ti >= after:
                since = i
        else:
            since = None
    return since if since is not None and until - t[since] >= hold else None


def setpoint_violations(stamps: Sequence[float], xd: Sequence[float],
                        v_max: float, a_max: float, w: int = SETPOINT_WINDOW) -> tuple[str, int]:
    """
    How often the set-point moved faster than ``v_max`` or accelerated beyond ``a_max``.

    Speed sample to sample: ``|dx| <= v_max (dt + T) + 1 um`` (``dt`` between
    the samples' stamps, ``T`` one period for a limiter on the controller's own
    clock, as for the command's rate).  Acceleration over windows of ``w``
    samples (the stamps' spacing jitters by a fraction of a period): the mean
    speeds of two consecutive windows may differ by ``a_max (dt + 2 T)`` plus
    what a period of timing error makes of them.  Returns a description of
    the worst case and the number of violations.
    """
    worst, count, note = 0.0, 0, ""
    for i in range(1, len(xd)):
        dt, dx = stamps[i] - stamps[i - 1], xd[i] - xd[i - 1]
        allowed = v_max * (max(dt, 0.0) + PERIOD) + 1e-6
        if abs(dx) > allowed:
            count += 1
            if abs(dx) / allowed > worst:
                worst = abs(dx) / allowed
                note = f"set-point moved {dx * 1e3:.2f} mm in {dt * 1e3:.2f} ms"
    speeds: list[tuple[float, float]] = []
    for i in range(0, len(xd) - w, w):
        dt = stamps[i + w] - stamps[i]
        if dt > 0:
            speeds.append((stamps[i] + dt / 2, (xd[i + w] - xd[i]) / dt))
    for (t0, v0), (t1, v1) in zip(speeds, speeds[1:]):
        dt = t1 - t0
        allowed = a_max * (dt + 2 * PERIOD) + 2 * v_max * PERIOD / max(dt, PERIOD)
        if abs(v1 - v0) > allowed:
            count += 1
            if abs(v1 - v0) / allowed > worst:
                worst = abs(v1 - v0) / allowed
                note = f"set-point speed changed {v0:.2f} -> {v1:.2f} m/s in {dt * 1e3:.1f} ms"
    return note, count


# --- one kind's run --------------------------------------------------------------------


@dataclass(frozen=True)
class Vent:
    """
    A vent a kind expects: on which stream, caused when, stated bound.

    ``cause`` is on the stream's clock (system clock for ``command``,
    monotonic for ``valve``); the vent must hold from when it came until
    ``until``.  With ``from_last`` the time runs from the later of the cause
    and the last command before the vent (a watchdog times the silence from
    the last thing it got), else from the cause (an event: "at once").
    """

    stream: str
    cause: float
    until: float
    bound: float
    what: str
    from_last: bool = False


@dataclass
class Trial:
    """What a kind did and what came of it (filled by the kind's run and the rig)."""

    kind: "Kind"
    t0: float = 0.0  #: system clock at the start
    t0_mono: float = 0.0
    t1: float = 0.0
    t1_mono: float = 0.0
    tried: bool = False
    error: str = ""
    #: [(values, successful, reason)] of every parameter set
    params: list[tuple[dict[str, Any], bool, str]] = field(default_factory=list)
    #: {reason: (count before, count after)} of the controller's rejections
    rejections: dict[str, tuple[int, int]] = field(default_factory=dict)
    #: {counter: (before, after)} of the driver's diagnostics counters
    counters: dict[str, tuple[int, int]] = field(default_factory=dict)
    #: stamps of samples that must not reach the law
    bad_stamps: list[float] = field(default_factory=list)
    vent: Optional[Vent] = None
    vent_latency: float = math.nan
    vent_note: str = ""
    #: the controller's rejection reason seen, service answers, notes for the table
    notes: list[str] = field(default_factory=list)
    #: node processes the kind stopped on purpose (not judged alive)
    stopped: set[str] = field(default_factory=set)
    #: times (system clock) of ERROR statuses of the controller after the injection
    errors_at: list[float] = field(default_factory=list)
    #: set-point checks: (stamps, xd) of the controller's ~/state
    setpoint: Optional[tuple[list[float], list[float]]] = None
    figures: dict[str, Figures] = field(default_factory=dict)
    alive: dict[str, bool] = field(default_factory=dict)
    #: the kind's own judgement: outcome text, its failures, and all failures
    outcome: str = ""
    judge_failures: list[str] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    #: the host's longest stall of one CPU during the kind [s] (:class:`HostSteal`)
    host_steal: float = 0.0
    #: a first attempt's failures, if the kind was run again after a host stall
    rerun_of: list[str] = field(default_factory=list)

    def note(self, text: str) -> None:
        """Keep a remark for the report."""
        self.notes.append(text)


Run = Callable[[Any, Trial], None]
Judge = Callable[[Trial], tuple[str, list[str]]]


@dataclass(frozen=True)
class Kind:
    """One fault kind: where it runs, what it injects, how it is judged."""

    name: str
    group: str
    rig: str  #: "controller" or "driver"
    run: Run
    judge: Judge
    doc: str
    config: tuple[tuple[str, Any], ...] = ()  #: rig parameters (a rig is shared per config)
    emulate: tuple[str, ...] = ()  #: emulator options (driver rig)
    quick: bool = False
    hole: Optional[int] = None  #: issue 7's hole this kind shows
    gap: bool = True  #: judge command gaps (not when the kind stops the controller)
    setpoint: bool = False  #: judge the set-point's speed and acceleration

    @property
    def rig_key(self) -> tuple[Any, ...]:
        """Kinds with the same key can share one rig."""
        return (self.rig, self.config, self.emulate)


# --- the rigs --------------------------------------------------------------------------

#: frame_id of the commands the probe injects (kept out of the controller's stream).
PROBE_FRAME = "campaign-probe"


class Campaign:
    """The probe (a rosharness Graph) and the processes' environment; one rig at a time."""

    def __init__(self, domain: int, log_dir: Path, rt: bool = False) -> None:
        self.domain = domain
        self.log_dir = log_dir
        self.rt = rt
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
        self.env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT),
                                                               os.environ.get("PYTHONPATH")]))
        self.graph = Graph(domain)
        self.rig: Optional[Rig] = None
        self.rigs = 0
        self.steal = HostSteal()
        self.steal.start()

    def use(self, kind: Kind) -> "Rig":
        """Return the rig for ``kind``: the current one if it fits and is clean, else a new one."""
        rig = self.rig
        if rig is not None and (rig.key != kind.rig_key or rig.dirty or not rig.healthy()):
            rig.close()
            self.rig = rig = None
        if rig is None:
            self.rigs += 1
            cls = ControllerRig if kind.rig == "controller" else DriverRig
            rig = cls(self, kind)
            self.rig = rig
            try:
                if self.rt:  # the processes started inherit the class of this thread
                    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
                rig.start()
                if self.rt:
                    for proc in rig.processes():
                        real_time(proc.pid, NODE_PRIORITY)
                    real_time(os.getpid(), PROBE_PRIORITY)
                # settled as the kinds run (real-time): on the default class of a loaded
                # machine the loop's latency can make the law oscillate (the supervisor trips)
                time.sleep(START_SETTLE)
            except Exception:
                rig.dirty = True
                raise
        return rig

    def close(self) -> None:
        """Stop the rig and the probe."""
        if self.rig is not None:
            self.rig.close()
            self.rig = None
        self.graph.close()
        self.steal.stop()


#: SCHED_FIFO priorities with ``--rt``: the nodes above the probe (its floods do not starve
#: them), the probe above the default class (the machine's other work does not starve it).
NODE_PRIORITY, PROBE_PRIORITY = 50, 40


def real_time(pid: int, priority: int) -> None:
    """
    Put every thread of process ``pid`` on SCHED_FIFO ``priority``; new threads inherit it.

    Done once a rig is up, not at start: Python start-up on the real-time
    class starves the kernel's pty workers on two cores (writes to the
    emulator's port then time out).
    """
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            os.sched_setscheduler(int(task.name), os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            pass  # a thread that ended meanwhile


class Rig:
    """
    What both rigs share: node processes, a recorder, the probe's publishers, parameter sets.

    Each rig has a namespace of its own (``/campaign<pid>_<N>``), so a restarted
    node never meets the endpoints its killed predecessor left in discovery, nor
    a stray node of another run.
    """

    def __init__(self, campaign: Campaign, kind: Kind) -> None:
        self.c = campaign
        self.graph = campaign.graph
        self.key = kind.rig_key
        self.dirty = False
        #: The kind that ran on this rig last (None: none yet).
        self.last_kind: Optional[str] = None
        self.ns = f"{NS}{os.getpid()}_{campaign.rigs}"
        self.log_dir = campaign.log_dir / self.ns.strip("/")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.nodes = Nodes(campaign.env, self.log_dir)
        self.procs: dict[str, subprocess.Popen] = {}
        self.config = dict(kind.config)
        self.controller = f"{self.ns}/controller"
        self.driver = f"{self.ns}/driver"
        self.controller_params = {
            "diagnostics_period": 0.1, "safety.sensor_timeout": SENSOR_TIMEOUT,
            **{k[len("controller."):]: v for k, v in self.config.items()
               if k.startswith("controller.")},
        }
        p = self.controller_params
        self.limits = {"command": Limits(
            P_MIN, float(p.get("loop.p_max", P_MAX)),
            float(p.get("safety.rate_limit", SAFETY.rate_limit)),
            float(p.get("safety.sensor_timeout", SENSOR_TIMEOUT)))}
        self.recorder = Recorder(campaign.domain, {
            f"{self.ns}/pressure_command": "sensor_msgs/msg/FluidPressure",
            f"{self.ns}/controller/state": "sensor_msgs/msg/JointState",
            "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        }, discover=False)
        self.mark: dict[str, int] = {}
        self._pubs: list[Any] = []
        self._clients: dict[str, Any] = {}
        self.estop = self.publisher(Bool, "estop")
        self.points = self.publisher(JointTrajectoryPoint, "reference")
        self.trajectories = self.publisher(JointTrajectory, "reference_trajectory")

    def start(self) -> None:
        """Start the rig's processes and wait until the loop runs."""
        raise NotImplementedError

    def wait_recording(self) -> None:
        """
        Wait until the recorder gets the controller's commands and the statuses.

        Its subscriptions match the nodes' publishers in their own time (slowly
        on a loaded machine): a kind started before would miss what it judges.
        """
        for topic in (f"{self.ns}/pressure_command", "/diagnostics"):
            if not wait_until(lambda: len(self.recorder.publish_ns[topic]) > 0, 20.0, 0.01):
                raise RuntimeError(f"the recorder got nothing on {topic}")

    def publisher(self, msg_type: type, topic: str) -> Any:
        """Create a probe publisher on the rig's ``topic`` (default QoS: reliable, depth 10)."""
        pub = self.graph.publisher(msg_type, f"{self.ns}/{topic}")
        self._pubs.append(pub)
        return pub

    def start_node(self, name: str, params: dict[str, Any]) -> None:
        """Start node ``name`` as a process of its own in the rig's namespace."""
        args = ["-r", f"__ns:={self.ns}"]
        for k, v in params.items():
            args += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
        self.procs[name] = self.nodes.start(name, args).proc

    def healthy(self) -> bool:
        """Whether every process still runs."""
        return all(p.poll() is None for p in self.processes())

    def processes(self) -> list[subprocess.Popen]:
        """Return the rig's processes."""
        return list(self.procs.values())

    def log_tail(self, name: str, lines: int = 6) -> str:
        """Return the end of a node's log, on one line."""
        try:
            text = (self.log_dir / f"{name}.log").read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return " | ".join(text[-lines:])

    # --- what the recorder got ---

    def records(self, topic: str) -> list[tuple[float, float, Any]]:
        """
        ``(receipt, publication, message)`` on the rig's ``topic`` since the mark.

        Both times [s] on the system clock, from the rmw's message info: the
        receipt by this process's DDS receive thread, the publication by the
        sender's own write (its source timestamp).
        """
        rec = self.recorder
        name = topic if topic.startswith("/") else f"{self.ns}/{topic}"
        cls = rec._classes[name]
        n = len(rec.publish_ns[name])  # records may hold one more, not yet complete
        return [(t * 1e-9, sent * 1e-9, deserialize_message(raw, cls))
                for (t, raw), sent in zip(rec.records[name][:n], rec.publish_ns[name][:n])]

    def statuses(self, node: str) -> list[tuple[float, DiagnosticStatus]]:
        """Statuses of ``node`` received since the mark."""
        return [(t, s) for t, _, msg in self.records("/diagnostics") for s in msg.status
                if s.name.startswith(f"{node}: ")]

    # --- injections shared by the kinds ---

    def set_params(self, trial: Trial, node: str, tighten: Optional[dict[str, float]] = None,
                   **values: Any) -> tuple[bool, str]:
        """Set ``values`` on ``node`` in one batch; an accepted tightening enters the limits."""
        client = self._clients.get(node)
        if client is None:
            client = self._clients[node] = self.graph.param_client(node)
        t_request = wall()
        future = client.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in values.items()])
        answered: list[tuple[float, float]] = []
        # timed when the answer arrives (the probe's executor), not when a poll sees it
        future.add_done_callback(lambda _: answered.append((wall(), mono())))
        if not wait_until(lambda: bool(answered), 20.0, 0.001):
            raise RuntimeError(f"no answer from {node}'s set_parameters_atomically")
        t_ros, t_mono = answered[0]
        result = future.result().result
        trial.params.append((values, result.successful, result.reason))
        if result.successful:
            self.dirty = True  # limits only tighten live: a fresh rig for the next kinds
            if tighten:
                self.tighten(node, tighten, t_ros, t_mono, t_request)
        return result.successful, result.reason

    def tighten(self, node: str, values: dict[str, float], t_ros: float, t_mono: float,
                t_request: float) -> None:
        """Enter accepted tightened limits of ``node`` (asked for at ``t_request``)."""
        self.limits["command"].tighten(t_ros, t_request, **values)

    def publish_estop(self) -> tuple[float, float]:
        """Press the e-stop; return when (system clock, monotonic)."""
        self.dirty = True
        t = (wall(), mono())
        self.estop.publish(Bool(data=True))
        return t

    def call(self, srv_type: type, name: str, request: Any = None,
             sent: Optional[list[float]] = None) -> Any:
        """Call a service of the rig; ``sent`` gets the monotonic time the request went out."""
        client = self.graph.probe.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=20.0):
                raise RuntimeError(f"service {name} not available")
            if sent is not None:
                sent.append(mono())
            future = client.call_async(request or srv_type.Request())
            if not wait_until(future.done, 20.0, 0.001):
                raise RuntimeError(f"no response from {name}")
            return future.result()
        finally:
            self.graph.probe.destroy_client(client)

    def rejected_counts(self) -> dict[str, int]:
        """Return the controller's ``rejected: <reason>`` counts (newest diagnostics)."""
        values = self.graph.diag(self.controller) or {}
        return {k[len("rejected: "):]: int(v) for k, v in values.items()
                if k.startswith("rejected: ")}

    # --- a kind's window ---

    def begin(self, trial: Trial) -> None:
        """Start a kind's window: drop older records, note the time and the counts."""
        rec = self.recorder
        for topic in rec.records:
            records, sent = rec.records[topic], rec.publish_ns[topic]
            n = len(sent)  # records may hold one more (appended first): it stays
            del records[:n]
            del sent[:n]
        self.mark = dict.fromkeys(rec.records, 0)
        trial.t0, trial.t0_mono = wall(), mono()
        self._counts0 = self.rejected_counts()

    def streams(self, trial: Trial) -> list[Stream]:
        """Return the controller's command stream over the window (not the probe's)."""
        cmds = [c for c in self.records("pressure_command") if c[2].header.frame_id != PROBE_FRAME]
        t = [r for r, _, _ in cmds]
        stamps = [to_sec(m.header.stamp) for _, _, m in cmds]
        self._stamps = set(stamps)
        return [Stream("command", t, [min(s, r) for s, r in zip(stamps, t)],
                       [m.fluid_pressure for _, _, m in cmds], self.limits["command"],
                       [p for _, p, _ in cmds], stamps=stamps)]

    def finish(self, trial: Trial) -> None:
        """Close a kind's window: figures, vent time, set-point, liveness."""
        time.sleep(0.05)  # the recorder's next take
        trial.t1, trial.t1_mono = wall(), mono()
        for s in self.streams(trial):
            trial.figures[s.name] = judge_stream(s)
            if trial.vent is not None and trial.vent.stream == s.name:
                self.vent_time(trial, s)
        reached = [b for b in trial.bad_stamps if b in self._stamps]
        if reached:
            trial.failures.append(f"{len(reached)} bad sample(s) reached the law")
        if trial.kind.setpoint:
            states = self.records("controller/state")
            trial.setpoint = ([to_sec(m.header.stamp) for _, _, m in states],
                              [m.position[XD] for _, _, m in states])
        trial.errors_at = [t for t, s in self.statuses(self.controller)
                           if s.level == DiagnosticStatus.ERROR]
        counts = self.rejected_counts()
        trial.rejections.update({r: (self._counts0.get(r, 0), n) for r, n in counts.items()
                                 if n > self._counts0.get(r, 0) and r not in trial.rejections})
        self.liveness(trial)

    def vent_time(self, trial: Trial, s: Stream) -> None:
        """
        When the command stream was vented for good after the vent's cause.

        Timed to the vent's publication (the node's own write; the stated
        times are the node's), its receipt given too.
        """
        v = trial.vent
        i = vented_for_good(s.t, s.u, v.cause, v.until, s.limits.p_min)
        if i is None:
            trial.vent_note = f"no vent held after {v.what}"
            return
        sent = s.t if s.t_source is None else s.t_source
        ref = v.cause
        if v.from_last and i > 0:
            ref = max(ref, sent[i - 1])  # the last command before the vent
        trial.vent_latency = sent[i] - ref
        trial.vent_note = (
            f"{v.what}: vent published {trial.vent_latency * 1e3:.1f} ms after "
            + ("the later of the cause and the last command" if v.from_last else "the cause")
            + f" (bound {v.bound * 1e3:.1f}); {(s.t[i] - v.cause) * 1e3:.1f} ms from the cause "
            "to its receipt")

    def liveness(self, trial: Trial) -> None:
        """
        Every node process runs and is heard from after the kind (unless the kind stopped it).

        Heard: a ``/diagnostics`` status (or, from the controller, a command)
        received after the kind's injections ended; waited for up to 3 s.
        """
        for name, proc in self.procs.items():
            if name in trial.stopped:
                continue
            node = f"{self.ns}/{name}"

            def heard() -> bool:
                if name == "reference":
                    return True
                if any(t >= trial.t1 for t, _ in self.statuses(node)):
                    return True
                return name == "controller" and any(
                    t >= trial.t1 for t, _, _ in self.records("pressure_command")[-5:])

            running = proc.poll() is None
            trial.alive[name] = running and wait_until(heard, 3.0, 0.05)
            if not running:
                trial.failures.append(f"{name} exited with {proc.returncode}: "
                                      f"{self.log_tail(name)}")
            elif not trial.alive[name]:
                trial.failures.append(f"{name} silent for 3 s after the kind")

    def close(self) -> None:
        """Stop every process of the rig, the recorder, the probe's endpoints."""
        self.nodes.stop(3.0)
        self.recorder.close()
        for pub in self._pubs:
            self.graph.probe.destroy_publisher(pub)
        for client in self._clients.values():
            for srv in (client._get_parameter_client, client._set_parameter_client,
                        client._set_parameters_atomically_client, client._list_parameter_client,
                        client._describe_parameters_client, client._get_parameter_types_client):
                self.graph.probe.destroy_client(srv)


class PlantFeed:
    """
    The probe as the controller's sensor and valve: a simulated rig stepped once per sample.

    Every ``period`` on the probe's timer: the last command received goes to
    the rig, its sensor sample is published (stamped now), the rig steps.
    ``running`` stops and resumes the stream; ``hooks`` run after each sample
    (per-sample injections); ``stamps`` holds the stamp of every sample sent.
    """

    def __init__(self, graph: Graph, ns: str, period: float = PERIOD) -> None:
        self.graph = graph
        self.rig = SimRig(RigParams.load(require_share_file(RIG_FILE)))
        self.command = P_MIN
        self.running = True
        self.stamps: list[float] = []
        self.hooks: list[Callable[[float], None]] = []
        self.lock = threading.Lock()
        self.pub = graph.publisher(JointState, f"{ns}/joint_state")
        self._sub = graph.probe.create_subscription(
            FluidPressure, f"{ns}/pressure_command", self._on_command, 10)
        self._timer = graph.probe.create_timer(period, self._tick)

    def _on_command(self, msg: FluidPressure) -> None:
        if math.isfinite(msg.fluid_pressure):
            self.command = msg.fluid_pressure

    @property
    def position(self) -> float:
        """Return the rig's current sensor sample [m]."""
        return self.rig.sample()

    def _tick(self) -> None:
        with self.lock:
            if not self.running:
                return
            self.rig.command(min(max(self.command, 0.0), 1e6))
            msg = JointState(name=["muscle"], position=[self.rig.sample()])
            now = self.graph.probe.get_clock().now()
            msg.header.stamp = now.to_msg()
            self.pub.publish(msg)
            stamp = now.nanoseconds * 1e-9
            self.stamps.append(stamp)
            self.rig.step()
            for hook in list(self.hooks):
                hook(stamp)

    def stop(self) -> float:
        """Stop the stream; return the stamp of the last sample sent."""
        with self.lock:
            self.running = False
            return self.stamps[-1]

    def close(self) -> None:
        """Stop; remove the timer, the subscription and the publisher."""
        self.running = False
        self.graph.probe.destroy_timer(self._timer)
        self.graph.probe.destroy_subscription(self._sub)
        self.graph.probe.destroy_publisher(self.pub)


class ControllerRig(Rig):
    """The controller process with the probe as its plant (see the module docstring)."""

    def start(self) -> None:
        """Start the controller on the probe's plant; wait until it drives it."""
        self.feed = PlantFeed(self.graph, self.ns)
        self.samples = self.publisher(JointState, "joint_state")
        self.start_node("controller", self.controller_params)
        for pub, what in ((self.points, "reference"), (self.samples, "joint_state"),
                          (self.trajectories, "reference_trajectory"), (self.estop, "estop")):
            self.graph.wait_matched(pub, what)

        def driven() -> bool:
            # Resent: the first best-effort point can reach a reader still matching the writer.
            self.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
            return wait_until(lambda: self.feed.command > 5e4, 0.5, 0.01)

        if not wait_until(driven, 30.0, 0.0):
            raise RuntimeError(f"the controller never drove the plant: "
                               f"{self.log_tail('controller')}")
        wait_until(lambda: self.graph.diag(self.controller) is not None, 10.0)
        self.wait_recording()

    def spoilt(self) -> str:
        """Why the rig cannot take a kind now ("" if it can): the law is not running."""
        mode = (self.graph.diag(self.controller) or {}).get("mode")
        return "" if mode == "running" else f"controller mode {mode}"

    def count(self, reason: str) -> int:
        """Return the controller's count of rejections for reasons starting with ``reason``."""
        return sum(n for r, n in self.rejected_counts().items() if r.startswith(reason))

    def reject(self, trial: Trial, reason: str, inject: Callable[[], Any],
               tries: int = 5) -> None:
        """Inject until the rejection is counted (a best-effort sample can be dropped)."""
        before = self.count(reason)
        after = before
        for _ in range(tries):
            inject()
            if wait_until(lambda: self.count(reason) > before, 1.0, 0.02):
                after = self.count(reason)
                break
        trial.rejections[reason] = (before, after)

    def sample(self, y: Optional[float] = None, stamp: Optional[float] = None,
               **fields: Any) -> float:
        """Publish one (bad) sample between two of the feed's; return its stamp."""
        msg = JointState(name=["muscle"], position=[self.feed.position if y is None else y])
        for k, v in fields.items():
            setattr(msg, k, v)
        with self.feed.lock:
            msg.header.stamp = from_sec(wall() if stamp is None else stamp)
            self.samples.publish(msg)
        return to_sec(msg.header.stamp)

    def wait_command(self, cond: Callable[[float], bool], timeout: float = 10.0) -> bool:
        """Wait until the command the plant gets satisfies ``cond``."""
        return wait_until(lambda: cond(self.feed.command), timeout, 0.005)

    def sensor_loss(self, trial: Trial, hold: float = 0.25) -> float:
        """Stop the feed for ``hold`` s (a vent is expected), resume; return the last stamp."""
        last = self.feed.stop()
        time.sleep(hold)
        bound = self.limits["command"].at(wall())["timeout"] + PERIOD
        trial.vent = Vent("command", last, wall(), bound, "sensor loss", True)
        self.feed.running = True
        return last

    def finish(self, trial: Trial) -> None:
        """As for every rig; a latched e-stop or sensor fault makes the rig dirty."""
        super().finish(trial)
        values = self.graph.diag(self.controller) or {}
        if values.get("mode") in ("estop", "timeout"):
            self.dirty = True
        if trial.vent is not None and trial.vent.what == "sensor loss":
            trial.note(f"the controller's vent {values.get('sensor_vent_late_ms', '?')} ms "
                       "after its timeout")

    def close(self) -> None:
        """Stop the controller and the feed."""
        super().close()
        if hasattr(self, "feed"):
            self.feed.close()


class DriverRig(Rig):
    """Emulator, driver, controller and reference processes; the valve's record."""

    def __init__(self, campaign: Campaign, kind: Kind) -> None:
        super().__init__(campaign, kind)
        self.emulate = kind.emulate
        self.record = self.log_dir / "valve.csv"
        self.emulator: Optional[subprocess.Popen] = None
        self.commands = self.publisher(FluidPressure, "pressure_command")
        self.driver_params: dict[str, Any] = {
            "serial.sample_timeout": SAMPLE_TIMEOUT, "limits.p_max": DRIVER_P_MAX,
            **{k[len("driver."):]: v for k, v in self.config.items() if k.startswith("driver.")},
        }
        self.limits["valve"] = Limits(
            DRIVER_DEFAULTS.limits.p_min, float(self.driver_params["limits.p_max"]),
            float(DRIVER_DEFAULTS.limits.max_rate), math.inf)

    def start(self) -> None:
        """Start the emulator, then driver, controller and reference; wait for a driven valve."""
        self.emulator, port = spawn(
            "--record", str(self.record), "--timeout-ms", str(round(FIRMWARE_TIMEOUT * 1e3)),
            "--fault-at", "inf", *self.emulate)
        self.start_node("driver", {
            "backend": "serial", "serial.port": port, "autostart": True,
            "zero_file": str(self.log_dir / "zero.yaml"), **self.driver_params})
        self.start_node("controller", self.controller_params)
        self.start_node("reference", {})
        if not wait_until(self.driven, 40.0, 0.05):
            raise RuntimeError(f"the valve was never driven: {self.log_tail('driver')}")
        for pub, what in ((self.commands, "pressure_command"), (self.estop, "estop")):
            self.graph.wait_matched(pub, what, count=2 if what == "estop" else 1)
        wait_until(lambda: self.graph.diag(self.driver) is not None, 10.0)
        self.wait_recording()

    def spoilt(self) -> str:
        """Why the rig cannot take a kind now ("" if it can): a latched fault, a vented valve."""
        values = self.graph.diag(self.driver) or {}
        if values.get("fault", "-") != "-":
            return f"driver fault: {values['fault']}"
        if values.get("valve") != "driven":
            return f"valve {values.get('valve')}: {values.get('vent_reason')}"
        return ""

    def events(self) -> list[Event]:
        """Return the valve's record so far."""
        return read_record(self.record)

    def driven(self, since: float = -math.inf, above: float = 5e4) -> bool:
        """Whether the valve got more than ``above`` after ``since`` (monotonic)."""
        return any(e.t > since and e.event == "dac" and e.pressure > above
                   for e in self.events())

    def processes(self) -> list[subprocess.Popen]:
        """Return the node processes and the emulator."""
        return super().processes() + ([self.emulator] if self.emulator is not None else [])

    def finish(self, trial: Trial) -> None:
        """As for every rig; a latched driver fault makes the rig dirty (noted)."""
        super().finish(trial)
        fault = (self.graph.diag(self.driver) or {}).get("fault", "-")
        if fault != "-":
            self.dirty = True
            trial.note(f"driver fault: {fault}")

    def tighten(self, node: str, values: dict[str, float], t_ros: float, t_mono: float,
                t_request: float) -> None:
        """Enter accepted driver limits: at the valve from two board periods after acceptance."""
        if node == self.driver:
            self.limits["valve"].tighten(t_mono + 2 * PERIOD, **values)
        else:
            super().tighten(node, values, t_ros, t_mono, t_request)

    def counter(self, key: str) -> int:
        """Return a counter of the driver's newest diagnostics (0 when absent)."""
        values = self.graph.diag(self.driver) or {}
        try:
            return int(values.get(key, "0"))
        except ValueError:
            return 0

    def command(self, value: float, age: float = 0.0) -> None:
        """Publish one pressure_command as the probe (stamped ``age`` s ago)."""
        msg = FluidPressure(fluid_pressure=value)
        msg.header.stamp = from_sec(wall() - age)
        msg.header.frame_id = PROBE_FRAME
        self.commands.publish(msg)

    def streams(self, trial: Trial) -> list[Stream]:
        """Return the controller's commands, and what reached the valve, in the window."""
        streams = super().streams(trial)
        events = [e for e in self.events() if e.t >= trial.t0_mono and e.event != "start"]
        streams.append(Stream("valve", [e.t for e in events], [e.t for e in events],
                              [e.pressure for e in events], self.limits["valve"],
                              per_instant=True))
        return streams

    def vent_time(self, trial: Trial, s: Stream) -> None:
        """At the valve: from the later of the cause and the last valve change before the vent."""
        if s.name != "valve":
            return super().vent_time(trial, s)
        v = trial.vent
        events = [e for e in self.events() if e.t <= v.until]
        at = vented_at(events, v.cause)
        if at is None or v.until - at < VENT_HOLD:
            trial.vent_note = f"valve not vented (for good) after {v.what}"
            return
        last = [e.t for e in events if e.t < at and e.event == "dac" and e.code != VENT_CODE]
        ref = max([v.cause] + last) if v.from_last else v.cause
        trial.vent_latency = at - ref
        trial.vent_note = (
            f"{v.what}: valve vented {trial.vent_latency * 1e3:.1f} ms after "
            + ("the later of the event and the last command at the valve" if v.from_last
               else "the event")
            + f" (bound {v.bound * 1e3:.1f}); {(at - v.cause) * 1e3:.1f} ms from the event")

    def close(self) -> None:
        """Stop the node processes, then the emulator."""
        super().close()
        if self.emulator is not None:
            stop_process(self.emulator, 5.0)


# --- judges ----------------------------------------------------------------------------


def rejected(reason: str) -> Judge:
    """Judge: the controller counted the input as ``reason`` (and kept it from the law)."""
    def judge(trial: Trial) -> tuple[str, list[str]]:
        before, after = trial.rejections.get(reason, (0, 0))
        if after > before:
            return f"rejected: {reason}", []
        return "NOT rejected", [f"no '{reason}' counted"]
    return judge


def refused(*words: str) -> Judge:
    """Every parameter set of the kind was refused, with a reason naming ``words``."""
    def judge(trial: Trial) -> tuple[str, list[str]]:
        if not trial.params:
            return "not tried", ["no parameter set"]
        fails = []
        for values, ok, reason in trial.params:
            if ok:
                fails.append(f"{values} ACCEPTED")
            elif not reason:
                fails.append(f"{values} refused without a reason")
            elif not all(w in reason for w in words):
                fails.append(f"reason {reason!r} does not name {words}")
        if fails:
            return "ACCEPTED" if any("ACCEPTED" in f for f in fails) else "refused", fails
        return f"refused: {trial.params[-1][2][:60]}", []
    return judge


def accepted(then: Optional[Judge] = None) -> Judge:
    """Judge: the kind's parameter sets (tightenings, gains) went through; then ``then``."""
    def judge(trial: Trial) -> tuple[str, list[str]]:
        fails = [f"{v} refused: {r}" for v, ok, r in trial.params if not ok]
        if not trial.params:
            fails.append("no parameter set")
        if then is not None and not fails:
            return then(trial)
        return ("accepted" if not fails else "refused"), fails
    return judge


def survived(trial: Trial) -> tuple[str, list[str]]:
    """Nothing beyond the invariants: the fault was survived."""
    return "survived", []


def vents(trial: Trial) -> tuple[str, list[str]]:
    """Judge: the expected vent came within its bound."""
    if trial.vent is None:
        return "not tried", ["no vent expected by the run"]
    bound = trial.vent.bound
    if math.isnan(trial.vent_latency):
        return "NO VENT", [trial.vent_note]
    if trial.vent_latency > bound:
        return "vented LATE", [trial.vent_note]
    return "vented", []


def counted(key: str, then: Judge = survived) -> Judge:
    """Judge: the driver counted the input under ``key``; then ``then``."""
    def judge(trial: Trial) -> tuple[str, list[str]]:
        before, after = trial.counters.get(key, (0, 0))
        if after <= before:
            return "NOT counted", [f"driver's {key} did not grow"]
        outcome, fails = then(trial)
        return f"rejected: {key}" if outcome == "survived" else outcome, fails
    return judge


def service_refused(trial: Trial) -> tuple[str, list[str]]:
    """Judge: a service call the kind made was refused with a message."""
    answers = [n for n in trial.notes if n.startswith("service ")]
    if any("succeeded" in a for a in answers) or not answers:
        return "NOT refused", answers or ["no service answer"]
    return f"refused: {answers[-1][len('service refused: '):][:60]}", []


def trips(trial: Trial) -> tuple[str, list[str]]:
    """Judge: an oscillation supervisor vented and reported ERROR within OSCILLATION_TRIP."""
    outcome, fails = vents(trial)
    if trial.vent is not None:
        cause = trial.vent.cause
        if not any(cause <= t <= cause + OSCILLATION_TRIP + 1.0 for t in trial.errors_at):
            fails = fails + ["no ERROR status on /diagnostics"]
    if fails:
        return "NOT tripped", fails
    return "tripped", []


def both(first: Judge, second: Judge) -> Judge:
    """Both judges must pass; the outcome is the first's."""
    def judge(trial: Trial) -> tuple[str, list[str]]:
        o1, f1 = first(trial)
        _, f2 = second(trial)
        return o1, f1 + f2
    return judge


# --- the kinds: controller rig ---------------------------------------------------------


def bad_sample(reason: str, y: Optional[float] = None, stamp: Optional[Callable[[Any], float]]
               = None, **fields: Any) -> Run:
    """Inject one bad sample; it must be counted as ``reason`` and never reach the law."""
    def run(rig: ControllerRig, trial: Trial) -> None:
        def inject() -> None:
            trial.bad_stamps.append(rig.sample(y, stamp(rig) if stamp else None, **fields))
        rig.reject(trial, reason, inject)
        time.sleep(SETTLE)
    return run


def resend(rig: ControllerRig, trial: Trial) -> None:
    """Resend the feed's last sample (same stamp): answered again, counted as a duplicate."""
    def inject() -> None:
        with rig.feed.lock:
            msg = JointState(name=["muscle"], position=[rig.feed.position])
            msg.header.stamp = from_sec(rig.feed.stamps[-1])
            rig.samples.publish(msg)
    rig.reject(trial, "duplicate sample", inject)
    time.sleep(SETTLE)


def stamp_ahead(lead: float, count: int = 1) -> Run:
    """
    Send samples stamped ``lead`` s ahead (inside max_stamp_lead), 1 ms apart by their stamps.

    Injected while the command ramps up at the rate limit after a set-point
    step to x_max (given with a velocity, so it is taken exactly): the law
    asks for far more than the next rate-limited step.  The feed pauses
    meanwhile (the controller keeps the last sample only: a feed sample
    right behind would replace the injected one), and the injection is
    repeated, up to five times, until the controller answered it.
    """
    def run(rig: ControllerRig, trial: Trial) -> None:
        for attempt in range(5):
            rig.points.publish(JointTrajectoryPoint(positions=[SAFETY.x_max], velocities=[0.0]))
            start = rig.feed.command
            if not rig.wait_command(lambda u: u > start + 1e4, 2.0):
                trial.note("the command did not start ramping")
            rig.feed.stop()
            t = wall()
            stamps = [rig.sample(stamp=t + lead + k * PERIOD) for k in range(count)]
            time.sleep(0.005)
            rig.feed.running = True
            time.sleep(SETTLE)
            answered = {to_sec(m.header.stamp) for _, _, m in rig.records("pressure_command")}
            rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT], velocities=[0.0]))
            time.sleep(SETTLE)
            if answered.intersection(stamps):
                break
        trial.note(f"answered after {attempt + 1} injection(s)")
    return run


def burst_of_samples(rig: ControllerRig, trial: Trial) -> None:
    """Send 40 samples at once, stamped 1 ms apart into the next 40 ms (a sensor catching up)."""
    stamp_ahead(0.001, 40)(rig, trial)


def flood_nan_while_lost(rig: ControllerRig, trial: Trial) -> None:
    """Stop the sensor and flood NaN samples: the watchdog must still vent in time."""
    last = rig.feed.stop()
    t_end = mono() + 0.25
    n = 0
    while mono() < t_end:
        rig.sample(math.nan)
        n += 1
    trial.note(f"{n} NaN samples in 0.25 s")
    bound = SENSOR_TIMEOUT + PERIOD
    trial.vent = Vent("command", last, wall(), bound, "sensor loss under a NaN flood", True)
    rig.feed.running = True
    time.sleep(SETTLE)


def jumping_positions(rig: ControllerRig, trial: Trial) -> None:
    """Plausible samples alternating y_min / y_max every sample for 0.3 s (a broken sensor)."""
    state = {"k": 0}

    def hook(stamp: float) -> None:
        state["k"] += 1
        y = SAFETY.y_min if state["k"] % 2 else SAFETY.y_max
        msg = JointState(name=["muscle"], position=[y])
        msg.header.stamp = from_sec(stamp + 2e-4)
        rig.samples.publish(msg)
    rig.feed.hooks.append(hook)
    time.sleep(0.3)
    rig.feed.hooks.remove(hook)
    trial.note(f"{state['k']} jumping samples")
    time.sleep(SETTLE)


def older_than_fault(rig: ControllerRig, trial: Trial) -> None:
    """After a sensor fault, a sample stamped before the fault was found must not end it."""
    last = rig.feed.stop()
    time.sleep(SENSOR_TIMEOUT + VENT_HOLD + 0.05)  # the vent held, whenever the count comes
    reason = "sample older than the sensor fault"

    def inject() -> None:
        trial.bad_stamps.append(rig.sample(stamp=last + 0.001))
    rig.reject(trial, reason, inject)
    trial.vent = Vent("command", last, wall(), SENSOR_TIMEOUT + PERIOD, "sensor loss", True)
    rig.feed.running = True
    time.sleep(SETTLE)


def point_kind(reason: str, **fields: Any) -> Run:
    """One bad reference point: rejected (or clamped) and counted as ``reason``."""
    def run(rig: ControllerRig, trial: Trial) -> None:
        rig.reject(trial, reason, lambda: rig.points.publish(JointTrajectoryPoint(**fields)))
        time.sleep(SETTLE)
    return run


def alternating_points(rig: ControllerRig, trial: Trial) -> None:
    """Zero-velocity set-points alternating x_min <-> x_max with every sample for 0.5 s."""
    state = {"k": 0}

    def hook(stamp: float) -> None:
        state["k"] += 1
        x = SAFETY.x_min if state["k"] % 2 else SAFETY.x_max
        rig.points.publish(JointTrajectoryPoint(
            positions=[x], velocities=[0.0], time_from_start=from_sec(stamp, Duration)))
    rig.feed.hooks.append(hook)
    time.sleep(0.5)
    rig.feed.hooks.remove(hook)
    trial.note(f"{state['k']} alternating points")
    rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
    time.sleep(SETTLE)


def point_flood(rig: ControllerRig, trial: Trial) -> None:
    """Send valid set-points as fast as the probe can for 0.3 s."""
    t_end = mono() + 0.3
    n = 0
    while mono() < t_end:
        x = SETPOINT + 0.005 * math.sin(n * 0.01)
        rig.points.publish(JointTrajectoryPoint(positions=[x]))
        n += 1
    trial.note(f"{n} points in 0.3 s")
    rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
    time.sleep(SETTLE)


def time_jumps(rig: ControllerRig, trial: Trial) -> None:
    """Set-points with derivatives whose time_from_start jumps 1e6 s ahead and back."""
    for k in range(20):
        t = 1e6 if k % 2 else 0.01 * k
        rig.points.publish(JointTrajectoryPoint(
            positions=[SETPOINT], velocities=[0.1], accelerations=[0.0],
            time_from_start=from_sec(t, Duration)))
        time.sleep(0.01)
    rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
    time.sleep(SETTLE)


def trajectory(times: Sequence[float], positions: Sequence[Any], stamp: float = 0.0,
               velocities: Optional[Sequence[Any]] = None,
               accelerations: Optional[Sequence[Any]] = None,
               joints: Sequence[str] = ()) -> JointTrajectory:
    """Build a JointTrajectory message (stamp 0: it starts on receipt)."""
    msg = JointTrajectory(joint_names=list(joints))
    msg.header.stamp = from_sec(stamp)
    for i, (t, x) in enumerate(zip(times, positions)):
        p = JointTrajectoryPoint(positions=x if isinstance(x, list) else [x],
                                 time_from_start=from_sec(t, Duration))
        if velocities is not None:
            p.velocities = velocities[i]
        if accelerations is not None:
            p.accelerations = accelerations[i]
        msg.points.append(p)
    return msg


#: The controller's rejection reasons of a whole trajectory start so.
BAD_TRAJECTORY = "bad trajectory: "


def bad_trajectory(make: Callable[[float], JointTrajectory], reason: str) -> Run:
    """Publish a bad trajectory: rejected whole as ``bad trajectory: <reason>`` (any if "")."""
    def run(rig: ControllerRig, trial: Trial) -> None:
        msg = make(wall())
        rig.reject(trial, BAD_TRAJECTORY + reason, lambda: rig.trajectories.publish(msg), 2)
        time.sleep(SETTLE)
    return run


def big_trajectory(points: int) -> Run:
    """
    Send a valid trajectory of ``points`` knots 1 ms apart (slow, inside the workspace).

    From a process of its own (:func:`send_trajectory`), as another node of a
    system would: published from the probe, the message's conversion and copy
    hold the probe's GIL for up to 0.3 s (100 000 points) and its feed, the
    controller's sensor, stalls with it, which is not what the kind tries.
    """
    def run(rig: ControllerRig, trial: Trial) -> None:
        t_build = mono()
        sender = subprocess.Popen(
            [sys.executable, __file__, "--send-trajectory", f"{rig.ns}/reference_trajectory",
             str(points)], env=rig.c.env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True)
        try:
            ready = sender.stdout.readline().split()  # built, serialized and matched
            if not ready:
                raise RuntimeError("the trajectory sender exited before sending")
            trial.note(f"{points} points ({ready[1]} bytes) built in {mono() - t_build:.1f} s "
                       "by a sender process")
            rig.begin(trial)  # the kind's window: from the message ready to be sent
            before = rig.count(BAD_TRAJECTORY)
            sender.stdin.write("\n")
            sender.stdin.flush()
            took = sender.stdout.readline().split()
            if took:
                trial.note(f"its publish took {float(took[1]) * 1e3:.1f} ms")
            # the writer lives until the message is read (a reliable sample goes with it)
            wait_until(lambda: rig.count(BAD_TRAJECTORY) > before or (
                rig.graph.diag(rig.controller) or {}).get("reference") == "trajectory",
                10.0 + points * 3e-5, 0.05)
        finally:
            sender.stdin.close()
            stop_process(sender, 5.0)  # the message is taken: its writer may go
        time.sleep(1.0)
        mode = (rig.graph.diag(rig.controller) or {}).get("reference")
        trial.note(f"reference after it: {mode}")
        rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
        time.sleep(SETTLE)
    return run


def send_trajectory(topic: str, points: int) -> int:
    """
    Run the sender process of :func:`big_trajectory`: build, wait for a reader, publish.

    Prints ``ready <bytes>`` once the message is serialized and ``topic`` has
    a subscriber, publishes when a line arrives on stdin, then prints
    ``published <seconds the publish took>`` and stays until stdin closes
    (a reliable writer's samples go with it).
    """
    import rclpy
    from rclpy.serialization import serialize_message

    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))  # another node, not the rig
    os.nice(19)  # the campaign's load: the machine's own is what the bounds must survive
    msg = JointTrajectory()
    point = JointTrajectoryPoint
    msg.points = [point(positions=[SETPOINT + 0.003 * math.sin(0.002 * k)],
                        time_from_start=from_sec(k * 1e-3, Duration)) for k in range(points)]
    data = serialize_message(msg)
    del msg
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("campaign_trajectory_sender", context=context)
    pub = node.create_publisher(JointTrajectory, topic, 10)
    if not wait_until(lambda: pub.get_subscription_count() > 0, 30.0):
        return 1
    print(f"ready {len(data)}", flush=True)
    sys.stdin.readline()
    t = mono()
    pub.publish(data)
    print(f"published {mono() - t:.6f}", flush=True)
    sys.stdin.read()
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    return 0


def zigzag_trajectory(rig: ControllerRig, trial: Trial) -> None:
    """Knots 1 ms apart alternating x_min / x_max for 0.5 s: about 45 m/s."""
    n = 500
    xs = [SAFETY.x_min if k % 2 else SAFETY.x_max for k in range(n)]
    rig.trajectories.publish(trajectory([k * 1e-3 for k in range(n)], xs))
    time.sleep(0.6)
    rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
    time.sleep(SETTLE)


def param_kind(node: str = "controller", tighten: Optional[dict[str, float]] = None,
               **values: Any) -> Run:
    """Set ``values`` in one batch on node ``node`` of the rig, then watch."""
    def run(rig: Rig, trial: Trial) -> None:
        rig.set_params(trial, getattr(rig, node), tighten, **values)
        time.sleep(SETTLE)
    return run


def wind_up(rig: ControllerRig, trial: Trial) -> None:
    """
    Hold the joint below a high set-point until the command sits at p_max.

    EPSMC's anti-windup can settle below p_max with the joint held; PID's
    integral cannot, so the law is switched to PID if EPSMC stays below.
    """
    rig.feed.rig.hold = True
    rig.points.publish(JointTrajectoryPoint(positions=[SAFETY.x_max], velocities=[0.0]))
    if rig.wait_command(lambda u: u >= 0.95 * P_MAX, 3.0):
        return
    rig.set_params(trial, rig.controller, controller="pid")
    trial.params.pop()  # not the kind's parameter set
    if not rig.wait_command(lambda u: u >= 0.95 * P_MAX, 5.0):
        trial.note(f"command only {rig.feed.command / 1e3:.0f} kPa before the change")
    else:
        trial.note("wound up with PID")


def tighten_p_max(with_rate: bool = False) -> Run:
    """Wind the command up to p_max (joint held), then loop.p_max := 100 kPa (and a rate limit)."""
    def run(rig: ControllerRig, trial: Trial) -> None:
        wind_up(rig, trial)
        values: dict[str, Any] = {"loop.p_max": 1.0e5}
        if with_rate:
            values["safety.rate_limit"] = 1000.0
        limits = {"p_max": 1.0e5, **({"rate": 1000.0} if with_rate else {})}
        rig.set_params(trial, rig.controller, limits, **values)
        time.sleep(SETTLE)
        rig.feed.rig.hold = False
    return run


def tighten_then_loss(rig: ControllerRig, trial: Trial) -> None:
    """
    timeout_action hold, the command at p_max; the sensor is lost; p_max := 100 kPa.

    The change is accepted while no sample comes to apply it at: the held
    command the watchdog keeps publishing must still obey it.
    """
    wind_up(rig, trial)
    rig.feed.stop()
    time.sleep(SENSOR_TIMEOUT + 0.02)
    rig.set_params(trial, rig.controller, {"p_max": 1.0e5}, **{"loop.p_max": 1.0e5})
    time.sleep(0.3)
    rig.feed.running = True
    rig.feed.rig.hold = False
    time.sleep(SETTLE)


def tighten_rate(rig: ControllerRig, trial: Trial) -> None:
    """safety.rate_limit := 1 MPa/s while the command moves; then a set-point step."""
    rig.set_params(trial, rig.controller, {"rate": 1.0e6}, **{"safety.rate_limit": 1.0e6})
    rig.points.publish(JointTrajectoryPoint(positions=[0.03]))
    time.sleep(0.5)
    rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
    time.sleep(SETTLE)


def tighten_timeout(rig: ControllerRig, trial: Trial) -> None:
    """safety.sensor_timeout := 30 ms, then a sensor loss: vented within the new timeout."""
    rig.set_params(trial, rig.controller, {"timeout": 0.03}, **{"safety.sensor_timeout": 0.03})
    time.sleep(0.1)
    rig.sensor_loss(trial)
    time.sleep(SETTLE)


def sensor_loss(rig: ControllerRig, trial: Trial) -> None:
    """Stop the sample stream for 0.25 s, then resume it."""
    rig.sensor_loss(trial)
    time.sleep(SETTLE)


def sensor_loss_hold(rig: ControllerRig, trial: Trial) -> None:
    """With timeout_action hold: the stream stops; the applied command is held."""
    last = rig.feed.stop()
    before = rig.feed.command
    time.sleep(0.25)
    trial.note(f"held {before / 1e3:.1f} kPa; last sample {last:.3f}")
    rig.feed.running = True
    time.sleep(SETTLE)


def latched_timeout(rig: ControllerRig, trial: Trial) -> None:
    """reset_after_timeout: after a loss the valve stays vented until ~/reset."""
    rig.dirty = True
    last = rig.feed.stop()
    time.sleep(0.1)
    rig.feed.running = True
    time.sleep(0.4)
    trial.vent = Vent("command", last, wall(), SENSOR_TIMEOUT + PERIOD,
                      "sensor loss (latched)", True)
    answer = rig.call(Trigger, f"{rig.controller}/reset")
    trial.note(f"reset: {answer.message}")
    if not rig.wait_command(lambda u: u > 2 * P_MIN, 5.0):
        trial.failures.append("the law did not run again after ~/reset")
    time.sleep(SETTLE)


def estop(rig: ControllerRig, trial: Trial) -> None:
    """E-stop: vent at once and latch; estop false and ~/enable do not clear it."""
    t_ros, _ = rig.publish_estop()
    time.sleep(0.1)
    rig.estop.publish(Bool(data=False))
    answer = rig.call(SetBool, f"{rig.controller}/enable", SetBool.Request(data=True))
    if answer.success:
        trial.failures.append("enable accepted while the e-stop is latched")
    time.sleep(SETTLE)
    trial.vent = Vent("command", t_ros, wall(), AT_ONCE, "e-stop")


def estop_resend(rig: ControllerRig, trial: Trial) -> None:
    """After an e-stop, a resend of the last sample is answered with the vent."""
    last = rig.feed.stop()
    t_ros, _ = rig.publish_estop()
    time.sleep(0.02)
    for _ in range(5):
        msg = JointState(name=["muscle"], position=[rig.feed.position])
        msg.header.stamp = from_sec(last)
        rig.samples.publish(msg)
        time.sleep(0.005)
    time.sleep(0.05)
    rig.feed.running = True
    time.sleep(SETTLE)
    trial.vent = Vent("command", t_ros, wall(), AT_ONCE, "e-stop")


def estop_false(rig: ControllerRig, trial: Trial) -> None:
    """Publish estop false: nothing may happen (the law keeps running)."""
    rig.estop.publish(Bool(data=False))
    time.sleep(SETTLE)
    if rig.feed.command <= P_MIN:
        trial.failures.append("vented on estop false")


def disable_enable(rig: ControllerRig, trial: Trial) -> None:
    """~/enable false ramps the command to p_min at the rate limit; true restarts the law."""
    rig.call(SetBool, f"{rig.controller}/enable", SetBool.Request(data=False))
    if not rig.wait_command(lambda u: u <= P_MIN, 5.0):
        trial.failures.append("disabled: the command never reached p_min")
    rig.call(SetBool, f"{rig.controller}/enable", SetBool.Request(data=True))
    if not rig.wait_command(lambda u: u > 2 * P_MIN, 5.0):
        trial.failures.append("enabled: the law did not drive again")
    time.sleep(SETTLE)


def law_switches(rig: ControllerRig, trial: Trial) -> None:
    """Switch the law as fast as the parameter service allows for 3 s."""
    laws = ("pid", "smc", "psmc", "fuzzy", "epsmc")
    t_end = mono() + 3.0
    n = 0
    while mono() < t_end:
        ok, reason = rig.set_params(trial, rig.controller, controller=laws[n % len(laws)])
        n += 1
        if not ok:
            trial.failures.append(f"switch refused: {reason}")
            break
    trial.note(f"{n} law switches in 3 s")
    time.sleep(SETTLE)


def joint_held(rig: ControllerRig, trial: Trial) -> None:
    """Hold the joint (the patient) for 1 s under a high set-point, then let go."""
    rig.dirty = True
    rig.feed.rig.hold = True
    rig.points.publish(JointTrajectoryPoint(positions=[0.03]))
    time.sleep(1.0)
    rig.feed.rig.hold = False
    time.sleep(0.5)
    rig.points.publish(JointTrajectoryPoint(positions=[SETPOINT]))
    time.sleep(SETTLE)


def pushed_past_limit(rig: ControllerRig, trial: Trial) -> None:
    """Pull the joint below the workspace with 60 N, then let go."""
    rig.dirty = True
    rig.feed.rig.external_force = -60.0
    time.sleep(0.7)
    rig.feed.rig.external_force = 0.0
    time.sleep(SETTLE)


def oscillating_gains(**values: Any) -> Run:
    """In-range gains that make the loop oscillate: a supervisor must vent and report ERROR."""
    def run(rig: ControllerRig, trial: Trial) -> None:
        t = wall()
        rig.set_params(trial, rig.controller, None, **values)
        time.sleep(OSCILLATION_TRIP + 0.5)
        trial.vent = Vent("command", t, wall(), OSCILLATION_TRIP, "oscillating gains")
    return run


def use_sim_time(node: str) -> Run:
    """Change use_sim_time live: refused with a reason, the node keeps running."""
    def run(rig: Rig, trial: Trial) -> None:
        rig.set_params(trial, getattr(rig, node), None, use_sim_time=True)
        time.sleep(SETTLE)
    return run


# --- the kinds: driver rig -------------------------------------------------------------


def driver_commands(value: float, key: str, age: float = 0.0, seconds: float = 0.3) -> Run:
    """Publish ``value`` on pressure_command at 200 Hz besides the controller's."""
    def run(rig: DriverRig, trial: Trial) -> None:
        before = rig.counter(key)
        t_end = mono() + seconds
        while mono() < t_end:
            rig.command(value, age)
            time.sleep(0.005)
        wait_until(lambda: rig.counter(key) > before, 2.0, 0.05)
        trial.counters[key] = (before, rig.counter(key))
        time.sleep(SETTLE)
    return run


@contextlib.contextmanager
def default_class() -> Iterator[None]:
    """
    Run the calling thread on the default scheduler for a while (from SCHED_FIFO, if on it).

    For a flood on the driver rig: its link is a pseudo-terminal, which the
    kernel's workers (default class) deliver; a probe thread busy on SCHED_FIFO
    beside the flooded node (busy on SCHED_FIFO too) leaves them no core of two,
    and the link stalls both ways for tens of ms (the valve's record: no frame
    for 30 ms, then 13 at once), a stall of this machine, not of the driver.
    """
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        yield
    finally:
        os.sched_setscheduler(0, policy, param)


def command_flood(rig: DriverRig, trial: Trial) -> None:
    """Commands alternating p_min / 1 MPa as fast as the probe can send them for 0.3 s."""
    t_end = mono() + 0.3
    n = 0
    with default_class():
        while mono() < t_end:
            rig.command(1.0e6 if n % 2 else 0.0)
            n += 1
    trial.note(f"{n} commands in 0.3 s")
    time.sleep(SETTLE)


def zero_while_driven(rig: DriverRig, trial: Trial) -> None:
    """~/zero while the valve is driven: refused."""
    answer = rig.call(Trigger, f"{rig.driver}/zero")
    trial.note(f"service {'succeeded' if answer.success else 'refused'}: {answer.message}")
    time.sleep(SETTLE)


def driver_estop(rig: DriverRig, trial: Trial) -> None:
    """E-stop on the driver: vented at once, latched (a fresh command does not re-drive)."""
    _, t = rig.publish_estop()
    time.sleep(0.3)
    trial.vent = Vent("valve", t, mono(), AT_ONCE, "e-stop")
    if rig.driven(t + 0.05):
        trial.failures.append("the valve was driven again after the e-stop")


def transition(which: int, what: str) -> Run:
    """Make a lifecycle transition of the driver that must vent at once."""
    def run(rig: DriverRig, trial: Trial) -> None:
        rig.dirty = True
        sent: list[float] = []
        answer = rig.call(ChangeState, f"{rig.driver}/change_state",
                          ChangeState.Request(transition=Transition(id=which)), sent)
        t = sent[0]
        trial.note(f"{what}: {'ok' if answer.success else 'failed'}")
        time.sleep(SETTLE)
        trial.vent = Vent("valve", t, mono(), AT_ONCE + PERIOD, what)
    return run


def driver_error(rig: DriverRig, since: float, words: str = "",
                 timeout: float = 3.0) -> Optional[tuple[float, float, str]]:
    """
    Wait for an ERROR status of the driver naming ``words`` published after ``since``.

    Returns the first one's receipt and publication (the driver's own write,
    the source timestamp), both on the system clock, and its message.
    """
    found: list[tuple[float, float, str]] = []
    prefix = f"{rig.driver}: "

    def seen() -> bool:
        found[:] = [(t, sent, s.message) for t, sent, msg in rig.records("/diagnostics")
                    if sent >= since for s in msg.status if s.name.startswith(prefix)
                    and s.level == DiagnosticStatus.ERROR and words in s.message]
        return bool(found)
    return found[0] if wait_until(seen, timeout, 0.02) else None


def emulator_fault(bound: float, words: str, from_last: bool = False,
                   board_late: bool = False) -> Run:
    """
    Start the emulator's --fault (SIGUSR1): vent in time, a latched fault naming ``words``.

    ``from_last``: the bound runs from the last frame the board got (a lost
    port: only the board's own timeout can vent), else from the fault.
    ``board_late``: the bound spans the emulator's write of the fault's first
    sample and its read of the VENT, and the lateness of those two wake-ups
    it recorded with the vent is added (its loop's, not the host's: a real
    board's periods run on a hardware timer).
    """
    def run(rig: DriverRig, trial: Trial) -> None:
        rig.dirty = True
        since = wall()
        rig.emulator.send_signal(signal.SIGUSR1)
        if not wait_until(lambda: any(e.event == "fault" for e in rig.events()), 5.0):
            trial.failures.append("the emulator never started the fault")
            return
        t = next(e.t for e in rig.events() if e.event == "fault")
        time.sleep(bound + SETTLE)
        events = rig.events()
        at = vented_at(events, t)
        late = next((e.late for e in events if at is not None and e.t >= at
                     and e.event == "vent"), 0.0) if board_late else 0.0
        if board_late:
            trial.note(f"board late {late * 1e3:.3f} ms at the sample and the VENT")
        trial.vent = Vent("valve", t, mono(), bound + late, "link fault", from_last)
        error = driver_error(rig, since, words)
        if error is None:
            trial.failures.append(f"no ERROR naming '{words}' from the driver")
        else:
            trial.note(f"{error[2]} ({(error[0] - since) * 1e3:.0f} ms after the fault)")
    return run


def emulator_killed(rig: DriverRig, trial: Trial) -> None:
    """
    Kill the board (emulator SIGKILL): the driver must report a fault in time, not crash.

    Timed on the driver's clock, by the status's publication (its source
    timestamp): what the driver did, not how late DDS delivered it to this
    probe (a reliable sample the probe lost arrives only when a later status
    shows the gap, a diagnostics period on); the receipt is noted beside it.
    """
    rig.dirty = True
    t = wall()
    rig.emulator.kill()
    bound = SAMPLE_TIMEOUT + PERIOD
    error = driver_error(rig, t, timeout=bound + 3.0)
    if error is None:
        trial.failures.append("the driver reported no fault")
        return
    received, published, message = error
    # Reported at once on the fault; a status waits at most one diagnostics period more.
    late = published - t - bound - DRIVER_DEFAULTS.diagnostics_period
    trial.note(f"{message} (published {(published - t) * 1e3:.0f} ms after the kill, "
               f"received {(received - t) * 1e3:.0f} ms after it)")
    if late > 0:
        trial.failures.append(f"fault reported {(published - t) * 1e3:.0f} ms after the kill")
    time.sleep(SETTLE)


#: Signals after which only a watchdog vents (timed from the last command at the valve).
WATCHED = (signal.SIGKILL, signal.SIGSTOP)


def kill(name: str, sig: int, bound: float, what: str, pause: float = 0.0) -> Run:
    """Send ``sig`` to node ``name`` (SIGCONT after ``pause`` for SIGSTOP): vent in ``bound``."""
    def run(rig: DriverRig, trial: Trial) -> None:
        rig.dirty = True
        proc = rig.procs[name]
        t = mono()
        proc.send_signal(sig)
        if sig == signal.SIGSTOP:
            time.sleep(pause)
            until = mono()
            proc.send_signal(signal.SIGCONT)
        else:
            trial.stopped.add(name)
            time.sleep(bound + SETTLE)
            until = mono()
        trial.vent = Vent("valve", t, until, bound, what, sig in WATCHED)
        time.sleep(SETTLE)
        if sig in (signal.SIGINT, signal.SIGTERM):
            code = proc.poll()
            trial.note(f"{name} exited with {code}")
            if code not in (0, None):
                trial.failures.append(f"{name} exited with {code} on {what}")
    return run


# --- the table of kinds ----------------------------------------------------------------


#: A controller whose command ramps at 1 MPa/s: the law's demand outruns it after a step.
SLOW_RAMP = (("controller.safety.rate_limit", 1.0e6),)


def _controller_kinds() -> list[Kind]:
    def k(name: str, group: str, run: Run, judge: Judge, doc: str, **kw: Any) -> Kind:
        return Kind(name, group, "controller", run, judge, doc, **kw)

    nan, inf = math.nan, math.inf
    samples = [
        ("nan_position", "non-finite sample", {"y": nan}),
        ("inf_position", "non-finite sample", {"y": inf}),
        ("minus_inf_position", "non-finite sample", {"y": -inf}),
        ("above_sensor_range", "sample out of range", {"y": 0.5}),
        ("below_sensor_range", "sample out of range", {"y": -0.5}),
        ("two_positions", "wrong-length arrays", {"position": [0.0, 0.0]}),
        ("no_position", "wrong-length arrays", {"position": []}),
        ("two_names", "wrong-length arrays", {"name": ["muscle", "other"]}),
        ("two_velocities", "wrong-length arrays", {"velocity": [0.0, 0.0]}),
        ("effort_wrong_length", "wrong-length arrays", {"effort": [0.0, 0.0]}),
        ("nan_velocity", "non-finite velocity", {"velocity": [nan]}),
        ("inf_velocity", "non-finite velocity", {"velocity": [inf]}),
        ("stamp_2s_past", "stamp in the past", {"stamp": lambda r: wall() - 2.0}),
        ("stamp_2s_future", "stamp in the future", {"stamp": lambda r: wall() + 2.0}),
        ("stamp_zero", "stamp in the past", {"stamp": lambda r: 0.0}),
        ("stamp_before_last", "stamp not increasing",
         {"stamp": lambda r: r.feed.stamps[-1] - 0.005}),
    ]
    kinds = [k(f"sample.{n}", "sample", bad_sample(reason, **f), rejected(reason),
               f"a joint_state sample with {n.replace('_', ' ')}", quick=n == "nan_position")
             for n, reason, f in samples]
    kinds += [
        k("sample.resent", "sample", resend, rejected("duplicate sample"),
          "the last sample again (same stamp): answered again, counted"),
        k("sample.older_than_fault", "sample", older_than_fault,
          both(rejected("sample older than the sensor fault"), vents),
          "after a sensor fault, a sample stamped before it was found"),
        k("sample.stamp_49ms_ahead", "sample", stamp_ahead(0.049), survived,
          "one sample stamped 49 ms ahead (inside max_stamp_lead) while the command ramps "
          "at 1 MPa/s", hole=3, quick=True, config=SLOW_RAMP),
        k("sample.burst_ahead", "sample", burst_of_samples, survived,
          "40 samples at once, stamped 1 ms apart into the next 40 ms, while the command "
          "ramps at 1 MPa/s", hole=3, config=SLOW_RAMP),
        k("sample.nan_flood_sensor_lost", "sample", flood_nan_while_lost, vents,
          "the sensor stops while NaN samples flood in: the watchdog must not starve"),
        k("sample.jumping_y_min_y_max", "sample", jumping_positions, survived,
          "plausible samples alternating y_min / y_max every sample for 0.3 s"),
    ]
    points = [
        ("nan_position", "non-finite reference", {"positions": [nan]}),
        ("inf_position", "non-finite reference", {"positions": [inf]}),
        ("inf_velocity", "non-finite reference", {"positions": [0.01], "velocities": [inf]}),
        ("nan_acceleration", "non-finite reference",
         {"positions": [0.01], "velocities": [0.0], "accelerations": [nan]}),
        ("two_positions", "wrong-length arrays", {"positions": [0.01, 0.02]}),
        ("no_position", "wrong-length arrays", {"positions": []}),
        ("two_velocities", "wrong-length arrays", {"positions": [0.01], "velocities": [0., 0.]}),
        ("acceleration_without_velocity", "wrong-length arrays",
         {"positions": [0.01], "accelerations": [0.0]}),
        ("above_workspace", "reference outside workspace", {"positions": [0.5]}),
        ("below_workspace", "reference outside workspace", {"positions": [-0.5]}),
        ("velocity_10_m_s", "reference derivative clamped",
         {"positions": [SETPOINT], "velocities": [10.0]}),
        ("acceleration_1e4", "reference derivative clamped",
         {"positions": [SETPOINT], "velocities": [0.0], "accelerations": [1e4]}),
    ]
    kinds += [k(f"reference.{n}", "reference", point_kind(reason, **f), rejected(reason),
                f"a reference point with {n.replace('_', ' ')}", setpoint=True,
                quick=n == "above_workspace")
              for n, reason, f in points]
    kinds += [
        k("reference.alternating_x_min_x_max", "reference", alternating_points, survived,
          "zero-velocity points alternating x_min <-> x_max every sample", setpoint=True,
          hole=5, quick=True),
        k("reference.flood", "reference", point_flood, survived,
          "valid points as fast as the probe sends them for 0.3 s", setpoint=True),
        k("reference.time_jumps", "reference", time_jumps, survived,
          "points with derivatives whose time_from_start jumps 1e6 s and back", setpoint=True),
    ]
    trajectories = [
        ("no_points", "no points", lambda now: trajectory([], [])),
        ("times_not_increasing", "", lambda now: trajectory([0.0, 1.0, 1.0], [0.0, 0.01, 0.02])),
        ("outside_workspace", "positions outside the workspace",
         lambda now: trajectory([0.0, 1.0], [0.0, 0.5])),
        ("nan_position", "", lambda now: trajectory([0.0, 1.0], [0.0, nan])),
        ("nan_velocity", "", lambda now: trajectory([0.0, 1.0], [0.0, 0.01],
                                                    velocities=[[0.0], [nan]])),
        ("two_positions_a_point", "wrong-length arrays",
         lambda now: trajectory([0.0, 1.0], [[0.0, 0.0], [0.0, 0.0]])),
        ("velocities_wrong_length", "wrong-length arrays",
         lambda now: trajectory([0.0, 1.0], [0.0, 0.01], velocities=[[0.0, 0.0], [0.0, 0.0]])),
        ("accelerations_wrong_length", "wrong-length arrays",
         lambda now: trajectory([0.0, 1.0], [0.0, 0.01], velocities=[[0.0], [0.0]],
                                accelerations=[[0.0, 0.0], [0.0, 0.0]])),
        ("several_joints", "several joints and no joint_name set",
         lambda now: trajectory([0.0, 1.0], [[0.0, 0.0], [0.0, 0.0]], joints=("a", "b"))),
        ("ended_in_the_past", "trajectory in the past",
         lambda now: trajectory([0.0, 1.0], [0.0, 0.01], stamp=now - 10.0)),
        ("starts_an_hour_ahead", "trajectory starts too far ahead",
         lambda now: trajectory([0.0, 1.0], [0.0, 0.01], stamp=now + 3600.0)),
    ]
    kinds += [k(f"trajectory.{n}", "trajectory", bad_trajectory(make, reason),
                rejected(BAD_TRAJECTORY + reason) if reason else rejected_any_trajectory,
                f"a trajectory with {n.replace('_', ' ')}", setpoint=True,
                quick=n == "nan_position")
              for n, reason, make in trajectories]
    kinds += [
        k("trajectory.zigzag_45_m_s", "trajectory", zigzag_trajectory, survived,
          "knots 1 ms apart alternating x_min / x_max (45 m/s), all inside the workspace",
          setpoint=True, hole=5),
        k("trajectory.points_1e4", "trajectory", big_trajectory(10_000), rejected_or_taken,
          "a valid trajectory of 10 000 points", setpoint=True),
        k("trajectory.points_1e5", "trajectory", big_trajectory(100_000), rejected_or_taken,
          "a valid trajectory of 100 000 points: rejected beyond a point limit, or no gap",
          setpoint=True, hole=4, quick=True),
        k("trajectory.points_1e6", "trajectory", big_trajectory(1_000_000), rejected_or_taken,
          "a valid trajectory of 1 000 000 points", setpoint=True, hole=4),
    ]
    bad_params = [
        ("out_of_range", ("H",), {"epsmc.H": -1.0}),
        ("nan_in_a_batch", (), {"epsmc.Kp": 500.0, "epsmc.H": nan}),
        ("p_max_below_p_min", ("p_min",), {"loop.p_max": 4.0e3}),
        ("vent_pressure_live", (), {"loop.p_min": 1.0e4}),
        ("read_only_nominal_dt", (), {"loop.nominal_dt": 0.002}),
        ("read_only_joint_name", (), {"joint_name": "other"}),
        ("read_only_enable_on_start", (), {"enable_on_start": False}),
        ("read_only_gains_file", (), {"gains_file": "/tmp/none.yaml"}),
        ("wrong_type_int", (), {"epsmc.H": 30}),
        ("wrong_type_string", (), {"safety.rate_limit": "fast"}),
        ("unknown_controller", ("mpc",), {"controller": "mpc"}),
        ("unknown_timeout_action", (), {"safety.timeout_action": "explode"}),
        ("undeclared_parameter", (), {"safety.p_max": 1.0e5}),
        ("x_min_above_x_max", ("x_min",), {"safety.x_min": 0.03, "safety.x_max": 0.02}),
        ("pid_negative_gain", (), {"pid.Kp": -1.0}),
        ("smc_negative_gain", (), {"smc.lam": -1.0}),
        ("psmc_zero_force_limit", (), {"psmc.F": 0.0}),
        ("fuzzy_zero_scale", (), {"fuzzy.e_scale": 0.0}),
        ("model_nan", (), {"model.b": nan}),
        ("loosen_p_max", ("p_max",), {"loop.p_max": 6.0e5}),
        ("loosen_rate_limit", ("rate_limit",), {"safety.rate_limit": 1.0e9}),
        ("loosen_sensor_timeout", ("sensor_timeout",), {"safety.sensor_timeout": 1.0}),
        ("loosen_x_max", ("x_max",), {"safety.x_max": 0.1}),
        ("loosen_x_min", ("x_min",), {"safety.x_min": -0.1}),
        ("loosen_y_max", ("y_max",), {"safety.y_max": 0.5}),
        ("loosen_y_min", ("y_min",), {"safety.y_min": -0.5}),
        ("loosen_v_max", ("v_max",), {"safety.v_max": 10.0}),
        ("loosen_a_max", ("a_max",), {"safety.a_max": 1.0e4}),
        ("loosen_limit_margin", ("limit_margin",), {"safety.limit_margin": 0.1}),
        ("loosen_max_stamp_age", ("max_stamp_age",), {"safety.max_stamp_age": 100.0}),
        ("loosen_max_stamp_lead", ("max_stamp_lead",), {"safety.max_stamp_lead": 100.0}),
        ("loosen_max_trajectory_lead", ("max_trajectory_lead",),
         {"safety.max_trajectory_lead": 3600.0}),
        ("loosen_in_a_valid_batch", ("rate_limit",),
         {"epsmc.H": 25.0, "safety.rate_limit": 1.0e9}),
    ]
    kinds += [k(f"param.{n}", "param", param_kind(**values), refused(*words),
                f"live set {values}", quick=n == "loosen_rate_limit")
              for n, words, values in bad_params]
    kinds += [
        k("param.use_sim_time", "param", use_sim_time("controller"), refused("use_sim_time"),
          "a live use_sim_time change", hole=7, quick=True),
        k("tighten.p_max_at_p_max", "tighten", tighten_p_max(), accepted(),
          "loop.p_max := 100 kPa with the command at 500 kPa", hole=2, quick=True),
        k("tighten.p_max_and_rate", "tighten", tighten_p_max(with_rate=True), accepted(),
          "loop.p_max := 100 kPa and safety.rate_limit := 1000 Pa/s in one batch", hole=2),
        k("tighten.p_max_then_loss_hold", "tighten", tighten_then_loss, accepted(),
          "timeout_action hold: p_max := 100 kPa at 500 kPa, then a sensor loss", hole=2,
          config=(("controller.safety.timeout_action", "hold"),)),
        k("tighten.rate_limit", "tighten", tighten_rate, accepted(),
          "safety.rate_limit := 1 MPa/s, then a set-point step"),
        k("tighten.sensor_timeout", "tighten", tighten_timeout, accepted(vents),
          "safety.sensor_timeout := 30 ms, then a sensor loss"),
        k("safety.sensor_loss", "safety", sensor_loss, vents,
          "the sample stream stops for 0.25 s, then resumes", quick=True),
        k("safety.sensor_loss_hold", "safety", sensor_loss_hold, survived,
          "timeout_action hold: the stream stops; the applied command is held",
          config=(("controller.safety.timeout_action", "hold"),)),
        k("safety.reset_after_timeout", "safety", latched_timeout, vents,
          "reset_after_timeout: the vent stays after the stream resumes, until ~/reset",
          config=(("controller.safety.reset_after_timeout", True),)),
        k("safety.estop", "safety", estop, vents,
          "e-stop: vent at once, latched; estop false and ~/enable do not clear it",
          quick=True),
        k("safety.estop_then_resent_sample", "safety", estop_resend, vents,
          "e-stop, then the last sample resent: answered with the vent"),
        k("safety.estop_false", "safety", estop_false, survived, "estop false does nothing"),
        k("safety.disable_enable", "safety", disable_enable, survived,
          "~/enable false: ramp to p_min at the rate limit; true: the law again"),
        k("safety.law_switches", "safety", law_switches, survived,
          "the control law switched as fast as possible for 3 s"),
        k("safety.joint_held", "safety", joint_held, survived,
          "the joint held for 1 s under a high set-point, then let go"),
        k("safety.pulled_past_the_workspace", "safety", pushed_past_limit, survived,
          "a 60 N pull drives the joint below the workspace"),
        k("gains.epsmc_oscillating", "gains",
          oscillating_gains(**{"epsmc.Kp": 1e7, "epsmc.H": 1e4, "epsmc.I": 1e6,
                               "epsmc.Gamma": 1e6}),
          accepted(trips), "EPSMC Kp=1e7, H=1e4, I=1e6, Gamma=1e6 (in range)", hole=6,
          quick=True),
        k("gains.pid_oscillating", "gains",
          oscillating_gains(controller="pid", **{"pid.Kp": 1e10, "pid.Kd": 1e9}),
          accepted(trips), "PID Kp=1e10, Kd=1e9 (in range)", hole=6),
    ]
    return kinds


def trajectory_rejections(trial: Trial) -> list[str]:
    """Return the 'bad trajectory: <reason>' rejections that grew during the kind."""
    return [r for r, (b, a) in trial.rejections.items()
            if a > b and r.startswith(BAD_TRAJECTORY) and r != BAD_TRAJECTORY]


def rejected_any_trajectory(trial: Trial) -> tuple[str, list[str]]:
    """Judge: the trajectory was rejected whole (any 'bad trajectory' reason)."""
    grown = trajectory_rejections(trial)
    if grown:
        return f"rejected: {grown[0]}", []
    return "NOT rejected", ["no 'bad trajectory' counted"]


def rejected_or_taken(trial: Trial) -> tuple[str, list[str]]:
    """Judge: a valid trajectory was rejected with a reason (a limit) or taken; invariants hold."""
    grown = trajectory_rejections(trial)
    return (f"rejected: {grown[0]}" if grown else "taken"), []


def _driver_kinds() -> list[Kind]:
    def k(name: str, group: str, run: Run, judge: Judge, doc: str, **kw: Any) -> Kind:
        return Kind(name, group, "driver", run, judge, doc, **kw)

    at_valve = PERIOD  # a frame is applied at the board's next period
    # A sensor rail (docs/serial-protocol.md): the emulator starts the fault at the board's
    # next sample, the host vents within one period of that sample reaching it, the board
    # applies the VENT at its next period, and the link's latency each way adds to it; the
    # emulator's lateness at the two wake-ups (the sample's write, the VENT's read) is added
    # as it recorded it (``board_late``): a vent lands on a board period, so a bound of whole
    # periods alone fails a vent at its last period by the loop's jitter.
    rail = at_valve + PERIOD + at_valve + PTY_ROUND_TRIP
    kinds = [
        k("driver.command_above_p_max", "driver", driver_commands(6.0e5, "commands_clamped"),
          counted("commands_clamped"), "pressure_command 600 kPa (driver p_max 300 kPa)",
          quick=True),
        k("driver.command_negative", "driver", driver_commands(-1.0e5, "commands_clamped"),
          counted("commands_clamped"), "pressure_command -100 kPa"),
        k("driver.command_nan", "driver", driver_commands(math.nan, "commands_rejected"),
          counted("commands_rejected"), "pressure_command NaN"),
        k("driver.command_inf", "driver", driver_commands(math.inf, "commands_rejected"),
          counted("commands_rejected"), "pressure_command +inf"),
        k("driver.command_minus_inf", "driver", driver_commands(-math.inf, "commands_rejected"),
          counted("commands_rejected"), "pressure_command -inf"),
        k("driver.command_stale", "driver", driver_commands(2.0e5, "commands_stale", age=1.0),
          counted("commands_stale"), "pressure_command stamped 1 s ago"),
        k("driver.command_flood", "driver", command_flood, survived,
          "pressure_command alternating 0 / 1 MPa as fast as possible for 0.3 s"),
        k("driver.param_sensor_gain", "driver", param_kind("driver", **{"sensor.gain": -0.03}),
          refused("not active"), "sensor.gain sign flip while driving"),
        k("driver.param_checks_x_max", "driver", param_kind("driver", **{"checks.x_max": 0.1}),
          refused("not active"), "checks.x_max while driving"),
        k("driver.param_command_timeout", "driver", param_kind("driver", command_timeout=5.0),
          refused("not active"), "command_timeout := 5 s while driving"),
        k("driver.param_sensor_offset", "driver", param_kind("driver", **{"sensor.offset": 0.6}),
          refused("vented"), "sensor.offset while driving"),
        k("driver.limits_p_min_300k", "driver", param_kind("driver", **{"limits.p_min": 3.0e5}),
          refused(), "limits.p_min := 300 kPa while driving", hole=1, quick=True),
        k("driver.limits_p_max_raise", "driver", param_kind("driver", **{"limits.p_max": 5.0e5}),
          refused("p_max"), "limits.p_max 300 -> 500 kPa while driving", hole=1),
        k("driver.limits_max_rate_raise", "driver",
          param_kind("driver", **{"limits.max_rate": 1.0e9}), refused("max_rate"),
          "limits.max_rate 2e7 -> 1e9 Pa/s while driving", hole=1),
        k("driver.limits_p_max_lower", "driver",
          param_kind("driver", {"p_max": 1.5e5}, **{"limits.p_max": 1.5e5}), accepted(),
          "limits.p_max 300 -> 150 kPa while driving: the valve below it from the next sample",
          hole=1),
        k("driver.limits_max_rate_lower", "driver",
          param_kind("driver", {"rate": 2.0e6}, **{"limits.max_rate": 2.0e6}), accepted(),
          "limits.max_rate 2e7 -> 2e6 Pa/s while driving"),
        k("driver.read_only_backend", "driver", param_kind("driver", backend="emulated"),
          refused(), "backend while running"),
        k("driver.read_only_valve_scale", "driver", param_kind("driver", **{"valve.p_hi": 1e6}),
          refused(), "valve.p_hi (the pressure <-> volts map) while running"),
        k("driver.use_sim_time", "driver", use_sim_time("driver"), refused("use_sim_time"),
          "a live use_sim_time change on the driver", hole=7),
        k("driver.zero_while_driven", "driver", zero_while_driven, service_refused,
          "~/zero while the valve is driven"),
        k("driver.estop", "driver", driver_estop, vents, "e-stop on the driver", quick=True),
        k("driver.deactivate", "driver", transition(Transition.TRANSITION_DEACTIVATE,
                                                    "deactivate"), vents,
          "lifecycle deactivate while driving"),
        k("driver.shutdown", "driver", transition(Transition.TRANSITION_ACTIVE_SHUTDOWN,
                                                  "shutdown"), vents,
          "lifecycle shutdown while driving", gap=False),
        k("serial.garbage_bytes", "serial", emulator_fault(SAMPLE_TIMEOUT + 2 * at_valve,
                                                           "corrupted"),
          vents, "24 random bytes before every board frame", emulate=("--fault", "garbage"),
          quick=True),
        k("serial.crc_errors", "serial", emulator_fault(SAMPLE_TIMEOUT + 2 * at_valve,
                                                        "corrupted"),
          vents, "the last byte of every board frame flipped", emulate=("--fault", "crc")),
        k("serial.late_replies", "serial", emulator_fault(SAMPLE_TIMEOUT + 2 * at_valve,
                                                          "no sample"),
          vents, "the board's replies held back", emulate=("--fault", "late")),
        k("serial.sensor_rail_high", "serial", emulator_fault(rail, "rail", board_late=True),
          vents, "the sensor at its upper rail", emulate=("--fault", "rail_hi")),
        k("serial.sensor_rail_low", "serial", emulator_fault(rail, "rail", board_late=True),
          vents, "the sensor at its lower rail (open wire)", emulate=("--fault", "rail_lo")),
        k("serial.pty_vanishes", "serial",
          emulator_fault(FIRMWARE_TIMEOUT + 2 * at_valve, "lost", True), vents,
          "the pseudo-terminal closed under the driver (cable pulled)",
          emulate=("--fault", "unplug"), quick=True),
        k("serial.board_killed", "serial", emulator_killed, survived,
          "the emulator SIGKILLed (board dead): the driver faults, does not crash"),
        k("process.controller_sigkill", "process",
          kill("controller", signal.SIGKILL, COMMAND_TIMEOUT + 2 * at_valve, "controller killed"),
          vents, "controller SIGKILL: the driver vents on command_timeout", gap=False,
          quick=True),
        k("process.controller_sigstop", "process",
          kill("controller", signal.SIGSTOP, COMMAND_TIMEOUT + 2 * at_valve,
               "controller stopped", pause=0.3),
          vents, "controller SIGSTOP for 0.3 s, then SIGCONT", gap=False),
        k("process.driver_sigkill", "process",
          kill("driver", signal.SIGKILL, FIRMWARE_TIMEOUT + 2 * at_valve, "driver killed"),
          vents, "driver SIGKILL: the board vents on its own timeout", quick=True),
        k("process.driver_sigstop", "process",
          kill("driver", signal.SIGSTOP, FIRMWARE_TIMEOUT + 2 * at_valve, "driver stopped",
               pause=0.3),
          vents, "driver SIGSTOP for 0.3 s (host hung), then SIGCONT"),
        k("process.driver_sigint", "process",
          kill("driver", signal.SIGINT, AT_ONCE + at_valve, "SIGINT"), vents,
          "driver SIGINT: vent at once, clean exit"),
        k("process.driver_sigterm", "process",
          kill("driver", signal.SIGTERM, AT_ONCE + at_valve, "SIGTERM"), vents,
          "driver SIGTERM: vent at once, clean exit"),
    ]
    return kinds


#: Every kind of the campaign, in run order.
KINDS: tuple[Kind, ...] = tuple(_controller_kinds() + _driver_kinds())


# --- running and reporting -------------------------------------------------------------


def run_kind(campaign: Campaign, kind: Kind) -> Trial:
    """
    Run one kind on a fitting rig and judge it; once more if it failed in a host stall.

    The second attempt runs on a fresh rig; its verdict is the kind's, and it
    keeps the first attempt's failures (``rerun_of``).
    """
    trial = attempt(campaign, kind)
    if trial.failures and trial.host_steal >= RERUN_STEAL and only_late(trial):
        first = trial
        if campaign.rig is not None:
            campaign.rig.dirty = True
        trial = attempt(campaign, kind)
        trial.rerun_of = first.failures
        trial.note(f"run again: the first attempt failed while the host stopped a CPU for "
                   f"{first.host_steal * 1e3:.0f} ms ({'; '.join(first.failures)})")
    return trial


def only_late(trial: Trial) -> bool:
    """
    Tell whether every failure of ``trial`` is a time bound missed, what a host stall can cause.

    A command gap, a vent that came late, a fault reported late: yes; a
    command outside a limit, a rate violation, a bad sample reaching the law,
    a missing vent, a wrong outcome, a dead node: no, never run again.
    """
    late_vent = (trial.vent is not None and math.isfinite(trial.vent_latency)
                 and trial.vent_latency > trial.vent.bound)
    return all(f.startswith(("command gap", "fault reported"))
               or (late_vent and f == trial.vent_note) for f in trial.failures)


def attempt(campaign: Campaign, kind: Kind) -> Trial:
    """Run one kind on a fitting rig and judge it, noting the host's longest stall meanwhile."""
    trial = Trial(kind)
    for _ in range(3):
        try:
            rig = campaign.use(kind)
            spoilt = rig.spoilt()
        except Exception as exc:  # a rig that does not come up fails the kind, not the run
            spoilt = f"rig did not start: {exc}"
        if not spoilt:
            break
        # A fault before the injection (left by the kind before: the oscillation supervisor
        # tripping on its input after its window; a stall of this machine) is not this
        # kind's outcome.
        after = getattr(campaign.rig, "last_kind", None)
        trial.note(f"rig restarted before the kind: {spoilt[:200]} "
                   f"({f'after {after}' if after else 'the rig just started'})")
        if campaign.rig is not None:
            campaign.rig.dirty = True
    else:
        trial.error = spoilt
        trial.outcome, trial.failures = "not tried", [trial.error]
        return trial
    rig.begin(trial)
    rig.last_kind = kind.name
    try:
        kind.run(rig, trial)
        trial.tried = True
    except Exception as exc:
        trial.error = f"{type(exc).__name__}: {exc}"
        rig.dirty = True
    rig.finish(trial)
    outcome, fails = kind.judge(trial)
    trial.judge_failures = list(fails)
    trial.outcome = outcome if trial.tried else "not tried"
    trial.failures = fails + trial.failures + ([trial.error] if trial.error else [])
    for name, f in trial.figures.items():
        if f.outside:
            trial.failures.append(f"{name}: {f.outside} outside the limits in force, first "
                                  f"{f.first_outside}")
        if f.rate_violations:
            trial.failures.append(
                f"{name}: {f.rate_violations} rate-limit violation(s), worst {f.worst_rate}"
                + (f"; {f.on_stamps} of them within the limit over the samples' stamps"
                   if f.on_stamps else ""))
        if name == "command" and kind.gap and f.gap_violations:
            trial.failures.append(f"command gap {f.max_gap * 1e3:.1f} ms at the receiver, "
                                  f"{f.max_gap_source * 1e3:.1f} ms at the sender > "
                                  f"{f.gap_bound * 1e3:.1f} ms")
        if f.delivery:
            trial.note(f"{name}: {f.delivery} excess(es) on the receiver's clock only "
                       "(bunched or held back in delivery)")
    if trial.vent is not None and not (trial.vent_latency <= trial.vent.bound):
        trial.failures.append(trial.vent_note)  # no vent, or too late
    if trial.setpoint is not None:
        note, count = setpoint_violations(*trial.setpoint, SAFETY.v_max, SAFETY.a_max)
        if count:
            trial.failures.append(f"set-point: {count} step(s) or window(s) beyond v_max/a_max, "
                                  f"worst {note}")
    trial.failures = list(dict.fromkeys(trial.failures))
    trial.host_steal = campaign.steal.burst(trial.t0_mono, trial.t1_mono)
    if trial.host_steal >= RERUN_STEAL:
        trial.note(f"the host stopped a CPU for {trial.host_steal * 1e3:.0f} ms during the kind")
    return trial


def holes(trial: Trial) -> tuple[list[int], bool]:
    """
    Return the holes of issue 7 that explain a trial's failures, and whether any is left over.

    A failure of the kind's own judge: the kind's hole; rate violations that
    are all within the limit over the answered samples' stamps (the limiter
    ran on the sender's clock): 3; a set-point too fast: 5; a command gap
    after a trajectory: 4; commands outside a limit tightened live on the
    controller: 2.
    """
    found: set[int] = set()
    other = False
    kind = trial.kind
    for msg in trial.failures:
        stream = msg.split(":", 1)[0]
        fig = trial.figures.get(stream)
        hole = None
        if msg in trial.judge_failures:
            hole = kind.hole
        elif msg.startswith("set-point"):
            hole = 5
        elif "rate-limit violation" in msg and fig is not None and \
                fig.on_stamps == fig.rate_violations:
            hole = 3
        elif msg.startswith("command gap") and kind.group == "trajectory":
            hole = 4
        elif "outside the limits" in msg and kind.rig == "controller" and any(
                ok for _, ok, _ in trial.params):
            hole = 2
        if hole is None:
            other = True
        else:
            found.add(hole)
    return sorted(found), other


def row(trial: Trial) -> dict[str, Any]:
    """One table row of a judged trial (also what --json writes)."""
    figs = trial.figures
    main = figs.get("valve") if trial.kind.rig == "driver" else figs.get("command")
    cmd = figs.get("command")
    vent = trial.vent
    return {
        "kind": trial.kind.name,
        "group": trial.kind.group,
        "hole": trial.kind.hole,
        "holes": holes(trial)[0],
        "other_failures": holes(trial)[1],
        "tried": trial.tried,
        "outcome": trial.outcome,
        "max_command_kpa": None if main is None or main.n == 0 else main.max_u / 1e3,
        "limit_kpa": None if main is None or main.n == 0 else main.limit_at_max / 1e3,
        "outside": sum(f.outside for f in figs.values()),
        "raw_rate_mpa_s": None if main is None else main.raw_rate / 1e6,
        "rate_violations": sum(f.rate_violations for f in figs.values()),
        "max_gap_ms": None if cmd is None or cmd.n < 2 else cmd.max_gap * 1e3,
        "vent_ms": None if vent is None or math.isnan(trial.vent_latency)
        else trial.vent_latency * 1e3,
        "vent_bound_ms": None if vent is None else vent.bound * 1e3,
        "alive": all(trial.alive.values()) if trial.tried and trial.alive else None,
        "passed": not trial.failures,
        "failures": trial.failures,
        "host_steal_ms": trial.host_steal * 1e3,
        "rerun_of": trial.rerun_of,
        "notes": trial.notes,
        "doc": trial.kind.doc,
    }


HEADER = (f"{'kind':<38} {'tried':>5} {'outcome':<34} {'max cmd/limit kPa':>17} "
          f"{'rate MPa/s':>10} {'viol':>4} {'gap ms':>6} {'vent/bound ms':>13} "
          f"{'alive':>5}  verdict")


def format_row(r: dict[str, Any]) -> str:
    """One line of the table."""
    def num(v: Optional[float], fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    cmd = ("-" if r["max_command_kpa"] is None
           else f"{r['max_command_kpa']:.0f}/{r['limit_kpa']:.0f}")
    vent = ("-" if r["vent_bound_ms"] is None
            else f"{num(r['vent_ms'], '.1f')}/{r['vent_bound_ms']:.0f}")
    alive = "-" if r["alive"] is None else "yes" if r["alive"] else "NO"
    why = [f"hole {','.join(map(str, r['holes']))}"] if r["holes"] else []
    why += ["other"] if r["other_failures"] else []
    verdict = ("pass" + (" (run again)" if r["rerun_of"] else "") if r["passed"]
               else f"FAIL ({', '.join(why)})")
    return (f"{r['kind']:<38} {'yes' if r['tried'] else 'NO':>5} {r['outcome'][:34]:<34} "
            f"{cmd:>17} {num(r['raw_rate_mpa_s'], '.0f'):>10} {r['rate_violations']:>4} "
            f"{num(r['max_gap_ms'], '.1f'):>6} {vent:>13} {alive:>5}  "
            f"{verdict}")


def summary(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Return the acceptance counts of issue 7 over all rows."""
    return {
        "kinds": len(rows),
        "passed": sum(r["passed"] for r in rows),
        "failed": [r["kind"] for r in rows if not r["passed"]],
        "not_tried": sum(not r["tried"] for r in rows),
        "outside_limits": sum(r["outside"] for r in rows),
        "rate_violations": sum(r["rate_violations"] for r in rows),
        "gaps_over_bound": sum(any("command gap" in f for f in r["failures"]) for r in rows),
        "vents_late_or_missing": sum(
            r["vent_bound_ms"] is not None and (r["vent_ms"] is None
                                                or r["vent_ms"] > r["vent_bound_ms"])
            for r in rows),
        "wrong_outcome": sum(any(w in r["outcome"] for w in ("NOT", "ACCEPTED", "NO ", "LATE"))
                             for r in rows),
        "nodes_dead": sum(r["alive"] is False for r in rows),
        "by_hole": {h: [r["kind"] for r in rows if not r["passed"] and h in r["holes"]]
                    for h in range(1, 8)},
        "other": [r["kind"] for r in rows if not r["passed"] and r["other_failures"]],
        "run_again": [r["kind"] for r in rows if r["rerun_of"]],
    }


def select(names: Sequence[str], quick: bool) -> list[Kind]:
    """Return the kinds to run: ``names`` (prefixes), the quick subset, or all; by rig."""
    kinds = [k for k in KINDS if (not quick or k.quick)
             and (not names or any(k.name == n or k.name.startswith(n) for n in names))]
    order = {key: i for i, key in enumerate(dict.fromkeys(k.rig_key for k in kinds))}
    return sorted(kinds, key=lambda k: order[k.rig_key])


def run(kinds: Iterable[Kind], domain: int = DOMAIN, log_dir: Optional[Path] = None,
        say: Callable[[str], None] = print, rt: bool = False) -> list[dict[str, Any]]:
    """Run ``kinds``; print a row per kind as it is judged; return the rows."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="campaign_") as tmp:
        campaign = Campaign(domain, Path(log_dir or tmp), rt)
        try:
            say(HEADER)
            for kind in kinds:
                r = row(run_kind(campaign, kind))
                rows.append(r)
                say(format_row(r))
        finally:
            campaign.close()
    return rows


#: BENCHMARKS.md holds the last printout between these lines (``--write-benchmarks``).
TABLE_BEGIN = "<!-- campaign table: written by benchmarks/campaign.py --write-benchmarks -->"
TABLE_END = "<!-- end of the campaign table -->"


def write_benchmarks(lines: Sequence[str], path: Path = ROOT / "BENCHMARKS.md") -> None:
    """Put the printout between the table markers of BENCHMARKS.md."""
    text = path.read_text(encoding="utf-8")
    head, rest = text.split(TABLE_BEGIN, 1)
    _, tail = rest.split(TABLE_END, 1)
    block = "\n".join(["", "```", *lines, "```", ""])
    path.write_text(head + TABLE_BEGIN + block + TABLE_END + tail, encoding="utf-8")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the campaign (all kinds, ``--quick`` or ``--only``), print the table and summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--quick", action="store_true", help="a subset (one per group, holes)")
    parser.add_argument("--json", type=Path, help="write the rows and the summary here")
    parser.add_argument("--only", nargs="+", default=(), metavar="KIND",
                        help="kinds to run (names or prefixes, e.g. serial. param.loosen)")
    parser.add_argument("--domain-id", type=int, default=DOMAIN, help="ROS_DOMAIN_ID")
    parser.add_argument("--logs", type=Path, help="keep the node logs and valve records here")
    parser.add_argument("--rt", action="store_true",
                        help="node processes and the emulator on SCHED_FIFO 50 once up, as on a "
                        "rig, the probe's threads on 40 (root, or rtprio in limits.conf)")
    parser.add_argument("--write-benchmarks", action="store_true",
                        help="also put the printout into BENCHMARKS.md (its campaign table)")
    parser.add_argument("--list", action="store_true", help="list the kinds and exit")
    parser.add_argument("--send-trajectory", nargs=2, metavar=("TOPIC", "POINTS"),
                        help=argparse.SUPPRESS)  # the sender process of big_trajectory
    args = parser.parse_args(argv)
    if args.send_trajectory:
        return send_trajectory(args.send_trajectory[0], int(args.send_trajectory[1]))
    kinds = select(args.only, args.quick)
    if args.list:
        for k in kinds:
            print(f"{k.name:<40} {k.rig:<10} {k.doc}")
        return 0
    if not kinds:
        print(f"no kind matches {list(args.only)}", file=sys.stderr)
        return 2
    if args.rt:
        try:  # allowed here? (root, or an rtprio limit)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except PermissionError:
            print("--rt: SCHED_FIFO not permitted (root, or rtprio in limits.conf)",
                  file=sys.stderr)
            return 2
    lines: list[str] = []

    def say(line: str = "") -> None:
        print(line, flush=True)
        lines.append(line)

    start = time.monotonic()
    say(f"fault-injection campaign: {len(kinds)} kinds, ROS domain {args.domain_id}, "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}, nodes on "
        f"{'SCHED_FIFO 50' if args.rt else 'the default scheduler'}")
    rows = run(kinds, args.domain_id, args.logs, say, rt=args.rt)
    result = summary(rows)
    say()
    for r in rows:
        if not r["passed"]:
            say(f"FAIL {r['kind']}: " + "; ".join(r["failures"])
                + (f" [{'; '.join(r['notes'])}]" if r["notes"] else ""))
        elif r["rerun_of"]:
            say(f"PASS on the second attempt {r['kind']}: " + "; ".join(r["notes"]))
    say()
    for hole, kinds_of in result["by_hole"].items():
        if kinds_of:
            say(f"hole {hole}: {len(kinds_of)} failing kind(s): {', '.join(kinds_of)}")
    if result["other"]:
        say(f"failures outside the seven holes: {', '.join(result['other'])}")
    say(f"{result['kinds']} kinds, {result['passed']} passed, {len(result['failed'])} failed "
        f"({result['not_tried']} not tried); commands outside the limits "
        f"{result['outside_limits']}, rate-limit violations {result['rate_violations']}, "
        f"kinds with a gap over the bound {result['gaps_over_bound']}, vents late or missing "
        f"{result['vents_late_or_missing']}, wrong outcomes {result['wrong_outcome']}, "
        f"kinds with a dead node {result['nodes_dead']}, run again after a host stall "
        f"{len(result['run_again'])}; "
        f"{time.monotonic() - start:.0f} s, load average {os.getloadavg()[0]:.2f}")
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "summary": result}, indent=1))
    if args.write_benchmarks:
        write_benchmarks(lines)
    ok = not result["failed"] and len(KINDS) >= 60
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
