"""What the package declares matches what it needs."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_python_version_covers_what_the_code_imports() -> None:
    """The code imports tomllib (3.11+): the declared floor and the lint target agree."""
    assert PYPROJECT["project"]["requires-python"] == ">=3.11"
    assert PYPROJECT["tool"]["ruff"]["target-version"] == "py311"
    assert PYPROJECT["tool"]["mypy"]["python_version"] == "3.11"
    assert any("import tomllib" in p.read_text() for p in (ROOT / "src").rglob("*.py"))


def test_the_test_extras_install_what_the_tests_import() -> None:
    extras = PYPROJECT["project"]["optional-dependencies"]
    for extra in ("test", "dev"):
        assert any(d.startswith("supersuit") for d in extras[extra]), extra


def test_make_install_warms_the_kernel_cache() -> None:
    recipe = (ROOT / "Makefile").read_text().split("$(STAMP): pyproject.toml")[1].split("\n\n")[0]
    assert "make_vec_env" in recipe and "reset()" in recipe and "step(" in recipe
