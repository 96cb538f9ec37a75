"""Seeded floor plans of different kinds, for evaluating SLAM, merging and exploration on
worlds nobody tuned on.

:func:`generate` returns an :class:`~collabslam.grid.OccupancyGrid` (walls 100, free 0,
no unknown cells, origin (0, 0)) whose free space is one connected region (free pockets a
robot could never reach are filled in). The same ``(kind, seed, size_m, resolution)``
gives the same grid. Kinds (:class:`WorldKind`):

- ``rooms``: rooms on both sides of one or two corridors, doors into the corridor, a few
  boxes of furniture (an office floor).
- ``corridors``: long narrow featureless corridors (a spine and side branches), few
  doors: the case where a scan constrains the pose across the corridor only.
- ``hall``: one large open hall, a few small boxes: from its middle most beams see nothing
  within a 5.6 m range.
- ``clutter``: a room full of round pillars and small boxes.
- ``loops``: a ring corridor around one or more solid blocks, with rooms off it: loops to
  close.
- ``campus``: buildings (solid rectangles) in open space, the boundary far away: outdoor-
  like, walls mostly beyond range.
- ``grid``: wide corridors between long featureless blocks (a warehouse aisle grid).

Sizes: ``size_m`` is the side of the square world (metres); walls are 0.15 m thick (three
0.05 m cells) inside and 0.3 m on the boundary.
"""

from __future__ import annotations

import math
from enum import Enum

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.grid import FREE, OCCUPIED, OccupancyGrid

BoolGrid = NDArray[np.bool_]

WALL_M = 0.15
BOUNDARY_M = 0.3


class WorldKind(str, Enum):
    """Kinds of generated floor plans (see the module docstring)."""

    ROOMS = "rooms"
    CORRIDORS = "corridors"
    HALL = "hall"
    CLUTTER = "clutter"
    LOOPS = "loops"
    CAMPUS = "campus"
    GRID = "grid"


