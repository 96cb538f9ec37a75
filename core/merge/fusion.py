"""n maps: every pair merged, a spanning tree of the confident pairs, the fused grid and
the overlay picture.

:func:`merge_maps` merges every pair with the chosen method (hints between those two
robots included), chains the transforms of a maximum spanning tree over the confident
pairs (weighted by score, Kruskal) into the first map's frame, and fuses the placed maps:
known beats unknown; where maps disagree the majority wins and a tie goes to occupied (a
wall wrongly kept costs a detour; a wall wrongly erased sends a robot into it). Warps
never invent cells (:func:`collabslam.merge.prepare.warp_classes`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.io.hints import Detection, pair_hints, robots_named
from collabslam.merge.methods import MergeMethod
from collabslam.merge.pair import load_kernels
from collabslam.merge.prepare import classes, shrink_safe, warp_classes
from collabslam.merge.registry import PAIR_METHODS
from collabslam.merge.types import (
    C_FREE,
    C_OCC,
    U8,
    MergeResult,
    PairEdge,
    SearchConfig,
    Thresholds,
)

#: The fused grid is refused above this many cells (int8: 1 byte/cell, plus 3 temporaries).
MAX_FUSED_CELLS = 200_000_000


def merge_maps(
    grids: Sequence[OccupancyGrid],
    *,
    names: Sequence[str] | None = None,
    hints: Sequence[Detection] = (),
    hint_max_dt: float = 0.5,
    method: MergeMethod = MergeMethod.HOUGH,
    search: SearchConfig = SearchConfig(),
    thresholds: Thresholds = Thresholds(),
    labels: Sequence[str] | None = None,
    fused: bool = True,
) -> MergeResult:
    """Merge n >= 2 maps into the first one's frame.

    Every pair is searched with ``method`` (:data:`~collabslam.merge.registry.PAIR_METHODS`;
    ``search`` and ``thresholds`` go to every pair); a maximum spanning tree over the
    confident pairs, weighted by score, chains the transforms to map 0; the maps so placed
    are fused (:func:`fuse`). ``names`` match maps to robots in ``hints`` (default
    ``robot_0``, ``robot_1``, ...); ``labels`` name the maps in error messages (e.g. file
    paths); detections closer than ``hint_max_dt`` seconds pair up (equation 4).
    ``fused=False`` skips the fused grid (``grid`` is None): a caller that only reports
    the transforms need not pay for it (``collabslam merge`` without ``-o``).

    Detections naming robots that are not among ``names`` are skipped and reported in
    ``warnings``; a hints list in which no detection names two of the maps is an error.
    """
    n = len(grids)
    if n < 2:
        raise MergeError(f"merging needs at least two maps, got {n}")
    names = tuple(names) if names is not None else tuple(f"robot_{k}" for k in range(n))
    if len(names) != n:
        raise MergeError(f"{len(names)} names for {n} maps")
    if len(set(names)) != n:
        raise MergeError(f"map names must be distinct, got {', '.join(names)}")
    labels = tuple(labels) if labels is not None else names
    warnings: list[str] = []
    if hints:
        stray = sorted(robots_named(hints) - set(names))
        usable = [d for d in hints if d.detector in names and d.target in names]
        if not usable:
            raise MergeError(
                f"no detection in the hints names two of the maps' robots "
                f"({', '.join(names)}); it names {', '.join(sorted(robots_named(hints)))}"
            )
        if stray:
            warnings.append(
                f"hints: skipped detections of robots not among the maps: {', '.join(stray)}"
            )
        hints = usable
    merge_pair = PAIR_METHODS[method]
    load_kernels()
    start = time.perf_counter()
    edges = []
    for i in range(n):
        for j in range(i + 1, n):
            ph = pair_hints(hints, names[i], names[j], max_dt=hint_max_dt)
            r = merge_pair(
                grids[i],
                grids[j],
                search=search,
                thresholds=thresholds,
                hints=ph.transforms,
                anchors=ph.anchors,
                labels=(labels[i], labels[j]),
            )
            edges.append(PairEdge(i, j, r))
    tree = spanning_tree(n, edges)
    transforms = chain(n, edges, tree)
    confident = all(t is not None for t in transforms)
    grid = fuse(grids, transforms) if confident and fused else None
    return MergeResult(
        names,
        tuple(transforms),
        tuple(edges),
        tuple(tree),
        grid,
        confident,
        time.perf_counter() - start,
        tuple(warnings),
    )


def spanning_tree(n: int, edges: Sequence[PairEdge]) -> list[tuple[int, int]]:
    """Maximum spanning forest over confident edges, weighted by score (Kruskal)."""
    parent = list(range(n))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    tree = []
    for e in sorted((e for e in edges if e.result.confident), key=lambda e: -e.result.score):
        ri, rj = find(e.i), find(e.j)
        if ri != rj:
            parent[ri] = rj
            tree.append((e.i, e.j))
    return tree


def chain(
    n: int, edges: Sequence[PairEdge], tree: Sequence[tuple[int, int]]
) -> list[Pose2D | None]:
    """``T_0k`` for every map by composition along the tree; None for maps not joined."""
    by = {(e.i, e.j): e.result.transform for e in edges}
    out: list[Pose2D | None] = [None] * n
    out[0] = Pose2D()
    frontier = [0]
    while frontier:
        k = frontier.pop()
        tk = out[k]
        if tk is None:  # only placed maps enter the frontier
            continue
        for i, j in tree:
            if i == k and out[j] is None:
                out[j] = compose(tk, by[(i, j)])
                frontier.append(j)
            elif j == k and out[i] is None:
                out[i] = compose(tk, invert(by[(i, j)]))
                frontier.append(i)
    return out


def _to_frame_matrix(
    out_origin: Pose2D, out_res: float, g: OccupancyGrid, t0g: Pose2D
) -> NDArray[np.float64]:
    """2x3 inverse map for cv2.warpAffine: output pixel (col, row) -> source pixel of g."""
    hmat = compose(compose(invert(g.origin), invert(t0g)), out_origin).as_matrix()
    r = hmat[:2, :2] * (out_res / g.resolution)
    off = (hmat[:2, :2] @ np.array([0.5 * out_res, 0.5 * out_res]) + hmat[:2, 2]) / g.resolution
    return np.hstack([r, (off - 0.5).reshape(2, 1)])


@dataclass(frozen=True, slots=True)
class FusedFrame:
    """A cell lattice in the first map's frame: nav layout, the lower-left corner of cell
    (0, 0) at ``origin``, ``res`` metres per cell, ``shape`` (rows, cols)."""

    origin: Pose2D
    res: float
    shape: tuple[int, int]


def fused_frame(
    grids: Sequence[OccupancyGrid],
    transforms: Sequence[Pose2D | None],
    *,
    max_cells: int = MAX_FUSED_CELLS,
    what: str = "the merged grid",
) -> FusedFrame:
    """The first map's lattice, extended to hold the known part of every placed map
    (``transforms[k]``: map k into the first map's frame; None leaves map k out). Used by
    :func:`fuse` and by the merge overlay picture (:mod:`collabslam.render.figures`), so
    the two line up cell for cell. Refuses (MergeError) above ``max_cells`` cells."""
    base = grids[0]
    res = base.resolution
    pts = []
    for g, t in zip(grids, transforms, strict=True):
        if t is None:
            continue
        bbox = g.known_bbox() or (0, 0, g.height - 1, g.width - 1)
        pts.append(apply(t, g.block_corners(*bbox)))
    if not pts:
        raise MergeError("no map has a transform")
    cells = base.world_to_cell_float(np.concatenate(pts))  # (row, col) in the first grid
    rmin, cmin = np.floor(cells.min(axis=0)).astype(np.int64)
    rmax, cmax = np.ceil(cells.max(axis=0)).astype(np.int64)
    h, w = int(rmax - rmin), int(cmax - cmin)
    if h * w > max_cells:
        raise MergeError(
            f"{what} would be {w} x {h} cells ({h * w / 1e6:.0f} MB); "
            f"refusing above {max_cells / 1e6:.0f} M cells"
        )
    origin = compose(base.origin, Pose2D(float(cmin) * res, float(rmin) * res, 0.0))
    return FusedFrame(origin, res, (h, w))


def warped_classes(g: OccupancyGrid, t: Pose2D, frame: FusedFrame) -> U8:
    """Map g's class image (0 unknown, 1 free, 2 occupied) placed by ``t`` in ``frame``:
    nearest neighbour, thin walls kept through a shrink, unknown outside g."""
    cls = classes(g)
    scale = g.resolution / frame.res
    if scale < 1.0:
        cls = shrink_safe(cls, scale)
    return warp_classes(cls, _to_frame_matrix(frame.origin, frame.res, g, t), frame.shape)


def vote(occ: NDArray[np.uint8], free: NDArray[np.uint8], ties: str) -> NDArray[np.int8]:
    """The fused cells from the counts of maps that see each cell occupied and free: known
    beats unknown, the majority wins, a tie goes to ``ties`` (see :func:`fuse`)."""
    data = np.full(occ.shape, UNKNOWN, np.int8)
    if ties == "occupied":
        data[free > occ] = FREE
        data[(occ > 0) & (occ >= free)] = OCCUPIED
    else:
        data[occ > free] = OCCUPIED
        data[(free > 0) & (free >= occ)] = FREE
    return data


def fuse(
    grids: Sequence[OccupancyGrid],
    transforms: Sequence[Pose2D | None],
    *,
    ties: Literal["occupied", "free"] = "occupied",
) -> OccupancyGrid:
    """One grid in the first map's frame and resolution from every map with a transform.

    Known beats unknown. Where maps disagree, the majority wins and a tie goes to
    ``ties``: occupied by default (a map to plan on: a wall wrongly kept costs a detour,
    one wrongly erased sends a robot into it); ``"free"`` for the best estimate of the
    world (a beam crossed the cell in one map; the other's hit cell straddles a wall face
    that a small misalignment moved by a cell, which thickens every wall seen twice).
    """
    if ties not in ("occupied", "free"):
        raise ValueError(f"ties must be 'occupied' or 'free', got {ties!r}")
    frame = fused_frame(grids, transforms)
    placed = [(g, t) for g, t in zip(grids, transforms, strict=True) if t is not None]
    n = len(placed)
    if (n + 1) ** 2 > 256:  # the counts do not fit one byte's code: count them apart
        occ = np.zeros(frame.shape, np.uint8)
        free = np.zeros(frame.shape, np.uint8)
        for g, t in placed:
            w = warped_classes(g, t, frame)
            occ += w == C_OCC
            free += w == C_FREE
        return OccupancyGrid(vote(occ, free, ties), frame.res, frame.origin)
    # code = occupied count * (n + 1) + free count of every cell (at most n * (n + 1)),
    # added map by map through a lookup table, and the vote looked up by code: the same
    # grid as counting apart (tests: fusion.vote), without four full-size temporaries
    # per map
    per_map = np.zeros(256, np.uint8)
    per_map[C_OCC], per_map[C_FREE] = n + 1, 1
    code = np.zeros(frame.shape, np.uint8)
    for g, t in placed:
        code += np.asarray(cv2.LUT(warped_classes(g, t, frame), per_map), dtype=np.uint8)
    counts = np.arange(256)
    votes = vote(
        (counts // (n + 1)).astype(np.uint8), (counts % (n + 1)).astype(np.uint8), ties
    ).view(np.uint8)
    data = np.asarray(cv2.LUT(code, votes)).view(np.int8)
    return OccupancyGrid(data, frame.res, frame.origin)
