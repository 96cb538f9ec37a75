"""Navigation costmap from an occupancy grid: footprint inflation plus a decaying cost band.

Reference: the inflation layer of ROS 2 nav2 (``nav2_costmap_2d/inflation_layer``,
Lu, Hershberger & Smart, "Layered Costmaps for Context-Sensitive Navigation", IROS 2014):
cells closer to an obstacle than the robot's inscribed radius are lethal, and beyond it the
cost decays exponentially with distance, ``cost = band * exp(-k (d - r))``, up to
``r + inflation_radius``.

Here the cost of a cell is the *extra cost per metre* of travel through it, added to the
metre itself (A* step cost ``= step_length * (1 + cost[next])``); ``inf`` marks cells where
the robot body would not fit. The robot body is a disc of ``robot_radius_m``; it "fits" at a
cell when every cell whose centre lies within that radius of the cell's centre is free
(:func:`body_fits`), and cells beyond the map edge count as not free. Unknown cells either
block like obstacles (:attr:`UnknownPolicy.FORBID`) or are allowed at ``unknown_cost``.

The whole map is rebuilt in one OpenCV Euclidean distance transform (a few milliseconds for
1000 x 1000 cells; ``bench/astar_bench.py`` prints the figure), so a planner simply rebuilds
it every planning cycle.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid, euclidean_distance
from collabslam.io.config import check_bounds

FloatGrid = NDArray[np.float32]
BoolGrid = NDArray[np.bool_]

#: Pioneer 3-DX body, the paper's robot: a 0.45 m square, inscribed radius 0.225 m.
PIONEER_RADIUS_M = 0.225
# A cell whose centre lies within this many cells beyond the robot radius still counts as
# covered, so a radius of exactly k cells keeps cells at distance k lethal despite rounding.
FOOTPRINT_TOL_CELLS = 1e-3


class UnknownPolicy(str, enum.Enum):
    """How unknown cells count in the costmap."""

    #: Unknown cells block like obstacles (the robot body must stay in known free space).
    FORBID = "forbid"
    #: Unknown cells are traversable at ``unknown_cost`` per metre.
    ALLOW = "allow"


@dataclass(frozen=True, slots=True)
class CostmapConfig:
    """Costmap parameters (all lengths in metres).

    Attributes
    ----------
    robot_radius_m : radius of the robot's disc footprint; cells nearer an obstacle are lethal.
    inflation_radius_m : width of the decaying cost band beyond the footprint; 0 turns it off.
    band_cost : extra cost per metre right at the footprint's edge (nav2's 252 / 254 scaled
        to a multiplier); decays as ``exp(-cost_scaling * (d - robot_radius_m))``.
    cost_scaling : decay rate of the band, 1/m (nav2's ``cost_scaling_factor``).
    unknown : :class:`UnknownPolicy`.
    unknown_cost : extra cost per metre through an unknown cell under ``ALLOW``.
    """

    robot_radius_m: float = field(default=PIONEER_RADIUS_M, metadata={"ge": 0.0})
    inflation_radius_m: float = field(default=0.3, metadata={"ge": 0.0})
    band_cost: float = field(default=4.0, metadata={"ge": 0.0})
    cost_scaling: float = field(default=6.0, metadata={"ge": 0.0})
    unknown: UnknownPolicy = UnknownPolicy.FORBID
    unknown_cost: float = field(default=1.0, metadata={"ge": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="costmap")


@dataclass(frozen=True, slots=True, eq=False)
class Costmap:
    """A costmap in the grid's frame (nav_msgs layout, row 0 = lowest y).

    Attributes
    ----------
    cost : (H, W) float32, extra cost per metre of travel through each cell, >= 0;
        ``inf`` where the robot body does not fit.
    clearance_m : (H, W) float32, distance from each cell centre to the nearest blocking
        cell centre (obstacle, edge of the map, or unknown under ``FORBID``), metres.
    resolution : metres per cell.
    origin : map-frame pose of cell (0, 0)'s lower-left corner.
    config : the parameters it was built with.
    """

    cost: FloatGrid
    clearance_m: FloatGrid
    resolution: float
    origin: Pose2D
    config: CostmapConfig

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cost.shape[0]), int(self.cost.shape[1]))

    @property
    def traversable(self) -> BoolGrid:
        """(H, W) bool: cells where the robot body fits."""
        return np.isfinite(self.cost)

    def grid(self) -> OccupancyGrid:
        """An empty grid with this costmap's frame (for ``cell_to_world`` / ``world_to_cell``)."""
        return OccupancyGrid(np.zeros((1, 1), np.int8), self.resolution, self.origin)


def blocking_cells(grid: OccupancyGrid, unknown: UnknownPolicy) -> BoolGrid:
    """(H, W) bool: cells the robot body may not overlap (occupied, and unknown if forbidden)."""
    blocked = ~grid.free
    if unknown is UnknownPolicy.ALLOW:
        blocked &= ~grid.unknown
    return blocked


def clearance(blocked: BoolGrid, resolution: float) -> FloatGrid:
    """Euclidean distance (metres) from each cell centre to the nearest blocked cell centre,
    counting the ring of cells just outside the grid as blocked.

    Parameters
    ----------
    blocked : (H, W) bool.
    resolution : metres per cell.

    Returns
    -------
    (H, W) float32, 0 on blocked cells.
    """
    h, w = blocked.shape
    padded = np.zeros((h + 2, w + 2), np.uint8)
    padded[1:-1, 1:-1] = ~blocked
    # the exact Euclidean transform (Felzenszwalb & Huttenlocher), reproducible to the bit
    dist = euclidean_distance(padded)
    return np.ascontiguousarray(dist[1:-1, 1:-1] * np.float32(resolution))


def build(grid: OccupancyGrid, config: CostmapConfig | None = None) -> Costmap:
    """Build the costmap of ``grid``.

    Parameters
    ----------
    grid : the occupancy grid (any size; cells of value 0..19 free, >= 65 occupied, -1 unknown).
    config : :class:`CostmapConfig`; defaults to the Pioneer with a 0.3 m band.

    Returns
    -------
    :class:`Costmap` of the same shape and frame.

    Examples
    --------
    >>> import numpy as np
    >>> g = OccupancyGrid(np.zeros((5, 9), np.int8), 0.1, Pose2D())
    >>> g.data[:, 4] = 100  # a wall across the middle column
    >>> cm = build(g, CostmapConfig(robot_radius_m=0.1, inflation_radius_m=0.0))
    >>> np.isfinite(cm.cost[2]).astype(int).tolist()  # lethal: the wall, one cell beside it
    [0, 1, 1, 0, 0, 0, 1, 1, 0]
    """
    cfg = config or CostmapConfig()
    blocked = blocking_cells(grid, cfg.unknown)
    dist = clearance(blocked, grid.resolution)
    radius = np.float32(footprint_reach_m(cfg.robot_radius_m, grid.resolution))
    cost = np.zeros(dist.shape, np.float32)
    if cfg.inflation_radius_m > 0.0 and cfg.band_cost > 0.0:
        band = (dist > radius) & (dist <= radius + cfg.inflation_radius_m)
        excess = dist[band] - np.float32(cfg.robot_radius_m)
        cost[band] = np.float32(cfg.band_cost) * np.exp(-np.float32(cfg.cost_scaling) * excess)
    if cfg.unknown is UnknownPolicy.ALLOW and cfg.unknown_cost > 0.0:
        cost[grid.unknown] += np.float32(cfg.unknown_cost)
    cost[(dist <= radius) | blocked] = np.inf
    return Costmap(cost, dist, grid.resolution, grid.origin, cfg)


def footprint_reach_m(radius_m: float, resolution: float) -> float:
    """Distance up to which a cell centre counts as under a disc of ``radius_m`` (metres)."""
    return radius_m + FOOTPRINT_TOL_CELLS * resolution


def body_fits(
    grid: OccupancyGrid,
    cell: tuple[int, int],
    radius_m: float,
    unknown: UnknownPolicy = UnknownPolicy.FORBID,
) -> bool:
    """Slow reference for :func:`build`'s footprint test: does a disc of ``radius_m`` centred
    on ``cell``'s centre cover only free cells (and not leave the grid)?"""
    r0, c0 = cell
    blocked = blocking_cells(grid, unknown)
    reach_m = footprint_reach_m(radius_m, grid.resolution)
    reach = int(math.floor(reach_m / grid.resolution))
    for dr in range(-reach, reach + 1):
        for dc in range(-reach, reach + 1):
            if math.hypot(dr, dc) * grid.resolution > reach_m:
                continue
            r, c = r0 + dr, c0 + dc
            if not (0 <= r < grid.height and 0 <= c < grid.width) or blocked[r, c]:
                return False
    return True


def render(
    grid: OccupancyGrid,
    costmap: Costmap,
    path_cells: NDArray[np.int64] | None = None,
    *,
    marks: tuple[tuple[int, int], ...] = (),
) -> NDArray[np.uint8]:
    """An RGB picture of the map, the costmap and a path, image row 0 at the TOP.

    Free cells are white, unknown grey, occupied black; cells where the robot does not fit
    are tinted red, the cost band shades toward orange; the path is blue and ``marks``
    ((row, col) cells, e.g. start and goal) are green dots.

    Returns
    -------
    (H, W, 3) uint8 RGB.
    """
    img = np.full(grid.shape + (3,), 255, np.uint8)
    img[grid.unknown] = (160, 160, 160)
    lethal = ~costmap.traversable & grid.free
    img[lethal] = (240, 170, 170)
    finite = np.isfinite(costmap.cost) & (costmap.cost > 0)
    if finite.any():
        level = np.clip(costmap.cost[finite] / max(costmap.config.band_cost, 1e-6), 0.0, 1.0)
        img[finite] = np.stack(
            [np.full_like(level, 255), 255 - 90 * level, 255 - 200 * level], axis=1
        ).astype(np.uint8)
    img[grid.occupied] = (0, 0, 0)
    if path_cells is not None and len(path_cells) > 1:
        pts = np.asarray(path_cells)[:, ::-1].astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], isClosed=False, color=(30, 60, 230), thickness=1)
    for r, c in marks:
        cv2.circle(img, (int(c), int(r)), 2, (0, 170, 0), thickness=-1)
    return np.ascontiguousarray(img[::-1])