class _Canvas:
    """A wall mask in metres: ``wall(x0, y0, x1, y1)`` fills a rectangle, ``free`` clears
    one, ``disc`` fills a circle. Row 0 is the lowest y (nav layout)."""

    def __init__(self, size_m: float, resolution: float) -> None:
        self.res = resolution
        self.size = size_m
        n = int(round(size_m / resolution))
        self.walls = np.zeros((n, n), np.bool_)

    def _cells(self, lo: float, hi: float) -> slice:
        a, b = sorted((lo, hi))
        n = self.walls.shape[0]
        return slice(max(int(round(a / self.res)), 0), min(int(round(b / self.res)), n))

    def wall(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.walls[self._cells(y0, y1), self._cells(x0, x1)] = True

    def free(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.walls[self._cells(y0, y1), self._cells(x0, x1)] = False

    def disc(self, x: float, y: float, r: float) -> None:
        centre = (int(round(x / self.res)), int(round(y / self.res)))
        cv2.circle(self.walls.view(np.uint8), centre, max(int(round(r / self.res)), 1), 1, -1)

    def boundary(self) -> None:
        s, b = self.size, BOUNDARY_M
        self.wall(0, 0, s, b)
        self.wall(0, s - b, s, s)
        self.wall(0, 0, b, s)
        self.wall(s - b, 0, s, s)


def generate(
    kind: WorldKind | str, *, seed: int, size_m: float = 30.0, resolution: float = 0.05
) -> OccupancyGrid:
    """A seeded floor plan of the given kind.

    Parameters
    ----------
    kind : a :class:`WorldKind` or its value (``"rooms"``, ``"corridors"``, ...).
    seed : the random seed (any int >= 0).
    size_m : side of the square world, metres (>= 12).
    resolution : metres per cell.

    Returns
    -------
    OccupancyGrid, (H, W) = (size_m / resolution,) * 2, origin (0, 0): walls 100, free 0.

    Raises
    ------
    ValueError
        Unknown kind, size below 12 m, or a resolution that is not positive or coarser than
        the wall thickness.
    """
    try:
        world = WorldKind(kind)
    except ValueError:
        known = ", ".join(k.value for k in WorldKind)
        raise ValueError(f"unknown world kind {kind!r} (known: {known})") from None
    if not (math.isfinite(size_m) and size_m >= 12.0):
        raise ValueError(f"size_m must be at least 12 m, got {size_m}")
    if not (math.isfinite(resolution) and 0 < resolution <= WALL_M):
        raise ValueError(f"resolution must be in (0, {WALL_M}] m, got {resolution}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng([seed, list(WorldKind).index(world)])
    canvas = _Canvas(size_m, resolution)
    _BUILDERS[world](canvas, rng)
    canvas.boundary()
    walls = _keep_largest_free(canvas.walls)
    data = np.where(walls, OCCUPIED, FREE).astype(np.int8)
    return OccupancyGrid(data, resolution)


def _keep_largest_free(walls: BoolGrid) -> BoolGrid:
    """Fill every free pocket but the largest (4-connected) with wall."""
    free = (~walls).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(free, connectivity=4)
    if n <= 2:
        return walls
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return np.asarray(labels != biggest, dtype=np.bool_)


def _boxes(c: _Canvas, rng: np.random.Generator, x0: float, y0: float, x1: float, y1: float,
           count: int, size: tuple[float, float] = (0.4, 1.2)) -> None:  # fmt: skip
    """``count`` random furniture boxes inside a rectangle, away from its edges."""
    for _ in range(count):
        w, h = rng.uniform(*size, 2)
        if x1 - x0 < w + 1.6 or y1 - y0 < h + 1.6:
            continue
        x = rng.uniform(x0 + 0.8, x1 - 0.8 - w)
        y = rng.uniform(y0 + 0.8, y1 - 0.8 - h)
        c.wall(x, y, x + w, y + h)


def _row_of_rooms(c: _Canvas, rng: np.random.Generator, x0: float, x1: float, y_wall: float,
                  y_far: float) -> None:  # fmt: skip
    """Rooms between a corridor wall at ``y_wall`` and ``y_far``, each with a door."""
    lo, hi = sorted((y_wall, y_far))
    x = x0
    while x < x1 - 2.5:
        width = min(rng.uniform(3.0, 5.5), x1 - x)
        if x1 - (x + width) < 2.5:
            width = x1 - x
        door = rng.uniform(x + 0.5, x + width - 1.5)
        c.free(door, y_wall - WALL_M, door + rng.uniform(0.9, 1.2), y_wall + WALL_M)
        if x + width < x1 - 0.1:
            c.wall(x + width, lo, x + width + WALL_M, hi)
            if rng.random() < 0.3:  # a door to the next room too
                y = rng.uniform(lo + 0.5, hi - 1.5)
                c.free(x + width - 0.05, y, x + width + WALL_M + 0.05, y + 1.0)
        _boxes(c, rng, x, lo, x + width, hi, int(rng.integers(0, 3)))
        x += width


def _rooms(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    n_corr = 1 if s < 24 else 2
    bands = np.linspace(0.0, s, n_corr + 1)
    for k in range(n_corr):
        lo, hi = bands[k], bands[k + 1]
        mid = 0.5 * (lo + hi) + rng.uniform(-1.0, 1.0)
        w = rng.uniform(1.6, 2.4)
        y0, y1 = mid - w / 2, mid + w / 2
        c.wall(0, y0 - WALL_M, s, y0)
        c.wall(0, y1, s, y1 + WALL_M)
        _row_of_rooms(c, rng, 0.3, s - 0.3, y0 - WALL_M / 2, lo + 0.3)
        _row_of_rooms(c, rng, 0.3, s - 0.3, y1 + WALL_M / 2, hi - 0.3)
        if k > 0:
            c.wall(0, lo - WALL_M / 2, s, lo + WALL_M / 2)
    # a vertical corridor joining the bands
    x = rng.uniform(0.3 * s, 0.7 * s)
    c.free(x, 0.5, x + rng.uniform(1.6, 2.2), s - 0.5)


def _corridors(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    c.walls[:] = True
    w = rng.uniform(1.4, 2.0)
    spine = rng.uniform(0.35 * s, 0.65 * s)
    c.free(1.0, spine, s - 1.0, spine + w)
    n = int(rng.integers(2, 5))
    xs = np.sort(rng.choice(np.arange(2.0, s - 4.0, 3.0), size=n, replace=False))
    for x in xs:
        bw = rng.uniform(1.4, 2.0)
        up, down = rng.random() < 0.7, rng.random() < 0.7
        c.free(x, (spine if not down else 1.0), x + bw, (spine + w if not up else s - 1.0))
        # a room or two at branch ends and along the spine: a few features
        if rng.random() < 0.5:
            y = s - 1.0 - rng.uniform(3.0, 4.0) if up else 1.0
            c.free(x - 1.5, y, x + bw + 1.5, y + 3.0)
    for _ in range(int(rng.integers(1, 4))):
        x = rng.uniform(2.0, s - 6.0)
        side = 1 if rng.random() < 0.5 else -1
        y0 = spine + w if side > 0 else spine - 3.5
        c.free(x, y0 + (0.3 if side > 0 else 0.0), x + 3.5, y0 + (3.5 if side > 0 else 3.2))
        door = x + rng.uniform(0.5, 2.5)
        c.free(door, spine - 0.35, door + 1.0, spine + w + 0.35)


def _hall(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    _boxes(c, rng, 1.0, 1.0, s - 1.0, s - 1.0, int(rng.integers(3, 7)), (0.5, 1.5))


def _clutter(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    spacing = rng.uniform(1.6, 2.4)
    for x in np.arange(1.5, s - 1.0, spacing):
        for y in np.arange(1.5, s - 1.0, spacing):
            if rng.random() < 0.75:
                c.disc(x + rng.uniform(-0.4, 0.4), y + rng.uniform(-0.4, 0.4),
                       rng.uniform(0.12, 0.35))  # fmt: skip
    _boxes(c, rng, 1.0, 1.0, s - 1.0, s - 1.0, int(rng.integers(2, 6)), (0.4, 0.9))


def _loops(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    n = 1 if s < 24 else int(rng.integers(1, 3))
    w = rng.uniform(1.6, 2.4)
    cuts = np.linspace(0.0, s, n + 1)
    for k in range(n):
        x0, x1 = cuts[k] + 0.3, cuts[k + 1] - 0.3
        # ring corridor: free band of width w inside [x0, x1] x [0.3, s - 0.3]; solid core
        core = (x0 + w + WALL_M, 0.3 + w + WALL_M, x1 - w - WALL_M, s - 0.3 - w - WALL_M)
        c.wall(*core)
        # rooms carved into the core, doors onto the ring
        cx0, cy0, cx1, cy1 = core
        y = cy0 + WALL_M
        while y < cy1 - 3.0:
            h = min(rng.uniform(3.0, 5.0), cy1 - WALL_M - y)
            side = rng.random() < 0.5
            xa = cx0 + WALL_M if side else 0.5 * (cx0 + cx1) + WALL_M
            xb = 0.5 * (cx0 + cx1) if side else cx1 - WALL_M
            c.free(xa, y, xb, y + h - WALL_M)
            door = rng.uniform(y + 0.3, y + h - 1.5)
            if side:
                c.free(cx0 - 0.05, door, cx0 + WALL_M + 0.05, door + 1.0)
            else:
                c.free(cx1 - WALL_M - 0.05, door, cx1 + 0.05, door + 1.0)
            _boxes(c, rng, xa, y, xb, y + h, int(rng.integers(0, 2)))
            y += h
        if k > 0:  # the rings share a wall with a gap
            c.wall(cuts[k] - WALL_M, 0.3, cuts[k] + WALL_M, s - 0.3)
            g = rng.uniform(0.3 * s, 0.6 * s)
            c.free(cuts[k] - WALL_M - 0.05, g, cuts[k] + WALL_M + 0.05, g + 1.5)


def _campus(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    placed: list[tuple[float, float, float, float]] = []
    for _ in range(200):
        if len(placed) >= int(0.008 * s * s) + 2:
            break
        w, h = rng.uniform(3.0, 9.0, 2)
        x, y = rng.uniform(2.0, s - 2.0 - w), rng.uniform(2.0, s - 2.0 - h)
        gap = 4.0
        if any(x < b[2] + gap and b[0] < x + w + gap and y < b[3] + gap and b[1] < y + h + gap
               for b in placed):  # fmt: skip
            continue
        placed.append((x, y, x + w, y + h))
        c.wall(x, y, x + w, y + h)


def _grid(c: _Canvas, rng: np.random.Generator) -> None:
    s = c.size
    aisle = rng.uniform(2.5, 4.0)
    length, depth = rng.uniform(7.0, 11.0), rng.uniform(2.5, 4.5)
    y = aisle
    while y + depth < s - aisle * 0.8:
        x = aisle + rng.uniform(-0.5, 0.5)
        while x + length < s - aisle * 0.8:
            c.wall(x, y, x + length, y + depth)
            x += length + aisle
        y += depth + aisle


_BUILDERS = {
    WorldKind.ROOMS: _rooms,
    WorldKind.CORRIDORS: _corridors,
    WorldKind.HALL: _hall,
    WorldKind.CLUTTER: _clutter,
    WorldKind.LOOPS: _loops,
    WorldKind.CAMPUS: _campus,
    WorldKind.GRID: _grid,
}
