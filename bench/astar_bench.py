"""A* benchmark: 1000 x 1000 costmaps between far corners, against pyastar2d.

Three grids, each inflated by the Pioneer's radius plus a 0.3 m cost band (core/nav/costmap.py):

- ``building``: ../shared/maps/seed_meeting (the paper's world) resampled to 1000 x 1000
  (0.03 m cells); from the end of one wing to the end of the other.
- ``clutter``: 50 x 50 m at 0.05 m with 400 random wall segments and boxes (seeded): a
  hard case, most of the grid is searched.
- ``open``: an empty 50 x 50 m room.

Both planners get the same grid: ours the costmap (``inf`` lethal), pyastar2d its weights
``1 + cost`` (``inf`` lethal, 8-connected). Note pyastar2d charges a diagonal step like a
straight one (its paths are longer in metres); ours charges sqrt(2). Figures are medians
over ``--repeat`` runs after one warm-up (the kernel is C compiled at install:
core/nav/_astar.c).

Usage (repo root; run with ``nice`` on a shared machine)::

    nice python bench/astar_bench.py [--size 1000] [--repeat 11] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.nav import astar, costmap


def clutter(size: int, rng: np.random.Generator) -> OccupancyGrid:
    data = np.zeros((size, size), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    for _ in range(400 * size * size // 1_000_000):
        r, c = rng.integers(0, size, 2)
        if rng.random() < 0.5:  # a wall segment
            length = int(rng.integers(20, 200))
            if rng.random() < 0.5:
                data[r : r + 2, c : c + length] = 100
            else:
                data[r : r + length, c : c + 2] = 100
        else:  # a box
            h, w = rng.integers(5, 40, 2)
            data[r : r + h, c : c + w] = 100
    keep = 40  # keep the far corners open
    data[1:keep, 1:keep] = 0
    data[-keep:-1, -keep:-1] = 0
    return OccupancyGrid(data, 0.05, Pose2D())


def timed(fn, repeat: int) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    fn()
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def path_length(cells: np.ndarray) -> float:
    return float(np.hypot(*np.diff(cells.astype(float), axis=0).T).sum())


def main() -> int:
    ap = argparse.ArgumentParser(description="A* on a 1000 x 1000 costmap vs pyastar2d")
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=11)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--grids", nargs="*", default=["building", "clutter", "open"])
    args = ap.parse_args()
    for name in args.grids:
        print(f"== {name}")
        bench(name, args.size, args.repeat, args.seed)
    return 0


def building(size: int) -> OccupancyGrid | None:
    import cv2

    from collabslam.io import mapio

    path = Path("../shared/maps/seed_meeting.yaml")
    if not path.exists():
        return None
    src = mapio.read(path)
    data = cv2.resize(src.data, (size, size), interpolation=cv2.INTER_NEAREST)
    return OccupancyGrid(data, src.resolution * src.width / size, src.origin)


def far_corners(
    cm: costmap.Costmap, toward: tuple[tuple[float, float], tuple[float, float]]
) -> tuple[tuple[int, int], tuple[int, int]]:
    """Traversable cells nearest to two opposite grid corners (fractions of the size)."""
    rr, cc = np.nonzero(cm.traversable)
    h, w = cm.shape
    out = []
    for fy, fx in toward:
        k = int(np.argmin(np.hypot(rr - fy * h, cc - fx * w)))
        out.append((int(rr[k]), int(cc[k])))
    return out[0], out[1]


def bench(name: str, size: int, repeat: int, seed: int) -> None:
    if name == "building":
        maybe = building(size)
        if maybe is None:
            print("../shared/maps is not present: skipped")
            return
        grid = maybe
        corners = ((1.0, 0.0), (0.0, 1.0))  # top-left wing to bottom-right wing
    elif name == "clutter":
        grid = clutter(size, np.random.default_rng(seed))
        corners = ((0.0, 0.0), (1.0, 1.0))
    else:
        data = np.zeros((size, size), np.int8)
        data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
        grid = OccupancyGrid(data, 0.05, Pose2D())
        corners = ((0.0, 0.0), (1.0, 1.0))
    build_s, cm = timed(lambda: costmap.build(grid), repeat)
    assert isinstance(cm, costmap.Costmap)
    start, goal = far_corners(cm, corners)
    ours_s, res = timed(lambda: astar.search(cm.cost, start, goal), repeat)
    path, cost, expanded = res  # type: ignore[misc]
    print(
        f"grid {size} x {size}, {int(np.count_nonzero(cm.traversable))} "
        f"traversable cells; start {start} goal {goal}"
    )
    print(f"costmap build (distance transform + band): {1000 * build_s:.1f} ms median")
    print(
        f"collabslam A* (C, 4-ary heap): {1000 * ours_s:.1f} ms median, "
        f"{expanded} expanded, path {len(path)} cells, length {path_length(path):.1f} cells, "
        f"cost {cost:.1f}"
    )
    smooth_s, short = timed(lambda: astar.shortcut(cm.cost, path), repeat)
    print(f"shortcutting: {1000 * smooth_s:.1f} ms median, {len(short)} vertices")  # type: ignore[arg-type]
    try:
        import pyastar2d
    except ImportError:
        print("pyastar2d not installed: no comparison")
        return
    weights = (1.0 + cm.cost).astype(np.float32)
    theirs_s, theirs = timed(
        lambda: pyastar2d.astar_path(weights, start, goal, allow_diagonal=True), repeat
    )
    if theirs is None:
        print("pyastar2d found no path")
        return
    their_path = np.asarray(theirs)
    their_cost = astar.step_costs(cm.cost, their_path.astype(np.int64)).sum()
    print(
        f"pyastar2d (C++): {1000 * theirs_s:.1f} ms median, path {len(their_path)} cells, "
        f"length {path_length(their_path):.1f} cells, cost under our metric {their_cost:.1f}"
    )
    print(f"ratio ours / pyastar2d: {ours_s / theirs_s:.2f}")


if __name__ == "__main__":
    sys.exit(main())
