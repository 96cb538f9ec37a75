"""The drawing module: a world <-> pixel frame and the shapes every picture is made of.

Images are RGB ``uint8`` arrays of shape ``(H, W, 3)`` with row 0 at the **top**, as in
image files; they become BGR only when encoded (:func:`encode_png`). Maps in memory keep
nav_msgs layout (row 0 = lowest y, :mod:`collabslam.grid`); :func:`warp_cells` is the one
place where a map's cells are turned into pixels of a frame.

A :class:`PixelFrame` places an image in the world: ``origin`` is the world pose of the
image's lower-left corner and ``resolution`` the metres per pixel, exactly like a map's YAML.
Continuous pixel coordinates ``(u, v)`` run right and down from the top-left corner of the
image; pixel ``(col, row)`` covers ``[col, col + 1) x [row, row + 1)``, so its centre is at
``(col + 0.5, row + 0.5)``. With origin ``(ox, oy, 0)``::

    u = (x - ox) / resolution,    v = height - (y - oy) / resolution

>>> f = PixelFrame(Pose2D(0.0, 0.0, 0.0), 0.1, width=100, height=50)
>>> f.to_pixel(np.array([[1.05, 0.05]])).round(6).tolist()
[[10.5, 49.5]]
>>> f.pixel_of(np.array([[1.05, 0.05]])).tolist()
[[10, 49]]

Shapes are drawn with OpenCV at 1/16 pixel precision (``shift = 4``) and anti-aliased lines.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import RenderError
from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Image = NDArray[np.uint8]
RGB = tuple[int, int, int]

#: Sub-pixel bits of OpenCV's drawing calls: coordinates are passed times 16.
SHIFT = 4
_ONE = 1 << SHIFT
_AA = cv2.LINE_AA
FONT = cv2.FONT_HERSHEY_SIMPLEX

WHITE: RGB = (255, 255, 255)
BLACK: RGB = (0, 0, 0)
#: Unknown space (the grey of map_server's 205, a little lighter so walls stand out).
UNKNOWN_GREY: RGB = (214, 214, 214)
#: Ground-truth walls drawn faintly under everything else.
FAINT_WALL: RGB = (172, 172, 172)
DARK: RGB = (40, 40, 40)

#: Matplotlib's tab10, the palette robots and teams take colours from in order.
PALETTE: tuple[RGB, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)

#: Team names that are colour names are drawn in that colour (yellow darkened to read on white).
NAMED_COLOURS: dict[str, RGB] = {
    "blue": PALETTE[0],
    "orange": PALETTE[1],
    "green": PALETTE[2],
    "red": PALETTE[3],
    "purple": PALETTE[4],
    "brown": PALETTE[5],
    "pink": PALETTE[6],
    "grey": PALETTE[7],
    "gray": PALETTE[7],
    "olive": PALETTE[8],
    "cyan": PALETTE[9],
    "yellow": (214, 170, 0),
    "black": (50, 50, 50),
}


# -- colours ---------------------------------------------------------------------------------
def shade(colour: RGB, factor: float) -> RGB:
    """``factor`` < 1 darkens toward black, > 1 lightens toward white (2 = white)."""
    c = np.asarray(colour, np.float64)
    out = c * factor if factor <= 1.0 else c + (255.0 - c) * min(factor - 1.0, 1.0)
    r, g, b = (int(round(v)) for v in np.clip(out, 0, 255))
    return (r, g, b)


def team_colours(teams: Sequence[str]) -> dict[str, RGB]:
    """One colour per distinct team (in first-seen order): its name if it is a colour name,
    else the next palette colour not taken by a named team."""
    distinct = list(dict.fromkeys(teams))
    taken = {NAMED_COLOURS[t.lower()] for t in distinct if t.lower() in NAMED_COLOURS}
    free = [c for c in PALETTE if c not in taken] or list(PALETTE)
    out: dict[str, RGB] = {}
    k = 0
    for team in distinct:
        if team.lower() in NAMED_COLOURS:
            out[team] = NAMED_COLOURS[team.lower()]
        else:
            out[team] = free[k % len(free)]
            k += 1
    return out


#: Shades that tell robots of one team apart (first robot in the team's own colour).
_TEAM_SHADES = (1.0, 0.62, 1.45, 0.8, 1.25)


def robot_colours(teams: Sequence[str]) -> list[RGB]:
    """A colour per robot, given each robot's team.

    Several teams: robots take their team's colour (:func:`team_colours`), the second,
    third, ... robot of a team a darker or lighter shade of it. One team only: each robot
    takes the next palette colour, since one colour would not tell them apart.
    """
    if len(set(teams)) <= 1:
        return [PALETTE[k % len(PALETTE)] for k in range(len(teams))]
    base = team_colours(teams)
    seen: dict[str, int] = {}
    out = []
    for team in teams:
        k = seen.get(team, 0)
        seen[team] = k + 1
        out.append(shade(base[team], _TEAM_SHADES[k % len(_TEAM_SHADES)]))
    return out


# -- the frame -------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class PixelFrame:
    """Where an image lies in the world.

    Parameters
    ----------
    origin : world pose of the image's lower-left corner (a map YAML's ``origin``).
    resolution : metres per pixel, > 0.
    width, height : image size in pixels.
    """

    origin: Pose2D
    resolution: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be positive, got {self.resolution}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"frame size must be positive, got {self.width} x {self.height}")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the image."""
        return (self.height, self.width)

    @staticmethod
    def fit(
        bounds: tuple[float, float, float, float], width: int, height: int, *, margin_px: int = 0
    ) -> PixelFrame:
        """An axis-aligned frame of ``width x height`` pixels showing the world box
        ``(xmin, ymin, xmax, ymax)`` whole, centred, with at least ``margin_px`` around it."""
        xmin, ymin, xmax, ymax = bounds
        span_x, span_y = max(xmax - xmin, 1e-6), max(ymax - ymin, 1e-6)
        usable_w, usable_h = max(width - 2 * margin_px, 1), max(height - 2 * margin_px, 1)
        res = max(span_x / usable_w, span_y / usable_h)
        cx, cy = 0.5 * (xmin + xmax), 0.5 * (ymin + ymax)
        origin = Pose2D(cx - 0.5 * width * res, cy - 0.5 * height * res, 0.0)
        return PixelFrame(origin, res, width, height)

    @staticmethod
    def of_grid(grid: OccupancyGrid, scale: int = 1) -> PixelFrame:
        """The frame of a map's image, ``scale`` pixels per cell."""
        return PixelFrame(
            grid.origin, grid.resolution / scale, grid.width * scale, grid.height * scale
        )

    def to_pixel(self, points: FloatArray) -> FloatArray:
        """(N, 2) world (x, y) metres -> (N, 2) continuous pixel (u, v), v down."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        o = self.origin
        c, s = math.cos(o.theta), math.sin(o.theta)
        dx, dy = pts[:, 0] - o.x, pts[:, 1] - o.y
        out = np.empty_like(pts)
        out[:, 0] = (c * dx + s * dy) / self.resolution
        out[:, 1] = self.height - (-s * dx + c * dy) / self.resolution
        return out

    def to_world(self, pixels: FloatArray) -> FloatArray:
        """Inverse of :meth:`to_pixel`: (N, 2) continuous (u, v) -> (N, 2) world (x, y)."""
        uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
        a = uv[:, 0] * self.resolution
        b = (self.height - uv[:, 1]) * self.resolution
        o = self.origin
        c, s = math.cos(o.theta), math.sin(o.theta)
        out = np.empty_like(uv)
        out[:, 0] = o.x + c * a - s * b
        out[:, 1] = o.y + s * a + c * b
        return out

    def pixel_of(self, points: FloatArray) -> IntArray:
        """(N, 2) int64 (col, row) of the pixels containing world points (may be outside)."""
        return np.floor(self.to_pixel(points)).astype(np.int64)

    def px(self, metres: float) -> float:
        """A length in pixels."""
        return metres / self.resolution

    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the world the image shows (axis-aligned box)."""
        corners = self.to_world(
            np.array([[0, 0], [self.width, 0], [0, self.height], [self.width, self.height]])
        )
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _cv_points(frame: PixelFrame, points: FloatArray) -> NDArray[np.int32]:
    """World points -> int32 OpenCV coordinates with :data:`SHIFT` fraction bits (OpenCV's
    integer coordinate is a pixel centre, hence the half pixel)."""
    uv = frame.to_pixel(points) - 0.5
    big = np.clip(np.rint(uv * _ONE), -(2**29), 2**29)
    return big.astype(np.int32)


