"""ament_pep257 over the package, as the ament_python package template runs it."""

from pathlib import Path

from ament_pep257.main import main
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257(monkeypatch: pytest.MonkeyPatch) -> None:
    """Check the package with ament_pep257 and its default (ament) convention."""
    monkeypatch.chdir(ROOT)  # the template's paths are relative to the package root
    rc = main(argv=[".", "test"])
    assert rc == 0, "Found code style errors / warnings"
