"""Tests of collabslam.merge.fusion and .registry: n maps, the fused grid, the overlay."""

from __future__ import annotations

import numpy as np
import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.merge import evaluation as ev
from collabslam.merge import fusion
from collabslam.merge.methods import MergeMethod
from collabslam.merge.pair import merge_pair
from collabslam.merge.registry import PAIR_METHODS
from collabslam.merge.types import Thresholds
from tests.helpers.maps import OFFICE, pair, partial_view


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def test_three_maps_chain_into_the_first_frame(world: OccupancyGrid) -> None:
    a = partial_view(world, Pose2D(), (-1.0, 9.0), 0.05)
    f1, f2 = Pose2D(2.0, 1.0, 0.7), Pose2D(-3.0, 4.0, -2.0)
    b = partial_view(world, f1, (5.0, 15.0), 0.05)
    c = partial_view(world, f2, (11.0, 21.0), 0.05)
    r = fusion.merge_maps([a, b, c], names=["a", "b", "c"])
    assert r.confident and r.grid is not None
    assert r.transforms[0] == Pose2D()
    assert ev.rms_error(b, r.transforms[1] or Pose2D(), f1) <= 1.5
    assert ev.rms_error(c, r.transforms[2] or Pose2D(), f2) <= 1.5
    # the fused map knows (nearly) everything the world knows
    known = np.count_nonzero(r.grid.data >= 0)
    assert known >= 0.97 * np.count_nonzero(world.data >= 0)
    doc = r.to_json()
    assert [t["name"] for t in doc["transforms"]] == ["a", "b", "c"]
    assert {"transform", "acceptance", "confident", "hypotheses", "time_s"} <= set(doc)


def test_without_the_fused_grid_the_transforms_are_the_same(world: OccupancyGrid) -> None:
    a, b, _ = pair(world, 30.0)
    full = fusion.merge_maps([a, b])
    light = fusion.merge_maps([a, b], fused=False)
    assert full.confident and full.grid is not None
    assert light.confident and light.grid is None
    assert light.transforms == full.transforms
    assert light.pairs[0].result.hypotheses == full.pairs[0].result.hypotheses


def test_thresholds_reach_every_pair(world: OccupancyGrid) -> None:
    a, b, _ = pair(world, 30.0)
    strict = Thresholds(min_overlap=10**7)
    r = fusion.merge_maps([a, b], thresholds=strict)
    assert not r.confident and r.grid is None and r.transforms[1] is None
    assert any("< 10000000 cells" in x for x in r.pairs[0].result.reasons)
    assert r.best_guess()[1] == r.pairs[0].result.transform


def test_bad_names_are_errors(world: OccupancyGrid) -> None:
    with pytest.raises(MergeError, match="at least two"):
        fusion.merge_maps([world])
    with pytest.raises(MergeError, match="distinct"):
        fusion.merge_maps([world, world], names=["x", "x"])


def test_fuse_known_beats_unknown_and_ties_go_to_occupied() -> None:
    d1 = np.array([[-1, 0, 100, 0]], np.int8)
    d2 = np.array([[0, -1, 0, 0]], np.int8)
    g1, g2 = OccupancyGrid(d1, 1.0), OccupancyGrid(d2, 1.0)
    fused = fusion.fuse([g1, g2], [Pose2D(), Pose2D()])
    np.testing.assert_array_equal(fused.data, [[0, 0, 100, 0]])
    assert fused.origin == Pose2D()


def test_fuse_resamples_and_places_a_shifted_map() -> None:
    d = np.full((4, 4), -1, np.int8)
    d[1, 2] = 100
    a = OccupancyGrid(np.zeros((4, 4), np.int8), 1.0)
    b = OccupancyGrid(d, 1.0)
    fused = fusion.fuse([a, b], [Pose2D(), Pose2D(2.0, 0.0, 0.0)])
    assert fused.shape == (4, 5)  # up to b's only known cell
    assert fused.data[1, 4] == 100 and np.count_nonzero(fused.data == 100) == 1


def test_every_method_has_a_function() -> None:
    assert set(PAIR_METHODS) == set(MergeMethod)
    assert PAIR_METHODS[MergeMethod.HOUGH] is merge_pair


def _fuse_by_counting(
    grids: list[OccupancyGrid], transforms: list[Pose2D | None], ties: str
) -> np.ndarray:
    """fuse()'s rule written out: occupied and free counts per cell, then the vote."""
    frame = fusion.fused_frame(grids, transforms)
    occ = np.zeros(frame.shape, np.uint8)
    free = np.zeros(frame.shape, np.uint8)
    for g, t in zip(grids, transforms, strict=True):
        if t is not None:
            w = fusion.warped_classes(g, t, frame)
            occ += w == 2
            free += w == 1
    return fusion.vote(occ, free, ties)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 16])
@pytest.mark.parametrize("ties", ["occupied", "free"])
def test_fuse_by_code_is_fuse_by_counting(n: int, ties: str) -> None:
    rng = np.random.default_rng(n)
    grids = [
        OccupancyGrid(rng.choice(np.array([-1, 0, 100], np.int8), size=(40, 50)), 0.05, Pose2D())
        for _ in range(n)
    ]
    transforms: list[Pose2D | None] = [
        Pose2D(float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)), float(k))
        for k in range(n)
    ]
    if n > 2:
        transforms[1] = None  # a map left out
    fused = fusion.fuse(grids, transforms, ties=ties)  # type: ignore[arg-type]
    assert np.array_equal(fused.data, _fuse_by_counting(grids, transforms, ties))
    assert {-1, 0, 100} >= set(np.unique(fused.data).tolist())
