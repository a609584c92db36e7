"""
The outbox: publishing from a thread of its own, so that a blocked write holds no caller.

The queueing logic runs against a sender the test controls (it records, blocks
or fails); the default sender, rcl's write with the GIL released, against real
DDS on this module's domain.
"""

import ctypes
import threading
import time

import pytest
import rclpy
from rosharness import TIMEOUT, wait_for
from std_msgs.msg import Float64, String

from pma_epsmc.nodes.outbox import gil_free_sender, Outbox

DOMAIN = 27


class Sender:
    """
    Records (publisher, message) in the order written; blocks while ``gate`` is clear.

    Publishers are names: "s" publishes String, any other Float64.
    """

    def __init__(self, blocked: bool = False) -> None:
        self.gate = threading.Event()
        if not blocked:
            self.gate.set()
        self.waiting = threading.Event()  # a write is waiting at the gate
        self.sent: list[tuple[str, object]] = []

    def __call__(self, publisher, data: bytes) -> None:
        self.waiting.set()
        assert self.gate.wait(TIMEOUT)
        kind = String if publisher == "s" else Float64
        self.sent.append((publisher, rclpy.serialization.deserialize_message(data, kind)))


@pytest.fixture
def outbox():
    boxes = []

    def make(publisher, send, depth=8):
        boxes.append(Outbox(publisher, depth, "test-outbox", send))
        return boxes[-1]

    yield make
    for box in boxes:
        box.close()


def test_messages_go_out_in_the_order_queued(outbox):
    send = Sender(blocked=True)
    box = outbox("f", send)
    for k in range(3):
        box.publish(Float64(data=float(k)))
    send.gate.set()
    wait_for(lambda: len(send.sent) == 3, "three writes")
    assert [(p, m.data) for p, m in send.sent] == [("f", 0.0), ("f", 1.0), ("f", 2.0)]


def test_publish_returns_while_a_write_is_blocked_and_a_full_queue_drops_its_oldest(outbox):
    send = Sender(blocked=True)
    box = outbox("f", send, depth=2)
    box.publish(Float64(data=0.0))
    wait_for(send.waiting.is_set, "the first write blocked")
    for k in range(1, 6):  # each returns although the write before is held
        box.publish(Float64(data=float(k)))
    assert box.dropped == 3 and box.pending() == 2
    send.gate.set()
    wait_for(lambda: len(send.sent) == 3, "three writes")
    assert [m.data for _, m in send.sent] == [0.0, 4.0, 5.0]


def test_a_write_blocked_in_one_outbox_holds_not_another(outbox):
    """A campaign run: a fault report waited 1.97 s behind a held joint_state write."""
    held, free = Sender(blocked=True), Sender()
    samples, reports = outbox("f", held, depth=1), outbox("s", free)
    samples.publish(Float64(data=0.0))
    wait_for(held.waiting.is_set, "the sample's write blocked")
    for k in range(1, 10):
        samples.publish(Float64(data=float(k)))
    reports.publish(String(data="fault"))
    wait_for(lambda: free.sent, "the report written")
    assert [m.data for _, m in free.sent] == ["fault"] and not held.sent
    held.gate.set()
    wait_for(lambda: len(held.sent) == 2, "the samples written")
    assert [m.data for _, m in held.sent] == [0.0, 9.0]


def test_a_failed_write_is_counted_with_its_error_and_the_next_goes_out(outbox):
    sent = []

    def send(publisher, data):
        if not sent:
            sent.append(None)
            raise RuntimeError("publisher destroyed")
        sent.append(data)

    box = outbox("f", send)
    box.publish(Float64(data=1.0))
    box.publish(Float64(data=2.0))
    wait_for(lambda: len(sent) == 2, "the second write")
    assert box.failed == 1 and "publisher destroyed" in box.error


def test_close_writes_what_is_queued_and_later_messages_are_dropped(outbox):
    send = Sender(blocked=True)
    box = outbox("f", send)
    for k in range(3):
        box.publish(Float64(data=float(k)))
    threading.Timer(0.05, send.gate.set).start()
    assert box.close(timeout=TIMEOUT)  # the thread ended
    box.publish(Float64(data=9.0))
    assert box.pending() == 0
    assert [m.data for _, m in send.sent] == [0.0, 1.0, 2.0]


def test_close_says_so_while_a_write_is_still_blocked(outbox):
    send = Sender(blocked=True)
    box = outbox("f", send)
    box.publish(Float64(data=0.0))
    wait_for(send.waiting.is_set, "the write blocked")
    assert not box.close(timeout=0.05)
    send.gate.set()


class Managed:
    """A lifecycle publisher's stand-in: ``is_activated`` as rclpy's LifecyclePublisher."""

    def __init__(self) -> None:
        self.is_activated = True


def test_a_message_of_a_publisher_deactivated_before_its_turn_is_dropped(outbox):
    send = Sender(blocked=True)
    managed = Managed()
    box = outbox(managed, send)
    box.publish(Float64(data=0.0))
    wait_for(send.waiting.is_set, "the first write blocked")
    box.publish(Float64(data=1.0))
    managed.is_activated = False  # deactivated while its message waited
    send.gate.set()
    wait_for(lambda: box.pending() == 0 and len(send.sent) == 1, "the queue taken")
    time.sleep(0.05)
    assert [m.data for _, m in send.sent] == [0.0]


def test_a_depth_below_one_is_refused():
    with pytest.raises(ValueError, match="depth"):
        Outbox("f", 0, "test-outbox", Sender())


def test_the_default_sender_delivers_over_dds_as_rclpys_publish_does(graph):
    """The write of rcl, called through ctypes (which releases the GIL), reaches a subscriber."""
    send = gil_free_sender()
    assert send is not None  # librcl is loaded with rclpy
    assert not isinstance(send.library, ctypes.PyDLL)  # a PyDLL's calls keep the GIL
    pub = graph.publisher(Float64, "outbox_topic")
    box = Outbox(pub, 4, "test-outbox")
    assert box.gil_free
    got = graph.collect(Float64, "outbox_topic")
    graph.wait_matched(pub, "the probe's subscription")
    for k in range(5):
        box.publish(Float64(data=float(k)))
        wait_for(lambda: len(got) > k, f"message {k}")
    box.close()
    assert [m.data for m in got] == [0.0, 1.0, 2.0, 3.0, 4.0] and box.failed == 0
