"""Procedural floor plans in several public map styles, for evaluating map merging on
worlds it was never tuned on.

A :class:`Plan` is drawn in metres on a label canvas (unknown, free, wall) by one of the
:class:`Style` generators -- rooms off a corridor, a corridor loop, cubicle farms, an open
floor full of round pillars, a floor plan with half-turn symmetry -- with walls drawn as
single lines, as thick walls or as double lines (two thin lines with free space between,
as CAD floor plans draw them). :func:`render` turns it into the image a map_server YAML
would point to, in one of the storage forms maps come in (:class:`Storage`): a SLAM
export's trinary PGM (0 / 205 / 254), an anti-aliased RGB PNG with tinted floor and
coloured walls, or a Stage-style bitmap (black walls on white, free outside the building
too). Reading the image back with :func:`collabslam.io.mapio.read` gives the world grid,
so the file reader's thresholds and the anti-aliasing are part of what is evaluated.

Everything is seeded by the ``rng`` argument.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]

#: Labels of the drawing canvas.
_UNKNOWN, _FREE, _WALL = 0, 1, 2
#: Canvas cells per map cell (anti-aliasing of the PNG forms).
SUPERSAMPLE = 4


class Style(str, enum.Enum):
    """Floor-plan generators."""

    ROOMS = "rooms"  # rooms on both sides of a corridor, thin walls
    DOUBLE = "double"  # the same with double-line walls (CAD plans)
    THICK = "thick"  # the same with 0.3-0.5 m walls
    LOOP = "loop"  # a rectangular corridor loop with rooms off it
    CUBICLES = "cubicles"  # an open-plan floor of cubicle partitions
    PILLARS = "pillars"  # an open floor full of round pillars
    SYMMETRIC = "symmetric"  # rooms with half-turn symmetry


class Storage(str, enum.Enum):
    """How a plan is stored as a map image."""

    PGM = "pgm"  # trinary SLAM export: 0 wall, 254 free, 205 unknown
    RGB = "rgb"  # anti-aliased RGB PNG, tinted floor, coloured walls, grey unknown
    STAGE = "stage"  # anti-aliased grey PNG, black walls on white (outside free too)


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    """A drawn floor plan: labels (rows from the bottom, nav layout) on a canvas of
    ``resolution / SUPERSAMPLE`` metres per cell."""

    name: str
    style: Style
    storage: Storage
    resolution: float  # metres per map cell
    labels: U8  # (H * SUPERSAMPLE, W * SUPERSAMPLE)
    #: the building's bounds in metres (x0, y0, x1, y1) in the map frame
    bounds: tuple[float, float, float, float]


class _Canvas:
    """Label drawing in metres (origin at the canvas' lower-left corner)."""

    def __init__(self, width: float, height: float, res: float, margin: float) -> None:
        self.res = res / SUPERSAMPLE
        self.margin = margin
        w = int(math.ceil((width + 2 * margin) / res)) * SUPERSAMPLE
        h = int(math.ceil((height + 2 * margin) / res)) * SUPERSAMPLE
        self.labels = np.full((h, w), _UNKNOWN, np.uint8)

    def _px(self, x: float, y: float) -> tuple[int, int]:
        return (
            int(round((x + self.margin) / self.res)),
            int(round((y + self.margin) / self.res)),
        )

    def rect(self, x0: float, y0: float, x1: float, y1: float, label: int) -> None:
        c0, r0 = self._px(min(x0, x1), min(y0, y1))
        c1, r1 = self._px(max(x0, x1), max(y0, y1))
        self.labels[max(0, r0) : max(0, r1), max(0, c0) : max(0, c1)] = label

    def disc(self, x: float, y: float, radius: float, label: int) -> None:
        c, r = self._px(x, y)
        cv2.circle(self.labels, (c, r), max(1, int(round(radius / self.res))), label, -1)

    def wall(self, x0: float, y0: float, x1: float, y1: float, thick: float) -> None:
        """An axis-aligned wall of thickness ``thick`` along the segment."""
        h = thick / 2
        if abs(y1 - y0) < abs(x1 - x0):
            self.rect(min(x0, x1) - h, y0 - h, max(x0, x1) + h, y0 + h, _WALL)
        else:
            self.rect(x0 - h, min(y0, y1) - h, x0 + h, max(y0, y1) + h, _WALL)

    def door(self, x0: float, y0: float, x1: float, y1: float, thick: float) -> None:
        """Free space cut through walls along the segment (a doorway)."""
        h = thick / 2 + self.res
        if abs(y1 - y0) < abs(x1 - x0):
            self.rect(min(x0, x1), y0 - h, max(x0, x1), y0 + h, _FREE)
        else:
            self.rect(x0 - h, min(y0, y1), x0 + h, max(y0, y1), _FREE)


@dataclass(frozen=True, slots=True)
class _Walls:
    """How walls are drawn: one line of ``thick`` metres, or two lines of ``line`` metres
    ``gap`` apart (double-line walls; the gap is free, as CAD plans draw it)."""

    thick: float
    double: bool = False
    line: float = 0.05
    gap: float = 0.15

    def draw(self, cv: _Canvas, x0: float, y0: float, x1: float, y1: float) -> None:
        if not self.double:
            cv.wall(x0, y0, x1, y1, self.thick)
            return
        off = (self.gap + self.line) / 2
        if abs(y1 - y0) < abs(x1 - x0):
            for d in (-off, off):
                cv.wall(x0 - off, y0 + d, x1 + off, y1 + d, self.line)
        else:
            for d in (-off, off):
                cv.wall(x0 + d, y0 - off, x1 + d, y1 + off, self.line)

    @property
    def width(self) -> float:
        return self.gap + 2 * self.line if self.double else self.thick


def _rooms_row(
    cv: _Canvas,
    walls: _Walls,
    rng: np.random.Generator,
    x0: float,
    x1: float,
    y_wall: float,
    y_far: float,
) -> None:
    """Rooms between a corridor wall at ``y_wall`` and the far wall at ``y_far``: random
    widths, one door each in the corridor wall, now and then a cupboard block."""
    x = x0
    cuts: list[float] = []
    while x < x1 - 2.0:
        w = float(rng.uniform(2.5, 5.5))
        cuts.append(min(x + w, x1))
        x += w
    lo = x0
    for hi in cuts:
        if hi < x1 - 0.5:
            walls.draw(cv, hi, y_wall, hi, y_far)
        dw = float(rng.uniform(0.8, 1.2))
        dx = float(rng.uniform(lo + 0.4, max(lo + 0.5, hi - dw - 0.4)))
        cv.door(dx, y_wall, dx + dw, y_wall, walls.width)
        if rng.random() < 0.4:  # furniture against the far wall
            fx = float(rng.uniform(lo + 0.5, max(lo + 0.6, hi - 1.5)))
            sgn = 1.0 if y_far > y_wall else -1.0
            fy = y_far - sgn * (walls.width / 2 + 0.6)
            cv.rect(fx, fy, fx + float(rng.uniform(0.6, 1.2)), fy + sgn * 0.5, _WALL)
        lo = hi


def _ring(cv: _Canvas, walls: _Walls, x0: float, y0: float, x1: float, y1: float) -> None:
    """The four walls of the rectangle (x0, y0)-(x1, y1): south, north, west, east."""
    for seg in ((x0, y0, x1, y0), (x0, y1, x1, y1), (x0, y0, x0, y1), (x1, y0, x1, y1)):
        walls.draw(cv, *seg)


def _outline(cv: _Canvas, walls: _Walls, w: float, h: float) -> None:
    cv.rect(0, 0, w, h, _FREE)
    _ring(cv, walls, 0, 0, w, h)


def _corridor_plan(
    cv: _Canvas, walls: _Walls, rng: np.random.Generator, w: float, h: float
) -> None:
    """A corridor across the building (at a random height), rooms on both sides."""
    _outline(cv, walls, w, h)
    cw = float(rng.uniform(1.8, 2.6))
    cy = float(rng.uniform(0.35, 0.55)) * h
    walls.draw(cv, 0, cy, w, cy)
    walls.draw(cv, 0, cy + cw, w, cy + cw)
    # the corridor opens into a hall at one end
    end = float(rng.uniform(3.0, 5.0))
    if rng.random() < 0.5:
        cv.door(0.2, cy, end, cy, walls.width)
        _rooms_row(cv, walls, rng, end, w, cy, 0)
    else:
        _rooms_row(cv, walls, rng, 0, w, cy, 0)
    _rooms_row(cv, walls, rng, 0, w, cy + cw, h)


def _loop_plan(cv: _Canvas, walls: _Walls, rng: np.random.Generator, w: float, h: float) -> None:
    """A rectangular corridor loop 3-4 m inside the outer wall: rooms between it and the
    outer wall, an inner block of rooms (with doors onto the loop)."""
    _outline(cv, walls, w, h)
    d = float(rng.uniform(3.5, 4.5))
    cw = float(rng.uniform(1.6, 2.2))
    a, b = d, d + cw  # the loop's outer and inner lines from each side
    for k in (a, b):
        _ring(cv, walls, k, k, w - k, h - k)
    # outer rooms south and north (doors in the loop's outer line), west and east bands
    _rooms_row(cv, walls, rng, a, w - a, a, 0)
    _rooms_row(cv, walls, rng, a, w - a, h - a, h)
    for x in (a, w - a):
        y = float(rng.uniform(a + 1.0, h - a - 2.0))
        cv.door(x, y, x, y + 1.0, walls.width)
    # the inner block: rooms off the loop's inner line
    mid = h / 2
    walls.draw(cv, b, mid, w - b, mid)
    _rooms_row(cv, walls, rng, b, w - b, b, mid)
    _rooms_row(cv, walls, rng, b, w - b, h - b, mid)


def _cubicle_plan(cv: _Canvas, walls: _Walls, rng: np.random.Generator, w: float, h: float) -> None:
    """An open floor of cubicles (1.6-2.4 m, 1.2 m high partitions drawn as thin walls,
    open on one side) in rows with aisles, a row of offices along one wall."""
    _outline(cv, walls, w, h)
    office = float(rng.uniform(3.0, 4.0))
    walls.draw(cv, 0, h - office, w, h - office)
    _rooms_row(cv, walls, rng, 0, w, h - office, h)
    size = float(rng.uniform(1.6, 2.4))
    aisle = float(rng.uniform(1.2, 1.8))
    part = _Walls(0.05)
    y = 1.5
    while y + 2 * size < h - office - 1.0:
        x = 1.5
        while x + size < w - 1.5:
            for yy, open_up in ((y, False), (y + size, True)):
                part.draw(cv, x, yy, x, yy + size)  # left side
                if open_up:
                    part.draw(cv, x, yy + size, x + size, yy + size)
                else:
                    part.draw(cv, x, yy, x + size, yy)
            x += size
            if rng.random() < 0.15:
                x += aisle  # a cross aisle
        part.draw(cv, x, y, x, y + 2 * size)
        y += 2 * size + aisle


def _pillar_plan(cv: _Canvas, walls: _Walls, rng: np.random.Generator, w: float, h: float) -> None:
    """An open floor with round pillars on a jittered grid, a few shelves and a
    partitioned corner."""
    _outline(cv, walls, w, h)
    step = float(rng.uniform(2.0, 3.2))
    radius = float(rng.uniform(0.15, 0.35))
    for x in np.arange(step, w - step / 2, step):
        for y in np.arange(step, h - step / 2, step):
            if rng.random() < 0.9:
                jx, jy = rng.normal(0.0, 0.15, 2)
                cv.disc(float(x + jx), float(y + jy), radius, _WALL)
    for _ in range(int(rng.integers(1, 4))):
        x0 = float(rng.uniform(1.0, w - 4.0))
        y0 = float(rng.uniform(1.0, h - 1.5))
        cv.rect(x0, y0, x0 + float(rng.uniform(2.0, 4.0)), y0 + 0.4, _WALL)
    cx, cy = float(rng.uniform(3.0, 5.0)), float(rng.uniform(3.0, 5.0))
    walls.draw(cv, cx, 0, cx, cy)
    walls.draw(cv, 0, cy, cx - 1.0, cy)


def _symmetric_plan(
    cv: _Canvas, walls: _Walls, rng: np.random.Generator, w: float, h: float
) -> None:
    """A corridor plan with half-turn symmetry about the building's centre (the south
    half drawn, then copied turned by 180 degrees), broken only by a few pieces of
    furniture: nearly but not exactly ambiguous, like a real symmetric building."""
    _corridor_plan(cv, walls, rng, w, h)
    lab = cv.labels
    m = int(round(cv.margin / cv.res))
    inner = lab[m : lab.shape[0] - m, m : lab.shape[1] - m]
    half = inner.shape[0] // 2
    inner[inner.shape[0] - half :] = inner[:half][::-1, ::-1]
    for _ in range(int(rng.integers(2, 5))):
        x0, y0 = float(rng.uniform(1.0, w - 2.0)), float(rng.uniform(1.0, h - 2.0))
        cv.rect(x0, y0, x0 + float(rng.uniform(0.5, 1.2)), y0 + float(rng.uniform(0.4, 0.8)), _WALL)


_GENERATORS = {
    Style.ROOMS: _corridor_plan,
    Style.DOUBLE: _corridor_plan,
    Style.THICK: _corridor_plan,
    Style.LOOP: _loop_plan,
    Style.CUBICLES: _cubicle_plan,
    Style.PILLARS: _pillar_plan,
    Style.SYMMETRIC: _symmetric_plan,
}


def make_plan(
    style: Style,
    rng: np.random.Generator,
    *,
    name: str | None = None,
    storage: Storage | None = None,
    resolution: float = 0.05,
) -> Plan:
    """A random building of ``style`` (16-32 m by 12-22 m; 24-36 by 18-26 for the loop);
    ``storage`` defaults to RGB for the loop (the issue's corridor loop came as an RGB
    PNG) and to a random form for the others."""
    if style is Style.LOOP:
        w, h = float(rng.uniform(24.0, 36.0)), float(rng.uniform(18.0, 26.0))
    else:
        w, h = float(rng.uniform(16.0, 32.0)), float(rng.uniform(12.0, 22.0))
    if style is Style.THICK:
        walls = _Walls(float(rng.uniform(0.3, 0.5)))
    elif style is Style.DOUBLE:
        walls = _Walls(
            0.0, double=True, line=float(rng.choice([0.05, 0.1])), gap=float(rng.uniform(0.1, 0.25))
        )
    else:
        walls = _Walls(float(rng.choice([0.05, 0.1, 0.15])))
    cv = _Canvas(w, h, resolution, margin=1.0)
    _GENERATORS[style](cv, walls, rng, w, h)  # in building coordinates [0, w] x [0, h]
    if storage is None:
        storage = (
            Storage.RGB
            if style is Style.LOOP
            else Storage(str(rng.choice([s.value for s in Storage])))
        )
    return Plan(
        name=name or style.value,
        style=style,
        storage=storage,
        resolution=resolution,
        labels=cv.labels,
        bounds=(0.0, 0.0, w, h),
    )


def render(plan: Plan, rng: np.random.Generator) -> tuple[U8, dict[str, Any]]:
    """The map image (row 0 at the top, as stored) and the map_server YAML fields
    (``image`` left to the caller) of ``plan`` in its storage form."""
    lab = plan.labels[::-1]  # image row 0 = top
    k = SUPERSAMPLE
    h, w = lab.shape[0] // k, lab.shape[1] // k
    lab = lab[: h * k, : w * k]
    meta: dict[str, Any] = {
        "resolution": plan.resolution,
        "origin": [-1.0, -1.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    if plan.storage is Storage.PGM:
        # nearest: the label at each map cell's centre
        cells = lab[k // 2 :: k, k // 2 :: k][:h, :w]
        img = np.choose(cells, [np.uint8(205), np.uint8(254), np.uint8(0)]).astype(np.uint8)
        return img, meta
    if plan.storage is Storage.STAGE:
        grey = np.where(lab == _WALL, 0.0, 255.0).astype(np.float32)
        small = cv2.resize(grey, (w, h), interpolation=cv2.INTER_AREA)
        return np.rint(small).astype(np.uint8), meta
    floor = rng.uniform(228.0, 248.0, 3) - np.array([0.0, 4.0, 14.0])
    wall = rng.uniform(20.0, 80.0, 3)
    unknown = np.full(3, float(rng.uniform(150.0, 190.0)))
    colours = np.stack([unknown, floor, wall]).astype(np.float32)
    rgb = colours[lab]
    small = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
    return np.clip(np.rint(small), 0, 255).astype(np.uint8), meta
