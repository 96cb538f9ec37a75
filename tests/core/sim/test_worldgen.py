"""Generated floor plans: deterministic, one connected free region, the kind's character."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from collabslam.grid import FREE, OCCUPIED
from collabslam.sim.worldgen import WorldKind, generate


def free_components(data: np.ndarray) -> int:
    n, _labels = cv2.connectedComponents((data == FREE).astype(np.uint8), connectivity=4)
    return n - 1


@pytest.mark.parametrize("kind", list(WorldKind))
def test_every_kind_is_seeded_connected_and_walled(kind: WorldKind) -> None:
    a = generate(kind, seed=7, size_m=20.0)
    assert a.data.shape == (400, 400) and a.resolution == 0.05
    assert set(np.unique(a.data).tolist()) == {FREE, OCCUPIED}
    assert free_components(a.data) == 1
    # closed boundary: the outermost ring is wall
    assert (a.data[0] == OCCUPIED).all() and (a.data[:, -1] == OCCUPIED).all()
    assert np.array_equal(a.data, generate(kind.value, seed=7, size_m=20.0).data)
    assert not np.array_equal(a.data, generate(kind, seed=8, size_m=20.0).data)
    assert 0.2 < float(np.mean(a.data == FREE)) < 0.97


def distance_to_walls(data: np.ndarray) -> np.ndarray:
    free = (data == FREE).astype(np.uint8)
    return cv2.distanceTransform(free, cv2.DIST_L2, 5) * 0.05


def test_halls_are_open_and_corridors_narrow() -> None:
    hall = distance_to_walls(generate(WorldKind.HALL, seed=1).data)
    corridors = distance_to_walls(generate(WorldKind.CORRIDORS, seed=1).data)
    # from somewhere in the hall every wall is beyond a 5.6 m range; not in corridors
    assert hall.max() > 5.6
    assert np.percentile(corridors[corridors > 0], 90) < hall.max() / 3


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="unknown world kind 'maze'"):
        generate("maze", seed=0)
    with pytest.raises(ValueError, match="at least 12 m"):
        generate(WorldKind.ROOMS, seed=0, size_m=5.0)
    with pytest.raises(ValueError, match="resolution"):
        generate(WorldKind.ROOMS, seed=0, resolution=0.5)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        generate(WorldKind.ROOMS, seed=-1)
