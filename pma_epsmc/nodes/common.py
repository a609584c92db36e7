"""
What every node shares: QoS choices, executor, start/stop, statistics.

QoS (see docs/ros-interface.md):

- :data:`SAMPLE_SUB`: best effort, keep last 1, volatile.  Accepts reliable
  and best-effort publishers (``ros2 topic pub`` included) and never queues
  a stale sample behind a fresh one.
- :data:`SAMPLE_PUB`: reliable, keep last 1, volatile.  Matches every
  subscriber (default-QoS ones included); depth 1 means a slow reader gets
  the newest sample, not a backlog.
- :data:`EVENT_QOS`: reliable, keep last 10: commands that must not be lost
  (e-stop, whole trajectories); a default-QoS publisher matches it.
"""

from __future__ import annotations

import collections
import ctypes
import gc
import signal
import sys
import threading
from typing import Any, Callable, Mapping, Optional, Sequence, TypeVar, Union

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from pma_epsmc.params.files import PACKAGE

SAMPLE_SUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE,
)
SAMPLE_PUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
EVENT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)

#: The two valves' command topics of an antagonistic pair (``pair.enabled``): agonist, antagonist.
PAIR_COMMANDS = ("pressure_command/agonist", "pressure_command/antagonist")

#: The steady clock for loop timing and watchdogs (never jumps, ignores sim time).
STEADY = ClockType.STEADY_TIME


def steady_clock() -> Clock:
    """Return a clock on the steady (monotonic) time base."""
    return Clock(clock_type=STEADY)


def now_ns(clock: Clock) -> int:
    """
    Return ``clock.now().nanoseconds``, the same reading without building a ``Time``.

    For the per-sample paths: rclpy's ``Clock.now()`` builds and validates a
    ``Time``, several times the cost of the reading itself (about 1 against
    5 us on the 2-core VM under load).  Reads rclpy's handle of the clock as
    ``Clock.now()`` does, under its lock.
    """
    handle = clock.handle
    with handle:
        return handle.get_now().nanoseconds


#: ``builtin_interfaces`` Time or Duration (both are ``sec`` + ``nanosec``).
Stamp = TypeVar("Stamp", Time, Duration)


def to_sec(stamp: Union[Time, Duration]) -> float:
    """Return a ``builtin_interfaces/Time`` (or Duration) in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def from_sec(t: float, msg_type: type[Stamp] = Time) -> Stamp:
    """Seconds as a ``builtin_interfaces/Time`` (or ``msg_type=Duration``), non-negative."""
    ns = max(int(round(t * 1e9)), 0)
    return msg_type(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def diagnostics(
    node: Node, what: str, level: bytes, message: str, hardware_id: str,
    values: Mapping[str, str],
) -> DiagnosticArray:
    """One node's status as a ``/diagnostics`` message, named ``<node>: <what>``, stamped now."""
    status = DiagnosticStatus(
        level=level,
        name=f"{node.get_fully_qualified_name()}: {what}",
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )
    msg = DiagnosticArray(status=[status])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


#: Longest a spin runs before it looks at its stop flag [s].
SPIN_SLICE = 0.1


