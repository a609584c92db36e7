"""
The controller's ``reference_trajectory`` intake: a child process that checks sizes.

A subscription takes a whole message before any callback can look at it:
rclpy's take copies it twice (into the rmw's buffer, then into a Python
``bytes``) with the GIL held, so a 48 MB trajectory kept the control loop of
the process that took it silent for 57-92 ms on a loaded 2-core machine
(BENCHMARKS.md section 10), beyond the sensor watchdog's bound.  So the
controller does not subscribe to ``reference_trajectory`` itself: this child
process does, on the default scheduling class and at a lower priority
(:data:`NICE`), and forwards through a pipe only what the controller may read
(at most the byte limit the controller gives it), and a one-byte record for
each larger message (counted as ``bad trajectory: too large``).  Whatever
arrives on the topic, the controller reads at most one bounded trajectory
record per call of :meth:`TrajectoryIntake.take`.

:class:`TrajectoryIntake` is the controller's side (spawn, limit, take,
restart); :func:`main` the child's (``python -m pma_epsmc.nodes.trajectory_intake``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from typing import BinaryIO, Callable, Optional, Sequence

#: Records from the child: a kind byte and the payload's length (little-endian u32).
HEADER = struct.Struct("<cI")
#: Record kinds: a trajectory's serialized bytes; a message over the byte limit (no payload).
TRAJECTORY, TOO_LARGE = b"T", b"R"
#: The child's niceness: below the controller on the default class.
NICE = 10
#: Least time from the child's exit to its restart [s] (restarted, not in a loop).
RESTART_PERIOD = 1.0
#: Longest wait for the child to exit once its input is closed [s], before SIGKILL.
EXIT_TIMEOUT = 2.0
#: The most the controller reads from the pipe at once [bytes].
READ_CHUNK = 1 << 16


class TrajectoryIntake:
    """
    The controller's side: spawn the child, send it the byte limit, take its records.

    ``take()`` never blocks: it reads what the pipe holds (only when a poll
    says it holds something: an empty pipe costs a sample one ``poll``, no
    read) and returns the records complete so far, at most one trajectory
    (the rest wait for the next call, so a flood costs one bounded read per
    call), any number of rejections.  Once the child has exited (seen by a
    ``take()``), the first ``take()`` :data:`RESTART_PERIOD` later starts a
    new one; ``restarts`` counts them, and ``on_restart`` is called at each.
    """

    def __init__(self, topic: str, domain_id: int, node_name: str, namespace: str, limit: int,
                 clock: Callable[[], float] = time.monotonic,
                 on_restart: Callable[[], None] = lambda: None) -> None:
        self.args = [topic, str(domain_id), node_name, namespace]
        self.limit = limit
        self.restarts = 0
        self._clock = clock
        self._on_restart = on_restart
        self._proc: Optional[subprocess.Popen] = None
        self._buf = bytearray()
        self._exited = -math.inf
        self._spawn()

    def _spawn(self) -> None:
        """Start the child: its stdin gets limits from us, its stdout carries records to us."""
        env = dict(os.environ)
        # the child runs this very package, wherever it was imported from
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
        self._proc = subprocess.Popen(
            [sys.executable, "-m", __name__, *self.args, str(self.limit)], env=env,
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0,
        )
        os.set_blocking(self._proc.stdout.fileno(), False)
        self._poll = select.poll()  # a new child's pipe: a poll of its own
        self._poll.register(self._proc.stdout.fileno(), select.POLLIN)
        self._buf.clear()

    def set_limit(self, limit: int) -> None:
        """Forward only trajectories of at most ``limit`` serialized bytes from now on."""
        self.limit = limit
        if self._proc is not None:
            try:
                self._proc.stdin.write(f"{limit}\n".encode())
            except OSError:
                pass  # the child is gone: take() restarts it with the new limit

    def take(self) -> tuple[Optional[bytes], int]:
        """Return ``(a trajectory's bytes or None, how many messages were too large)``."""
        if self._proc is None:
            if self._clock() - self._exited >= RESTART_PERIOD:
                self.restarts += 1
                self._spawn()
                self._on_restart()
            return None, 0
        if self._complete() is None and self._poll.poll(0):  # data, or the child gone
            try:
                chunk = os.read(self._proc.stdout.fileno(), READ_CHUNK)
            except BlockingIOError:
                chunk = None
            if chunk == b"":
                self._stop(0.0)  # the child exited: restarted RESTART_PERIOD after now
                self._exited = self._clock()
            elif chunk:
                self._buf += chunk
        trajectory, too_large = None, 0
        while trajectory is None:
            end = self._complete()
            if end is None:
                break
            kind, _ = HEADER.unpack_from(self._buf)
            if kind == TRAJECTORY:
                trajectory = bytes(self._buf[HEADER.size:end])
            else:
                too_large += 1
            del self._buf[:end]
        return trajectory, too_large

    def _complete(self) -> Optional[int]:
        """End of the first record in the buffer if it is complete, else None."""
        if len(self._buf) < HEADER.size:
            return None
        _, size = HEADER.unpack_from(self._buf)
        end = HEADER.size + size
        return end if len(self._buf) >= end else None

    def _stop(self, timeout: float) -> None:
        """Close the pipes (the child exits on EOF), wait ``timeout`` for it, then SIGKILL."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        proc.stdin.close()
        proc.stdout.close()
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()

    def close(self) -> None:
        """Stop the child (its input closed: it exits) and wait for it."""
        self._stop(EXIT_TIMEOUT)


def _write_record(out: BinaryIO, kind: bytes, payload: bytes = b"") -> None:
    out.write(HEADER.pack(kind, len(payload)))
    out.write(payload)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the child: subscribe ``TOPIC`` on ``DOMAIN`` raw, forward what fits; exit on EOF."""
    topic, domain, node_name, namespace, limit = argv if argv is not None else sys.argv[1:]
    # below the controller, whatever class it runs on (a real-time one is inherited)
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.nice(NICE)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the controller's stop closes our input
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from trajectory_msgs.msg import JointTrajectory

    from pma_epsmc.nodes.common import EVENT_QOS, make_executor, spin_until

    out = os.fdopen(1, "wb", buffering=0)
    state = {"limit": int(limit)}
    stop = threading.Event()

    def on_message(data: bytes) -> None:
        if len(data) > state["limit"]:
            _write_record(out, TOO_LARGE)
        else:
            _write_record(out, TRAJECTORY, data)

    def read_limits() -> None:
        for line in sys.stdin.buffer:
            state["limit"] = int(line)
        stop.set()  # the controller closed our input (or exited)

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(domain), signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(node_name, namespace=namespace, context=ctx,
                             start_parameter_services=False)
    node.create_subscription(JointTrajectory, topic, on_message, EVENT_QOS, raw=True)
    threading.Thread(target=read_limits, daemon=True).start()
    executor = make_executor(ctx)
    executor.add_node(node)
    try:
        spin_until(executor, stop, ctx)
    except BrokenPipeError:
        pass  # the controller is gone
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return 0


if __name__ == "__main__":
    sys.exit(main())
