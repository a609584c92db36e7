"""ament_flake8 over the package, as the ament_python package template runs it."""

from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8(monkeypatch: pytest.MonkeyPatch) -> None:
    """Check the package with ament_flake8, its plugins and setup.cfg's configuration."""
    monkeypatch.chdir(ROOT)  # the template runs it from the package root
    # flake8 forks its workers; a fork of this process, where earlier tests ran rclpy
    # and its DDS threads, can crash and hang the pool: run it from a fresh interpreter.
    spawn = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=spawn) as pool:
        rc, errors = pool.submit(main_with_errors, argv=["--config", "setup.cfg"]).result()
    assert rc == 0, \
        "Found %d code style errors / warnings:\n" % len(errors) + \
        "\n".join(errors)
