"""Draw the bundled office floor plan: maps/office.yaml + maps/office.pgm.

A 20 x 15 m building at 0.05 m/cell: an east-west corridor, four rooms north of it and
three south (one of them a dead-end cubby), doors 1.0-1.2 m wide, walls 0.15 m thick, and
a few furniture blocks. Everything outside the outer wall is unknown, as in a SLAM map.
Run from the repository root:  python maps/make_office.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from collabslam.geometry import Pose2D
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.io import mapio

RES = 0.05  # m/cell
WIDTH_M, HEIGHT_M = 20.0, 15.0
MARGIN_M = 0.5  # unknown band around the building
WALL_M = 0.15


def _c(metres: float) -> int:
    return int(round(metres / RES))


def draw() -> OccupancyGrid:
    w, h = _c(WIDTH_M + 2 * MARGIN_M), _c(HEIGHT_M + 2 * MARGIN_M)
    data = np.full((h, w), UNKNOWN, dtype=np.int8)

    def box(x0: float, y0: float, x1: float, y1: float, value: int) -> None:
        """Fill building coordinates [x0, x1] x [y0, y1] (metres, y up)."""
        m = MARGIN_M
        data[_c(y0 + m) : _c(y1 + m), _c(x0 + m) : _c(x1 + m)] = value

    def wall_h(y: float, x0: float, x1: float) -> None:
        box(x0, y, x1, y + WALL_M, OCCUPIED)

    def wall_v(x: float, y0: float, y1: float) -> None:
        box(x, y0, x + WALL_M, y1, OCCUPIED)

    def door_h(y: float, x0: float, width: float) -> None:
        box(x0, y, x0 + width, y + WALL_M, FREE)

    def door_v(x: float, y0: float, width: float) -> None:
        box(x, y0, x + WALL_M, y0 + width, FREE)

    box(0, 0, WIDTH_M, HEIGHT_M, FREE)
    # outer walls
    wall_h(0, 0, WIDTH_M)
    wall_h(HEIGHT_M - WALL_M, 0, WIDTH_M)
    wall_v(0, 0, HEIGHT_M)
    wall_v(WIDTH_M - WALL_M, 0, HEIGHT_M)
    # corridor from y = 6 to y = 8.2, open at both ends into the end rooms
    wall_h(6.0, 0, WIDTH_M)
    wall_h(8.2, 0, WIDTH_M)
    # north rooms (y 8.35 .. 15): partitions at x = 5, 9.5, 14.5
    for x in (5.0, 9.5, 14.5):
        wall_v(x, 8.2, HEIGHT_M)
    for x0 in (2.0, 6.5, 11.5, 16.5):
        door_h(8.2, x0, 1.2)
    # a second door between the two middle north rooms
    door_v(9.5, 12.5, 1.0)
    # south rooms (y 0 .. 6): partitions at x = 7 and 12.5, a cubby at x 12.5..15
    for x in (7.0, 12.5, 15.0):
        wall_v(x, 0, 6.0)
    for x0 in (3.0, 9.0, 13.2, 17.0):
        door_h(6.0, x0, 1.1)
    # furniture: tables and shelves
    box(1.5, 10.5, 3.5, 11.5, OCCUPIED)
    box(11.0, 11.0, 12.2, 13.5, OCCUPIED)
    box(17.5, 12.5, 19.0, 13.0, OCCUPIED)
    box(2.0, 1.0, 2.6, 3.5, OCCUPIED)
    box(9.0, 2.0, 10.5, 3.0, OCCUPIED)
    box(17.0, 1.5, 18.2, 2.5, OCCUPIED)
    # a pillar in the corridor
    box(10.0, 7.0, 10.4, 7.4, OCCUPIED)
    return OccupancyGrid(data, RES, Pose2D(-MARGIN_M, -MARGIN_M, 0.0))


def main() -> None:
    out = Path(__file__).resolve().parent / "office.yaml"
    mapio.write(out, draw())
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
