"""Tests for collabslam.merge.features: the m-explore-style feature-matching baseline."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.merge import evaluation as ev
from collabslam.merge import features as mf
from collabslam.merge.methods import MergeMethod
from collabslam.merge.registry import PAIR_METHODS

MAPS = Path("../shared/maps")


def test_grid_image_uses_raw_values() -> None:
    g = OccupancyGrid(np.array([[UNKNOWN, FREE, OCCUPIED]], np.int8), 0.05)
    assert mf.grid_image(g).tolist() == [[255, 0, 100]]


def test_pixel_frame_matches_cell_centres() -> None:
    g = OccupancyGrid(np.zeros((4, 6), np.int8), 0.1, Pose2D(2.0, -1.0, 0.7))
    m = mf._pixel_to_world(g)
    rc = np.array([[0, 0], [3, 5], [2, 1]])
    px = np.column_stack([rc[:, 1], rc[:, 0], np.ones(3)])  # (col, row, 1)
    assert np.allclose((m @ px.T).T[:, :2], g.cell_to_world(rc))


@pytest.fixture(scope="module")
def hospital_pair() -> tuple[OccupancyGrid, OccupancyGrid, Pose2D]:
    """One path seen in two frames: full overlap, known transform."""
    if not MAPS.is_dir():
        pytest.skip("../shared/maps not available")
    from collabslam.io import mapio

    world = mapio.read(MAPS / "stage_hospital_section.yaml")
    rng = np.random.default_rng(5)
    path = ev.random_tour(world, 25.0, rng=rng, cfg=ev.PathConfig())
    fa, fb = Pose2D(1.0, 2.0, 0.4), Pose2D(-6.0, 3.0, -2.1)
    a = ev.make_partial_map(world, path, frame=fa, rng=rng)
    b = ev.make_partial_map(world, path, frame=fb, rng=rng)
    return a, b, compose(invert(fa), fb)


def test_recovers_a_known_transform(hospital_pair: tuple[OccupancyGrid, ...]) -> None:
    a, b, true = hospital_pair
    assert isinstance(true, Pose2D)
    for kind in mf.FeatureType:
        est = mf.estimate_features(a, b, feature=kind)
        assert est.estimated and est.inliers >= 10, kind
        assert ev.rms_error(b, est.transform, true) <= ev.SUCCESS_CELLS, kind
        assert abs(est.scale - 1.0) < 0.05
    r = mf.merge_pair_features(a, b)
    assert r.confident and r.method is MergeMethod.FEATURES
    assert r.score == pytest.approx(mf.estimate_features(a, b).confidence)
    assert r.acceptance > 0.95 and len(r.hypotheses) == 1
    # the registry's features method is this one
    via = PAIR_METHODS[MergeMethod.FEATURES](a, b)
    assert via.transform == r.transform and via.method is MergeMethod.FEATURES


def test_identical_maps_give_identity(hospital_pair: tuple[OccupancyGrid, ...]) -> None:
    a = hospital_pair[0]
    assert isinstance(a, OccupancyGrid)
    r = mf.merge_pair_features(a, a)
    assert r.confident
    assert abs(r.transform.x) < a.resolution and abs(r.transform.y) < a.resolution
    assert abs(r.transform.theta) < math.radians(0.5)


def test_deterministic(hospital_pair: tuple[OccupancyGrid, ...]) -> None:
    a, b, _ = hospital_pair
    assert isinstance(a, OccupancyGrid) and isinstance(b, OccupancyGrid)
    one = mf.estimate_features(a, b, rng=np.random.default_rng(3))
    two = mf.estimate_features(a, b, rng=np.random.default_rng(3))
    assert one == two


def test_featureless_maps_are_not_confident() -> None:
    # A box smaller than ORB's 31-pixel border has no keypoints at all.
    data = np.full((20, 20), FREE, np.int8)
    data[[0, -1], :] = OCCUPIED
    data[:, [0, -1]] = OCCUPIED
    box = OccupancyGrid(data, 0.05)
    r = mf.merge_pair_features(box, box)
    assert not r.confident and "no feature model" in r.reasons[0]
    assert r.transform == Pose2D()
    with pytest.raises(MergeError, match="unknown"):
        mf.merge_pair_features(box, box.with_data(np.full((20, 20), UNKNOWN, np.int8)))


def test_resolution_mismatch_is_resampled(hospital_pair: tuple[OccupancyGrid, ...]) -> None:
    a, b, true = hospital_pair
    assert isinstance(a, OccupancyGrid) and isinstance(b, OccupancyGrid)
    assert isinstance(true, Pose2D)
    half = mf._same_resolution(b, b.resolution / 2)
    assert half.shape == (2 * b.height, 2 * b.width)
    assert half.data[::2, ::2].tolist() == b.data.tolist()
