"""Merge speed: two W x W maps, N rotation hypotheses, epsilon on/off, one core.

The pair is made from a real floor plan (../shared/maps/stage_autolab, 20 x 17 m) resampled
so that its known area is larger than W cells: map A is a W x W crop, map B is the plan
rotated by 37 degrees and shifted, also W x W (cells outside the plan unknown). Walls of
a resampled plan are several cells thick, so these maps have more occupied cells than a
SLAM map of the same size would: a conservative load.

Times are ``PairResult.time_s`` (everything but file I/O: preparation, spectra, coarse
correlations, refinement, evidence), median and minimum of ``--repeats`` runs after one
warm-up run (start-up excluded: the evidence kernel is numba-compiled, cached on disk),
and the median CPU time of the process over the same call (``time.process_time``), which
a loaded machine inflates less than wall time. Every run's answer is checked against the
true transform.

Usage (from the repo root; on a shared machine run with nice and expect noise)::

    nice python bench/merge_speed.py                  # W = 1000, 2000; N = 1..20; eps 0, 2
    nice python bench/merge_speed.py --sizes 1000 --hypotheses 15 --repeats 9
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from collabslam.geometry import Pose2D  # noqa: E402
from collabslam.grid import OccupancyGrid  # noqa: E402
from collabslam.io import mapio  # noqa: E402
from collabslam.merge.evaluation import rms_error  # noqa: E402
from collabslam.merge.pair import merge_pair  # noqa: E402
from collabslam.merge.prepare import classes, resample_classes  # noqa: E402
from collabslam.merge.types import SearchConfig  # noqa: E402

cv2.setNumThreads(1)
ROTATION_DEG = 37.0


def make_pair(world: OccupancyGrid, size: int) -> tuple[OccupancyGrid, OccupancyGrid, Pose2D]:
    """Two ``size`` x ``size`` maps of ``world`` resampled; returns (a, b, true T_ab)."""
    longest = max(world.shape)
    res = world.resolution * longest / (1.3 * size)
    cls = resample_classes(classes(world), world.resolution / res)
    values = np.array([-1, 0, 100], np.int8)[cls]
    h, w = values.shape
    a = np.full((size, size), -1, np.int8)
    a[: min(h, size), : min(w, size)] = values[:size, :size]
    # B: the plan rotated about its centre by ROTATION_DEG and shifted, in a W x W frame
    centre = (w / 2.0, h / 2.0)
    rot = cv2.getRotationMatrix2D(centre, ROTATION_DEG, 1.0)
    rot[:, 2] += (size / 2.0 - centre[0] + 0.1 * size, size / 2.0 - centre[1] - 0.05 * size)
    b = cv2.warpAffine(
        cls,
        rot,
        (size, size),
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    grid_a = OccupancyGrid(a, res, Pose2D(0.0, 0.0, 0.0))
    grid_b = OccupancyGrid(np.array([-1, 0, 100], np.int8)[b], res, Pose2D(0.0, 0.0, 0.0))
    # cv2's matrix maps A-pixel (x, y) to B-pixel: x_b = M [x_a, y_a, 1]; invert it for T_ab
    m = np.vstack([rot, [0.0, 0.0, 1.0]])
    inv = np.linalg.inv(m)  # B pixel -> A pixel (pixel centres at integer coordinates)
    theta = math.atan2(inv[1, 0], inv[0, 0])
    # pixel coordinates are p_m / res - 0.5 in both maps (origins at 0)
    off = inv[:2, 2] + 0.5 - inv[:2, :2] @ np.array([0.5, 0.5])
    return grid_a, grid_b, Pose2D(float(off[0] * res), float(off[1] * res), theta)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", type=Path, default=Path("../shared/maps"))
    ap.add_argument("--sizes", default="1000,2000")
    ap.add_argument("--hypotheses", default="1,2,5,10,15,20")
    ap.add_argument("--epsilons", default="0,2")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    world_path = args.maps / "stage_autolab.yaml"
    if not world_path.exists():
        print(f"{world_path}: not found (run from the repo root with ../shared present)")
        return 1
    world = mapio.read(world_path)
    print(f"merge speed, one core, median of {args.repeats} (machine shared with other jobs)")
    print(
        f"{'size':>9} {'walls':>7} {'N':>3} {'eps':>4} {'median s':>9} {'min s':>7} "
        f"{'cpu s':>6} {'hyps':>5} {'err cells':>9} {'confident':>9}"
    )
    for size in (int(s) for s in args.sizes.split(",")):
        a, b, true = make_pair(world, size)
        walls = int(np.count_nonzero(b.occupied))
        merge_pair(a, b)  # warm-up (numba cache of the evidence kernel, page faults)
        for eps in (float(e) for e in args.epsilons.split(",")):
            for n in (int(k) for k in args.hypotheses.split(",")):
                times, cpu, r = [], [], None
                for _ in range(args.repeats):
                    c0 = time.process_time()
                    r = merge_pair(a, b, search=SearchConfig(hypotheses=n, epsilon_deg=eps))
                    cpu.append(time.process_time() - c0)
                    times.append(r.time_s)
                assert r is not None
                err = rms_error(b, r.transform, true)
                print(
                    f"{size:>4}x{size:<4} {walls:>7} {n:>3} {eps:>4g} "
                    f"{statistics.median(times):>9.3f} {min(times):>7.3f} "
                    f"{statistics.median(cpu):>6.3f} {len(r.hypotheses):>5} {err:>9.2f} "
                    f"{str(r.confident):>9}"
                )
                sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
