"""Still pictures other commands write: ``merge --overlay`` and ``plan --png``.

Both are drawn with :mod:`collabslam.render.draw`. :func:`merge_overlay_png` gives the same
bytes as the merge package's original overlay (the maps in the first map's cell lattice, one
pixel per cell), so ``merge --overlay`` output did not change when it moved here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MergeError, RenderError
from collabslam.geometry import Pose2D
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

_C_FREE, _C_OCC = 1, 2  # the merge's class image values (collabslam.merge.types)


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
    # the merge's own lattice and warp (imported here: plan's pictures need no merge code)
    from collabslam.merge.fusion import fused_frame, warped_classes

    if all(t is None for t in transforms):
        raise RenderError("no map has a transform; there is nothing to draw")
    try:
        lattice = fused_frame(grids, transforms, max_cells=MAX_OVERLAY_CELLS, what="the overlay")
    except MergeError as e:
        raise RenderError(str(e)) from None
    img = np.full((*lattice.shape, 3), 205, np.uint8)
    placed = [
        (k, warped_classes(g, t, lattice))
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
