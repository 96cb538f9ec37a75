"""The occupancy grid type and its frames: the one place the grid convention lives.

Layout (nav_msgs/OccupancyGrid's): ``data`` is an ``(H, W)`` int8 array, **row 0 is the
lowest y**, column 0 the lowest x (before the origin's yaw). Values: ``-1`` unknown,
``0`` free ... ``100`` occupied (``0`` and ``100`` only, for trinary maps).

``origin`` is the map-frame pose of the grid's lower-left cell *corner* (as in a map_server
YAML). With origin ``(ox, oy, yaw)``, the centre of cell ``(row r, col c)`` is::

    (x, y) = (ox, oy) + R(yaw) @ ((c + 0.5) * res, (r + 0.5) * res)

Image files have row 0 at the *top*; :mod:`collabslam.io.mapio` flips rows when reading and
writing, and nothing else ever flips. Thresholds and ``negate`` exist only in map I/O.

>>> import numpy as np
>>> g = OccupancyGrid(np.zeros((4, 6), np.int8), 0.5, Pose2D(1.0, 2.0, 0.0))
>>> g.cell_to_world(np.array([[0, 0]])).tolist()
[[1.25, 2.25]]
>>> g.world_to_cell(np.array([[1.25, 2.25], [3.9, 3.9]])).tolist()
[[0, 0], [3, 5]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D

UNKNOWN = -1
FREE = 0
OCCUPIED = 100
#: A cell whose value is at least this counts as occupied (map_saver's 0.65 * 100).
OCCUPIED_MIN = 65
#: A cell whose value is at most this counts as free (map_saver's 0.196 * 100, floored).
FREE_MAX = 19

Int8Grid = NDArray[np.int8]
IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True, eq=False)
class OccupancyGrid:
    """An occupancy grid in nav_msgs layout (row 0 = lowest y).

    Parameters
    ----------
    data : (H, W) int8 array; -1 unknown, 0..100 occupancy percent.
    resolution : float, metres per cell, > 0.
    origin : Pose2D, map-frame pose of the lower-left corner of cell (0, 0).
    """

    data: Int8Grid
    resolution: float
    origin: Pose2D = field(default_factory=Pose2D)

    def __post_init__(self) -> None:
        arr = np.asarray(self.data)
        if arr.ndim != 2:
            raise ValueError(f"grid data must be 2-D, got shape {arr.shape}")
        if arr.dtype != np.int8:
            arr = arr.astype(np.int8)
        object.__setattr__(self, "data", arr)
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number, got {self.resolution}")

    # -- shape -----------------------------------------------------------------------------
    @property
    def height(self) -> int:
        """Number of rows (cells along the grid's y axis)."""
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (cells along the grid's x axis)."""
        return int(self.data.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    # -- classes ---------------------------------------------------------------------------
    @property
    def occupied(self) -> NDArray[np.bool_]:
        """(H, W) bool: cells at or above :data:`OCCUPIED_MIN`."""
        return self.data >= OCCUPIED_MIN

    @property
    def free(self) -> NDArray[np.bool_]:
        """(H, W) bool: known cells at or below :data:`FREE_MAX`."""
        return (self.data >= 0) & (self.data <= FREE_MAX)

    @property
    def unknown(self) -> NDArray[np.bool_]:
        """(H, W) bool: cells with value -1."""
        return self.data < 0

    def with_data(self, data: Int8Grid) -> OccupancyGrid:
        """Same frame and resolution, other cells."""
        return OccupancyGrid(data, self.resolution, self.origin)

    # -- frames ----------------------------------------------------------------------------
    def cell_to_world(self, cells: IntArray | FloatArray) -> FloatArray:
        """Centres of cells in the map frame.

        Parameters
        ----------
        cells : (N, 2) array of (row, col), integer or fractional. Integer cells give the
            cell centre; ``(-0.5, -0.5)`` is the grid's lower-left corner.

        Returns
        -------
        (N, 2) float64 array of (x, y), metres.
        """
        rc = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        gx = (rc[:, 1] + 0.5) * self.resolution
        gy = (rc[:, 0] + 0.5) * self.resolution
        c, s = math.cos(self.origin.theta), math.sin(self.origin.theta)
        out = np.empty_like(rc)
        out[:, 0] = self.origin.x + c * gx - s * gy
        out[:, 1] = self.origin.y + s * gx + c * gy
        return out

    def world_to_cell_float(self, points: FloatArray) -> FloatArray:
        """Continuous cell coordinates (row, col) of map-frame points; cell (r, c) spans
        ``[r, r+1) x [c, c+1)``. (N, 2) in, (N, 2) float64 out."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        dx = pts[:, 0] - self.origin.x
        dy = pts[:, 1] - self.origin.y
        c, s = math.cos(self.origin.theta), math.sin(self.origin.theta)
        out = np.empty_like(pts)
        out[:, 1] = (c * dx + s * dy) / self.resolution
        out[:, 0] = (-s * dx + c * dy) / self.resolution
        return out

    def world_to_cell(self, points: FloatArray) -> IntArray:
        """Cell (row, col) containing each map-frame point (may lie outside the grid).

        (N, 2) float (x, y) metres in; (N, 2) int64 (row, col) out. Use :meth:`in_bounds`.
        """
        return np.floor(self.world_to_cell_float(points)).astype(np.int64)

    def in_bounds(self, cells: IntArray) -> NDArray[np.bool_]:
        """(N,) bool: which (row, col) cells lie inside the grid."""
        rc = np.asarray(cells).reshape(-1, 2)
        return (
            (rc[:, 0] >= 0) & (rc[:, 0] < self.height) & (rc[:, 1] >= 0) & (rc[:, 1] < self.width)
        )

    def block_corners(self, r0: int, c0: int, r1: int, c1: int) -> FloatArray:
        """(4, 2) map-frame corners (x, y), metres, of the cells rows r0..r1, cols c0..c1
        (inclusive): the outer corners, so origin yaw is accounted for."""
        return self.cell_to_world(
            np.array(
                [
                    [r0 - 0.5, c0 - 0.5],
                    [r0 - 0.5, c1 + 0.5],
                    [r1 + 0.5, c0 - 0.5],
                    [r1 + 0.5, c1 + 0.5],
                ]
            )
        )

    def block_extent(self, r0: int, c0: int, r1: int, c1: int) -> tuple[float, float, float, float]:
        """Axis-aligned bounds (xmin, ymin, xmax, ymax), metres, of the cells rows r0..r1,
        cols c0..c1 (inclusive)."""
        corners = self.block_corners(r0, c0, r1, c1)
        return (
            float(corners[:, 0].min()),
            float(corners[:, 1].min()),
            float(corners[:, 0].max()),
            float(corners[:, 1].max()),
        )

    def extent(self) -> tuple[float, float, float, float]:
        """Axis-aligned bounds (xmin, ymin, xmax, ymax) of the whole grid, metres."""
        return self.block_extent(0, 0, self.height - 1, self.width - 1)

    def known_bbox(self) -> tuple[int, int, int, int] | None:
        """(row_min, col_min, row_max, col_max), inclusive, of known cells; None if none."""
        # a row (column) has a known cell iff its largest value is >= 0: two reductions of
        # the int8 data, no (H, W) mask
        rows = np.flatnonzero(self.data.max(axis=1) >= 0)
        if rows.size == 0:
            return None
        cols = np.flatnonzero(self.data.max(axis=0) >= 0)
        return (int(rows[0]), int(cols[0]), int(rows[-1]), int(cols[-1]))


@dataclass(frozen=True, slots=True)
class GridStats:
    """Counts and extents of a grid, as ``collabslam info`` prints them."""

    width: int
    height: int
    resolution: float
    origin: Pose2D
    free: int
    occupied: int
    unknown: int
    #: (row_min, col_min, row_max, col_max) of known cells, inclusive; None if none known.
    known_cells: tuple[int, int, int, int] | None
    #: (xmin, ymin, xmax, ymax) in metres of the known cells' corners; None if none known.
    known_world: tuple[float, float, float, float] | None

    def to_json(self) -> dict[str, object]:
        return {
            "width": self.width,
            "height": self.height,
            "resolution": self.resolution,
            "origin": [self.origin.x, self.origin.y, self.origin.theta],
            "size_m": [self.width * self.resolution, self.height * self.resolution],
            "counts": {"free": self.free, "occupied": self.occupied, "unknown": self.unknown},
            "known_bbox_cells": None
            if self.known_cells is None
            else {
                "row_min": self.known_cells[0],
                "col_min": self.known_cells[1],
                "row_max": self.known_cells[2],
                "col_max": self.known_cells[3],
            },
            "known_bbox_m": None if self.known_world is None else list(self.known_world),
        }


def grid_stats(grid: OccupancyGrid) -> GridStats:
    """Free/occupied/unknown counts and the bounding box of known cells."""
    bbox = grid.known_bbox()
    world = None if bbox is None else grid.block_extent(*bbox)
    occupied = int(np.count_nonzero(grid.occupied))
    unknown = int(np.count_nonzero(grid.unknown))
    return GridStats(
        width=grid.width,
        height=grid.height,
        resolution=grid.resolution,
        origin=grid.origin,
        free=int(np.count_nonzero(grid.free)),
        occupied=occupied,
        unknown=unknown,
        known_cells=bbox,
        known_world=world,
    )


def euclidean_distance(src: NDArray[np.uint8]) -> NDArray[np.float32]:
    """(H, W) float32 exact Euclidean distance, in cells, from each nonzero pixel of
    ``src`` to the nearest zero pixel (0 on zero pixels): OpenCV's
    ``distanceTransform(DIST_L2, DIST_MASK_PRECISE)`` with its last bit made reproducible.

    OpenCV's exact transform returns the square root of the integer squared distance, but
    that root is off by one unit in the last place in some cells depending on where the
    output buffer lands relative to a 32-byte boundary and on its thread count (measured
    with OpenCV 5.1 on AVX2: 9 different outputs for one hospital map over 16 buffer
    offsets and 1, 2 or 4 threads, about 1 200 cells apart). Memory layout changes from
    run to run, so a run's results did too. Rounding the square back to its integer and
    taking a correctly rounded root gives one answer every time (exact while distances
    stay below 2048 cells, where one unit in the last place cannot change the integer).
    """
    import cv2  # (lazy: the ground floor's import time stays small)

    dist = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    square = dist.astype(np.float64)
    np.square(square, out=square)
    np.rint(square, out=square)
    np.sqrt(square, out=square)
    return square.astype(np.float32)
