"""Where the "walls within one cell" figure of a CARMEN log is lost (docs/slam.md, "Round 8b:
ACES walls"): one SLAM run (with loop closure) per seed, then

- the sensitivity of the measure: the map drawn at the reference poses plus independent
  per-pose noise (x-y sigma, theta sigma), scored against the map of the clean poses;
- by range band: both maps drawn only from the returns in a band of range (the other
  beams ignored), and both maps drawn with a shorter usable range;
- by segment of the trajectory (``--segment`` scans each): the segment's own map against
  the reference map of the same scans, placed once by the whole run's ATE alignment and
  once by the segment's own, the segment's ATE after its own alignment, and how many of its
  returns fall within one cell of the walls of the whole map (reference poses and SLAM
  poses: a self-consistency that needs no reference).

Run from the repository root::

    nice python bench/slam_walls_diagnose.py --log aces --seeds 1
    nice python bench/slam_walls_diagnose.py --log aces --seeds 1 --drift 0,0
    nice python bench/slam_walls_diagnose.py --log aces --seeds 1 --smoke   # a quick check
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from collabslam.geometry import Pose2D, compose, relative
from collabslam.io.scans import read_scans, read_tum
from collabslam.slam.mapper import Slam, SlamConfig
from collabslam.slam.metrics import align_rigid, ate, returns_on_walls, wall_agreement
from collabslam.slam.offline import OdometryDrift, run_log

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slam_datasets import DATASETS, LOGS, relative_to_first, scan_returns  # noqa: E402


def draw(log, poses, config, usable, band=(0.0, np.inf), part=slice(None)):  # type: ignore[no-untyped-def]
    """The map drawn (no matching) at ``poses`` from the scans in ``part``, only returns
    with ``band[0] <= r < band[1]`` (other beams ignored when the band starts above 0, no
    return when it starts at 0), in the frame of the part's first pose."""
    slam = Slam(replace(config, matching=False, loop_closure=False, laser_pose=log.laser_pose))
    lo, hi = band
    for scan, p in zip(log.scans[part], poses[part], strict=True):
        r = scan.ranges.copy()
        out = (r < lo) | (r >= hi)
        r[out] = np.nan if lo > 0 else np.inf
        slam.update(Pose2D(*p), r, scan.angles, max_range=usable)
    return slam.grid()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default="aces", choices=list(LOGS))
    ap.add_argument("--seeds", nargs="*", type=int, default=[1])
    ap.add_argument("--drift", default="0.05,0.05", help="odometry noise a,b")
    ap.add_argument("--segment", type=int, default=40, help="scans per segment")
    ap.add_argument("--smoke", action="store_true", help="first 120 scans only")
    args = ap.parse_args()
    if not DATASETS.is_dir():
        print(f"{DATASETS} not found: run from the repository root", file=sys.stderr)
        return 1
    stem = LOGS[args.log]
    log = read_scans(DATASETS / f"{stem}.log.gz", max_scans=120 if args.smoke else None)
    _stamps, ref_abs = read_tum(DATASETS / f"{stem}.gt.tum")
    ref = relative_to_first(ref_abs[: len(log.scans)])
    cfg = SlamConfig()
    usable = log.range_max
    a, b = (float(v) for v in args.drift.split(","))
    truth = draw(log, ref, cfg, usable)
    returns = scan_returns(log, usable)
    print(f"{args.log}: {len(log.scans)} scans, drift {a:g},{b:g}")
    rng = np.random.default_rng(0)
    for sd in (0.01, 0.02, 0.05):
        noisy = ref + np.column_stack(
            (rng.normal(0, sd, (len(ref), 2)), rng.normal(0, sd / 5, len(ref)))
        )
        w = wall_agreement(draw(log, noisy, cfg, usable), truth, np.zeros(3))
        print(
            f"  reference poses + noise {sd:.2f} m / {sd / 5:.3f} rad: walls {100 * w:.1f} %",
            flush=True,
        )
    for seed in args.seeds:
        run = run_log(
            log, cfg, max_range=usable, drift=OdometryDrift(a, b), rng=np.random.default_rng(seed)
        )
        est = run.trajectory
        grid = run.slam.grid()
        align = align_rigid(est, ref)
        print(
            f" seed {seed}: ATE {ate(est, ref).rmse:.3f} m, walls "
            f"{100 * wall_agreement(grid, truth, align):.1f} %",
            flush=True,
        )
        for band in ((0.0, 5.0), (5.0, 10.0), (10.0, 20.0), (20.0, np.inf)):
            t = draw(log, ref, cfg, usable, band)
            o = draw(log, est, cfg, usable, band)
            print(
                f"  returns {band[0]:g}-{band[1]:g} m: walls "
                f"{100 * wall_agreement(o, t, align):.1f} % of {int(o.occupied.sum())} wall "
                f"cells (reference map: {int(t.occupied.sum())})",
                flush=True,
            )
        for cap in (10.0, 20.0, 30.0):
            t = draw(log, ref, cfg, cap)
            o = draw(log, est, cfg, cap)
            print(f"  usable range {cap:g} m: walls {100 * wall_agreement(o, t, align):.1f} %")
        whole = draw(log, est, cfg, usable)
        n = args.segment
        for k in range(0, len(ref), n):
            part = slice(k, k + n)
            t = draw(log, ref, cfg, usable, part=part)
            o = draw(log, est, cfg, usable, part=part)
            e0, r0 = Pose2D(*est[k]), Pose2D(*ref[k])

            def placed(t_: np.ndarray, e0: Pose2D = e0, r0: Pose2D = r0) -> np.ndarray:
                # segment map frame (pose k of est) -> reference segment frame (pose k of ref)
                return relative(r0, compose(Pose2D(*t_), e0)).as_array()

            own = align_rigid(est[part], ref[part])
            print(
                f"  scans {k:3d}-{min(k + n, len(ref)) - 1:3d} near ({ref[k, 0]:5.1f}, "
                f"{ref[k, 1]:5.1f}): walls {100 * wall_agreement(o, t, placed(align)):5.1f} % "
                f"(own placement {100 * wall_agreement(o, t, placed(own)):5.1f} %), ATE own "
                f"{ate(est[part], ref[part]).rmse:.3f} m; returns on whole map's walls: "
                f"reference {100 * returns_on_walls(truth, ref[part], returns[part]):.1f} %, "
                f"SLAM {100 * returns_on_walls(whole, est[part], returns[part]):.1f} %",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
