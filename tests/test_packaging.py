"""The package's name and the Python it needs, said the same everywhere and true."""

from __future__ import annotations

import re
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path

import service

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _texts() -> dict[Path, str]:
    paths = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "service").rglob("*.py")]
    paths += [ROOT / "Makefile", *(ROOT / "docker").rglob("*")]
    return {p: p.read_text() for p in paths if p.is_file() and p.suffix not in (".png",)}


def test_the_distribution_has_one_name_everywhere():
    name = PYPROJECT["project"]["name"]
    assert name == service.DISTRIBUTION == "ston-route"
    assert version(name) == PYPROJECT["project"]["version"]
    # `ston` on PyPI is another project: every install line names ours.
    for path, text in _texts().items():
        for wanted in re.findall(r"pip install [\"']?([A-Za-z0-9_.-]+)\[", text):
            assert wanted == name, f"{path.relative_to(ROOT)}: pip install {wanted}[...]"
    assert "--exclude ston-route" in (ROOT / "Makefile").read_text()


def test_the_python_it_needs_is_the_one_it_is_checked_and_run_with():
    needs = PYPROJECT["project"]["requires-python"]
    m = re.fullmatch(r">=3\.(\d+)", needs)
    assert m, needs
    minor = int(m.group(1))
    # The code uses 3.11 (datetime.UTC): an older floor would be a promise the code breaks.
    assert minor >= 11
    assert sys.version_info >= (3, minor)
    assert PYPROJECT["tool"]["ruff"]["target-version"] == f"py3{minor}"
    assert PYPROJECT["tool"]["mypy"]["python_version"] == f"3.{minor}"
    # The image runs a Python the package accepts.
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    images = re.findall(r"python:3\.(\d+)", dockerfile)
    assert images and all(int(v) >= minor for v in images)
