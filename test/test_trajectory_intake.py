"""
The controller's side of the trajectory intake: a fake child on pipes, a fake clock.

What the intake does with the child's records and when it restarts it are
decided here exactly; the child itself (a ROS node taking the topic) is
tested through the controller in ``test_node_reference.py`` and
``test_node_trajectory_intake.py``.
"""

import os

import pytest

from pma_epsmc.nodes import trajectory_intake as intake_mod
from pma_epsmc.nodes.trajectory_intake import (
    HEADER,
    RESTART_PERIOD,
    TOO_LARGE,
    TRAJECTORY,
    TrajectoryIntake,
)


class FakeChild:
    """A child process as ``subprocess.Popen`` gives it: pipes to and from the test."""

    def __init__(self, args, env, stdin, stdout, bufsize):
        r, self._out = os.pipe()
        self.stdout = os.fdopen(r, "rb", buffering=0)
        self._in, w = os.pipe()
        self.stdin = os.fdopen(w, "wb", buffering=0)
        self.pid = -1

    def send(self, kind: bytes, payload: bytes = b"") -> None:
        os.write(self._out, HEADER.pack(kind, len(payload)) + payload)

    def exit(self) -> None:
        """Exit as the child would: its end of the records pipe closes."""
        os.close(self._out)
        self._out = -1

    def wait(self, timeout=None):
        return 0

    def kill(self):
        pass

    def close(self):
        for fd in (self._out, self._in):
            if fd >= 0:
                os.close(fd)


@pytest.fixture
def rig(monkeypatch):
    children: list[FakeChild] = []

    def popen(*args, **kwargs):
        children.append(FakeChild(*args, **kwargs))
        return children[-1]

    monkeypatch.setattr(intake_mod.subprocess, "Popen", popen)
    clock = [0.0]
    restarted: list[float] = []
    intake = TrajectoryIntake("/t", 0, "n", "/", 1000, clock=lambda: clock[0],
                              on_restart=lambda: restarted.append(clock[0]))
    yield intake, children, clock, restarted
    intake.close()
    for child in children:
        child.close()


def test_records_are_taken_one_trajectory_per_call_with_every_rejection(rig):
    intake, children, _, _ = rig
    assert intake.take() == (None, 0)  # an empty pipe
    children[0].send(TOO_LARGE)
    children[0].send(TRAJECTORY, b"abc")
    children[0].send(TRAJECTORY, b"de")
    assert intake.take() == (b"abc", 1)
    assert intake.take() == (b"de", 0)
    assert intake.take() == (None, 0)


def test_the_child_is_restarted_a_restart_period_after_its_exit_not_after_its_start(rig):
    intake, children, clock, restarted = rig
    clock[0] = 10 * RESTART_PERIOD  # the child ran long, then exits
    children[0].exit()
    assert intake.take() == (None, 0)  # sees the exit
    clock[0] += 0.99 * RESTART_PERIOD
    intake.take()
    assert len(children) == 1 and intake.restarts == 0 and restarted == []
    clock[0] += 0.01 * RESTART_PERIOD
    intake.take()
    assert len(children) == 2 and intake.restarts == 1 and restarted == [clock[0]]
    children[1].send(TRAJECTORY, b"x")
    assert intake.take() == (b"x", 0)  # the new child's records are taken
