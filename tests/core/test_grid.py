from __future__ import annotations

import math

import cv2
import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid, euclidean_distance, grid_stats


def test_cell_centre_formula_with_nonzero_origin() -> None:
    # map_server's convention: centre of image pixel (r_img, c) of an H-row image is
    # x = ox + (c + 0.5) res, y = oy + (H - r_img - 0.5) res; in nav layout row = H-1-r_img.
    h, w, res = 7, 5, 0.2
    g = OccupancyGrid(np.zeros((h, w), np.int8), res, Pose2D(-3.0, 4.0, 0.0))
    r_img, c = 2, 3
    row = h - 1 - r_img
    xy = g.cell_to_world(np.array([[row, c]]))[0]
    np.testing.assert_allclose(xy, [-3.0 + 3.5 * res, 4.0 + (h - r_img - 0.5) * res])


def test_origin_yaw_rotates_about_origin() -> None:
    g = OccupancyGrid(np.zeros((4, 4), np.int8), 1.0, Pose2D(10.0, 0.0, math.pi / 2))
    # cell (row 0, col 2): grid-frame (2.5, 0.5) -> rotated 90 deg -> (-0.5, 2.5) + origin
    np.testing.assert_allclose(g.cell_to_world(np.array([[0, 2]]))[0], [9.5, 2.5], atol=1e-12)


@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-math.pi, math.pi),
    st.floats(0.01, 1.0),
    st.integers(0, 99),
    st.integers(0, 79),
)
def test_world_cell_round_trip(
    ox: float, oy: float, yaw: float, res: float, r: int, c: int
) -> None:
    g = OccupancyGrid(np.zeros((100, 80), np.int8), res, Pose2D(ox, oy, yaw))
    cells = np.array([[r, c]])
    assert g.world_to_cell(g.cell_to_world(cells)).tolist() == cells.tolist()


def test_world_to_cell_boundaries_and_bounds() -> None:
    g = OccupancyGrid(np.zeros((3, 4), np.int8), 0.5, Pose2D(1.0, 1.0, 0.0))
    pts = np.array([[1.0, 1.0], [1.4999, 1.0], [1.5, 1.5], [0.99, 1.0], [2.99, 2.49]])
    cells = g.world_to_cell(pts)
    assert cells.tolist() == [[0, 0], [0, 0], [1, 1], [0, -1], [2, 3]]
    assert g.in_bounds(cells).tolist() == [True, True, True, False, True]


def test_stats_counts_and_bbox() -> None:
    data = np.full((10, 12), -1, np.int8)
    data[2:5, 3:9] = 0
    data[4, 8] = 100
    g = OccupancyGrid(data, 0.1, Pose2D(1.0, 2.0, 0.0))
    s = grid_stats(g)
    assert (s.free, s.occupied, s.unknown) == (17, 1, 102)
    assert s.known_cells == (2, 3, 4, 8)
    assert s.known_world is not None
    np.testing.assert_allclose(s.known_world, (1.3, 2.2, 1.9, 2.5))
    empty = grid_stats(g.with_data(np.full((10, 12), -1, np.int8)))
    assert empty.known_cells is None and empty.known_world is None


@given(
    st.integers(1, 12),
    st.integers(1, 12),
    st.lists(st.tuples(st.integers(0, 11), st.integers(0, 11), st.integers(-128, 127)), max_size=6),
)
def test_known_bbox_is_the_box_of_the_nonnegative_cells(
    h: int, w: int, cells: list[tuple[int, int, int]]
) -> None:
    data = np.full((h, w), -1, np.int8)
    for r, c, v in cells:
        data[r % h, c % w] = v
    rows, cols = np.nonzero(data >= 0)
    want = None if rows.size == 0 else (rows.min(), cols.min(), rows.max(), cols.max())
    assert OccupancyGrid(data, 1.0).known_bbox() == want


def test_euclidean_distance_is_exact_whatever_the_thread_count() -> None:
    # OpenCV 5.1's DIST_MASK_PRECISE root is off by one unit in the last place in some
    # cells on one thread (and with the output buffer's alignment): on this mask about
    # 9 600 cells single-threaded, 0 on two threads. The result must be the correctly
    # rounded root of the integer squared distance every time (scipy's exact transform).
    from scipy import ndimage

    rng = np.random.default_rng(3)
    src = (rng.random((240, 330)) > 0.01).astype(np.uint8)
    exact = ndimage.distance_transform_edt(src).astype(np.float32)
    before = cv2.getNumThreads()
    try:
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            for offset in range(0, 32, 4):  # output buffers at each 4-byte offset
                pad = np.empty(offset // 4 + 1, np.float32)  # moves the next allocation
                got = euclidean_distance(src)
                assert got.dtype == np.float32
                assert np.array_equal(got, exact), (threads, offset)
                del pad
    finally:
        cv2.setNumThreads(before)
