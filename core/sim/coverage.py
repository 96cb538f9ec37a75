"""Exploration coverage against time, and each team map against the ground truth.

**Reachable free area** of a team: the true map's free cells that are connected
(4-connected, through free cells) to a team robot's start and lie within ``SEEN_M`` of a
cell the robot's body can reach from a start (the costmap of the true map with the body's
radius and no inflation, 8-connected). That is what a LIDAR can see from where the robots
can go, and not space behind glass, beyond gaps too narrow for the body, or inside
outlined obstacles (the measure of bench/explore_bench.py).

**Coverage** of a team at time t: the fraction of its reachable free area that the union
of its robots' own SLAM maps shows as free, each map looked up through its robot's true
start pose (a SLAM map's frame is its robot's start pose). So the same measure compares
one robot, a team that shares its map and a team that does not (where it is the union
coverage); SLAM drift lowers it. Sampled every ``SAMPLE_S`` seconds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, apply, compose, invert, wrap_angle
from collabslam.grid import FREE_MAX, OccupancyGrid
from collabslam.nav import costmap
from collabslam.sim import teammerge
from collabslam.sim.teammap import Adoption

BoolGrid = NDArray[np.bool_]
FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SEEN_M = 1.5
SAMPLE_S = 5.0
#: How far (cells) a map's origin may lie off the first map's cell lattice and still be
#: looked up by a whole-cell shift (CoverageTracker).
LATTICE_TOL = 1e-6
#: An adopted transform further than this from the truth is wrong (confident-but-wrong).
WRONG_M = 0.5
WRONG_DEG = 5.0


def reachable_free(truth: OccupancyGrid, starts: Sequence[Pose2D], radius: float) -> BoolGrid:
    """(H, W) the reachable free area of robots of body radius ``radius`` starting at
    ``starts`` (map frame)."""
    cm = costmap.build(truth, costmap.CostmapConfig(robot_radius_m=radius, inflation_radius_m=0))
    _, lab = cv2.connectedComponents(cm.traversable.astype(np.uint8), connectivity=8)
    lab = np.asarray(lab, np.int64)
    _, free_lab = cv2.connectedComponents(truth.free.astype(np.uint8), connectivity=4)
    free_lab = np.asarray(free_lab, np.int64)
    cells = truth.world_to_cell(np.array([[p.x, p.y] for p in starts], np.float64))
    region = np.zeros(truth.shape, np.bool_)
    free_ids: set[int] = set()
    for r, c in cells.tolist():
        if not (0 <= r < truth.height and 0 <= c < truth.width):
            continue
        # the body's component nearest the start (a start may sit in the inflated band)
        k = int(lab[r, c])
        if k == 0:
            ys, xs = np.nonzero(lab > 0)
            if ys.size:
                j = int(np.argmin((ys - r) ** 2 + (xs - c) ** 2))
                k = int(lab[ys[j], xs[j]])
        if k > 0:
            region |= lab == k
        if free_lab[r, c] > 0:
            free_ids.add(int(free_lab[r, c]))
    if not region.any():
        return region
    near = cv2.distanceTransform((~region).astype(np.uint8), cv2.DIST_L2, 5) * truth.resolution
    return np.isin(free_lab, sorted(free_ids)) & (near <= SEEN_M)


def fraction_free(grid: OccupancyGrid, start: Pose2D, world_xy: FloatArray) -> BoolGrid:
    """(N,) which of the map-frame points ``world_xy`` a SLAM map (frame = ``start``)
    shows as free."""
    return free_at(grid, grid.world_to_cell(apply(invert(start), world_xy)))


def free_at(grid: OccupancyGrid, cells: IntArray) -> BoolGrid:
    """(N,) which (row, col) ``cells`` are free cells of ``grid`` (outside: not free);
    reads only those cells, not the whole grid's :attr:`~OccupancyGrid.free` mask."""
    ok = grid.in_bounds(cells)
    free = np.zeros(len(cells), np.bool_)
    v = grid.data[cells[ok, 0], cells[ok, 1]]
    free[ok] = (v >= 0) & (v <= FREE_MAX)
    return free


@numba.njit(cache=True, nogil=True)
def _mark_free_shifted(
    data: NDArray[np.int8],
    rows: IntArray,
    cols: IntArray,
    dr: int,
    dc: int,
    free_max: int,
    seen: BoolGrid,
) -> None:
    """``seen[k] |= data[rows[k] - dr, cols[k] - dc]`` is free (outside: not), for the
    points not seen yet: :func:`free_at` of the shifted cells, into a union."""
    h, w = data.shape
    for k in range(rows.shape[0]):
        if seen[k]:
            continue
        r = rows[k] - dr
        c = cols[k] - dc
        if 0 <= r < h and 0 <= c < w:
            v = data[r, c]
            if v >= 0 and v <= free_max:
                seen[k] = True


@dataclass(slots=True)
class TeamCoverage:
    members: tuple[int, ...]
    world_xy: FloatArray
    area_m2: float
    curve: list[tuple[float, float]] = field(default_factory=list)

    def first_at(self, level: float) -> float | None:
        for t, f in self.curve:
            if f >= level - 1e-12:
                return t
        return None

    def to_json(self) -> dict[str, Any]:
        return {
            "t90_s": self.first_at(0.90),
            "t95_s": self.first_at(0.95),
            "final": round(self.curve[-1][1], 4) if self.curve else 0.0,
            "reachable_m2": round(self.area_m2, 2),
            "curve": [[round(t, 3), round(f, 4)] for t, f in self.curve],
        }


