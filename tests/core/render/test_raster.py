"""The scan rasteriser against a slow per-beam reference, and known answers."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.render.raster import (
    BEYOND_CELLS,
    L_CLAMP,
    L_FREE,
    L_OCC,
    SHORTEN_CELLS,
    Lattice,
    ScanRaster,
)
from tests.helpers import runs
from tests.helpers.rays import box_ranges


def reference(lattice: Lattice, scans: list[tuple[tuple[float, float, float], np.ndarray]],
              angles: np.ndarray, max_range: float) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Log odds by walking every beam in 1/20-cell steps (slow, obvious), and the cells
    hit at least once."""
    lo = np.zeros(lattice.shape, np.int32)
    hits = np.zeros(lattice.shape, bool)
    h, w = lattice.shape
    for (x, y, th), ranges in scans:
        seen = np.zeros(lattice.shape, bool)
        hit = np.zeros(lattice.shape, bool)
        for r, a in zip(ranges, angles, strict=True):
            ok = math.isfinite(r) and 0 < r <= max_range
            reach = max(r - SHORTEN_CELLS * lattice.resolution, 0.0) if ok else max_range
            c, s = math.cos(th + a), math.sin(th + a)
            steps = np.arange(0.0, reach, lattice.resolution / 20)
            cells = np.floor(lattice.to_cell_float(np.column_stack((x + steps * c, y + steps * s))))
            cells = cells.astype(int)
            inside = (cells[:, 0] >= 0) & (cells[:, 0] < w) & (cells[:, 1] >= 0) & (cells[:, 1] < h)
            seen[cells[inside, 1], cells[inside, 0]] = True
            if ok:
                far = r + BEYOND_CELLS * lattice.resolution  # a boundary hit is in the next cell
                end = np.array([[x + far * c, y + far * s]])
                hc = np.floor(lattice.to_cell_float(end)).astype(int)[0]
                if 0 <= hc[0] < w and 0 <= hc[1] < h:
                    hit[hc[1], hc[0]] = True
        lo += L_FREE * seen + L_OCC * hit
        np.clip(lo, -L_CLAMP, L_CLAMP, out=lo)
        hits |= hit
    return lo, hits


def ring(x: float, y: float, th: float, beams: int) -> tuple[np.ndarray, np.ndarray]:
    """(angles, exact ranges to the room's walls) of a ``beams``-beam ring."""
    a = -math.pi + (2 * math.pi / beams) * np.arange(beams)
    r = box_ranges(x, y, th + a, runs.ROOM)
    return a, np.where(r <= runs.MAX_RANGE, r, np.inf)