# -- maps ------------------------------------------------------------------------------------
def grid_to_frame_matrix(origin: Pose2D, resolution: float, frame: PixelFrame) -> FloatArray:
    """(2, 3) inverse map for ``cv2.warpAffine(..., WARP_INVERSE_MAP)``: a frame pixel
    (col, row from the top) -> the (col, row) of a cell image in nav layout whose lower-left
    corner is at world pose ``origin`` with ``resolution`` metres per cell."""
    rf = frame.resolution
    to_local = np.array([[rf, 0.0, 0.5 * rf], [0.0, -rf, (frame.height - 0.5) * rf], [0, 0, 1]])
    scale = np.diag([1.0 / resolution, 1.0 / resolution, 1.0])
    m = scale @ invert(origin).as_matrix() @ frame.origin.as_matrix() @ to_local
    m[:2, 2] -= 0.5
    return np.ascontiguousarray(m[:2])


def warp_cells(
    cells: NDArray[np.uint8],
    origin: Pose2D,
    resolution: float,
    frame: PixelFrame,
    *,
    fill: RGB | int = UNKNOWN_GREY,
    smooth: bool = False,
) -> NDArray[np.uint8]:
    """A per-cell image in nav layout (``(H, W)`` or ``(H, W, 3)`` uint8, row 0 = lowest y;
    cell (0, 0)'s lower-left corner at world ``origin``) drawn into ``frame``: nearest
    neighbour (or bilinear with ``smooth``), ``fill`` outside. Returns the frame-sized image,
    row 0 at the top."""
    m = grid_to_frame_matrix(origin, resolution, frame)
    border = fill if isinstance(fill, int) else tuple(int(v) for v in fill)
    out = cv2.warpAffine(
        np.ascontiguousarray(cells),
        m,
        (frame.width, frame.height),
        flags=(cv2.INTER_LINEAR if smooth else cv2.INTER_NEAREST) | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=border,
    )
    return np.asarray(out, dtype=np.uint8)


