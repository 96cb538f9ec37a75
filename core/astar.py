"""A* on a costmap: 8-connected, octile heuristic, cost-aware, no corner cutting.

Reference: Hart, Nilsson & Raphael, "A Formal Basis for the Heuristic Determination of
Minimum Cost Paths", IEEE Trans. SSC 4(2), 1968. The octile distance is the exact shortest
8-connected distance on an empty grid, so it is admissible and consistent here.

Step cost from cell ``a`` to its neighbour ``b`` is ``length(a, b) * (1 + cost[b])`` in
cells (1 or sqrt 2), with ``cost`` the costmap's extra cost per metre (``inf`` = blocked).
A diagonal step is allowed only when both cells it passes between are traversable, so a
path never cuts a corner of an obstacle. :func:`plan` reports costs and lengths in metres.

The search kernel is numba-compiled with an array binary heap (lazy deletion);
:func:`search_reference` is the slow obvious version (``heapq``) that the tests compare it
with, and the tests also check optimality against an independent Dijkstra (scipy).
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.costmap import Costmap
from collabslam.errors import CollabslamError, NoPathError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SQRT2 = math.sqrt(2.0)
#: Neighbour offsets (drow, dcol): 4 orthogonal first, then 4 diagonal.
_DR = np.array([-1, 1, 0, 0, -1, -1, 1, 1], np.int64)
_DC = np.array([0, 0, -1, 1, -1, 1, -1, 1], np.int64)
_DL = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])
#: Ties in f are broken toward larger g (deeper nodes) by inflating h by this relative
#: amount; bounds suboptimality by the same factor and cuts expansions on open floors.
TIE_BREAK = 1e-7


@numba.njit(cache=True)
def _octile(r0: int, c0: int, r1: int, c1: int) -> float:
    dr = abs(r0 - r1)
    dc = abs(c0 - c1)
    lo = min(dr, dc)
    return float(dr + dc) + (1.4142135623730951 - 2.0) * lo


@numba.njit(cache=True)
def _heap_push(keys: FloatArray, vals: IntArray, size: int, key: float, val: int) -> int:
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        vals[parent], vals[i] = vals[i], vals[parent]
        i = parent
    return size + 1


@numba.njit(cache=True)
def _heap_pop(keys: FloatArray, vals: IntArray, size: int) -> int:
    """Remove the root (caller reads keys[0], vals[0] first); returns the new size."""
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[child], keys[i] = keys[i], keys[child]
        vals[child], vals[i] = vals[i], vals[child]
        i = child
    return size


@numba.njit(cache=True)
def _search(
    cost: NDArray[np.float32],
    start: int,
    goal: int,
    use_heuristic: bool,
    dr: IntArray,
    dc: IntArray,
    dl: FloatArray,
) -> tuple[FloatArray, IntArray, int]:
    """A* (or Dijkstra when ``goal < 0`` or not ``use_heuristic``) over a flat costmap.

    Returns (g, parent, expanded): g in cells (inf where not reached; with a goal, exact
    only on the closed set), parent flat index (-1 none).
    """
    h, w = cost.shape
    n = h * w
    flat = cost.ravel()
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    closed = np.zeros(n, np.bool_)
    cap = 1024
    keys = np.empty(cap)
    vals = np.empty(cap, np.int64)
    size = 0
    gr, gc = (goal // w, goal % w) if goal >= 0 else (0, 0)
    heur = use_heuristic and goal >= 0
    scale = 1.0 + TIE_BREAK
    g[start] = 0.0
    f0 = _octile(start // w, start % w, gr, gc) * scale if heur else 0.0
    size = _heap_push(keys, vals, size, f0, start)
    expanded = 0
    while size > 0:
        cur = vals[0]
        size = _heap_pop(keys, vals, size)
        if closed[cur]:
            continue
        closed[cur] = True
        expanded += 1
        if cur == goal:
            break
        r = cur // w
        c = cur % w
        gcur = g[cur]
        for k in range(8):
            nr = r + dr[k]
            nc = c + dc[k]
            if nr < 0 or nr >= h or nc < 0 or nc >= w:
                continue
            nxt = nr * w + nc
            cn = flat[nxt]
            if closed[nxt] or not math.isfinite(cn):
                continue
            if k >= 4 and not (math.isfinite(flat[r * w + nc]) and math.isfinite(flat[nr * w + c])):
                continue  # no corner cutting: both cells beside the diagonal must be free
            ng = gcur + dl[k] * (1.0 + cn)
            if ng < g[nxt]:
                g[nxt] = ng
                parent[nxt] = cur
                f = ng + (_octile(nr, nc, gr, gc) * scale if heur else 0.0)
                if size >= cap:
                    cap *= 2
                    nk = np.empty(cap)
                    nv = np.empty(cap, np.int64)
                    nk[:size] = keys[:size]
                    nv[:size] = vals[:size]
                    keys = nk
                    vals = nv
                size = _heap_push(keys, vals, size, f, nxt)
    return g, parent, expanded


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
    cost = np.ascontiguousarray(cost, dtype=np.float32)
    w = cost.shape[1]
    s = start[0] * w + start[1]
    t = goal[0] * w + goal[1]
    g, parent, expanded = _search(cost, s, t, True, _DR, _DC, _DL)
    if not math.isfinite(g[t]):
        return np.zeros((0, 2), np.int64), math.inf, int(expanded)
    return _backtrack(parent, t, w), float(g[t]), int(expanded)


def distance_field(cost: NDArray[np.float32], start: tuple[int, int]) -> FloatArray:
    """Dijkstra from ``start`` over the same graph as :func:`search`.

    Returns (H, W) float64 path cost in cell units from ``start`` (inf where unreachable).
    """
    cost = np.ascontiguousarray(cost, dtype=np.float32)
    w = cost.shape[1]
    g, _, _ = _search(cost, start[0] * w + start[1], -1, False, _DR, _DC, _DL)
    return g.reshape(cost.shape)


def _backtrack(parent: IntArray, goal: int, width: int) -> IntArray:
    chain = [goal]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    idx = np.array(chain[::-1], np.int64)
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
        for dr, dc, length in zip(_DR.tolist(), _DC.tolist(), _DL.tolist(), strict=True):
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
        raise CollabslamError(
            f"the map has no cell where the robot fits (radius "
            f"{costmap.config.robot_radius_m:g} m): nothing to plan on"
        )
    raise CollabslamError(
        f"{what} ({point[0]:g}, {point[1]:g}) is inside an obstacle or its inflation, and no "
        f"cell where the robot fits lies within {max_snap_m:g} m"
    )


@numba.njit(cache=True)
def _segment_cost(cost: NDArray[np.float32], r0: int, c0: int, r1: int, c1: int) -> float:
    """Cost (cells) of the straight segment between two cell centres, walking every cell it
    touches (supercover; a pass exactly through a corner touches both side cells); inf when
    any touched cell is blocked."""
    dr = r1 - r0
    dc = c1 - c0
    nr = abs(dr)
    nc = abs(dc)
    sr = 1 if dr > 0 else -1
    sc = 1 if dc > 0 else -1
    r = r0
    c = c0
    total = 0.0
    touched = 1
    acc = float(cost[r, c])
    if not math.isfinite(acc):
        return math.inf
    ir = 0
    ic = 0
    while ir < nr or ic < nc:
        # Compare (0.5 + ir) / nr with (0.5 + ic) / nc without division.
        decision = (1 + 2 * ir) * nc - (1 + 2 * ic) * nr
        if decision == 0:
            if not (math.isfinite(cost[r + sr, c]) and math.isfinite(cost[r, c + sc])):
                return math.inf
            r += sr
            c += sc
            ir += 1
            ic += 1
        elif decision < 0:
            r += sr
            ir += 1
        else:
            c += sc
            ic += 1
        v = float(cost[r, c])
        if not math.isfinite(v):
            return math.inf
        acc += v
        touched += 1
    length = math.hypot(dr, dc)
    total = length * (1.0 + acc / touched)
    return total


def segment_cost(cost: NDArray[np.float32], a: tuple[int, int], b: tuple[int, int]) -> float:
    """Cost in cells of driving straight from cell ``a`` to ``b``: length times one plus the
    mean cost of the cells touched; inf when it crosses a blocked cell."""
    return float(_segment_cost(np.ascontiguousarray(cost, np.float32), a[0], a[1], b[0], b[1]))


def step_costs(cost: NDArray[np.float32], path: IntArray) -> FloatArray:
    """(N-1,) cell-unit A* step costs along a grid path."""
    if len(path) < 2:
        return np.zeros(0)
    d = np.abs(np.diff(path, axis=0))
    length = np.where(d.sum(axis=1) == 2, SQRT2, 1.0)
    return length * (1.0 + cost[path[1:, 0], path[1:, 1]].astype(np.float64))


def shortcut(cost: NDArray[np.float32], path: IntArray) -> IntArray:
    """Greedy line-of-sight shortcutting: from each kept vertex jump to the farthest later
    vertex whose straight segment crosses only traversable cells and costs no more than the
    stretch of path it replaces. Returns the kept vertices (K, 2), first and last included."""
    if len(path) <= 2:
        return path.copy()
    cum = np.concatenate([[0.0], np.cumsum(step_costs(cost, path))])
    cost32 = np.ascontiguousarray(cost, np.float32)
    keep = [0]
    i = 0
    n = len(path)
    while i < n - 1:
        j = n - 1
        while j > i + 1:
            seg = _segment_cost(cost32, path[i, 0], path[i, 1], path[j, 0], path[j, 1])
            if seg <= cum[j] - cum[i] + 1e-9:
                break
            j -= 1
        keep.append(j)
        i = j
    return path[keep]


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
