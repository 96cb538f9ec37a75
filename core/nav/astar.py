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

The search kernel is numba-compiled with an array 4-ary heap (lazy deletion) on a grid
padded with one ring of blocked cells;
:func:`search_reference` is the slow obvious version (``heapq``) that the tests compare it
with, and the tests also check optimality against an independent Dijkstra (scipy).
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError, NoPathError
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


@numba.njit(cache=True, inline="always")
def _sift_down(heap: NDArray[np.uint64], size: int, key: np.uint64) -> None:
    """Put ``key`` at the root of the 4-ary min-heap ``heap[:size]`` (replacing the root)
    and sift it down to its place."""
    i = 0
    while True:
        child = 4 * i + 1
        if child >= size:
            break
        best = child
        bkey = heap[child]
        end = min(child + 4, size)
        for c in range(child + 1, end):
            if heap[c] < bkey:
                bkey = heap[c]
                best = c
        if key <= bkey:
            break
        heap[i] = bkey
        i = best
    if size > 0:
        heap[i] = key


@numba.njit(cache=True)
def _goal_rings(padded: NDArray[np.float32], gr: int, gc: int) -> FloatArray:
    """Lower bounds on the extra cost of reaching the goal, by Chebyshev ring.

    A path from a cell ``D`` rings (Chebyshev distance) from the goal enters a cell of every
    ring ``D - 1, ..., 0`` with a step at least one cell long, so beyond the octile
    distance it pays at least ``sum(c_min(k) for k < D)``, with ``c_min(k)`` the smallest
    cost of a traversable cell on ring ``k``. Returns those sums ``S[D]`` for ``D`` up to
    the first ring holding a zero-cost cell (at most :data:`MAX_RINGS`); farther cells use
    the last entry. Adding ``S[D]`` to the octile distance keeps the heuristic admissible and
    consistent (a step changes ``D`` by at most one and ``S[D] - S[D - 1] = c_min(D - 1)``
    is at most the cost of the cell it enters), and lifts it over the goal's cost band.
    """
    h, w = padded.shape
    sums = np.zeros(MAX_RINGS + 1)
    total = 0.0
    for k in range(MAX_RINGS):
        best = np.inf
        for r in range(max(gr - k, 0), min(gr + k, h - 1) + 1):
            on_edge = r == gr - k or r == gr + k
            step = 1 if on_edge else 2 * k
            c = gc - k
            while c <= gc + k:
                if 0 <= c < w:
                    v = padded[r, c]
                    if v < best:
                        best = v
                c += step if step > 0 else 1
        if not best > 0.0 or best == np.inf:  # a free cell, or a ring with nothing open
            return sums[: k + 1].copy()
        total += best
        sums[k + 1] = total
    return sums