def class_image(
    grid: OccupancyGrid,
    *,
    free: RGB = WHITE,
    unknown: RGB = UNKNOWN_GREY,
    occupied: RGB = BLACK,
) -> NDArray[np.uint8]:
    """(H, W, 3) RGB per cell of a grid in nav layout: free, unknown and occupied colours."""
    img = np.empty((*grid.shape, 3), np.uint8)
    img[...] = unknown
    img[grid.free] = free
    img[grid.occupied] = occupied
    return img


def draw_grid(
    img: Image,
    frame: PixelFrame,
    grid: OccupancyGrid,
    *,
    placement: Pose2D | None = None,
    free: RGB | None = WHITE,
    occupied: RGB | None = BLACK,
    thicken: bool = True,
) -> None:
    """Paint a map's known cells onto ``img`` (unknown cells leave it as it is).

    ``placement`` is the pose of the map's frame in the world (None: the map is in the
    world frame). ``free`` / ``occupied`` None skip that class. When the frame is coarser
    than the map, walls are dilated first (``thicken``) so that one-cell walls survive the
    nearest-neighbour shrink.
    """
    origin = grid.origin if placement is None else compose(placement, grid.origin)
    cls = np.zeros(grid.shape, np.uint8)
    if free is not None:
        cls[grid.free] = 1
    if occupied is not None:
        wall = grid.occupied.astype(np.uint8)
        k = math.ceil(frame.resolution / grid.resolution)
        if thicken and k > 1:
            wall = np.asarray(cv2.dilate(wall, np.ones((k, k), np.uint8), anchor=(0, 0)), np.uint8)
        cls[wall > 0] = 2
    warped = warp_cells(cls, origin, grid.resolution, frame, fill=0)
    if free is not None:
        img[warped == 1] = free
    if occupied is not None:
        img[warped == 2] = occupied


