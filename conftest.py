"""
Test configuration: the tests run against the checkout (installed or not).

Every test of a module that uses ROS (imports rclpy, the DDS harness
``rosharness``, the ROS layer ``pma_epsmc.nodes`` or the ament linters, or
declares ``pytestmark = pytest.mark.ros`` because it starts nodes as
processes) is marked ``ros``, as is a test that starts nodes itself
(``@pytest.mark.ros``), so ``pytest -m "not ros"`` runs the pure core alone.

A test marked ``slow`` (a benchmark-like run: the seeded BENCHMARKS.md
blocks, whole ``bench``, ``tune`` and ``identify`` runs, worker processes,
long plant runs; each takes from half a second to a minute) is skipped
unless asked for: ``--run-slow``, a ``-m`` expression that names ``slow``,
or the ``CI`` environment variable set.  The README's test command
(``python -m pytest -q --run-slow``, which .ci/run runs) runs everything.

Under CI (the ``CI`` environment variable set, as .ci/run and most CI
services do) Hypothesis runs derandomised: each property test draws the
same examples on every run, so a landing cannot fail on a draw no run before
it made (a property that fails there fails every time).  Elsewhere it
explores new examples on each run, as usual.
"""

import os
import types

from hypothesis import settings
import pytest

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

#: Modules whose use makes a test module a ROS one.
ROS_PREFIXES = ("rclpy", "rosharness", "pma_epsmc.nodes", "ament_")


def _uses_ros(module: types.ModuleType) -> bool:
    """Return whether ``module`` imported anything from ROS (a module or a name from one)."""
    for value in vars(module).values():
        name = value.__name__ if isinstance(value, types.ModuleType) else getattr(
            value, "__module__", None)
        if isinstance(name, str) and name.startswith(ROS_PREFIXES):
            return True
    return False


def pytest_addoption(parser: pytest.Parser) -> None:
    """Add ``--run-slow``."""
    parser.addoption("--run-slow", action="store_true",
                     help="also run the tests marked slow (as .ci/run does)")


def _runs_slow(config: pytest.Config) -> bool:
    """Return whether the tests marked ``slow`` run (asked for, or under CI)."""
    return (config.getoption("--run-slow") or bool(os.environ.get("CI"))
            or "slow" in (config.getoption("markexpr") or ""))


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the tests of ROS modules ``ros``; skip the ``slow`` ones unless asked for."""
    skip_slow = None if _runs_slow(config) else pytest.mark.skip(
        reason="slow: run with --run-slow (the README's test command and .ci/run do)")
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and _uses_ros(module):
            item.add_marker(pytest.mark.ros)
        if skip_slow is not None and item.get_closest_marker("slow"):
            item.add_marker(skip_slow)
