"""``SearchConfig.threads``: execution only, the same merge on one thread or two."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.merge import fusion
from collabslam.merge.pair import merge_pair
from collabslam.merge.threads import both
from collabslam.merge.types import SearchConfig
from tests.helpers.docs import without_times
from tests.helpers.maps import OFFICE, partial_view


@pytest.mark.parametrize(
    "pose", [Pose2D(3.0, -1.0, 0.5), Pose2D(-2.0, 4.0, 2.6)], ids=["near", "half-turn"]
)
def test_two_threads_give_the_same_merge(pose: Pose2D) -> None:
    world = mapio.read(OFFICE)
    a = partial_view(world, Pose2D(), (-1.0, 12.5), 0.05)
    b = partial_view(world, pose, (6.0, 21.0), 0.05)
    one, two = SearchConfig(), replace(SearchConfig(), threads=2)
    r1 = fusion.merge_maps([a, b], search=one)
    r2 = fusion.merge_maps([a, b], search=two)
    assert without_times(r1.to_json()) == without_times(r2.to_json())
    assert r1.grid is not None and r2.grid is not None
    assert np.array_equal(r1.grid.data, r2.grid.data)


def test_an_error_on_the_second_thread_is_raised_with_its_map() -> None:
    world = mapio.read(OFFICE)
    a = partial_view(world, Pose2D(), (-1.0, 12.5), 0.05)
    blank = OccupancyGrid(np.zeros((80, 80), np.int8), 0.05, Pose2D())  # free, no walls
    for threads in (1, 2):
        with pytest.raises(MergeError, match="map B: the map has no occupied cells"):
            merge_pair(a, blank, search=SearchConfig(threads=threads))


def test_both_returns_in_order_and_refuses_no_thread_count() -> None:
    assert both(lambda: 1, lambda: "b", 2) == (1, "b")
    assert both(lambda: 1, lambda: "b", 1) == (1, "b")
    with pytest.raises(MergeError, match="threads must be >= 1"):
        SearchConfig(threads=0)
