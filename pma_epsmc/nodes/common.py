"""What every node shares: QoS choices, executor, start/stop, statistics.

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
import sys
from typing import Callable, Optional, Sequence

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..paramfile import PACKAGE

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

#: The steady clock for loop timing and watchdogs (never jumps, ignores sim time).
STEADY = ClockType.STEADY_TIME


def steady_clock() -> Clock:
    """A clock on the steady (monotonic) time base."""
    return Clock(clock_type=STEADY)


def to_sec(stamp: Time) -> float:
    """A ``builtin_interfaces/Time`` as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def from_sec(t: float) -> Time:
    """Seconds as a ``builtin_interfaces/Time`` (non-negative)."""
    ns = max(int(round(t * 1e9)), 0)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def make_executor(context: Optional[rclpy.context.Context] = None):
    """EventsExecutor where this rclpy has it (Jazzy does), else SingleThreadedExecutor."""
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def main_for(factory: Callable[[], Node], args: Optional[Sequence[str]] = None) -> int:
    """Run one node until SIGINT/SIGTERM or shutdown; the body of every node's ``main``.

    A configuration error (bad parameter, unreadable file) is printed as one
    line and gives exit code 2, not a traceback.
    """
    rclpy.init(args=list(args) if args is not None else None)
    node = None
    code = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        print(f"{PACKAGE}: {exc}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


class Window:
    """The last ``n`` values of a quantity, with percentiles for diagnostics."""

    def __init__(self, n: int = 4000) -> None:
        self._values: collections.deque[float] = collections.deque(maxlen=n)

    def add(self, value: float) -> None:
        """Record one value."""
        self._values.append(value)

    def __len__(self) -> int:
        """Number of values held."""
        return len(self._values)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (NaN when empty)."""
        if not self._values:
            return float("nan")
        return float(np.percentile(np.fromiter(self._values, float), q))
