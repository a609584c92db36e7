"""
``pma-epsmc demo``: the sim, controller and reference nodes over DDS, recorded and measured.

Starts ``sim``, ``controller`` and ``reference`` (the paper's eq. 24 by default)
as separate processes (``pma-epsmc run NODE``, the same nodes as ``ros2 run``),
waits until the loop is closed and the controller follows the reference,
records every topic for ``--duration`` seconds from then, stops the nodes
(SIGINT, then SIGTERM, then SIGKILL after a timeout), writes a rosbag2 MCAP
directory, reads it back with ``rosbags`` and prints MaxERROR / InteERROR
(eq. 25, steady window ``t >= 1/f``, on the sim's true position) and the
latency figures.

The nodes run in their own ROS domain (``--domain-id``; by default one derived
from the process id, 1-100, printed at start) and discovery is limited to
this machine unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise, so the
demo neither sees nor disturbs another ROS system.

The recorder (:class:`~pma_epsmc.nodes.recorder.Recorder`) is a node in this
process that subscribes to every topic of the domain (the loop's from the
start, others as discovered) and keeps ``(receive time, message)`` in memory;
the bag is written after the run, so recording costs the loop as little as
possible.  :func:`run_loop` can record fewer topics (the benchmark does).

All three nodes start together, and the recording starts again
:data:`SETTLE` s after the loop has closed: a participant joining the domain can
stall the others' publishes for ~315-335 ms up to ~3 s after it joined (inside
Fast DDS, with either transport; BENCHMARKS.md section 15), which vents
the loop; the reference starting after the loop had closed used to do that
inside the measured window.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from pma_epsmc.nodes.recorder import Recorder
from pma_epsmc.nodes.recording import LOOP_TOPICS, named, reference_start_ns, stamp_ns
from pma_epsmc.params.files import require_share_file

#: Seconds between the loop closing and the measured window: the nodes' discovery settles.
SETTLE = 4.0

#: The nodes of the simulated loop, in start order.
NODES = ("sim", "controller", "reference")


def default_domain_id() -> int:
    """Return a domain for this run: 1-100 from the process id (ports Linux keeps free)."""
    return 1 + os.getpid() % 100


def node_command(name: str, ros_args: Sequence[str] = ()) -> list[str]:
    """Return the command that starts node ``name``: ``pma-epsmc run NAME --ros-args ...``."""
    return [sys.executable, "-m", "pma_epsmc.cli", "run", name, "--ros-args", *ros_args]


def shipped_params(name: str) -> list[str]:
    """``--params-file config/<name>.yaml``, the shipped defaults of node ``name``."""
    return ["--params-file", str(require_share_file(f"config/{name}.yaml"))]


def loop_node_args(controller: str = "epsmc") -> dict[str, list[str]]:
    """Each node's ROS arguments: the shipped parameter files, and the control law."""
    args = {name: shipped_params(name) for name in NODES}
    args["controller"] += ["-p", f"controller:={controller}"]
    return args


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (Linux ``/proc``; NaN elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return math.nan
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def runqueue_wait_seconds(pid: int) -> float:
    """
    Time the threads of process ``pid`` have spent runnable but not running (Linux; else NaN).

    The sum over ``/proc/PID/task/*/schedstat`` (second field, ns): waiting for
    a CPU another process holds, as opposed to pausing on its own.
    """
    try:
        return sum(int(stat.read_text().split()[1]) for stat in
                   Path(f"/proc/{pid}/task").glob("*/schedstat")) * 1e-9
    except (OSError, IndexError, ValueError):
        return math.nan


@dataclass
class Child:
    """One node process and where its output goes."""

    name: str
    proc: subprocess.Popen
    log: Path


@dataclass
class LoopRun:
    """What :func:`run_loop` recorded and measured."""

    records: dict[str, list[tuple[int, Any]]]
    publish_ns: dict[str, list[int]]
    types: dict[str, str]
    cpu: dict[str, float]  #: CPU time per wall second while the reference ran, per process
    stop_notes: list[str] = field(default_factory=list)
    #: Run-queue wait (runnable, no CPU) per wall second while the reference ran, per process.
    cpu_wait: dict[str, float] = field(default_factory=dict)


class LoopError(RuntimeError):
    """A node failed to start, died, or the loop never closed."""


def _tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join("    " + line for line in text[-lines:])


class Nodes:
    """The node processes of one run: started one by one, stopped together."""

    def __init__(self, env: Mapping[str, str], log_dir: Path) -> None:
        self.env = dict(env)
        self.log_dir = log_dir
        self.children: list[Child] = []

    def start(self, name: str, ros_args: Sequence[str]) -> Child:
        """Start node ``name``; its stdout and stderr go to ``<log_dir>/<name>.log``."""
        log = self.log_dir / f"{name}.log"
        with open(log, "wb") as fh:
            proc = subprocess.Popen(node_command(name, ros_args), env=self.env, stdout=fh,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def check(self, when: str) -> None:
        """Raise :class:`LoopError` if a node has exited."""
        for c in self.children:
            code = c.proc.poll()
            if code is not None:
                raise LoopError(f"node {c.name} exited with code {code} {when}; "
                                f"the end of {c.log}:\n{_tail(c.log)}")

    def wait_for(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        """Wait until ``cond()`` while the nodes run; :class:`LoopError` after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while not cond():
            self.check(f"while waiting for {what}")
            if time.monotonic() > deadline:
                raise LoopError(f"no {what} within {timeout:g} s (see the logs in {self.log_dir})")
            time.sleep(0.05)

    def sleep(self, seconds: float, what: str) -> None:
        """Let ``seconds`` pass while the nodes run (:class:`LoopError` if one exits)."""
        end = time.monotonic() + seconds
        self.wait_for(lambda: time.monotonic() >= end, seconds + 1.0, what)

    def stop(self, timeout: float) -> list[str]:
        """SIGINT every node, then SIGTERM, then SIGKILL, ``timeout`` apart; notes on those."""
        notes = []
        for sig, label in ((signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM"),
                           (signal.SIGKILL, "SIGKILL")):
            alive = [c for c in reversed(self.children) if c.proc.poll() is None]
            if not alive:
                break
            if sig != signal.SIGINT:
                notes.append(f"{', '.join(c.name for c in alive)} still running "
                             f"{timeout:g} s after the last signal; sending {label}")
            for c in alive:
                c.proc.send_signal(sig)
            deadline = time.monotonic() + timeout
            for c in alive:
                try:
                    c.proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
                except subprocess.TimeoutExpired:
                    pass
        return notes


def _progress_line(rec: Recorder, t: float) -> str:
    """One line on how the run is going: samples so far, recent error and latency."""
    truth = rec.messages("/sim/true_state", 200)
    state = rec.messages("/controller/state", 200)
    cmds = rec.messages("/pressure_command", 1000)
    xs = {stamp_ns(m): named(m, "x") for _, m in truth}
    errs = [abs(named(m, "xd") - xs[stamp_ns(m)]) for _, m in state if stamp_ns(m) in xs]
    lat = [(log - stamp_ns(m)) * 1e-6 for log, m in cmds]
    err = f"{max(errs) * 1e3:6.3f} mm" if errs else "   n/a"
    p50 = f"{np.percentile(lat, 50):.2f} ms" if lat else "n/a"
    return (f"  t = {t:5.1f} s  joint_state {rec.count('/joint_state'):6d}  "
            f"|xd - x| recent max {err}  latency p50 {p50}")


def run_loop(
    domain_id: int, duration: float, log_dir: Path, node_args: Mapping[str, Sequence[str]],
    startup_timeout: float = 30.0, stop_timeout: float = 3.0, progress: float = 2.0,
    say: Callable[[str], None] = print, topics: Mapping[str, str] = LOOP_TOPICS,
    discover: bool = True, settle: float = SETTLE,
) -> LoopRun:
    """
    Run sim, controller and reference; record ``duration`` s of the loop following it.

    All three nodes start together; once the controller follows the reference the
    run waits ``settle`` s (discovery settles: no participant joins in the window)
    and records afresh. The window starts at the first sample the controller
    answers with the reference after that, at a phase of the reference that
    depends on how long the start took (its time starts at its node's start).

    ``node_args`` gives each node's ROS arguments (``-p``, ``--params-file``).
    The recorder takes ``topics`` (``{name: type}``; they must include the
    loop's samples, ``/reference`` and ``/controller/state``) and, with
    ``discover``, every other topic of the domain as it appears.
    Raises :class:`LoopError` if a node fails to start or dies, or the loop
    does not close within ``startup_timeout``.
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE",
                          env["ROS_AUTOMATIC_DISCOVERY_RANGE"])
    rec = Recorder(domain_id, topics, discover)
    nodes = Nodes(env, log_dir)
    notes: list[str] = []
    cpu: dict[str, float] = {}
    wait: dict[str, float] = {}
    try:
        for name in NODES:
            nodes.start(name, node_args.get(name, ()))
        say(f"started {', '.join(NODES)} (ROS_DOMAIN_ID={domain_id}); waiting for the loop")
        loop_topics = [t for t in topics if t in LOOP_TOPICS
                       and t not in ("/reference", "/diagnostics")]
        nodes.wait_for(lambda: all(rec.count(t) for t in loop_topics), startup_timeout,
                       "pressure_command answering joint_state (all of " + ", ".join(loop_topics)
                       + " recorded)")
        started: list[int] = []
        seen = [0]

        def following() -> bool:
            # The new ~/state samples, after the last one seen (still the hold if no start).
            if not rec.count("/reference"):
                return False
            states = rec.messages("/controller/state", start=max(seen[0] - 1, 0))
            seen[0] += max(len(states) - 1, 0)
            t = reference_start_ns(states)
            started.extend([t] if t is not None else [])
            return bool(started)

        nodes.wait_for(following, startup_timeout, "the controller following the reference")
        if settle > 0.0:
            say(f"loop closed; {settle:g} s for discovery to settle")
            nodes.sleep(settle, "discovery to settle")
            rec.restart()
            started.clear()
            seen[0] = 0
            nodes.wait_for(following, startup_timeout,
                           "the controller following the reference after the settle")
        t_ref0 = started[0] * 1e-9
        say(f"loop closed, controller following the reference; tracking for {duration:g} s")
        pids = {c.name: c.proc.pid for c in nodes.children}
        pids["recorder"] = os.getpid()
        cpu0 = {k: cpu_seconds(p) for k, p in pids.items()}
        wait0 = {k: runqueue_wait_seconds(p) for k, p in pids.items()}
        wall0 = time.monotonic()
        next_line = time.time() + progress
        while time.time() < t_ref0 + duration + 0.05:
            time.sleep(0.02)
            nodes.check("during the run")
            if progress > 0 and time.time() >= next_line:
                next_line += progress
                say(_progress_line(rec, time.time() - t_ref0))
        wall = time.monotonic() - wall0
        cpu = {k: (cpu_seconds(p) - cpu0[k]) / wall for k, p in pids.items()}
        wait = {k: (runqueue_wait_seconds(p) - wait0[k]) / wall for k, p in pids.items()}
        rec.recording = False
    finally:
        rec.recording = False
        notes = nodes.stop(stop_timeout)
        rec.close()
    records = {t: rec.messages(t) for t in rec.records}
    return LoopRun(records, rec.publish_ns, rec.types, cpu, notes, wait)
