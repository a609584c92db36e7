"""
The DDS harness's fixtures: a :class:`rosharness.Graph` on the test module's ``DOMAIN``.

A module that uses one defines ``DOMAIN`` (its own ROS domain id).  rosharness
(and so rclpy) is imported only when a fixture runs, so the pure tests do not
load it.
"""

import gc
from typing import Any, Iterator

import pytest


def _graph(request: pytest.FixtureRequest) -> Iterator[Any]:
    """
    Yield a Graph on ``request.module.DOMAIN``; close it afterwards.

    Its nodes run in this process, beside pytest's heap (165 000 objects by
    test_node_reference in a full run): a full garbage collection of it holds
    every thread, the nodes' included, for 63 ms on an idle machine, longer
    with a core busy (a CI run saw a 122 ms gap in the commands of a controller
    there, its watchdog silent too: the whole process held).  So the heap is
    moved out of the collector's view while the graph lives, as the nodes'
    own processes do once built (``main_for``'s ``gc.freeze``).
    """
    from rosharness import Graph

    gc.collect()
    gc.freeze()
    graph = Graph(request.module.DOMAIN)
    try:
        yield graph
    finally:
        graph.close()
        gc.unfreeze()


@pytest.fixture
def graph(request: pytest.FixtureRequest) -> Iterator[Any]:
    """Yield a Graph on the module's ``DOMAIN`` for one test."""
    yield from _graph(request)


@pytest.fixture(scope="module")
def module_graph(request: pytest.FixtureRequest) -> Iterator[Any]:
    """Yield a Graph on the module's ``DOMAIN``, shared by the module's tests."""
    yield from _graph(request)