# -- shapes ----------------------------------------------------------------------------------
def draw_polyline(
    img: Image,
    frame: PixelFrame,
    points: FloatArray,
    colour: RGB,
    *,
    thickness: int = 1,
    closed: bool = False,
) -> None:
    """A line through world points (N, 2); rows with NaN split it into pieces."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) < 2:
        return
    ok = np.isfinite(pts).all(axis=1)
    if ok.all():
        pieces = [pts]
    else:
        cuts = np.flatnonzero(np.diff(np.concatenate(([0], ok.astype(np.int8), [0]))))
        pieces = [pts[a:b] for a, b in zip(cuts[::2], cuts[1::2], strict=True)]
    cv = [_decimated(_cv_points(frame, p)).reshape(-1, 1, 2) for p in pieces if len(p) > 1]
    if cv:
        cv2.polylines(img, cv, closed, colour, max(1, thickness), _AA, SHIFT)


#: A polyline keeps a vertex once the line has run this many pixels since the last one (a
#: trail of 0.1 s steps has many vertices per pixel; OpenCV's anti-aliased lines cost per
#: vertex).
_MIN_STEP_PX = 1.5


def _decimated(cv: NDArray[np.int32]) -> NDArray[np.int32]:
    """OpenCV points (N, 2) with vertices closer than :data:`_MIN_STEP_PX` along the line
    dropped (the first and last kept)."""
    if len(cv) <= 2:
        return cv
    step = np.hypot(*np.diff(cv.astype(np.float64), axis=0).T) / _ONE
    bucket = np.floor(np.concatenate(([0.0], np.cumsum(step))) / _MIN_STEP_PX)
    keep = np.concatenate(([True], bucket[1:] != bucket[:-1]))
    keep[-1] = True
    return cv[keep]


def draw_segments(
    img: Image,
    frame: PixelFrame,
    starts: FloatArray,
    ends: FloatArray,
    colour: RGB,
    *,
    thickness: int = 1,
    alpha: float = 1.0,
) -> None:
    """Line segments from ``starts[i]`` to ``ends[i]`` (world, (N, 2) each), in one call;
    ``alpha`` < 1 blends them over the image (only the segments' bounding box is touched)."""
    a = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(ends, dtype=np.float64).reshape(-1, 2)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    if not ok.any():
        return
    pa, pb = _cv_points(frame, a[ok]), _cv_points(frame, b[ok])
    segs = np.stack([pa, pb], axis=1)  # (N, 2, 2)
    if alpha >= 1.0:
        cv2.polylines(img, list(segs), False, colour, max(1, thickness), _AA, SHIFT)
        return
    pad = thickness + 2
    lo = np.floor(segs.reshape(-1, 2).min(axis=0) / _ONE).astype(int) - pad
    hi = np.ceil(segs.reshape(-1, 2).max(axis=0) / _ONE).astype(int) + pad
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), img.shape[1]), min(int(hi[1]), img.shape[0])
    if x1 <= x0 or y1 <= y0:
        return
    roi = img[y0:y1, x0:x1]
    layer = roi.copy()
    shifted = segs - np.array([x0 * _ONE, y0 * _ONE], np.int32)
    cv2.polylines(layer, list(shifted), False, colour, max(1, thickness), _AA, SHIFT)
    cv2.addWeighted(layer, alpha, roi, 1.0 - alpha, 0.0, dst=roi)


class Marker(str, enum.Enum):
    """Point symbols."""

    DOT = "dot"
    RING = "ring"
    CROSS = "cross"
    SQUARE = "square"
    DIAMOND = "diamond"