def near(a: np.ndarray, b: np.ndarray) -> bool:
    """Every True cell of ``a`` lies within one cell of a True cell of ``b``."""
    grown = cv2.dilate(b.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    return bool(np.all(grown[a]))


@pytest.mark.parametrize("beams", [360, 1440])
def test_agrees_with_the_per_beam_reference(beams: int) -> None:
    lattice = Lattice.of(runs.room_grid(), margin_cells=5)
    fast = ScanRaster(lattice)
    scans = []
    for t in (0.0, 1.3, 2.9):
        pose = runs.true_pose("a", t)
        angles, ranges = ring(*pose, beams)
        scans.append((pose, ranges))
        fast.add_scan(pose, ranges, angles, max_range=runs.MAX_RANGE)
    slow, hit = reference(lattice, scans, angles, runs.MAX_RANGE)
    # OpenCV's 4-connected rays and the sampled rays differ only by a cell here and there:
    # with dense beams they agree almost everywhere; with sparse beams (8.7 cm apart at
    # 5 m, wider than a cell) every cell one marks lies next to a cell the other marks
    known = (slow != 0) | (fast.log_odds != 0)
    same = np.sign(slow) == np.sign(fast.log_odds)
    if beams >= 1440:
        assert same[known].mean() > 0.99
    assert near(fast.known, slow != 0) and near(slow != 0, fast.known)
    assert near(slow > 0, fast.occupied) and near(fast.occupied, hit)  # walls where hits are
    assert fast.scans == 3


def test_room_walls_and_free_space() -> None:
    grid = runs.room_grid()
    lattice = Lattice.of(grid)
    m = ScanRaster(lattice)
    for t in np.arange(0.0, 8.0, 0.5):
        pose = runs.true_pose("a", float(t))
        m.add_scan(pose, runs.ranges_in_room(*pose), runs.angles(), max_range=runs.MAX_RANGE)
    truth_free, truth_wall = grid.free, grid.occupied
    # the robot drove from (1, 1) to (4.75, 1): room cells within 4.5 m of that are seen
    # (but for a few between the 1-degree beams far out), cells beyond the 5 m range are not
    centres = grid.cell_to_world(np.argwhere(np.ones(grid.shape, bool))).reshape(*grid.shape, 2)
    px = np.clip(centres[..., 0], 1.0, 4.75)
    dist = np.hypot(centres[..., 0] - px, centres[..., 1] - 1.0)
    assert m.free[truth_free & (dist < 4.5)].mean() > 0.97
    assert not m.known[truth_free & (dist > 5.05)].any()
    assert not np.any(m.occupied & truth_free)  # no wall inside the room
    assert m.occupied[truth_wall].mean() > 0.3  # walls within range are walls
    assert not np.any(m.known & grid.unknown)  # nothing seen behind the walls
    out = m.grid()
    assert out.resolution == grid.resolution and out.origin == grid.origin
    assert set(np.unique(out.data).tolist()) == {-1, 0, 100}


def test_no_return_clears_to_max_clear_only() -> None:
    lattice = Lattice(Pose2D(-10.0, -10.0, 0.0), 0.1, (200, 200))
    m = ScanRaster(lattice)
    m.add_scan((0.0, 0.0, 0.0), np.array([np.inf]), np.array([0.0]), max_range=8.0, max_clear=3.0)
    row = m.log_odds[100]
    assert np.all(row[100:129] == L_FREE) and np.all(row[131:] == 0)
    m2 = ScanRaster(lattice)
    m2.add_scan((0.0, 0.0, 0.0), np.array([np.nan, 0.0]), np.array([0.0, 1.0]), max_range=8.0)
    assert np.count_nonzero(m2.log_odds) <= 1  # invalid beams see nothing (the sensor cell)


def test_rotated_lattice_and_clamp() -> None:
    lattice = Lattice(Pose2D(0.0, 0.0, math.pi / 2), 0.1, (50, 50))  # cols run along world +y
    m = ScanRaster(lattice)
    for _ in range(20):
        m.add_scan((-2.5, 2.5, 0.0), np.array([1.0]), np.array([0.0]), max_range=5.0)
    # the sensor at world (-2.5, 2.5) is lattice (col 25, row 25); the beam runs along world
    # +x, i.e. down the rows; the hit at (-1.5, 2.5) is on the edge between rows 15 and 14,
    # and belongs to row 14, the cell the beam enters
    assert m.log_odds[14, 25] == L_CLAMP and m.log_odds[15, 25] == -L_CLAMP
    assert m.log_odds[20, 25] == -L_CLAMP and m.log_odds[13, 25] == 0


def test_lattice_of_with_margin() -> None:
    grid = runs.room_grid()
    lat = Lattice.of(grid, margin_cells=4)
    assert lat.shape == (grid.height + 8, grid.width + 8)
    assert lat.origin.x == pytest.approx(grid.origin.x - 0.2)
    p = grid.cell_to_world(np.array([[0, 0]]))
    assert np.floor(lat.to_cell_float(p)).tolist() == [[4.0, 4.0]]


def test_absorb_adds_and_refuses_other_lattices() -> None:
    lat = Lattice(Pose2D(), 0.1, (10, 10))
    a, b = ScanRaster(lat), ScanRaster(lat)
    a.log_odds[1, 1], b.log_odds[1, 1] = 30, 30
    a.absorb(b)
    assert a.log_odds[1, 1] == L_CLAMP
    with pytest.raises(ValueError):
        a.absorb(ScanRaster(Lattice(Pose2D(), 0.2, (10, 10))))
