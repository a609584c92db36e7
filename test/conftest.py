"""
The DDS harness's fixtures: a :class:`rosharness.Graph` on the test module's ``DOMAIN``.

A module that uses one defines ``DOMAIN`` (its own ROS domain id).  rosharness
(and so rclpy) is imported only when a fixture runs, so the pure tests do not
load it.
"""

from typing import Any, Iterator

import pytest


def _graph(request: pytest.FixtureRequest) -> Iterator[Any]:
    """Yield a Graph on ``request.module.DOMAIN``; close it afterwards."""
    from rosharness import Graph

    graph = Graph(request.module.DOMAIN)
    try:
        yield graph
    finally:
        graph.close()


@pytest.fixture
def graph(request: pytest.FixtureRequest) -> Iterator[Any]:
    """Yield a Graph on the module's ``DOMAIN`` for one test."""
    yield from _graph(request)


@pytest.fixture(scope="module")
def module_graph(request: pytest.FixtureRequest) -> Iterator[Any]:
    """Yield a Graph on the module's ``DOMAIN``, shared by the module's tests."""
    yield from _graph(request)
