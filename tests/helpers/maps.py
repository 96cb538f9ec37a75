"""Map pairs cut from a world map, in frames of our choosing (shared by the merge tests)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import OccupancyGrid

OFFICE = Path("maps/office.yaml")


def partial_view(
    world: OccupancyGrid, frame: Pose2D, xlim: tuple[float, float], res: float
) -> OccupancyGrid:
    """The part of ``world`` with x in ``xlim`` as a map whose frame is ``frame`` (pose of
    the map frame in the world), sampled at ``res`` by nearest neighbour."""
    x0, y0, x1, y1 = world.extent()
    x0, x1 = max(x0, xlim[0]), min(x1, xlim[1])
    corners = apply(invert(frame), np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]]))
    lo, hi = corners.min(axis=0) - 2 * res, corners.max(axis=0) + 2 * res
    h, w = (int(math.ceil(v)) for v in (hi - lo)[::-1] / res)
    grid = OccupancyGrid(np.full((h, w), -1, np.int8), res, Pose2D(lo[0], lo[1], 0.0))
    rc = np.argwhere(np.ones((h, w), bool))
    pts = apply(frame, grid.cell_to_world(rc))
    src = world.world_to_cell(pts)
    ok = world.in_bounds(src) & (pts[:, 0] >= xlim[0]) & (pts[:, 0] <= xlim[1])
    data = grid.data.copy()
    data[rc[ok, 0], rc[ok, 1]] = world.data[src[ok, 0], src[ok, 1]]
    return grid.with_data(data)


def pair(
    world: OccupancyGrid,
    theta_deg: float,
    *,
    res_b: float = 0.05,
    shift: tuple[float, float] = (3.0, -1.0),
) -> tuple[OccupancyGrid, OccupancyGrid, Pose2D]:
    frame_a = Pose2D(0.0, 0.0, 0.0)
    frame_b = Pose2D(shift[0], shift[1], math.radians(theta_deg))
    a = partial_view(world, frame_a, (-1.0, 12.5), 0.05)
    b = partial_view(world, frame_b, (7.0, 21.0), res_b)
    return a, b, compose(invert(frame_a), frame_b)
