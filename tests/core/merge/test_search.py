"""Tests of collabslam.merge.search: compiled kernels against references, the rotation sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.merge import evaluation as ev
from collabslam.merge import search as ms
from collabslam.merge.evidence import evaluate, omega_sample, quality
from collabslam.merge.frames import cell_transform, cells_to_world, centre_form, world_to_cells
from collabslam.merge.prepare import prepare
from collabslam.merge.types import HypothesisSource, SearchConfig
from tests.helpers.maps import OFFICE, pair

CFG = SearchConfig()


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def test_wall_table_matches_reference(world: OccupancyGrid) -> None:
    prep = prepare(world, world.resolution)
    table = ms.wall_lut(prep, CFG)
    np.testing.assert_array_equal(table, ms.wall_lut_reference(prep, CFG))
    # 1 (scaled) on walls, negative in clear free space
    assert table.max() == CFG.lut_scale and table.min() < 0


def test_free_table_matches_reference(world: OccupancyGrid) -> None:
    """The class lookup table gives the masks' table: +free_lut on free, -2 free_lut on
    walls, 0 on unknown cells (the office map has all three)."""
    prep = prepare(world, world.resolution)
    table = ms.free_lut(prep, CFG)
    assert table.dtype == np.int8 and table.shape == prep.shape
    np.testing.assert_array_equal(table, ms.free_lut_reference(prep, CFG))
    assert set(np.unique(table).tolist()) == {
        0,
        round(CFG.free_lut * CFG.lut_scale),
        -round(2 * CFG.free_lut * CFG.lut_scale),
    }


@pytest.mark.parametrize("inverse", [False, True])
def test_score_kernel_matches_reference(world: OccupancyGrid, inverse: bool) -> None:
    a, b, _ = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    table = ms.wall_lut(pb if inverse else pa, CFG)
    pts = (pa.walls if inverse else pb.walls)[::7]
    poses = np.array([[0.1, 40.0, 30.0], [-0.4, 200.0, 150.0], [2.0, -10.0, 5.0]])
    fast = ms.score_poses(table, pts, pb.centre, poses, inverse=inverse)
    slow = ms.score_poses_reference(table, pts, pb.centre, poses, inverse=inverse)
    np.testing.assert_allclose(fast, slow, rtol=1e-5)
    assert np.abs(fast).max() > 0


def test_pattern_search_matches_reference(world: OccupancyGrid) -> None:
    a, b, _ = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    scorer = ms.Scorer.of(ms.Tables.of(pa, pb, CFG), pa, pb, 400, CFG)
    start = np.array([150.0, 120.0])
    got = ms.refine(scorer, 0.4, start, step=4.0, dtheta=0.01)
    want = ms.refine_reference(scorer, 0.4, start, step=4.0, dtheta=0.01)
    assert got.score == pytest.approx(want.score) and got.theta == pytest.approx(want.theta)
    np.testing.assert_allclose(got.t, want.t)
    first = scorer.score(np.array([0.4]), start[:1], start[1:])[0]
    assert got.score > first  # it climbed


def test_pattern_search_is_bit_identical_to_reference_from_many_starts(
    world: OccupancyGrid,
) -> None:
    """The compiled search reuses the scores of poses it has just scored (the previous
    move's neighbours and centre, matched exactly); every result must still be the
    reference's to the last bit, from starts far enough off that it moves many times."""
    a, b, true = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    scorer = ms.Scorer.of(ms.Tables.of(pa, pb, CFG), pa, pb, 300, CFG)
    theta0, t0 = centre_form(world_to_cells(true, pa, pb), pb.centre)
    rng = np.random.default_rng(3)
    climbed = 0
    for _ in range(12):
        theta = theta0 + float(rng.uniform(-0.05, 0.05))
        t = t0 + rng.uniform(-12.0, 12.0, 2)
        got = ms.refine(scorer, theta, t, step=4.0, dtheta=0.01)
        want = ms.refine_reference(scorer, theta, t, step=4.0, dtheta=0.01)
        assert (got.score, got.theta, *got.t) == (want.score, want.theta, *want.t)
        first = scorer.score(np.array([theta]), t[:1], t[1:])[0]
        climbed += got.score > first
    assert climbed >= 10


def test_table_lookups_floor_negative_coordinates() -> None:
    """A point at x or y in (-1, 0) lies outside the table (floor, not truncation towards
    zero, which would put it in row or column 0); one at exactly 0 is inside."""
    lut = np.zeros((4, 4), np.int8)
    lut[0, 0] = 1
    pts = np.array([[-0.5, 0.5], [0.5, -0.25], [-1e-9, -1e-9], [0.0, 0.0], [0.99, 0.5]])
    identity = np.array([[0.0, 0.0, 0.0]])
    got = ms.score_poses(lut, pts, np.zeros(2), identity)
    assert got[0] == 2.0  # only (0, 0) and (0.99, 0.5)
    np.testing.assert_array_equal(got, ms.score_poses_reference(lut, pts, np.zeros(2), identity))


def test_refinement_converges_from_a_few_cells_off(world: OccupancyGrid) -> None:
    a, b, true = pair(world, -70.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    scorer = ms.Scorer.of(ms.Tables.of(pa, pb, CFG), pa, pb, CFG.refine_points, CFG)
    theta, t = centre_form(world_to_cells(true, pa, pb), pb.centre)
    r = ms.refine(
        scorer, theta + math.radians(1.0), t + np.array([3.0, -2.0]), step=2.0, dtheta=0.01
    )
    found = cells_to_world(cell_transform(r.theta, r.t, pb.centre), pa, pb)
    assert ev.rms_error(b, found, true) < 1.0


def test_rotation_sweep_undoes_a_one_degree_error(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 40.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    scorer = ms.Scorer.of(ms.Tables.of(pa, pb, CFG), pa, pb, 10**6, CFG)
    theta, t = centre_form(world_to_cells(true, pa, pb), pb.centre)
    sample = omega_sample(pb, CFG.omega_cells)

    def q(th: float, tt: np.ndarray) -> float:
        m = cell_transform(th, tt, pb.centre)
        return quality(evaluate(pa, pb, m, sample=sample, search=CFG))

    off = theta + math.radians(1.3)
    start = ms.refit_translation(scorer, off, t)
    assert q(off, start) < q(theta, t)
    th, tt = ms.rotation_sweep(scorer, off, start, q, CFG.sweep_levels)
    assert abs(math.degrees(th - theta)) <= 0.25
    found = cells_to_world(cell_transform(th, tt, pb.centre), pa, pb)
    assert ev.rms_error(b, found, true) <= 1.5


def test_distinct_candidates_merge_the_same_alignment(world: OccupancyGrid) -> None:
    _, b, _ = pair(world, 10.0)
    pb = prepare(b, 0.05)
    src = HypothesisSource
    t = np.array([50.0, 60.0])
    cands = [
        ms.Candidate(10.0, 0.0, t, src.HOUGH, 5.0),
        ms.Candidate(9.0, 0.0, t + 0.5, src.HINT, 1.0),  # the same alignment, from a hint
        ms.Candidate(8.0, 0.0, t + 30.0, src.HOUGH, 9.0),
    ]
    out = ms.distinct_candidates(cands, pb, 10, CFG)
    assert len(out) == 2
    assert {c.source for c in out} == {src.HINT, src.HOUGH}
    assert len(ms.distinct_candidates(cands, pb, 1, CFG)) == 1