def draw_markers(
    img: Image,
    frame: PixelFrame,
    points: FloatArray,
    colour: RGB,
    *,
    kind: Marker = Marker.DOT,
    size_px: float = 4.0,
    thickness: int = 2,
    outline: RGB | None = None,
) -> None:
    """A symbol of radius ``size_px`` at each world point (N, 2)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if len(pts) == 0:
        return
    centres = _cv_points(frame, pts)
    r = int(round(size_px * _ONE))
    for cx, cy in centres.tolist():
        if kind is Marker.DOT:
            cv2.circle(img, (cx, cy), r, colour, -1, _AA, SHIFT)
            if outline is not None:
                cv2.circle(img, (cx, cy), r, outline, 1, _AA, SHIFT)
        elif kind is Marker.RING:
            cv2.circle(img, (cx, cy), r, colour, thickness, _AA, SHIFT)
        elif kind is Marker.CROSS:
            for dx, dy in ((r, r), (r, -r)):
                cv2.line(img, (cx - dx, cy - dy), (cx + dx, cy + dy), colour, thickness, _AA, SHIFT)
        else:
            shape = (
                [(-r, -r), (r, -r), (r, r), (-r, r)]
                if kind is Marker.SQUARE
                else [(0, -r), (r, 0), (0, r), (-r, 0)]
            )
            poly = np.array([(cx + dx, cy + dy) for dx, dy in shape], np.int32).reshape(-1, 1, 2)
            cv2.fillPoly(img, [poly], colour, _AA, SHIFT)
            if outline is not None:
                cv2.polylines(img, [poly], True, outline, 1, _AA, SHIFT)


def robot_outline(pose: tuple[float, float, float], radius: float) -> FloatArray:
    """(3, 2) world corners of the heading wedge drawn inside a robot's disc."""
    x, y, th = pose
    local = np.array([[0.85, 0.0], [-0.45, 0.5], [-0.45, -0.5]]) * radius
    c, s = math.cos(th), math.sin(th)
    return np.column_stack(
        (x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1])
    )


def draw_robot(
    img: Image,
    frame: PixelFrame,
    pose: tuple[float, float, float],
    radius: float,
    colour: RGB,
    *,
    min_radius_px: float = 5.0,
    outline: RGB = DARK,
    hollow: bool = False,
) -> None:
    """A robot: a disc of ``radius`` metres (at least ``min_radius_px``) in ``colour``, with
    a white wedge pointing along its heading; ``hollow`` draws only the outline and wedge
    (an estimate rather than the robot itself)."""
    x, y, th = (float(v) for v in pose)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
        return
    r_px = max(frame.px(radius), min_radius_px)
    r_m = r_px * frame.resolution
    ((cx, cy),) = _cv_points(frame, np.array([[x, y]])).tolist()
    r = int(round(r_px * _ONE))
    if hollow:
        cv2.circle(img, (cx, cy), r, colour, 2, _AA, SHIFT)
    else:
        cv2.circle(img, (cx, cy), r, colour, -1, _AA, SHIFT)
        cv2.circle(img, (cx, cy), r, outline, 1, _AA, SHIFT)
    wedge = _cv_points(frame, robot_outline((x, y, th), r_m)).reshape(-1, 1, 2)
    cv2.fillPoly(img, [wedge], colour if hollow else WHITE, _AA, SHIFT)


# -- text ------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=4096)
def text_size(text: str, scale: float, thickness: int = 1) -> tuple[int, int, int]:
    """(width, height above the baseline, depth below it) of a text in pixels."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, thickness)
    return int(w), int(h), int(base)


def draw_text(
    img: Image,
    text: str,
    at: tuple[int, int],
    colour: RGB = DARK,
    *,
    scale: float = 0.5,
    thickness: int = 1,
) -> None:
    """Text with its baseline's left end at pixel ``at`` (x, y)."""
    cv2.putText(img, text, (int(at[0]), int(at[1])), FONT, scale, colour, thickness, _AA)


class Swatch(str, enum.Enum):
    """The symbol before a legend line."""

    NONE = "none"
    BOX = "box"
    LINE = "line"
    ROBOT = "robot"
    MARKER = "marker"


@dataclass(frozen=True, slots=True)
class LegendEntry:
    """One line of a legend box: text, and a swatch in a colour before it."""

    text: str
    colour: RGB | None = None
    swatch: Swatch = Swatch.NONE
    bold: bool = False


def legend_size(entries: Sequence[LegendEntry], *, scale: float = 0.5) -> tuple[int, int]:
    """(width, height) in pixels of the box :func:`draw_legend` draws."""
    line_h, pad, sw = _legend_metrics(scale)
    widths = [text_size(e.text, scale, 2 if e.bold else 1)[0] for e in entries] or [0]
    swatch = sw + pad if any(e.swatch is not Swatch.NONE for e in entries) else 0
    return (2 * pad + swatch + max(widths), 2 * pad + line_h * len(entries))


