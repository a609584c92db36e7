"""A sampling thread's timer slack: tightened for the calling thread only (Linux)."""

import ctypes
import sys
import threading

import pytest

pytestmark = [
    pytest.mark.ros,  # pma_epsmc.nodes imports rclpy
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's"),
]

#: ``prctl`` option that returns the calling thread's timer slack (linux/prctl.h).
PR_GET_TIMERSLACK = 30


def timer_slack_ns() -> int:
    """Return the calling thread's timer slack [ns]."""
    return ctypes.CDLL(None).prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)


def test_the_calling_thread_gets_the_slack_and_the_others_keep_theirs() -> None:
    from pma_epsmc.nodes.common import tighten_timer_slack

    before = timer_slack_ns()
    seen: list[tuple[object, int]] = []

    def sampler() -> None:
        seen.append((tighten_timer_slack(), timer_slack_ns()))

    thread = threading.Thread(target=sampler)
    thread.start()
    thread.join()
    assert seen == [(None, 1)]  # None: set
    assert timer_slack_ns() == before


@pytest.mark.parametrize("ns", [0, -1])
def test_a_slack_below_one_nanosecond_is_refused(ns: int) -> None:
    """0 would restore the 50 us default, and -1 is the largest slack there is."""
    from pma_epsmc.nodes.common import tighten_timer_slack

    with pytest.raises(ValueError, match="at least 1"):
        tighten_timer_slack(ns)