class CoverageTracker:
    """Each team's coverage curve (module docstring)."""

    def __init__(
        self,
        truth: OccupancyGrid,
        starts: Sequence[Pose2D],
        radii: Sequence[float],
        teams: dict[str, tuple[int, ...]],
    ) -> None:
        self.starts = list(starts)
        self.teams: dict[str, TeamCoverage] = {}
        for team, idx in teams.items():
            mask = reachable_free(truth, [starts[i] for i in idx], max(radii[i] for i in idx))
            xy = truth.cell_to_world(np.argwhere(mask))
            self.teams[team] = TeamCoverage(idx, xy, float(mask.sum()) * truth.resolution**2)
        self._next = 0.0
        self._own: dict[tuple[str, int], FloatArray] = {}
        self._cells: dict[tuple[str, int], tuple[Pose2D, float, IntArray, IntArray]] = {}

    def due(self, t: float) -> bool:
        return t + 1e-9 >= self._next

    def sample(self, t: float, grids: Sequence[OccupancyGrid | None]) -> None:
        self._next = t + SAMPLE_S
        for team, cov in self.teams.items():
            if not len(cov.world_xy):
                cov.curve.append((t, 0.0))
                continue
            seen = np.zeros(len(cov.world_xy), np.bool_)
            for i in cov.members:
                g = grids[i]
                if g is not None:
                    key = (team, i)
                    if key not in self._own:  # the points in robot i's frame, once
                        self._own[key] = apply(invert(self.starts[i]), cov.world_xy)
                    self._mark_free(key, g, seen)
            cov.curve.append((t, float(seen.mean())))

    def _mark_free(self, key: tuple[str, int], g: OccupancyGrid, seen: BoolGrid) -> None:
        """Set ``seen`` where ``g`` shows the key's points free (:func:`fraction_free`, or
        into the union). A SLAM map is an unrotated window of one fixed grid whose origin
        moves by whole cells as it grows, so each point's cell is found once (against the
        first map's origin) and later maps shift it by their origin's whole-cell offset,
        in one compiled pass that skips the points already seen (a union: a point one
        teammate's map shows free needs no second look); an origin off that lattice
        (another map type, a rotated frame) is looked up afresh."""
        own = self._own[key]
        base = self._cells.get(key)
        if base is None or g.origin.theta != 0.0 or base[1] != g.resolution:
            if g.origin.theta != 0.0:
                seen |= free_at(g, g.world_to_cell(own))
                return
            cells = g.world_to_cell(own)
            base = (
                g.origin,
                g.resolution,
                np.ascontiguousarray(cells[:, 0]),
                np.ascontiguousarray(cells[:, 1]),
            )
            self._cells[key] = base
        ref, res, rows, cols = base
        kx, ky = (g.origin.x - ref.x) / res, (g.origin.y - ref.y) / res
        dc, dr = round(kx), round(ky)
        if abs(kx - dc) > LATTICE_TOL or abs(ky - dr) > LATTICE_TOL:
            seen |= free_at(g, g.world_to_cell(own))
            return
        _mark_free_shifted(g.data, rows, cols, dr, dc, FREE_MAX, seen)

    def latest(self) -> dict[str, float]:
        """Each team's last sampled coverage fraction (0 before the first sample)."""
        return {team: cov.curve[-1][1] if cov.curve else 0.0 for team, cov in self.teams.items()}

    def to_json(self) -> dict[str, Any]:
        return {team: cov.to_json() for team, cov in self.teams.items()}


def true_transform(starts: Sequence[Pose2D], anchor: int, robot: int) -> Pose2D:
    """The true ``T_team_robot``: the robot's start in the anchor's start frame."""
    return compose(invert(starts[anchor]), starts[robot])


def adoption_errors(
    adoptions: Sequence[Adoption],
    starts: Sequence[Pose2D],
    names: Sequence[str],
    anchors: dict[str, str],
) -> dict[str, list[dict[str, Any]]]:
    """Every adopted transform with its error against the truth, by team."""
    out: dict[str, list[dict[str, Any]]] = {}
    for a in adoptions:
        truth = true_transform(starts, names.index(anchors[a.team]), names.index(a.robot))
        err_m = math.hypot(a.transform.x - truth.x, a.transform.y - truth.y)
        err_deg = abs(math.degrees(wrap_angle(a.transform.theta - truth.theta)))
        out.setdefault(a.team, []).append(
            {
                "robot": a.robot,
                "t": round(a.t, 3),
                "x": round(a.transform.x, 4),
                "y": round(a.transform.y, 4),
                "theta": round(a.transform.theta, 5),
                "error_m": round(err_m, 4),
                "error_deg": round(err_deg, 3),
                "source": a.source,
                "wrong": err_m > WRONG_M or err_deg > WRONG_DEG,
            }
        )
    return out


def team_map_truth(
    truth: OccupancyGrid, team_grid: OccupancyGrid, anchor_start: Pose2D
) -> tuple[float | None, float | None]:
    """(omega, wall agreement) of a team map placed at its true frame (the anchor's start)
    on the true map; None when it cannot be evaluated (no walls)."""
    ev = teammerge.evidence(truth, team_grid, anchor_start)
    if ev is None:
        return None, None
    return ev.omega, ev.wall_agreement
