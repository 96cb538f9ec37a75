"""Maps rebuilt from logged laser scans at logged poses: a fast log-odds fill, not SLAM.

Each scan is one polygon: the sensor position and every beam's end point in beam order
(a beam without a return ends at ``max_range``; an invalid beam ends at the sensor). The
polygon's cells are the cells the scan saw through, filled at once with ``cv2.fillPoly``
(1/16-cell vertex precision) inside the scan's bounding box; then each return's cell is
marked as a hit. In log odds (Thrun, Burgard and Fox, "Probabilistic Robotics", ch. 9, with
small integers instead of floats): a seen cell gets :data:`L_FREE`, a hit cell
:data:`L_OCC` on top (so a hit wins over a crossing in the same scan), clamped to
``+-L_CLAMP``. A cell is occupied when its value is positive, free when negative, unknown
at zero.

The polygon fill and per-beam ray tracing differ only at the polygon's edges (a chord
between two neighbouring beam ends instead of the two rays; returns end the polygon half a
cell short so that the chord does not clear the wall between two hits), which the tests
bound against a slow per-beam reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid

FloatArray = NDArray[np.float64]

#: Log-odds steps in units of 0.2 nats (about Probabilistic Robotics' -0.4 / +0.85 ratio).
L_FREE = -2
L_OCC = 5
L_CLAMP = 40
#: Returns end the seen polygon this many cells short of the hit: the chord between two
#: neighbouring returns on a wall seen at a slant would otherwise clear the wall's cells
#: between the two hits.
SHORTEN_CELLS = 0.5
#: A return on a cell boundary (a simulated wall is exact to its cell's edge) belongs to the
#: cell the beam enters: hits are placed this far beyond the measured range.
BEYOND_CELLS = 0.01
_SHIFT = 4
_ONE = 1 << _SHIFT


@dataclass(frozen=True, slots=True)
class Lattice:
    """A cell lattice in nav layout: cell (0, 0)'s lower-left corner at world ``origin``."""

    origin: Pose2D
    resolution: float
    shape: tuple[int, int]

    @staticmethod
    def of(grid: OccupancyGrid, *, margin_cells: int = 0) -> Lattice:
        """A grid's lattice, grown by ``margin_cells`` on every side."""
        m = margin_cells
        c, s = math.cos(grid.origin.theta), math.sin(grid.origin.theta)
        dx, dy = -m * grid.resolution, -m * grid.resolution
        origin = Pose2D(grid.origin.x + c * dx - s * dy, grid.origin.y + s * dx + c * dy,
                        grid.origin.theta)  # fmt: skip
        return Lattice(origin, grid.resolution, (grid.height + 2 * m, grid.width + 2 * m))

    @staticmethod
    def around(bounds: tuple[float, float, float, float], resolution: float) -> Lattice:
        """An axis-aligned lattice covering the world box (xmin, ymin, xmax, ymax)."""
        xmin, ymin, xmax, ymax = bounds
        w = max(1, math.ceil((xmax - xmin) / resolution))
        h = max(1, math.ceil((ymax - ymin) / resolution))
        return Lattice(Pose2D(xmin, ymin, 0.0), resolution, (h, w))

    def to_cell_float(self, points: FloatArray) -> FloatArray:
        """(N, 2) world (x, y) -> (N, 2) continuous (col, row); cell (r, c) spans
        [c, c + 1) x [r, r + 1)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        o = self.origin
        c, s = math.cos(o.theta), math.sin(o.theta)
        dx, dy = pts[:, 0] - o.x, pts[:, 1] - o.y
        out = np.empty_like(pts)
        out[:, 0] = (c * dx + s * dy) / self.resolution
        out[:, 1] = (-s * dx + c * dy) / self.resolution
        return out


def scan_polygon(
    pose: tuple[float, float, float],
    ranges: FloatArray,
    angles: FloatArray,
    max_range: float,
    *,
    max_clear: float | None = None,
    shorten: float = 0.0,
    beyond: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """World points of one scan seen from the sensor pose ``pose`` (x, y, theta).

    Returns
    -------
    polygon : (B + 1, 2) the sensor position, then each beam's end (a return: ``shorten``
        metres short of it; no return: at ``max_clear``, default ``max_range``; invalid
        (NaN, <= 0): at the sensor).
    hits : (K, 2) the returns within ``max_range`` (``beyond`` metres further along the beam).
    """
    x, y, th = pose
    r = np.asarray(ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(r) & (r > 0) & (r <= max_range)
        miss = ~hit & ~np.isnan(r) & (r > max_range)
    clear = max_range if max_clear is None else min(max_clear, max_range)
    reach = np.where(hit, r, np.where(miss, clear, 0.0))
    heading = th + np.asarray(angles, dtype=np.float64)
    c, s = np.cos(heading), np.sin(heading)
    far = reach[hit] + beyond
    hits = np.column_stack((x + far * c[hit], y + far * s[hit]))
    if shorten > 0:
        reach = np.where(hit, np.maximum(reach - shorten, 0.0), reach)
    polygon = np.vstack(([x, y], np.column_stack((x + reach * c, y + reach * s))))
    return polygon, hits


class ScanRaster:
    """A log-odds grid on a fixed lattice that laser scans are added to.

    >>> lat = Lattice(Pose2D(-2.0, -2.0, 0.0), 0.1, (40, 40))
    >>> m = ScanRaster(lat)
    >>> a = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    >>> m.add_scan((0.0, 0.0, 0.0), np.full(360, 1.0), a, max_range=5.0)
    >>> g = m.grid()
    >>> int(g.data[20, 20]), int(g.data[20, 30]), int(g.data[20, 35])  # centre, ring, beyond
    (0, 100, -1)
    """

    def __init__(self, lattice: Lattice) -> None:
        self.lattice = lattice
        self.log_odds = np.zeros(lattice.shape, np.int16)
        #: Number of scans added.
        self.scans = 0

    def add_scan(
        self,
        pose: tuple[float, float, float],
        ranges: FloatArray,
        angles: FloatArray,
        *,
        max_range: float,
        max_clear: float | None = None,
    ) -> None:
        """Add one scan seen from the sensor's world pose (x, y, theta); ranges (B,) metres
        (inf or > max_range: no return, clearing up to ``max_clear``, default
        ``max_range``; NaN: invalid), angles (B,) radians from the sensor's heading."""
        polygon, hits = scan_polygon(
            pose, ranges, angles, max_range, max_clear=max_clear,
            shorten=SHORTEN_CELLS * self.lattice.resolution,
            beyond=BEYOND_CELLS * self.lattice.resolution,
        )  # fmt: skip
        self.add_polygon(polygon, hits)

    def add_polygon(self, polygon: FloatArray, hits: FloatArray) -> None:
        """Mark the cells on the rays from ``polygon[0]`` (the sensor) to each
        ``polygon[1:]`` (beam ends) as seen, then the cells of ``hits`` as hits; world
        coordinates, (B + 1, 2) and (K, 2)."""
        self.scans += 1
        h, w = self.lattice.shape
        cells = self.lattice.to_cell_float(polygon)
        lo = np.floor(cells.min(axis=0)).astype(np.int64) - 1
        hi = np.ceil(cells.max(axis=0)).astype(np.int64) + 2
        c0, r0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
        c1, r1 = min(int(hi[0]), w), min(int(hi[1]), h)
        if c1 <= c0 or r1 <= r0:
            return
        roi = self.log_odds[r0:r1, c0:c1]
        mask = np.zeros(roi.shape, np.uint8)
        # OpenCV's integer coordinate is a pixel centre: continuous cell c + 0.5.
        pts = np.rint((cells - [c0 + 0.5, r0 + 0.5]) * _ONE)
        pts = np.clip(pts, -(2**28), 2**28).astype(np.int32)
        # every ray as one star-shaped line (sensor, end 1, sensor, end 2, ...): one call
        star = np.empty((2 * (len(pts) - 1), 2), np.int32)
        star[0::2] = pts[0]
        star[1::2] = pts[1:]
        cv2.polylines(mask, [star.reshape(-1, 1, 2)], False, 1, 1, cv2.LINE_4, _SHIFT)
        roi += mask.astype(np.int16) * np.int16(L_FREE)  # 40x faster than a masked add
        if len(hits):
            hc = np.floor(self.lattice.to_cell_float(hits)).astype(np.int64)
            ok = (hc[:, 0] >= 0) & (hc[:, 0] < w) & (hc[:, 1] >= 0) & (hc[:, 1] < h)
            hc = hc[ok]
            # a cell hit by several beams of one scan counts once, like a seen cell
            self.log_odds[hc[:, 1], hc[:, 0]] += L_OCC
        np.clip(roi, -L_CLAMP, L_CLAMP, out=roi)

    # -- reading -------------------------------------------------------------------------------
    @property
    def occupied(self) -> NDArray[np.bool_]:
        return self.log_odds > 0

    @property
    def free(self) -> NDArray[np.bool_]:
        return self.log_odds < 0

    @property
    def known(self) -> NDArray[np.bool_]:
        return self.log_odds != 0

    def grid(self) -> OccupancyGrid:
        """The map as a trinary grid (-1 / 0 / 100) on the lattice."""
        data = np.full(self.lattice.shape, UNKNOWN, np.int8)
        data[self.free] = FREE
        data[self.occupied] = OCCUPIED
        return OccupancyGrid(data, self.lattice.resolution, self.lattice.origin)

    def absorb(self, other: ScanRaster) -> None:
        """Add another raster on the same lattice (a robot's map folded into its team's)."""
        if other.lattice != self.lattice:
            raise ValueError("rasters on different lattices")
        total = self.log_odds.astype(np.int32) + other.log_odds
        self.log_odds[...] = np.clip(total, -L_CLAMP, L_CLAMP)
        self.scans += other.scans
