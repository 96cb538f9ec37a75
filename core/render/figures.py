"""Still pictures other commands write: ``merge --overlay`` and ``plan --png``.

Both are drawn with :mod:`collabslam.render.draw`. :func:`merge_overlay_png` gives the same
bytes as the merge package's original overlay (the maps in the first map's cell lattice, one
pixel per cell), so ``merge --overlay`` output did not change when it moved here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import RenderError
from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.render import draw

if TYPE_CHECKING:  # only its attributes are read; render does not depend on nav at run time
    from collabslam.nav.costmap import Costmap

FloatArray = NDArray[np.float64]

#: Wall colours (RGB) of the merge overlay, in map order.
OVERLAY_COLOURS: tuple[draw.RGB, ...] = (
    (31, 119, 180),
    (230, 85, 13),
    (44, 160, 44),
    (148, 103, 189),
    (214, 39, 40),
    (140, 86, 75),
)
#: Refuse overlays larger than this many cells (the merge's own limit on a fused grid).
MAX_OVERLAY_CELLS = 200_000_000

_C_UNKNOWN, _C_FREE, _C_OCC = 0, 1, 2


@dataclass(frozen=True, slots=True)
class _Lattice:
    """A cell lattice: nav layout, lower-left corner of cell (0, 0) at world ``origin``."""

    origin: Pose2D
    res: float
    shape: tuple[int, int]


def _classes(grid: OccupancyGrid) -> NDArray[np.uint8]:
    out = np.zeros(grid.shape, np.uint8)
    out[grid.free] = _C_FREE
    out[grid.occupied] = _C_OCC
    return out


def _overlay_lattice(
    grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2D | None]
) -> _Lattice:
    """The first map's lattice, extended to hold the known part of every placed map."""
    base = grids[0]
    pts = []
    for g, t in zip(grids, transforms, strict=True):
        if t is None:
            continue
        bbox = g.known_bbox() or (0, 0, g.height - 1, g.width - 1)
        pts.append(apply(t, g.block_corners(*bbox)))
    if not pts:
        raise RenderError("no map has a transform; there is nothing to draw")
    cells = base.world_to_cell_float(np.concatenate(pts))
    rmin, cmin = np.floor(cells.min(axis=0)).astype(np.int64)
    rmax, cmax = np.ceil(cells.max(axis=0)).astype(np.int64)
    h, w = int(rmax - rmin), int(cmax - cmin)
    if h * w > MAX_OVERLAY_CELLS:
        raise RenderError(
            f"the overlay would be {w} x {h} cells ({h * w / 1e6:.0f} MB); "
            f"refusing above {MAX_OVERLAY_CELLS / 1e6:.0f} M cells"
        )
    res = base.resolution
    origin = compose(base.origin, Pose2D(float(cmin) * res, float(rmin) * res, 0.0))
    return _Lattice(origin, res, (h, w))


def _lattice_matrix(out: _Lattice, g: OccupancyGrid, t_out_g: Pose2D) -> FloatArray:
    """2x3 inverse map for cv2.warpAffine: output cell (col, row) -> source cell of g (both
    nav layout). Same arithmetic as the merge package's fused-frame warp, so pixels match."""
    hmat = compose(compose(invert(g.origin), invert(t_out_g)), out.origin).as_matrix()
    r = hmat[:2, :2] * (out.res / g.resolution)
    off = (hmat[:2, :2] @ np.array([0.5 * out.res, 0.5 * out.res]) + hmat[:2, 2]) / g.resolution
    return np.hstack([r, (off - 0.5).reshape(2, 1)])


def _placed_classes(g: OccupancyGrid, t: Pose2D, out: _Lattice) -> NDArray[np.uint8]:
    cls = _classes(g)
    scale = g.resolution / out.res
    if scale < 1.0:  # finer than the lattice: keep thin walls through the shrink
        k = math.ceil(1.0 / scale)
        occ = cv2.dilate((cls == _C_OCC).astype(np.uint8), np.ones((k, k), np.uint8), anchor=(0, 0))
        cls = cls.copy()
        cls[occ > 0] = _C_OCC
    m = _lattice_matrix(out, g, t)
    return np.asarray(
        cv2.warpAffine(
            cls,
            m,
            (out.shape[1], out.shape[0]),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=_C_UNKNOWN,
        ),
        dtype=np.uint8,
    )


def merge_overlay(
    grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2D | None]
) -> tuple[draw.Image, draw.PixelFrame]:
    """The merge overlay as an RGB image (row 0 at the top) and its world frame.

    Every placed map (``transforms[k]``: map k's frame into the first map's frame; None
    leaves map k out) in the first map's cell lattice, one pixel per cell: free space white,
    unknown grey (205). The first map's walls are drawn one cell wide in blue on top; the
    other maps' walls three cells wide underneath (orange, green, ...), so a right merge
    shows blue lines with orange edges and a wrong one lines of separate colours.
    """
    lattice = _overlay_lattice(grids, transforms)
    img = np.full((*lattice.shape, 3), 205, np.uint8)
    placed = [
        (k, _placed_classes(g, t, lattice))
        for k, (g, t) in enumerate(zip(grids, transforms, strict=True))
        if t is not None
    ]
    for _, cls in placed:
        img[cls == _C_FREE] = 255
    grow = np.ones((3, 3), np.uint8)
    for k, cls in reversed(placed):
        wall = (cls == _C_OCC).astype(np.uint8)
        if k > 0:
            wall = cv2.dilate(wall, grow)
        img[wall > 0] = OVERLAY_COLOURS[k % len(OVERLAY_COLOURS)]
    h, w = lattice.shape
    return np.ascontiguousarray(img[::-1]), draw.PixelFrame(lattice.origin, lattice.res, w, h)


