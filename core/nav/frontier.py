"""Frontier detection and goal choice: ``find_unexplored(G, P)`` of the paper's Algorithm 3.

Reference: Yamauchi, "A Frontier-Based Approach for Autonomous Exploration", CIRA 1997
(frontier = known free cell next to an unknown one; regions of adjacent frontier cells), with
the goal utility of m-explore's explore_lite (Horner 2016: travel cost against frontier size).

Method, all vectorised on the grid:

1. Frontier cells: free cells with an unknown 4-neighbour (beyond the edge is unknown).
2. Regions: 8-connected components of frontier cells with at least ``min_size_m`` of
   frontier (``cells * resolution``).
3. Approach cells: cells where the robot fits (the costmap) that lie within
   ``approach_m`` of the region (OpenCV distance transform with labels gives each cell its
   nearest frontier cell, hence its region). The robot cannot stand *on* a frontier when
   unknown space is forbidden, so it drives to where it can see it.
4. Travel cost: one Dijkstra from the robot over the A* graph (:func:`astar.distance_at`);
   each region's goal is its cheapest reachable approach cell at least ``min_travel_m``
   away; regions with none are unreachable (or already in view) and dropped.
5. Utility, larger is better::

       utility = size_weight * size_m - distance_weight * travel_m

   with ``size_m`` the region's frontier length and ``travel_m`` the costmap path cost to
   its goal (metres, weighted by the cost band). Defaults 1.0 and 1.0 favour a near region
   unless a far one is longer by more than the extra distance.

A :class:`Blacklist` removes approach cells near goals that proved unreachable or made no
progress, so the next choice goes elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io.config import check_bounds
from collabslam.nav import astar
from collabslam.nav.costmap import Costmap, CostmapConfig, build

BoolGrid = NDArray[np.bool_]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class FrontierConfig:
    """Frontier parameters (metres).

    Attributes
    ----------
    min_size_m : smallest frontier region kept (cells times resolution).
    approach_m : how far from its frontier a goal may lie (beyond the robot's radius).
    size_weight, distance_weight : utility weights (module docstring).
    min_travel_m : approach cells nearer the robot than this are skipped (the robot already
        sees what lies there; without it a frontier it cannot clear would hold it in place).
    blacklist_radius_m : approach cells this close to a blacklisted goal are skipped.
    max_snap_m : how far the robot's own pose may be snapped to a cell where it fits.
    """

    min_size_m: float = field(default=0.8, metadata={"ge": 0.0})
    approach_m: float = field(default=0.35, metadata={"ge": 0.0})
    size_weight: float = field(default=1.0, metadata={"ge": 0.0})
    distance_weight: float = field(default=1.0, metadata={"ge": 0.0})
    min_travel_m: float = field(default=1.0, metadata={"ge": 0.0})
    blacklist_radius_m: float = field(default=0.5, metadata={"ge": 0.0})
    max_snap_m: float = field(default=1.0, metadata={"ge": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="frontier")


@dataclass(slots=True)
class Blacklist:
    """Goals (map-frame metres) that proved unreachable or made no progress.

    Entries may carry the time they were added; :meth:`expire` drops old ones, so a goal
    that failed once (a door blocked by a passing robot, a bad SLAM moment) is retried
    later rather than never; an entry added at ``t = math.inf`` never expires.
    """

    points: list[tuple[float, float]] = field(default_factory=list)
    times: list[float] = field(default_factory=list)

    def add(self, point: tuple[float, float], t: float = 0.0) -> None:
        self.points.append((float(point[0]), float(point[1])))
        self.times.append(float(t))

    def expire(self, t: float, ttl: float) -> None:
        """Forget entries added more than ``ttl`` seconds before ``t``."""
        keep = [i for i, t0 in enumerate(self.times) if t - t0 <= ttl]
        self.points = [self.points[i] for i in keep]
        self.times = [self.times[i] for i in keep]

    def __len__(self) -> int:
        return len(self.points)

    def mask(self, grid: OccupancyGrid, radius_m: float) -> BoolGrid:
        """(H, W) bool: cells whose centre lies within ``radius_m`` of a blacklisted goal."""
        out = np.zeros(grid.shape, np.bool_)
        if not self.points:
            return out
        cells = grid.world_to_cell(np.array(self.points))
        img = np.zeros(grid.shape, np.uint8)
        rad = max(0, int(round(radius_m / grid.resolution)))
        for r, c in cells.tolist():
            cv2.circle(img, (int(c), int(r)), rad, 1, thickness=-1)
        out[:] = img > 0
        return out


def still_useful(
    grid: OccupancyGrid,
    costmap: Costmap,
    goal: tuple[float, float],
    *,
    config: FrontierConfig | None = None,
) -> bool:
    """Is ``goal`` still a valid approach point: a cell where the robot fits, within
    ``robot_radius + approach_m`` of a frontier cell? (Lets a planner keep its goal while the
    map grows instead of re-choosing the cheapest approach cell every cycle.)"""
    cfg = config or FrontierConfig()
    cell = grid.world_to_cell(np.array([goal]))[0]
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < grid.height and 0 <= c < grid.width) or not costmap.traversable[r, c]:
        return False
    reach = (costmap.config.robot_radius_m + cfg.approach_m) / grid.resolution
    k = int(math.ceil(reach))
    r0, r1 = max(0, r - k), min(grid.height, r + k + 1)
    c0, c1 = max(0, c - k), min(grid.width, c + k + 1)
    window = grid.with_data(grid.data[r0:r1, c0:c1])
    front = frontier_cells(window)
    # cells on the window's own edge are not frontier just for touching the window edge
    inner = np.zeros_like(front)
    inner[
        (r0 > 0) : front.shape[0] - (r1 < grid.height),
        (c0 > 0) : front.shape[1] - (c1 < grid.width),
    ] = True
    rr, cc = np.nonzero(front & inner)
    return bool(rr.size) and bool((np.hypot(rr + r0 - r, cc + c0 - c) <= reach).any())


@dataclass(frozen=True, slots=True)
class Frontier:
    """One reachable frontier region and the goal chosen for it.

    Attributes
    ----------
    cells : number of frontier cells in the region.
    size_m : frontier length, ``cells * resolution``.
    centroid : (x, y) metres, mean of the region's cell centres.
    goal : (x, y) metres, centre of the goal cell (where the robot fits).
    goal_cell : (row, col).
    travel_m : costmap path cost from the robot to ``goal``, metres.
    utility : ``size_weight * size_m - distance_weight * travel_m``.
    """

    cells: int
    size_m: float
    centroid: tuple[float, float]
    goal: tuple[float, float]
    goal_cell: tuple[int, int]
    travel_m: float
    utility: float

    def to_json(self) -> dict[str, object]:
        return {
            "cells": self.cells,
            "size_m": self.size_m,
            "centroid": list(self.centroid),
            "goal": list(self.goal),
            "travel_m": self.travel_m,
            "utility": self.utility,
        }


def frontier_cells(grid: OccupancyGrid) -> BoolGrid:
    """(H, W) bool: free cells with at least one unknown 4-neighbour; beyond the grid's edge
    counts as unknown (a SLAM map is cropped to what it has seen)."""
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
    near_unknown = (
        cv2.dilate(
            grid.unknown.astype(np.uint8), cross, borderType=cv2.BORDER_CONSTANT, borderValue=1
        )
        > 0
    )
    return grid.free & near_unknown


def near_regions(
    shape: tuple[int, int], fr: IntArray, fc: IntArray, fcomp: IntArray, reach: float
) -> tuple[IntArray, IntArray, IntArray]:
    """The cells within ``reach`` cells (OpenCV's 5 x 5 chamfer distance) of a frontier
    cell ``(fr[k], fc[k])``, row-major, and the region ``fcomp`` of their nearest one.

    The distance transform runs on the frontier cells' bounding box grown by ``reach`` + 3
    cells only: a chamfer step costs at least one cell of Chebyshev distance, so every
    cell within ``reach``, and every cell the transform passes such a value through, lies
    in that window, where the values and labels are those of the whole grid (the tests
    compare the two)."""
    h, w = shape
    m = int(math.ceil(reach)) + 3
    r0, r1 = max(int(fr.min()) - m, 0), min(int(fr.max()) + m + 1, h)
    c0, c1 = max(int(fc.min()) - m, 0), min(int(fc.max()) + m + 1, w)
    kept = np.zeros((r1 - r0, c1 - c0), np.bool_)
    kept[fr - r0, fc - c0] = True
    # Each cell's nearest kept-frontier cell, hence its region (label per zero pixel).
    dist, labels_mat = cv2.distanceTransformWithLabels(
        (~kept).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL
    )
    pixel_labels: NDArray[np.int32] = np.asarray(labels_mat, np.int32)  # no copy
    lut = np.zeros(int(pixel_labels.max()) + 1, np.int64)
    lut[pixel_labels[fr - r0, fc - c0]] = fcomp
    rr, cc = np.nonzero(dist <= reach)
    return rr + r0, cc + c0, lut[pixel_labels[rr, cc]]


@dataclass(frozen=True, slots=True)
class Regions:
    """The part of :func:`find_unexplored` that does not depend on the robot: the kept
    frontier regions of one map and costmap, and their approach cells (steps 1-3). A team
    computes it once per version of its map (:class:`collabslam.robot.SharedCache`) for
    every teammate that plans on that version.

    Attributes
    ----------
    n_comp : number of frontier components (label 0 is the background).
    sizes : (n_comp,) frontier cells per component.
    centroids : (n_comp, 2) map-frame mean of each component's kept cells.
    rr, cc, reg : the approach cells (row-major) and the region of their nearest frontier
        cell; empty when no region is kept.
    """

    n_comp: int
    sizes: IntArray
    centroids: NDArray[np.float64]
    rr: IntArray
    cc: IntArray
    reg: IntArray


def regions(
    grid: OccupancyGrid, costmap: Costmap, *, config: FrontierConfig | None = None
) -> Regions:
    """:class:`Regions` of ``grid`` (steps 1-3 of the module docstring)."""
    cfg = config or FrontierConfig()
    empty = np.zeros(0, np.int64)
    front = frontier_cells(grid)
    n_comp, comp_labels = cv2.connectedComponents(front.astype(np.uint8), connectivity=8)
    if n_comp <= 1:
        return Regions(n_comp, empty, np.zeros((0, 2)), empty, empty, empty)
    # Work on the frontier cells and the approach cells only, never on whole-grid copies
    # (the same figures as whole-grid label arrays, a fraction of the cost).
    fr, fc = np.nonzero(front)
    fcomp = comp_labels[fr, fc].astype(np.int64)
    res = grid.resolution
    sizes = np.bincount(fcomp, minlength=n_comp)
    keep = sizes * res >= cfg.min_size_m
    keep[0] = False
    if not keep.any():
        return Regions(n_comp, sizes, np.zeros((0, 2)), empty, empty, empty)
    on = keep[fcomp]
    fr, fc, fcomp = fr[on], fc[on], fcomp[on]
    reach = (costmap.config.robot_radius_m + cfg.approach_m) / res
    rr, cc, reg = near_regions(grid.shape, fr, fc, fcomp, reach)
    count = np.maximum(sizes, 1)
    mean_rc = np.stack(
        [
            np.bincount(fcomp, weights=fr, minlength=n_comp) / count,
            np.bincount(fcomp, weights=fc, minlength=n_comp) / count,
        ],
        axis=1,
    )
    return Regions(n_comp, sizes, grid.cell_to_world(mean_rc), rr, cc, reg)


def find_unexplored(
    grid: OccupancyGrid,
    pose: Pose2D,
    *,
    config: FrontierConfig | None = None,
    costmap: Costmap | None = None,
    blacklist: Blacklist | None = None,
    shared: Regions | None = None,
) -> tuple[Frontier, ...]:
    """Reachable frontier regions of ``grid`` seen from ``pose``, best first.

    Parameters
    ----------
    grid : the robot's (or team's) map.
    pose : robot pose in the map frame (only x, y are used).
    config : :class:`FrontierConfig`.
    costmap : the costmap of ``grid``; built with :class:`CostmapConfig` defaults if None.
    blacklist : goals to avoid.
    shared : :func:`regions` of ``grid`` and ``costmap`` if already computed (a team's
        version cache); computed here otherwise. The result is the same either way.

    Returns
    -------
    tuple of :class:`Frontier`, sorted by decreasing utility; empty when nothing is left to
    explore or nothing is reachable.

    Raises
    ------
    CollabslamError
        when the pose is outside the map or no cell where the robot fits lies near it.
    """
    cfg = config or FrontierConfig()
    cm = costmap if costmap is not None else build(grid, CostmapConfig())
    if cm.shape != grid.shape:
        raise CollabslamError(f"costmap shape {cm.shape} differs from the map's {grid.shape}")
    start = astar.snap(cm, (pose.x, pose.y), what="robot pose", max_snap_m=cfg.max_snap_m)
    found = regions(grid, cm, config=cfg) if shared is None else shared
    if not found.rr.size:  # no region kept (a kept region's own cells are approach cells)
        return ()
    rr, cc, reg, sizes, centroids = found.rr, found.cc, found.reg, found.sizes, found.centroids
    res = grid.resolution
    if blacklist is not None and len(blacklist) and rr.size:
        off = ~blacklist.mask(grid, cfg.blacklist_radius_m)[rr, cc]
        rr, cc, reg = rr[off], cc[off], reg[off]
    travel = astar.distance_at(cm.cost, start.cell, rr, cc) * res
    ok = np.isfinite(travel) & (travel >= cfg.min_travel_m)
    rr, cc, cost, reg = rr[ok], cc[ok], travel[ok], reg[ok]
    if rr.size == 0:
        return ()
    order = np.lexsort((cost, reg))
    reg_sorted = reg[order]
    first = order[np.flatnonzero(np.r_[True, reg_sorted[1:] != reg_sorted[:-1]])]
    frontiers = []
    for i in first.tolist():
        rid = int(reg[i])
        r, c = int(rr[i]), int(cc[i])
        centroid = centroids[rid]
        goal = grid.cell_to_world(np.array([[r, c]]))[0]
        size_m = float(sizes[rid] * res)
        travel_m = float(cost[i])
        frontiers.append(
            Frontier(
                cells=int(sizes[rid]),
                size_m=size_m,
                centroid=(float(centroid[0]), float(centroid[1])),
                goal=(float(goal[0]), float(goal[1])),
                goal_cell=(r, c),
                travel_m=travel_m,
                utility=cfg.size_weight * size_m - cfg.distance_weight * travel_m,
            )
        )
    frontiers.sort(key=lambda f: -f.utility)
    return tuple(frontiers)