@numba.njit(cache=True)
def _search(
    padded: NDArray[np.float32],
    start: int,
    goal: int,
    use_heuristic: bool,
    g: FloatArray,
    parent: NDArray[np.int32],
    stamp: NDArray[np.uint32],
    gen: int,
) -> int:
    """A* (Dijkstra when ``goal < 0`` or not ``use_heuristic``) over a costmap padded with
    one ring of ``inf`` cells (so no bounds checks); indices are flat in the padded grid.

    ``g``, ``parent`` and ``stamp`` are reused work arrays (padded size) that are never
    cleared: a cell's ``g`` and ``parent`` count only when ``stamp == gen`` (reached this
    call, open) or ``gen + 1`` (closed). The open set is an array 4-ary heap with lazy
    deletion (a cell may be pushed again with a better f; stale entries are skipped when
    popped). Each entry is one uint64: the float32 bit pattern of f (monotonic for f >= 0)
    above the 32-bit cell index, so a comparison is one integer compare. g stays float64;
    only the queue order is rounded to float32 (relative 6e-8).

    Returns the number of cells expanded.
    """
    w = padded.shape[1]
    flat = padded.ravel()
    closed_mark = np.uint32(gen + 1)
    open_mark = np.uint32(gen)
    # 4 orthogonal steps, then 4 diagonal ones with the two orthogonal steps beside them
    offs = np.array([-w, w, -1, 1, -w - 1, -w + 1, w - 1, w + 1], np.int64)
    drow = np.array([-1, 1, 0, 0, -1, -1, 1, 1], np.int64)
    dcol = np.array([0, 0, -1, 1, -1, 1, -1, 1], np.int64)
    side_a = np.array([0, 0, 0, 0, 0, 0, 1, 1], np.int64)
    side_b = np.array([0, 0, 0, 0, 2, 3, 2, 3], np.int64)
    length = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])
    ok = np.zeros(4, np.bool_)
    heur = use_heuristic and goal >= 0
    gr = goal // w if goal >= 0 else 0
    gc = goal - gr * w if goal >= 0 else 0
    rings = _goal_rings(padded, gr, gc) if heur else np.zeros(1)
    last_ring = rings.size - 1
    scale = 1.0 + TIE_BREAK
    low = np.uint64(0xFFFFFFFF)
    shift = np.uint64(32)
    f32 = np.zeros(1, np.float32)
    f32_bits = f32.view(np.uint32)
    cap = 1 << 16
    heap = np.empty(cap, np.uint64)
    g[start] = 0.0
    parent[start] = -1
    stamp[start] = open_mark
    heap[0] = np.uint64(start)
    size = 1
    expanded = 0
    while size > 0:
        cur = np.int64(heap[0] & low)
        if stamp[cur] == closed_mark:  # a stale entry: pop it
            size -= 1
            _sift_down(heap, size, heap[size])
            continue
        stamp[cur] = closed_mark
        expanded += 1
        if cur == goal:
            break
        # The root stays in place until the first push of this expansion overwrites it
        # (one sift-down of a key close to the minimum, which stops near the top, instead of
        # a pop that sifts the last leaf all the way down plus a push).
        root_free = True
        gcur = g[cur]
        rcur = cur // w
        ccur = cur - rcur * w
        for k in range(8):
            nxt = cur + offs[k]
            cn = flat[nxt]
            if k < 4:
                ok[k] = cn != np.inf
            elif not (ok[side_a[k]] and ok[side_b[k]]):
                continue  # no corner cutting: both cells beside the diagonal must be free
            if cn == np.inf:
                continue
            sn = stamp[nxt]
            if sn == closed_mark:
                continue
            ng = gcur + length[k] * (1.0 + cn)
            if sn == open_mark and ng >= g[nxt]:
                continue
            g[nxt] = ng
            parent[nxt] = cur
            stamp[nxt] = open_mark
            f = ng
            if heur:
                dr = abs(rcur + drow[k] - gr)
                dc = abs(ccur + dcol[k] - gc)
                octile = (dr + dc) + (SQRT2 - 2.0) * min(dr, dc)
                f += (octile + rings[min(max(dr, dc), last_ring)]) * scale
            f32[0] = f
            key = (np.uint64(f32_bits[0]) << shift) | np.uint64(nxt)
            if root_free:
                root_free = False
                _sift_down(heap, size, key)
                continue
            if size >= cap:
                cap *= 2
                grown = np.empty(cap, np.uint64)
                grown[:size] = heap[:size]
                heap = grown
            j = size  # push: sift the hole up
            size += 1
            while j > 0:
                p = (j - 1) >> 2
                if heap[p] <= key:
                    break
                heap[j] = heap[p]
                j = p
            heap[j] = key
        if root_free:  # nothing pushed: pop the expanded cell
            size -= 1
            _sift_down(heap, size, heap[size])
    return expanded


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
            _search(self.padded, start, goal, heur, self.g, self.parent, self.stamp, self.gen)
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
    cost grid, by Chebyshev ring (see the kernel's docstring): entry ``D`` bounds the cost
    band a path from ``D`` rings away must cross; cells farther than the last entry use it.

    >>> cost = np.zeros((5, 5), np.float32)
    >>> cost[1:4, 1:4] = 2.0  # a band around the goal, free beyond it
    >>> goal_ring_bounds(cost, (2, 2)).tolist()
    [0.0, 2.0, 4.0]
    """
    padded = np.pad(np.asarray(cost, np.float32), 1, constant_values=np.inf)
    return np.asarray(_goal_rings(padded, goal[0] + 1, goal[1] + 1), np.float64)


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
    ws = workspace((h, w))
    ws.run(cost, (start[0] + 1) * (w + 2) + start[1] + 1, -1, False)
    reached = (ws.stamp == ws.gen + 1).reshape(h + 2, w + 2)[1:-1, 1:-1]
    return np.where(reached, ws.g.reshape(h + 2, w + 2)[1:-1, 1:-1], np.inf)


@numba.njit(cache=True)
def _chain(parent: NDArray[np.int32], goal: int) -> IntArray:
    n = 1
    cur = goal
    while parent[cur] >= 0:
        cur = parent[cur]
        n += 1
    out = np.empty(n, np.int64)
    cur = goal
    for i in range(n - 1, -1, -1):
        out[i] = cur
        cur = parent[cur]
    return out


def _backtrack(parent: NDArray[np.int32], goal: int, width: int) -> IntArray:
    idx = _chain(parent, goal)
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


@numba.njit(cache=True)
def _shortcut_kernel(cost: NDArray[np.float32], path: IntArray, cum: FloatArray) -> IntArray:
    n = path.shape[0]
    keep = np.empty(n, np.int64)
    keep[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n:
            seg = _segment_cost(cost, path[i, 0], path[i, 1], path[j + 1, 0], path[j + 1, 1])
            if seg > cum[j + 1] - cum[i] + 1e-9:
                break
            j += 1
        keep[m] = j
        m += 1
        i = j
    return keep[:m]


def shortcut(cost: NDArray[np.float32], path: IntArray) -> IntArray:
    """Greedy line-of-sight shortcutting: from each kept vertex, extend a straight segment
    along the path for as long as it crosses only traversable cells and costs no more than
    the stretch of path it replaces (:func:`segment_cost`). Returns the kept vertices
    (K, 2), first and last included; the result is never costlier than ``path``."""
    if len(path) <= 2:
        return path.copy()
    cum = np.concatenate([[0.0], np.cumsum(step_costs(cost, path))])
    keep = _shortcut_kernel(
        np.ascontiguousarray(cost, np.float32), np.ascontiguousarray(path, np.int64), cum
    )
    return path[keep]


# -- the planner ---------------------------------------------------------------------------


def warm_up() -> None:
    """Load (or compile) the numba kernels on a tiny grid, so ``time_s`` measures the
    algorithm and not numba's one-time start-up (about a second per process)."""
    tiny = np.zeros((3, 3), np.float32)
    search(tiny, (0, 0), (2, 2))
    shortcut(tiny, np.array([[0, 0], [1, 1], [2, 2]], np.int64))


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
    time_s : wall time of the search (snapping, A*, shortcutting), seconds, after numba's
        one-time start-up (:func:`warm_up`).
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
    warm_up()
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
