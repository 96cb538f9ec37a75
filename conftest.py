"""pytest, repository level: the docstring examples of the package run as tests.

The package's folders are not its import names (core/ is ``collabslam``, cli/ is
``collabslam.cli``: pyproject's package-dir mapping), so pytest's own ``--doctest-modules``
would import core/geometry.py a second time as ``core.geometry``. Instead every module
file under core/ and cli/ is collected as a doctest module imported by its real name
(``collabslam.geometry``), with the ``doctest_optionflags`` of pyproject, and nothing is
ever imported as ``core.*`` or ``cli.*``. ``testpaths`` lists core and cli beside tests, so
``python -m pytest`` runs them all (``python -m pytest core`` only the examples).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
from _pytest.doctest import DoctestModule

ROOT = Path(__file__).resolve().parent
#: Folder -> import name (pyproject's [tool.setuptools] package-dir).
PACKAGE_DIRS = {ROOT / "core": "collabslam", ROOT / "cli": "collabslam.cli"}


def module_name(path: Path) -> str | None:
    """The import name of a module file of the package, None for any other file."""
    for folder, package in PACKAGE_DIRS.items():
        if path.is_relative_to(folder):
            parts = path.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            return ".".join((package, *parts))
    return None


class PackageDoctests(DoctestModule):
    """The doctests of one module of the package, imported under its package name."""

    def _getobj(self) -> ModuleType:
        name = module_name(Path(self.path))
        assert name is not None
        return importlib.import_module(name)


def pytest_collect_directory(path: Path, parent: pytest.Collector) -> Any:
    """Folders of the package are plain folders to pytest: its Package node would import
    their ``__init__.py`` under the folder name (``core``) to look for setup functions."""
    if module_name(path.resolve() / "__init__.py") is not None:
        return pytest.Dir.from_parent(parent, path=path)
    return None


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> Any:
    if file_path.suffix == ".py" and module_name(file_path.resolve()) is not None:
        return PackageDoctests.from_parent(parent, path=file_path)
    return None