def make_executor(context: Optional[rclpy.context.Context] = None):
    """
    Return an EventsExecutor where this rclpy has one (Jazzy does), else a SingleThreadedExecutor.

    Spin it with :func:`spin_until`: Jazzy's EventsExecutor neither returns
    from ``spin()`` on SIGINT nor can be shut down while another thread
    spins it (it waits for that thread holding the GIL).
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until(executor, stop: threading.Event,
               context: Optional[rclpy.context.Context] = None) -> None:
    """
    Spin ``executor`` until ``stop`` is set or ``context`` shuts down.

    The spin runs in slices of :data:`SPIN_SLICE`, so that a stop request
    (a signal handler, another thread) takes effect within one slice; when
    it returns nothing spins, and the executor and its nodes can be
    destroyed safely.
    """
    never = Future()
    while not stop.is_set() and rclpy.ok(context=context):
        executor.spin_until_future_complete(never, timeout_sec=SPIN_SLICE)


def _ignore(*_: Any) -> None:
    """Python signal handler that does nothing (rclpy's own handler does the work)."""


def main_for(
    factory: Callable[[], Union[Node, Sequence[Node]]], args: Optional[Sequence[str]] = None,
    executor: Callable[[], Any] = make_executor, shutdown_on_signal: bool = False,
) -> int:
    """
    Run one node until SIGINT/SIGTERM or shutdown; the body of every node's ``main``.

    ``factory`` may also return several nodes (one per joint,
    :mod:`pma_epsmc.nodes.joints`): they share the one executor, as in a ROS
    composition container, and are destroyed in reverse order.
    ``executor`` builds the executor (default :func:`make_executor`), spun with
    :func:`spin_until`. SIGINT/SIGTERM set a flag the spin looks at every
    :data:`SPIN_SLICE`; with ``shutdown_on_signal`` rclpy's own handlers shut
    the context down at once instead, so the spin ends at once (the node vents
    in ``destroy_node``), on SIGINT exactly as on SIGTERM: no KeyboardInterrupt
    races rclpy's shutdown thread. A configuration error (bad parameter,
    unreadable file) is printed as one line and gives exit code 2, not a
    traceback. Once the node is built, everything allocated so far is moved out
    of the garbage collector's view (:func:`gc.freeze`): a full collection then
    walks the few objects made since, not the ~40 000 of rclpy, NumPy and the
    node (~9 ms on a small machine, nine missed periods of a 1 kHz loop).
    """
    stop = threading.Event()
    # rclpy's handlers chain to the Python handler installed before them: a
    # no-op one, so that SIGINT cannot also raise KeyboardInterrupt in the main
    # thread while rclpy's own thread is shutting the context down.
    if shutdown_on_signal:
        previous = {signal.SIGINT: signal.signal(signal.SIGINT, _ignore)}
    else:
        previous = {sig: signal.signal(sig, lambda *_: stop.set())
                    for sig in (signal.SIGINT, signal.SIGTERM)}
    options = SignalHandlerOptions.ALL if shutdown_on_signal else SignalHandlerOptions.NO
    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=options)
    nodes: list[Node] = []
    spinner = None
    code = 0
    try:
        # The executor first: once a node exists a signal may come (the node is in the
        # graph), and one that shuts the context down while rclpy builds an executor leaves
        # a half-built one whose __del__ prints a traceback.
        spinner = executor()
        built = factory()
        nodes = [built] if isinstance(built, Node) else list(built)
        gc.freeze()
        for node in nodes:
            spinner.add_node(node)
        spin_until(spinner, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        print(f"{PACKAGE}: {exc}", file=sys.stderr)
        code = 2
    except Exception:
        if rclpy.ok():
            raise
        # else a signal shut the context down while the executor built its wait set
    finally:
        if spinner is not None:
            spinner.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


#: ``prctl`` option that sets the calling thread's timer slack (linux/prctl.h).
PR_SET_TIMERSLACK = 29


def tighten_timer_slack(ns: int = 1) -> Optional[str]:
    """
    Set the calling thread's timer slack to ``ns`` nanoseconds; return None, or why not.

    Linux lets a timed wait of a thread on the default scheduler end as much
    as its slack (50 us by default) late. A sampling thread that sleeps to
    each period's end calls this first, so that its samples are taken on
    time. Only the calling thread (and threads it starts later) is changed:
    the executor's timers keep the default. ``ns`` must be at least 1 (0
    would restore the default).
    """
    if ns < 1:
        raise ValueError(f"a timer slack of {ns} ns: it must be at least 1")
    if not sys.platform.startswith("linux"):
        return f"timer slack left as it is: {sys.platform} is not Linux"
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError) as exc:
        return f"timer slack left as it is: no prctl ({exc})"
    prctl.argtypes = [ctypes.c_int] + [ctypes.c_ulong] * 4
    prctl.restype = ctypes.c_int
    if prctl(PR_SET_TIMERSLACK, ns, 0, 0, 0) != 0:
        return f"timer slack left as it is: prctl failed, errno {ctypes.get_errno()}"
    return None


class Window:
    """The last ``n`` values of a quantity, with percentiles for diagnostics."""

    def __init__(self, n: int = 4000) -> None:
        self._values: collections.deque[float] = collections.deque(maxlen=n)

    def add(self, value: float) -> None:
        """Record one value."""
        self._values.append(value)

    def __len__(self) -> int:
        """Return the number of values held."""
        return len(self._values)

    def copy(self) -> "Window":
        """Return a window holding the same values (to read them while this one fills)."""
        other = Window()
        other._values = self._values.copy()  # the same length bound
        return other

    def percentile(self, q: float) -> float:
        """Return the ``q``-th percentile of the values (NaN when empty)."""
        if not self._values:
            return float("nan")
        return float(np.percentile(np.fromiter(self._values, float), q))
