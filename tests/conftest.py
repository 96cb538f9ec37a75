"""Shared fixtures: the real maps and bag in ../shared (relative to the repository root)."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

# CI and the README's test command run the same examples every time (derandomised), so a
# result is reproducible; `pytest --hypothesis-profile=explore` searches with fresh randomness.
settings.register_profile("default", derandomize=True)
settings.register_profile("explore", derandomize=False, max_examples=500)
settings.load_profile("default")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path("../shared")
SHARED_MAPS = SHARED / "maps"
SHARED_BAGS = SHARED / "bags"


def shared_map(name: str) -> Path:
    """Path of ../shared/maps/<name>.yaml, or skip the test with the reason."""
    path = SHARED_MAPS / f"{name}.yaml"
    if not path.exists():
        pytest.skip(f"{path} not present (the real maps live in ../shared, see README)")
    return path


def all_shared_maps() -> list[Path]:
    return sorted(SHARED_MAPS.glob("*.yaml")) if SHARED_MAPS.is_dir() else []


@pytest.fixture(autouse=True)
def _run_from_repo_root(monkeypatch: pytest.MonkeyPatch) -> None:
    # ../shared is relative to the repository root, whatever directory pytest started in.
    monkeypatch.chdir(REPO)
