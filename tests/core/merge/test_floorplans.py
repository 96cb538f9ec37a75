"""Tests of collabslam.merge.floorplans: every style drawn, stored and read back."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from collabslam.io import mapio
from collabslam.merge import floorplans as fp


def written(plan: fp.Plan, folder: Path) -> Path:
    img, meta = fp.render(plan, np.random.default_rng(1))
    ext = "pgm" if plan.storage is fp.Storage.PGM else "png"
    cv2.imwrite(str(folder / f"{plan.name}.{ext}"), img[..., ::-1] if img.ndim == 3 else img)
    meta["image"] = f"{plan.name}.{ext}"
    path = folder / f"{plan.name}.yaml"
    path.write_text(yaml.safe_dump(meta))
    return path


@pytest.mark.parametrize("storage", list(fp.Storage))
@pytest.mark.parametrize("style", list(fp.Style))
def test_every_style_reads_back_as_a_building(
    style: fp.Style, storage: fp.Storage, tmp_path: Path
) -> None:
    plan = fp.make_plan(style, np.random.default_rng(3), storage=storage, name=style.value)
    grid = mapio.read(written(plan, tmp_path))
    x0, y0, x1, y1 = plan.bounds
    assert grid.width * grid.resolution == pytest.approx(x1 - x0 + 2.0, abs=0.1)
    walls, free = grid.occupied.mean(), grid.free.mean()
    # (anti-aliased one-cell walls of the RGB form partly read as unknown: fewer walls)
    assert 0.002 < walls < 0.35 and free > 0.4
    # outside the building (the 1 m margin): free in a Stage bitmap (black walls on
    # white; only anti-aliased wall edges read as unknown), unknown in the others
    corner = grid.data[:10, :10]
    if storage is fp.Storage.STAGE:
        assert (corner == 0).all() and grid.unknown.mean() < 0.05
    else:
        assert (corner == -1).all()


def test_plans_are_seeded_and_styles_differ() -> None:
    a = fp.make_plan(fp.Style.ROOMS, np.random.default_rng(4))
    b = fp.make_plan(fp.Style.ROOMS, np.random.default_rng(4))
    assert np.array_equal(a.labels, b.labels) and a.storage == b.storage
    thick = fp.make_plan(fp.Style.THICK, np.random.default_rng(4), storage=fp.Storage.PGM)
    double = fp.make_plan(fp.Style.DOUBLE, np.random.default_rng(4), storage=fp.Storage.PGM)
    # double-line walls: free space between two thin lines, so wall runs are thin
    run_thick = (thick.labels == 2).sum() / max(1, thick.labels.size)
    run_double = (double.labels == 2).sum() / max(1, double.labels.size)
    assert run_thick > run_double