def _legend_metrics(scale: float) -> tuple[int, int, int]:
    _, h, base = text_size("Ag", scale)
    line_h = int(round((h + base) * 1.45))
    return line_h, max(4, int(round(0.6 * h))), int(round(1.6 * h))


def draw_legend(
    img: Image,
    entries: Sequence[LegendEntry],
    *,
    at: tuple[int, int] = (8, 8),
    scale: float = 0.5,
    width: int | None = None,
    background: RGB = WHITE,
    alpha: float = 0.88,
    border: RGB = (120, 120, 120),
) -> tuple[int, int]:
    """A box of text lines with colour swatches, its top-left corner at pixel ``at``.
    Returns its (width, height)."""
    line_h, pad, sw = _legend_metrics(scale)
    w, h = legend_size(entries, scale=scale)
    w = max(w, width or 0)
    x0, y0 = at
    x1, y1 = min(x0 + w, img.shape[1]), min(y0 + h, img.shape[0])
    if x1 <= x0 or y1 <= y0:
        return (0, 0)
    roi = img[y0:y1, x0:x1]
    fill = np.empty_like(roi)
    fill[...] = background
    cv2.addWeighted(fill, alpha, roi, 1.0 - alpha, 0.0, dst=roi)
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), border, 1)
    has_swatch = any(e.swatch is not Swatch.NONE for e in entries)
    _, th, _ = text_size("Ag", scale)
    for k, e in enumerate(entries):
        top = y0 + pad + k * line_h
        base_y = top + (line_h + th) // 2
        tx = x0 + pad + (sw + pad if has_swatch else 0)
        colour = e.colour or DARK
        mid = top + line_h // 2
        sx0, sx1 = x0 + pad, x0 + pad + sw
        if e.swatch is Swatch.BOX:
            cv2.rectangle(img, (sx0, mid - th // 2), (sx1, mid + th // 2), colour, -1)
            cv2.rectangle(img, (sx0, mid - th // 2), (sx1, mid + th // 2), DARK, 1)
        elif e.swatch is Swatch.LINE:
            cv2.line(img, (sx0, mid), (sx1, mid), colour, 2, _AA)
        elif e.swatch is Swatch.ROBOT:
            cv2.circle(img, ((sx0 + sx1) // 2, mid), max(3, th // 2 + 1), colour, -1, _AA)
            cv2.circle(img, ((sx0 + sx1) // 2, mid), max(3, th // 2 + 1), DARK, 1, _AA)
        elif e.swatch is Swatch.MARKER:
            r = max(3, th // 2)
            cx = (sx0 + sx1) // 2
            cv2.line(img, (cx - r, mid - r), (cx + r, mid + r), colour, 2, _AA)
            cv2.line(img, (cx - r, mid + r), (cx + r, mid - r), colour, 2, _AA)
        text_colour = DARK if e.swatch is not Swatch.NONE or e.colour is None else colour
        draw_text(img, e.text, (tx, base_y), text_colour, scale=scale, thickness=2 if e.bold else 1)
    return (x1 - x0, y1 - y0)


def draw_banner(
    img: Image,
    text: str,
    colour: RGB,
    *,
    top: int = 8,
    scale: float = 0.6,
    alpha: float = 0.9,
) -> None:
    """A band across the image with ``text`` centred on it, in white on ``colour`` (an
    event being flashed)."""
    tw, th, base = text_size(text, scale, 2)
    pad = max(4, th // 2)
    h = th + base + 2 * pad
    w = min(img.shape[1] - 16, tw + 4 * pad)
    x0 = max(0, (img.shape[1] - w) // 2)
    y0, y1 = top, min(top + h, img.shape[0])
    roi = img[y0:y1, x0 : x0 + w]
    if roi.size == 0:
        return
    fill = np.empty_like(roi)
    fill[...] = colour
    cv2.addWeighted(fill, alpha, roi, 1.0 - alpha, 0.0, dst=roi)
    draw_text(img, text, (x0 + (w - tw) // 2, y0 + pad + th), WHITE, scale=scale, thickness=2)


# -- files -----------------------------------------------------------------------------------
def encode_png(img: Image) -> bytes:
    """PNG bytes of an RGB image."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2BGR))
    if not ok:
        raise RenderError("could not encode the image as PNG")
    return bytes(buf.tobytes())
