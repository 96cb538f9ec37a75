"""Tests of collabslam.merge.distortion: wide wall evidence and its lead, and the merge's
use of it on a map distorted as a whole."""

from __future__ import annotations

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.merge import distortion as md
from collabslam.merge import evidence as me
from collabslam.merge.decision import Scored, rank
from collabslam.merge.frames import world_to_cells
from collabslam.merge.pair import merge_pair
from collabslam.merge.prepare import prepare, subsample
from collabslam.merge.types import SearchConfig, Thresholds
from tests.helpers.maps import OFFICE, pair

CFG = SearchConfig()


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def stretched(grid: OccupancyGrid, factor: float) -> OccupancyGrid:
    """``grid`` drawn ``factor`` times larger (its cells are that much bigger): a map whose
    scale is off, as a SLAM map's is when its odometry's is."""
    return OccupancyGrid(grid.data, grid.resolution * factor, grid.origin)


def test_wall_counts_equal_the_compiled_evidence_counts(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    pts = np.stack([pb.wx, pb.wy], axis=1)
    for m in (world_to_cells(true, pa, pb), Pose2D(30.0, -12.0, 0.3)):
        fast = me.cross_counts(
            pa.cls, pa.dt, pts, pb.wcls, m, match=CFG.match_dist, clear=CFG.clear_dist
        )
        got = md.wall_counts(
            pa.cls, pa.dt, pb.wx, pb.wy, m, match=CFG.match_dist, clear=CFG.clear_dist
        )
        assert got == (fast[3], fast[4], fast[5])
        assert got[0] > 100


def test_at_the_tight_distances_wide_evidence_is_the_evidence(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    m = world_to_cells(true, pa, pb)
    h = me.evaluate(pa, pb, m, sample=me.omega_sample(pb, CFG.omega_cells), search=CFG)
    tight = SearchConfig(wide_match_m=0.0, deep_clear_m=0.0)
    agreement, contradiction, score = md.wide_evidence(pa, pb, Scored(h, m), tight)
    assert agreement == pytest.approx(h.wall_agreement)
    assert contradiction == pytest.approx(h.contradiction)
    assert score == pytest.approx(h.score)


def test_a_stretched_map_contradicts_tightly_not_deeply(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 25.0)
    b3 = stretched(b, 1.03)  # walls up to 0.2 m off at the far end
    pa, pb = prepare(a, 0.05), prepare(b3, 0.05)
    m = world_to_cells(true, pa, pb)
    h = me.evaluate(pa, pb, m, sample=me.omega_sample(pb, CFG.omega_cells), search=CFG)
    agreement, contradiction, score = md.wide_evidence(pa, pb, Scored(h, m), CFG)
    assert agreement > h.wall_agreement + 0.05
    assert contradiction < h.contradiction / 2
    assert score > h.score
    # the wide lead is over the clearly different alternatives
    shifted = Scored(h, Pose2D(m.x + 40.0, m.y, m.theta))
    ranking = rank([Scored(h, m), shifted], subsample(pb.walls, 200), Thresholds(), CFG)
    d = md.distorted(pa, pb, ranking, subsample(pb.walls, 200), CFG)
    assert d.score == pytest.approx(score) and 0.0 <= d.margin <= 1.0


def test_merge_reports_wide_evidence_only_when_the_other_tiers_decline(
    world: OccupancyGrid,
) -> None:
    a, b, _ = pair(world, 25.0)
    crisp = merge_pair(a, b)
    assert crisp.confident and crisp.distorted is None
    assert crisp.to_json()["distorted"] is None
