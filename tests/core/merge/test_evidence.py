"""Tests of collabslam.merge.evidence: the counts kernel, omega and the evidence of a pose."""

from __future__ import annotations

import numpy as np
import pytest

from collabslam.geometry import Pose2D, compose
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.merge import evidence as me
from collabslam.merge.prepare import prepare
from collabslam.merge.types import SearchConfig
from tests.helpers.maps import OFFICE, pair

CFG = SearchConfig()


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def test_cross_counts_kernel_matches_reference(world: OccupancyGrid) -> None:
    a, b, _ = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    sample = me.omega_sample(pb, CFG.omega_cells)
    m = Pose2D(30.0, -12.0, 0.3)
    kw = {"match": CFG.match_dist, "clear": CFG.clear_dist}
    fast = me.cross_counts(pa.cls, pa.dt, sample.pts, sample.cls, m, **kw)
    np.testing.assert_array_equal(
        fast, me.cross_counts_reference(pa.cls, pa.dt, sample.pts, sample.cls, m, **kw)
    )
    assert fast[0] > 0 and fast[3] > 0


def test_cross_counts_floor_negative_coordinates() -> None:
    """Points just left of or below A's grid (x or y in (-1, 0)) are outside it, not in
    cell row or column 0 (the kernel's inline floor against truncation)."""
    cls = np.ones((3, 3), np.uint8)  # all free
    dt = np.full((3, 3), 9.0, np.float32)
    pts = np.array([[-0.5, 1.5], [1.5, -0.001], [0.0, 0.0], [2.999, 2.999], [3.0, 1.0]])
    cls_pts = np.ones(5, np.uint8)
    kw = {"match": 1.5, "clear": 2.5}
    got = me.cross_counts(cls, dt, pts, cls_pts, Pose2D(), **kw)
    assert got[0] == 2  # (0, 0) and (2.999, 2.999) only
    np.testing.assert_array_equal(
        got, me.cross_counts_reference(cls, dt, pts, cls_pts, Pose2D(), **kw)
    )


def test_evaluate_transform_prefers_truth(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 30.0)
    good = me.evaluate_transform(a, b, true)
    bad = me.evaluate_transform(a, b, compose(true, Pose2D(1.0, 0.0, 0.0)))
    assert good.acceptance > 0.95 and good.wall_agreement > 0.9
    assert good.score > bad.score and bad.contradiction > good.contradiction


def test_identity_of_a_map_with_itself_is_perfect(world: OccupancyGrid) -> None:
    h = me.evaluate_transform(world, world, Pose2D())
    assert h.acceptance == pytest.approx(1.0) and h.wall_agreement == pytest.approx(1.0)
    assert h.contradiction == 0.0 and h.overlap_fraction == pytest.approx(1.0, abs=0.02)
    assert me.quality(h) == pytest.approx(1.0)
