"""
Publishing from a thread of its own, without holding the GIL through the middleware's write.

Why: rclpy keeps the GIL through ``rcl_publish`` (``Publisher::publish`` in
rclpy's ``publisher.cpp`` releases it nowhere), and a Fast DDS write can block
while discovery matches a new endpoint: 0.3-2 s at a rig's start on this
machine (BENCHMARKS.md section 10, run C).  Every Python thread of the process
stands still meanwhile; in the driver that is the sampling thread, which runs
the command watchdog, the sensor checks and the board's heartbeat.

An :class:`Outbox` serialises each message in the caller's thread (CPU work,
no middleware lock) and queues the bytes; its own thread writes them with
``rcl_publish_serialized_message`` called through :mod:`ctypes`, which
releases the GIL for the call (:func:`gil_free_sender`).  A blocked write then
holds that one thread: the caller's :meth:`Outbox.publish` never waits for the
middleware, and the process's other threads run on.

Each publisher has a queue of its own, of the depth it was registered with;
beyond it the oldest message is dropped (counted: :attr:`Outbox.dropped`).
Messages go out in the order they were queued, across publishers; one for a
lifecycle publisher that is not activated when its turn comes is dropped, as
rclpy's own ``publish`` would.  Where
``librcl`` cannot be found loaded in the process, the thread publishes with
rclpy's own ``publish`` (the GIL held again: :attr:`Outbox.gil_free` is false).
"""

from __future__ import annotations

import collections
import ctypes
import itertools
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
    Queue messages for publishing and write them from one thread of its own.

    ``send`` writes one serialised message (default: :func:`gil_free_sender`,
    else :func:`rclpy_sender`); tests pass their own.  ``name`` names the
    thread.  :meth:`close` before the publishers are destroyed.
    """

    def __init__(self, name: str = "outbox", send: Optional[Sender] = None) -> None:
        found = gil_free_sender() if send is None else send
        self.gil_free = found is not None
        self._send: Sender = found or rclpy_sender
        self._ready = threading.Condition()
        self._queues: dict[Publisher, collections.deque] = {}
        self._order = itertools.count()
        self._closing = False
        #: Messages dropped unsent (their queue was full), and writes that failed.
        self.dropped = 0
        self.failed = 0
        #: The last failed write's error (None: none failed).
        self.error: Optional[str] = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def register(self, publisher: Publisher, depth: int = 1) -> Publisher:
        """Give ``publisher`` a queue of ``depth`` messages; return it."""
        if depth < 1:
            raise ValueError(f"depth must be >= 1, got {depth}")
        with self._ready:
            self._queues[publisher] = collections.deque(maxlen=depth)
        return publisher

    def publish(self, publisher: Publisher, msg: Any) -> None:
        """Serialise ``msg`` now and queue it for ``publisher`` (registered); never blocks."""
        data = serialize_message(msg)
        with self._ready:
            if self._closing:
                return
            queue = self._queues[publisher]
            if len(queue) == queue.maxlen:
                self.dropped += 1
            queue.append((next(self._order), data))
            self._ready.notify()

    def pending(self) -> int:
        """Return how many messages are queued and not yet being written."""
        with self._ready:
            return sum(len(q) for q in self._queues.values())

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

    def _next(self) -> Optional[tuple[Publisher, bytes]]:
        """Wait for the oldest queued message; None once closing and nothing is left."""
        with self._ready:
            while True:
                ready = [(q[0][0], p) for p, q in self._queues.items() if q]
                if ready:
                    publisher = min(ready, key=lambda item: item[0])[1]
                    return publisher, self._queues[publisher].popleft()[1]
                if self._closing:
                    return None
                self._ready.wait()

    def _run(self) -> None:
        while (item := self._next()) is not None:
            if not getattr(item[0], "is_activated", True):
                continue  # a lifecycle publisher deactivated since: as rclpy's publish does
            try:
                self._send(*item)
            except Exception as exc:  # a destroyed publisher, a shut-down context: count it
                with self._ready:
                    self.failed += 1
                    self.error = repr(exc)
