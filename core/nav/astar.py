"""A* on a costmap: 8-connected, octile heuristic, cost-aware, no corner cutting.

Reference: Hart, Nilsson & Raphael, "A Formal Basis for the Heuristic Determination of
Minimum Cost Paths", IEEE Trans. SSC 4(2), 1968. The octile distance is the exact shortest
8-connected distance on an empty grid, so it is admissible and consistent here. The
heuristic adds a lower bound on the cost band around the goal (:func:`goal_ring_bounds`: the
cheapest cell of each Chebyshev ring a path must cross), which stays admissible and
consistent and, with the goal in a band, halves the cells expanded or better.

Step cost from cell ``a`` to its neighbour ``b`` is ``length(a, b) * (1 + cost[b])`` in
cells (1 or sqrt 2), with ``cost`` the costmap's extra cost per metre (``inf`` = blocked).
A diagonal step is allowed only when both cells it passes between are traversable, so a
path never cuts a corner of an obstacle. :func:`plan` reports costs and lengths in metres.

The search kernel is C compiled when the package is installed (``core/nav/_astar.c``, the
extension ``collabslam.nav._astar``; no JIT, so ``collabslam plan`` starts fast): an array
4-ary heap with lazy deletion on a grid padded with one ring of blocked cells. Each heap
entry is one uint64, the float32 bit pattern of f (monotonic for f >= 0) above the 32-bit
cell index, so a comparison is one integer compare; g stays float64 and only the queue
order is rounded to float32 (relative 6e-8). The root stays in place until the first push
of an expansion overwrites it (one sift-down of a key close to the minimum instead of a pop
and a push). :func:`search_reference` is the slow obvious version (``heapq``) that the tests
compare it with, and the tests also check optimality against an independent Dijkstra
(scipy).
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError, NoPathError
from collabslam.nav import _astar
from collabslam.nav.costmap import Costmap

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SQRT2 = math.sqrt(2.0)
#: Neighbour steps (drow, dcol, length in cells) of the reference search.
_STEPS = (
    (-1, 0, 1.0),
    (1, 0, 1.0),
    (0, -1, 1.0),
    (0, 1, 1.0),
    (-1, -1, SQRT2),
    (-1, 1, SQRT2),
    (1, -1, SQRT2),
    (1, 1, SQRT2),
)
#: Ties in f are broken toward larger g (deeper nodes) by inflating h by this relative
#: amount; bounds suboptimality by the same factor and cuts expansions on open floors.
TIE_BREAK = 1e-7
#: Rings around the goal whose cost lifts the heuristic (:func:`goal_ring_bounds`).
MAX_RINGS = 64


class SearchWorkspace:
    """Work arrays of the search kernel for one grid shape, kept between calls (per thread,
    :func:`workspace`) so a search neither allocates nor clears ~13 bytes per cell: the
    padded costmap (its inf ring written once), g, parent and the generation stamps.

    ``gen`` is the generation of the last search: a cell's ``g`` and ``parent`` belong to
    the current search only when its stamp is ``gen`` (open) or ``gen + 1`` (closed); when
    the stamps would overflow 32 bits they are cleared and counting starts again.
    """

    def __init__(self, shape: tuple[int, int]) -> None:
        h, w = shape[0] + 2, shape[1] + 2
        self.shape = shape
        self.padded = np.full((h, w), np.inf, np.float32)
        self.g = np.empty(h * w, np.float64)
        self.parent = np.empty(h * w, np.int32)
        self.stamp = np.zeros(h * w, np.uint32)
        self.gen = -1

    def run(self, cost: NDArray[np.float32], start: int, goal: int, heur: bool) -> int:
        """Copy ``cost`` into the padded grid and search; returns cells expanded."""
        self.padded[1:-1, 1:-1] = cost
        self.gen += 2
        if self.gen >= 2**32 - 2:  # stamps would wrap: start over
            self.stamp[:] = 0
            self.gen = 1
        return int(
            _astar.search(self.padded, start, goal, heur, self.g, self.parent, self.stamp, self.gen)
        )

    def run_to(self, start: int, targets: IntArray) -> int:
        """Dijkstra on the padded grid as it is (the caller copied the cost into it) from
        ``start`` until every padded cell index in ``targets`` is closed; returns cells
        expanded."""
        self.gen += 2
        if self.gen >= 2**32 - 2:  # stamps would wrap: start over
            self.stamp[:] = 0
            self.gen = 1
        return int(
            _astar.dijkstra_to(
                self.padded, start, targets, self.g, self.parent, self.stamp, self.gen
            )
        )


_local = threading.local()


def workspace(shape: tuple[int, int]) -> SearchWorkspace:
    """The calling thread's :class:`SearchWorkspace` for grids of ``shape`` (one is kept;
    a search on another shape replaces it)."""
    ws: SearchWorkspace | None = getattr(_local, "ws", None)
    if ws is None or ws.shape != shape:
        ws = SearchWorkspace(shape)
        _local.ws = ws
    return ws


def goal_ring_bounds(cost: NDArray[np.float32], goal: tuple[int, int]) -> FloatArray:
    """The heuristic's lower bounds on the extra cost of reaching ``goal`` (row, col) of the
    cost grid, by Chebyshev ring: entry ``D`` bounds the cost band a path from ``D`` rings
    away must cross; cells farther than the last entry use it.

    A path from a cell ``D`` rings (Chebyshev distance) from the goal enters a cell of every
    ring ``D - 1, ..., 0`` with a step at least one cell long, so beyond the octile
    distance it pays at least ``sum(c_min(k) for k < D)``, with ``c_min(k)`` the smallest
    cost of a traversable cell on ring ``k``. The entries ``S[D]`` run up to the first ring
    holding a zero-cost cell (at most :data:`MAX_RINGS`). Adding ``S[D]`` to the octile
    distance keeps the heuristic admissible and consistent (a step changes ``D`` by at most
    one and ``S[D] - S[D - 1] = c_min(D - 1)`` is at most the cost of the cell it enters),
    and lifts it over the goal's cost band. The search computes the same bounds itself.

    >>> cost = np.zeros((5, 5), np.float32)
    >>> cost[1:4, 1:4] = 2.0  # a band around the goal, free beyond it
    >>> goal_ring_bounds(cost, (2, 2)).tolist()
    [0.0, 2.0, 4.0]
    """
    padded = np.pad(np.asarray(cost, np.float32), 1, constant_values=np.inf)
    return np.frombuffer(_astar.goal_rings(padded, goal[0] + 1, goal[1] + 1), np.float64).copy()


def search(
    cost: NDArray[np.float32], start: tuple[int, int], goal: tuple[int, int]
) -> tuple[IntArray, float, int]:
    """Fast A* between two cells of a cost grid.

    Parameters
    ----------
    cost : (H, W) float32, extra cost per metre (``inf`` blocked), as in :class:`Costmap`.
    start, goal : (row, col), both traversable.

    Returns
    -------
    (path, cost_cells, expanded): path (N, 2) int64 (row, col) from start to goal, empty
    (0, 2) when unreachable; its cost in cell units (inf when unreachable); nodes expanded.
    """
    if cost.size >= 2**32:
        raise CollabslamError(f"grid of {cost.shape} cells is too large for the planner")
    w = cost.shape[1] + 2
    s = (start[0] + 1) * w + start[1] + 1
    t = (goal[0] + 1) * w + goal[1] + 1
    ws = workspace((cost.shape[0], cost.shape[1]))
    expanded = ws.run(cost, s, t, True)
    if ws.stamp[t] != ws.gen + 1:
        return np.zeros((0, 2), np.int64), math.inf, expanded
    return _backtrack(ws.parent, t, w) - 1, float(ws.g[t]), expanded


def distance_field(cost: NDArray[np.float32], start: tuple[int, int]) -> FloatArray:
    """Dijkstra from ``start`` over the same graph as :func:`search`.

    Returns (H, W) float64 path cost in cell units from ``start`` (inf where unreachable).
    """
    h, w = cost.shape
    ws = _dijkstra(cost, start)
    reached = (ws.stamp == ws.gen + 1).reshape(h + 2, w + 2)[1:-1, 1:-1]
    return np.where(reached, ws.g.reshape(h + 2, w + 2)[1:-1, 1:-1], np.inf)


def distance_at(
    cost: NDArray[np.float32], start: tuple[int, int], rows: IntArray, cols: IntArray
) -> FloatArray:
    """:func:`distance_field` looked up at the cells ``(rows[k], cols[k])`` only: the same
    values, from a Dijkstra that stops once every one of those cells is settled (a settled
    cell's cost is final) instead of settling the whole grid."""
    h, w = cost.shape
    idx = np.ascontiguousarray(
        (np.asarray(rows, np.int64) + 1) * (w + 2) + np.asarray(cols, np.int64) + 1
    )
    s = (start[0] + 1) * (w + 2) + start[1] + 1
    ws = workspace((h, w))
    ws.padded[1:-1, 1:-1] = cost
    # a blocked cell is never settled (only the start is, whatever its cost): waiting for
    # one would settle the whole grid
    reachable = np.isfinite(ws.padded.ravel()[idx]) | (idx == s)
    ws.run_to(s, np.ascontiguousarray(idx[reachable]))
    return np.where(ws.stamp[idx] == ws.gen + 1, ws.g[idx], np.inf)


def _dijkstra(cost: NDArray[np.float32], start: tuple[int, int]) -> SearchWorkspace:
    """The workspace after a full Dijkstra from ``start`` (padded, row-major indices)."""
    h, w = cost.shape
    ws = workspace((h, w))
    ws.run(cost, (start[0] + 1) * (w + 2) + start[1] + 1, -1, False)
    return ws


def _backtrack(parent: NDArray[np.int32], goal: int, width: int) -> IntArray:
    idx = np.frombuffer(_astar.chain(np.ascontiguousarray(parent, np.int32), goal), np.int64)
    return np.stack([idx // width, idx % width], axis=1)


def search_reference(
    cost: NDArray[np.float32], start: tuple[int, int], goal: tuple[int, int]
) -> tuple[IntArray, float]:
    """Slow obvious A* (``heapq``, dict of g values) with the same graph and costs as
    :func:`search`; returns (path (N, 2), cost in cells) or ((0, 2), inf)."""
    h, w = cost.shape

    def free(r: int, c: int) -> bool:
        return 0 <= r < h and 0 <= c < w and math.isfinite(float(cost[r, c]))

    def octile(r: int, c: int) -> float:
        dr, dc = abs(r - goal[0]), abs(c - goal[1])
        return max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)

    g = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    done: set[tuple[int, int]] = set()
    heap = [(octile(*start), start)]
    while heap:
        _, cur = heapq.heappop(heap)
        if cur in done:
            continue
        done.add(cur)
        if cur == goal:
            break
        r, c = cur
        for dr, dc, length in _STEPS:
            nr, nc = r + dr, c + dc
            if not free(nr, nc) or (nr, nc) in done:
                continue
            if dr != 0 and dc != 0 and not (free(r, nc) and free(nr, c)):
                continue
            ng = g[cur] + length * (1.0 + float(cost[nr, nc]))
            if ng < g.get((nr, nc), math.inf):
                g[(nr, nc)] = ng
                parent[(nr, nc)] = cur
                heapq.heappush(heap, (ng + octile(nr, nc), (nr, nc)))
    if goal not in done:
        return np.zeros((0, 2), np.int64), math.inf
    chain = [goal]
    while chain[-1] != start:
        chain.append(parent[chain[-1]])
    return np.array(chain[::-1], np.int64), g[goal]


# -- snapping, line of sight, shortcutting -------------------------------------------------


@dataclass(frozen=True, slots=True)
class Snap:
    """Where a requested point ended up on the grid.

    Attributes
    ----------
    requested : (x, y) metres, as asked.
    cell : (row, col) used for planning.
    point : (x, y) metres, centre of ``cell``.
    snapped : True when the requested cell was not traversable and a nearby one was used.
    distance_m : distance from the requested point to ``point``.
    """

    requested: tuple[float, float]
    cell: tuple[int, int]
    point: tuple[float, float]
    snapped: bool
    distance_m: float


def snap(
    costmap: Costmap, point: tuple[float, float], *, what: str = "point", max_snap_m: float = 1.0
) -> Snap:
    """The traversable cell at or nearest to ``point`` (within ``max_snap_m``).

    Raises
    ------
    CollabslamError
        when the point lies outside the map, or no traversable cell lies within
        ``max_snap_m`` (the message names ``what``, e.g. "start" or "goal").
    """
    frame = costmap.grid()
    h, w = costmap.shape
    xy = np.array([point], np.float64)
    cell = frame.world_to_cell(xy)[0]
    r, c = int(cell[0]), int(cell[1])
    if not (0 <= r < h and 0 <= c < w):
        xmin, ymin = frame.cell_to_world(np.array([[-0.5, -0.5]]))[0]
        xmax, ymax = frame.cell_to_world(np.array([[h - 0.5, w - 0.5]]))[0]
        raise CollabslamError(
            f"{what} ({point[0]:g}, {point[1]:g}) lies outside the map "
            f"(x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f})"
        )
    ok = costmap.traversable
    if ok[r, c]:
        centre = frame.cell_to_world(np.array([[r, c]]))[0]
        return Snap(
            point,
            (r, c),
            (float(centre[0]), float(centre[1])),
            False,
            float(np.hypot(*(centre - xy[0]))),
        )
    reach = int(math.ceil(max_snap_m / costmap.resolution))
    r0, r1 = max(0, r - reach), min(h, r + reach + 1)
    c0, c1 = max(0, c - reach), min(w, c + reach + 1)
    rr, cc = np.nonzero(ok[r0:r1, c0:c1])
    if rr.size:
        cells = np.stack([rr + r0, cc + c0], axis=1)
        centres = frame.cell_to_world(cells)
        d = np.hypot(centres[:, 0] - xy[0, 0], centres[:, 1] - xy[0, 1])
        best = int(np.argmin(d))
        if d[best] <= max_snap_m:
            rc = (int(cells[best, 0]), int(cells[best, 1]))
            return Snap(
                point, rc, (float(centres[best, 0]), float(centres[best, 1])), True, float(d[best])
            )
    if not ok.any():
        if not (costmap.clearance_m > 0).any():
            blocks = "" if costmap.config.unknown.value == "allow" else ", and unknown cells block"
            raise CollabslamError(
                f"the map has no free cells (every cell is occupied or unknown{blocks}): "
                "nothing to plan on"
            )
        raise CollabslamError(
            f"the map has no cell where the robot fits (radius "
            f"{costmap.config.robot_radius_m:g} m): nothing to plan on"
        )
    raise CollabslamError(
        f"{what} ({point[0]:g}, {point[1]:g}) is inside an obstacle or its inflation, and no "
        f"cell where the robot fits lies within {max_snap_m:g} m"
    )


def segment_cost(cost: NDArray[np.float32], a: tuple[int, int], b: tuple[int, int]) -> float:
    """Cost in cells of driving straight from cell ``a`` to ``b``: length times one plus the
    mean cost of the cells touched; inf when it crosses a blocked cell."""
    return float(
        _astar.segment_cost(np.ascontiguousarray(cost, np.float32), a[0], a[1], b[0], b[1])
    )


def step_costs(cost: NDArray[np.float32], path: IntArray) -> FloatArray:
    """(N-1,) cell-unit A* step costs along a grid path."""
    if len(path) < 2:
        return np.zeros(0)
    d = np.abs(np.diff(path, axis=0))
    length = np.where(d.sum(axis=1) == 2, SQRT2, 1.0)
    return length * (1.0 + cost[path[1:, 0], path[1:, 1]].astype(np.float64))


def shortcut(cost: NDArray[np.float32], path: IntArray) -> IntArray:
    """Greedy line-of-sight shortcutting: from each kept vertex, extend a straight segment
    along the path for as long as it crosses only traversable cells and costs no more than
    the stretch of path it replaces (:func:`segment_cost`). Returns the kept vertices
    (K, 2), first and last included; the result is never costlier than ``path``."""
    if len(path) <= 2:
        return path.copy()
    cum = np.concatenate([[0.0], np.cumsum(step_costs(cost, path))])
    raw = _astar.shortcut(
        np.ascontiguousarray(cost, np.float32), np.ascontiguousarray(path, np.int64), cum
    )
    return path[np.frombuffer(raw, np.int64)]


# -- the planner ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PlanResult:
    """A planned path in the map frame.

    Attributes
    ----------
    path : (N, 2) float64 (x, y) metres, start to goal (cell centres; shortcut if asked).
    cells : (N, 2) int64 (row, col) of the same vertices.
    length_m : Euclidean length of ``path``.
    cost : A* cost of the grid path, metres (length weighted by ``1 + cost``).
    start, goal : :class:`Snap` records saying where each end ended up.
    expanded : nodes the search expanded.
    time_s : wall time of the search (snapping, A*, shortcutting), seconds.
    """

    path: FloatArray
    cells: IntArray
    length_m: float
    cost: float
    start: Snap
    goal: Snap
    expanded: int
    time_s: float

    def to_json(self) -> dict[str, object]:
        """``{"path", "length_m", "cost", "goal", "time_s"}`` plus snapping details."""
        return {
            "path": [[round(float(x), 4), round(float(y), 4)] for x, y in self.path],
            "length_m": self.length_m,
            "cost": self.cost,
            "goal": [self.goal.point[0], self.goal.point[1]],
            "time_s": self.time_s,
            "start": [self.start.point[0], self.start.point[1]],
            "start_snapped": self.start.snapped,
            "goal_snapped": self.goal.snapped,
            "expanded": self.expanded,
        }


def plan(
    costmap: Costmap,
    start: tuple[float, float],
    goal: tuple[float, float],
    *,
    smooth: bool = False,
    max_snap_m: float = 1.0,
) -> PlanResult:
    """Plan from ``start`` to ``goal`` (map-frame metres) on ``costmap``.

    Both ends snap to the nearest traversable cell within ``max_snap_m`` (``Snap.snapped``
    says which did). With ``smooth``, the grid path is shortcut by :func:`shortcut`.

    Raises
    ------
    CollabslamError
        an end outside the map, or with no traversable cell nearby.
    NoPathError
        when the goal is not reachable from the start.
    """
    t0 = time.perf_counter()
    s = snap(costmap, start, what="start", max_snap_m=max_snap_m)
    t = snap(costmap, goal, what="goal", max_snap_m=max_snap_m)
    cells, cost_cells, expanded = search(costmap.cost, s.cell, t.cell)
    if len(cells) == 0:
        raise NoPathError(
            f"no path from ({s.point[0]:.3f}, {s.point[1]:.3f}) to "
            f"({t.point[0]:.3f}, {t.point[1]:.3f}) for a robot of radius "
            f"{costmap.config.robot_radius_m:g} m"
        )
    if smooth:
        cells = shortcut(costmap.cost, cells)
    elapsed = time.perf_counter() - t0
    xy = costmap.grid().cell_to_world(cells)
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
    return PlanResult(xy, cells, length, cost_cells * costmap.resolution, s, t, expanded, elapsed)
