"""
The recorder of ``pma-epsmc demo`` and the ROS loop benchmark: topics kept in memory.

A node in the caller's process, in its own ROS context and domain, that
subscribes to a given set of topics (and, with ``discover``, every other
topic of the domain as it appears) and keeps ``(receive time, serialized
message)`` for each sample.  Nothing is decoded while recording.

There is no executor: one thread wakes every ``poll`` seconds and takes
everything queued on each subscription (keep-last queues of
:data:`QUEUE_DEPTH`).  The receive time is the rmw's (the message info), so
taking samples in batches changes no figure, and the per-message cost is one
``take``, not one wait-set round trip per sample: the measuring apparatus
loads the 1 kHz loop it measures as little as it can.
"""

from __future__ import annotations

import importlib
import threading
import time
from typing import Any, Mapping

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from pma_epsmc.nodes.recording import topic_types

#: Topics recorded reliably (events, logs); the sample-rate ones best effort (no backlog).
EVENT_TOPICS = ("/diagnostics", "/rosout", "/parameter_events")

#: Samples each subscription queues between two polls (10 s of a 1 kHz topic at 10 ms polls).
QUEUE_DEPTH = 10000

#: How often newly appeared topics are looked for (``discover``) [s].
DISCOVERY_PERIOD = 0.2


def message_class(msgtype: str) -> Any:
    """Return the Python class of message type ``pkg/msg/Type``."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class Recorder:
    """
    Subscribes to topics of a domain and keeps what arrives (see the module docstring).

    ``records[topic]`` holds ``(receive_ns, serialized message)``,
    ``publish_ns[topic]`` the sender's timestamps, both from the rmw message
    info (system clock); :meth:`messages` deserializes.  ``topics`` maps the
    topics subscribed from the start to their types; ``discover`` adds every
    other topic of the domain as it appears.
    """

    def __init__(self, domain_id: int, topics: Mapping[str, str], discover: bool = True,
                 poll: float = 0.01) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("pma_epsmc_demo_recorder", context=self.context,
                                      start_parameter_services=False)
        self.records: dict[str, list[tuple[int, bytes]]] = {}
        self.publish_ns: dict[str, list[int]] = {}
        self.types: dict[str, str] = {}
        self.recording = True
        self._lock = threading.Lock()  # _take appends, restart clears
        self._classes: dict[str, Any] = {}
        self._subs: list[tuple[Subscription, list[tuple[int, bytes]], list[int]]] = []
        self._skip: set[str] = set()
        self._discover_on = discover
        self._poll = poll
        for topic, msgtype in topics.items():
            self._subscribe(topic, msgtype)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def _qos(self, topic: str) -> QoSProfile:
        pubs = [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]
        reliable = topic in EVENT_TOPICS and all(
            q.reliability == ReliabilityPolicy.RELIABLE for q in pubs)
        latched = bool(pubs) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in pubs)
        return QoSProfile(
            depth=QUEUE_DEPTH,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

    def _subscribe(self, topic: str, msgtype: str) -> None:
        cls = message_class(msgtype)
        # Never called back (no executor): _take drains the queue.
        sub = self.node.create_subscription(cls, topic, lambda *_: None, self._qos(topic),
                                            raw=True)
        self.types[topic] = msgtype
        self._classes[topic] = cls
        self._subs.append((sub, self.records.setdefault(topic, []),
                           self.publish_ns.setdefault(topic, [])))

    def _discover(self) -> None:
        for topic, msgtype in topic_types(self.node.get_topic_names_and_types()).items():
            if topic not in self.types and topic not in self._skip:
                try:
                    self._subscribe(topic, msgtype)
                except (ImportError, AttributeError, ValueError):
                    self._skip.add(topic)  # a type this Python cannot import: not recorded

    def _take(self) -> None:
        """Take every queued sample of every subscription; keep them while recording."""
        for sub, records, sent in self._subs:
            handle = sub.handle
            while True:
                taken = handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                if self.recording:
                    raw, info = taken
                    received = info.get("received_timestamp") or time.time_ns()
                    with self._lock:
                        records.append((received, raw))
                        sent.append(info.get("source_timestamp") or received)

    def restart(self) -> None:
        """Forget what was recorded so far: the recording starts again from now."""
        with self._lock:
            for records in self.records.values():
                records.clear()
            for sent in self.publish_ns.values():
                sent.clear()

    def _run(self) -> None:
        next_discovery = time.monotonic()
        while not self._stop.wait(self._poll) and self.context.ok():
            self._take()
            if self._discover_on and time.monotonic() >= next_discovery:
                next_discovery += DISCOVERY_PERIOD
                self._discover()

    def messages(self, topic: str, last: int = 0, start: int = 0) -> list[tuple[int, Any]]:
        """Return the messages of ``topic`` (the last ``last``, or from ``start``), decoded."""
        cls = self._classes.get(topic)
        return [(t, deserialize_message(raw, cls))
                for t, raw in self.records.get(topic, [])[-last if last else start:]]

    def count(self, topic: str) -> int:
        """Messages recorded on ``topic`` so far."""
        return len(self.records.get(topic, ()))

    def close(self) -> None:
        """Stop recording and shut the recorder's ROS context down."""
        self.recording = False
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
