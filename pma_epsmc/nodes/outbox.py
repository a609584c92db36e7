"""
Publishing from a thread of its own, without holding the GIL through the middleware's write.

Why: rclpy keeps the GIL through ``rcl_publish`` (``Publisher::publish`` in
rclpy's ``publisher.cpp`` releases it nowhere), and a Fast DDS write can block
while discovery matches a new endpoint: 0.3-2 s at a rig's start on this
machine (BENCHMARKS.md section 10, run C).  Every Python thread of the process
stands still meanwhile; in the driver that is the sampling thread, which runs
the command watchdog, the sensor checks and the board's heartbeat.

An :class:`Outbox` publishes one publisher's messages: it serialises each in
the caller's thread (CPU work, no middleware lock) and queues the bytes; a
thread of its own writes them with ``rcl_publish_serialized_message`` called
through :mod:`ctypes`, which releases the GIL for the call
(:func:`gil_free_sender`).  A blocked write then holds that one thread: the
caller's :meth:`Outbox.publish` never waits for the middleware, the process's
other threads run on, and so do the other outboxes' writes (a write held while
a new reader of one topic is matched must not hold another topic's messages
behind it: a campaign run reported a fault 1.97 s late that way,
BENCHMARKS.md section 10).

The queue holds the newest ``depth`` messages; beyond it the oldest is
dropped (counted: :attr:`Outbox.dropped`).  A message of a lifecycle
publisher that is not activated when its turn comes is dropped, as rclpy's
own ``publish`` would.  Where ``librcl`` cannot be found loaded in the
process, the thread publishes with rclpy's own ``publish`` (the GIL held
again: :attr:`Outbox.gil_free` is false).
"""

from __future__ import annotations

import collections
import ctypes
import os
import threading
from typing import Any, Callable, Optional

from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message

#: Writes one serialised message through a publisher (from the outbox's thread).
Sender = Callable[[Publisher, bytes], None]


class _SerializedMessage(ctypes.Structure):
    """``rcl_serialized_message_t`` (``rcutils_uint8_array_t``); its allocator is unused here."""

    _fields_ = [
        ("buffer", ctypes.c_char_p),
        ("buffer_length", ctypes.c_size_t),
        ("buffer_capacity", ctypes.c_size_t),
        ("allocator", ctypes.c_void_p * 5),  # rcutils_allocator_t: four functions and a state
    ]


class _ErrorString(ctypes.Structure):
    """``rcutils_error_string_t``: ``RCUTILS_ERROR_MESSAGE_MAX_LENGTH`` (1024) characters."""

    _fields_ = [("str", ctypes.c_char * 1024)]


def gil_free_sender() -> Optional[Sender]:
    """
    Return a sender that calls ``rcl_publish_serialized_message`` with the GIL released.

    ``None`` where ``librcl`` and ``librcutils`` are not loaded in this process
    under those names (rclpy loads them; ``RTLD_NOLOAD`` finds them, it
    never loads a second copy).  :mod:`ctypes` releases the GIL around every
    call of a ``CDLL`` function.  rcl's error state is per thread, so the
    sender reads and resets it in the thread that called.
    """
    try:
        rcl = ctypes.CDLL("librcl.so", mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        rcutils = ctypes.CDLL("librcutils.so", mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        publish = rcl.rcl_publish_serialized_message
        error_string, reset_error = rcutils.rcutils_get_error_string, rcutils.rcutils_reset_error
    except (OSError, AttributeError):
        return None
    publish.argtypes = [ctypes.c_void_p, ctypes.POINTER(_SerializedMessage), ctypes.c_void_p]
    publish.restype = ctypes.c_int32
    error_string.argtypes, error_string.restype = [], _ErrorString
    reset_error.argtypes, reset_error.restype = [], None

    def send(publisher: Publisher, data: bytes) -> None:
        message = _SerializedMessage(data, len(data), len(data))
        with publisher.handle:  # rclpy defers destroying the publisher until this exits
            ret = publish(publisher.handle.pointer, ctypes.byref(message), None)
        if ret != 0:
            reason = error_string().str.decode(errors="replace")
            reset_error()
            raise RuntimeError(f"rcl_publish_serialized_message returned {ret}: {reason}")

    send.library = rcl  # type: ignore[attr-defined]  # (a CDLL: its calls release the GIL)
    return send


def rclpy_sender(publisher: Publisher, data: bytes) -> None:
    """Publish serialised bytes with rclpy's own ``publish`` (the GIL held through the write)."""
    publisher.publish(data)


class Outbox:
    """
    Queue ``publisher``'s messages and write them from a thread of its own.

    ``depth`` messages at most are queued; ``send`` writes one serialised
    message (default: :func:`gil_free_sender`, else :func:`rclpy_sender`);
    tests pass their own.  ``name`` names the thread.  :meth:`close` before
    the publisher is destroyed.
    """

    def __init__(self, publisher: Publisher, depth: int = 1, name: str = "outbox",
                 send: Optional[Sender] = None) -> None:
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        found = gil_free_sender() if send is None else send
        self.gil_free = found is not None
        self._send: Sender = found or rclpy_sender
        self.publisher = publisher
        self._queue: collections.deque[bytes] = collections.deque(maxlen=depth)
        self._ready = threading.Condition()
        self._closing = False
        #: Messages dropped unsent (the queue was full), and writes that failed.
        self.dropped = 0
        self.failed = 0
        #: The last failed write's error (None: none failed).
        self.error: Optional[str] = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def publish(self, msg: Any) -> None:
        """Serialise ``msg`` now and queue it; never blocks."""
        data = serialize_message(msg)
        with self._ready:
            if self._closing:
                return
            if len(self._queue) == self._queue.maxlen:
                self.dropped += 1
            self._queue.append(data)
            self._ready.notify()

    def pending(self) -> int:
        """Return how many messages are queued and not yet being written."""
        with self._ready:
            return len(self._queue)

    def close(self, timeout: float = 1.0) -> bool:
        """
        Write what is queued (for up to ``timeout`` s), then stop; drop later messages.

        Return whether the thread ended (False: a write is still blocked).
        """
        with self._ready:
            self._closing = True
            self._ready.notify()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)
        return not self._thread.is_alive()

    def _next(self) -> Optional[bytes]:
        """Wait for the oldest queued message; None once closing and nothing is left."""
        with self._ready:
            while not self._queue:
                if self._closing:
                    return None
                self._ready.wait()
            return self._queue.popleft()

    def _run(self) -> None:
        while (data := self._next()) is not None:
            if not getattr(self.publisher, "is_activated", True):
                continue  # a lifecycle publisher deactivated since: as rclpy's publish does
            try:
                self._send(self.publisher, data)
            except Exception as exc:  # a destroyed publisher, a shut-down context: count it
                with self._ready:
                    self.failed += 1
                    self.error = repr(exc)
