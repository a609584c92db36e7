"""The diagnostics' sliding window of a quantity (nodes.common.Window)."""

import math

import pytest

pytestmark = pytest.mark.ros  # pma_epsmc.nodes imports rclpy


def test_a_window_keeps_only_its_last_n_values() -> None:
    from pma_epsmc.nodes.common import Window

    w = Window(3)
    for v in (100.0, 1.0, 2.0, 3.0):
        w.add(v)
    assert len(w) == 3 and w.percentile(100) == 3.0 and w.percentile(0) == 1.0


def test_a_copy_keeps_the_values_and_the_bound_and_does_not_follow_the_original() -> None:
    from pma_epsmc.nodes.common import Window

    w = Window(2)
    w.add(1.0)
    w.add(2.0)
    c = w.copy()
    w.add(50.0)
    assert (len(c), c.percentile(0), c.percentile(100)) == (2, 1.0, 2.0)
    c.add(3.0)
    assert (len(c), c.percentile(0)) == (2, 2.0)


def test_an_empty_window_has_no_percentile() -> None:
    from pma_epsmc.nodes.common import Window

    assert math.isnan(Window().percentile(50))
