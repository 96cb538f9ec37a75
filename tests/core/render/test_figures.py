"""merge --overlay and plan --png pictures: known pixels, and the overlay drawn on the
fused map's frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.nav import astar, costmap
from collabslam.render import figures
from tests.helpers.images import decode_image
from tests.helpers.maps import OFFICE


def decode(png: bytes) -> np.ndarray:
    return decode_image(png)[:, :, ::-1]


def office() -> OccupancyGrid:
    return mapio.read(OFFICE)


CASES: dict[str, tuple[list[Pose2D | None], float]] = {
    "shifted": ([Pose2D(), Pose2D(0.5, 0.3, 0.2)], 1.0),
    "turned": ([Pose2D(0.1, -0.2, 0.3), Pose2D(0.0, 0.0, 1.0)], 1.0),
    "coarser second map": ([Pose2D(), Pose2D(1.0, 2.0, -2.0)], 2.0),
    "one left out": ([Pose2D(), None], 1.0),
}


@pytest.mark.parametrize("name", list(CASES))
def test_overlay_covers_the_fused_map(name: str) -> None:
    """The overlay is drawn on the fused map's frame: same size, and every cell the fused
    map knows is drawn white or in a wall colour, never the unknown grey."""
    from collabslam.merge import fusion

    transforms, coarsen = CASES[name]
    a = office()
    b = a if coarsen == 1 else OccupancyGrid(a.data[::2, ::2].copy(), a.resolution * 2, a.origin)
    img = decode(figures.merge_overlay_png([a, b], transforms))
    fused = fusion.fuse([a, b], transforms)
    assert img.shape[:2] == fused.shape
    known = fused.data[::-1] != -1
    assert not np.any(np.all(img[known] == 205, axis=1))


def test_overlay_known_pixels() -> None:
    data = np.full((20, 30), -1, np.int8)
    data[5:15, 5:25] = 0
    data[10, 5:25] = 100  # a wall along row 10
    a = OccupancyGrid(data, 0.5, Pose2D(0.0, 0.0, 0.0))
    b = a.with_data(np.where(data == 100, 0, data).astype(np.int8))
    b.data[12, 5:25] = 100  # b's wall two cells higher, then b placed 1 m lower: they meet
    img, frame = figures.merge_overlay([a, b], [Pose2D(), Pose2D(0.0, -1.0, 0.0)])
    col, row = frame.pixel_of(np.array([[5.25, 5.25]]))[0]  # centre of cell (10, 10)
    assert tuple(img[row, col]) == figures.OVERLAY_COLOURS[0]  # a's wall on top, blue
    assert tuple(img[row - 1, col]) == figures.OVERLAY_COLOURS[1]  # b's dilated wall under it
    col, row = frame.pixel_of(np.array([[5.25, 4.25]]))[0]
    assert tuple(img[row, col]) == (255, 255, 255)  # free in both
    # the picture spans the known cells of both: a's rows 5..14 and b's 5..14 moved to 3..12
    assert img.shape[:2] == (12, 20) and frame.origin == Pose2D(2.5, 1.5, 0.0)


def test_plan_picture_marks_start_goal_and_path() -> None:
    data = np.zeros((60, 120), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    grid = OccupancyGrid(data, 0.05, Pose2D(-1.0, -1.0, 0.0))
    cm = costmap.build(grid, costmap.CostmapConfig(inflation_radius_m=0.0))
    result = astar.plan(cm, (0.0, 0.0), (4.0, 1.0))
    img, frame = figures.plan_picture(
        grid, cm, result.path, start=result.start.point, goal=result.goal.point,
        frontiers=[(3.0, 1.5)], caption=["a caption"],
    )  # fmt: skip
    assert frame.width == 120 * figures.plan_scale(grid) and img.shape[:2] == frame.shape

    def at(point: tuple[float, float]) -> tuple[int, ...]:
        col, row = frame.pixel_of(np.array([point]))[0]
        return tuple(int(v) for v in img[row, col])

    assert at(result.start.point) == figures.START_COLOUR
    assert at(result.goal.point) == figures.GOAL_COLOUR
    mid = result.path[len(result.path) // 2]
    assert at(tuple(mid)) == figures.PATH_COLOUR
    assert at((3.0, 1.5)) == figures.FRONTIER_COLOUR
    wall = frame.pixel_of(np.array([[4.0, -0.975]]))[0]  # bottom wall row
    assert tuple(img[wall[1], wall[0]]) == (0, 0, 0)


def test_plan_scale() -> None:
    small = OccupancyGrid(np.zeros((60, 120), np.int8), 0.05)
    big = OccupancyGrid(np.zeros((900, 1000), np.int8), 0.05)
    assert figures.plan_scale(small) == math.ceil(800 / 120) and figures.plan_scale(big) == 1