def merge_overlay_png(grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2D | None]) -> bytes:
    """PNG bytes of :func:`merge_overlay` (what ``merge --overlay`` writes)."""
    img, _ = merge_overlay(grids, transforms)
    return draw.encode_png(img)


# -- plan --------------------------------------------------------------------------------------
#: The plan picture is scaled up by a whole number of pixels per cell until its longer side
#: reaches this (small maps are unreadable at one pixel per cell), at most :data:`_MAX_SCALE`.
PLAN_MIN_SIDE_PX = 800
_MAX_SCALE = 8

START_COLOUR: draw.RGB = (0, 150, 0)
GOAL_COLOUR: draw.RGB = (200, 30, 30)
PATH_COLOUR: draw.RGB = (30, 60, 230)
FRONTIER_COLOUR: draw.RGB = (240, 140, 0)


def plan_scale(grid: OccupancyGrid) -> int:
    """Pixels per cell of the plan picture."""
    side = max(grid.width, grid.height)
    return int(min(_MAX_SCALE, max(1, math.ceil(PLAN_MIN_SIDE_PX / side))))


def costmap_cells(grid: OccupancyGrid, costmap: Costmap) -> NDArray[np.uint8]:
    """(H, W, 3) RGB per cell, nav layout: free white, unknown grey, occupied black; free
    cells where the robot does not fit tinted red, the cost band shading toward orange."""
    img = np.empty((*grid.shape, 3), np.uint8)
    img[...] = draw.WHITE
    img[grid.unknown] = (160, 160, 160)
    img[~costmap.traversable & grid.free] = (240, 170, 170)
    band = np.isfinite(costmap.cost) & (costmap.cost > 0)
    if band.any():
        level = np.clip(costmap.cost[band] / max(costmap.config.band_cost, 1e-6), 0.0, 1.0)
        img[band] = np.stack(
            [np.full_like(level, 255), 255 - 90 * level, 255 - 200 * level], axis=1
        ).astype(np.uint8)
    img[grid.occupied] = draw.BLACK
    return img


def plan_picture(
    grid: OccupancyGrid,
    costmap: Costmap,
    path: FloatArray,
    *,
    start: tuple[float, float],
    goal: tuple[float, float],
    frontiers: Sequence[tuple[float, float]] = (),
    caption: Sequence[str] = (),
    scale: int | None = None,
) -> tuple[draw.Image, draw.PixelFrame]:
    """The picture ``plan --png`` writes, with its world frame.

    The map and costmap (:func:`costmap_cells`) at ``scale`` pixels per cell (default
    :func:`plan_scale`), the path (world (N, 2) metres) in blue, the start as a green dot,
    the goal as a red diamond, candidate frontier goals as orange crosses, and a legend box
    with the ``caption`` lines.
    """
    k = plan_scale(grid) if scale is None else scale
    frame = draw.PixelFrame.of_grid(grid, k)
    img = draw.warp_cells(costmap_cells(grid, costmap), grid.origin, grid.resolution, frame)
    r = max(3.0, 1.5 * k)
    if frontiers:
        draw.draw_markers(
            img, frame, np.asarray(frontiers, float), FRONTIER_COLOUR,
            kind=draw.Marker.CROSS, size_px=r, thickness=max(1, k // 3),
        )  # fmt: skip
    draw.draw_polyline(img, frame, path, PATH_COLOUR, thickness=max(1, k // 2))
    draw.draw_markers(img, frame, np.array([start]), START_COLOUR, size_px=r, outline=draw.DARK)
    draw.draw_markers(
        img, frame, np.array([goal]), GOAL_COLOUR, kind=draw.Marker.DIAMOND,
        size_px=r + 1, outline=draw.DARK,
    )  # fmt: skip
    entries = [draw.LegendEntry(line) for line in caption]
    entries += [
        draw.LegendEntry("path", PATH_COLOUR, draw.Swatch.LINE),
        draw.LegendEntry(f"start ({start[0]:.2f}, {start[1]:.2f})", START_COLOUR, draw.Swatch.BOX),
        draw.LegendEntry(f"goal ({goal[0]:.2f}, {goal[1]:.2f})", GOAL_COLOUR, draw.Swatch.BOX),
    ]
    if frontiers:
        entries.append(
            draw.LegendEntry(
                f"frontier goals ({len(frontiers)})", FRONTIER_COLOUR, draw.Swatch.MARKER
            )
        )
    font = max(0.35, min(0.6, frame.height / 1200))
    if frame.width >= 200 and frame.height >= 120:
        draw.draw_legend(img, entries, scale=font, alpha=0.8)
    return img, frame


def plan_png(
    grid: OccupancyGrid,
    costmap: Costmap,
    path: FloatArray,
    *,
    start: tuple[float, float],
    goal: tuple[float, float],
    frontiers: Sequence[tuple[float, float]] = (),
    caption: Sequence[str] = (),
) -> bytes:
    """PNG bytes of :func:`plan_picture`."""
    img, _ = plan_picture(
        grid, costmap, path, start=start, goal=goal, frontiers=frontiers, caption=caption
    )
    return draw.encode_png(img)
