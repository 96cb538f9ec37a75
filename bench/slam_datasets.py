"""SLAM on the classic CARMEN datasets of ../shared/datasets (Intel Research Lab, ACES) with
seeded odometry drift: ATE, translational RPE over 1 m and 10 m, walls, time per scan.

For every log and drift seed three runs: SLAM with loop closure, SLAM without loop closure
(front end and sequential graph only), odometry only (mapping at the drifted odometry).
The reference is the log's ``.gt.tum`` (the corrected logs' poses, one per scan; a SLAM
result itself, not independent ground truth). Measures (core/slam/metrics.py, evo's
definitions, implemented here because evo pulls in pandas and seaborn):

- ATE: RMSE of positions after a rigid SE(2) alignment (``evo_ape --align``).
- RPE 1 m / 10 m: RMSE of the translational error of relative motions over 1 m / 10 m of
  reference path (``evo_rpe --delta 1 --delta_unit m``). Published figures on these logs
  (GMapping 0.060-0.070 m) use the authors' hand-checked relation sets: a different
  measure.
- walls: the fraction of the SLAM map's wall cells within one cell of the walls of the map
  drawn (same mapper, no matching) at the reference poses, the SLAM map placed by the ATE
  alignment.
- ms/scan: mean CPU time of one update (this process; wall time is printed too but
  means little on a shared machine) (loop closures and rebuilds included, so
  amortised), over every scan of the log; the numba kernels are compiled (or loaded from
  their cache) by a warm-up run over the log's first 200 scans before anything is timed.

Run from the repository root (figures in docs/slam.md were taken this way)::

    nice python bench/slam_datasets.py                      # both logs, seeds 1-3
    nice python bench/slam_datasets.py --logs aces --seeds 1 --smoke
    nice python bench/slam_datasets.py --seeds 1 2 3 --loop-only   # SLAM + loop closure only
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

from collabslam.geometry import Pose2D
from collabslam.io.config import read_config
from collabslam.io.scans import read_scans, read_tum
from collabslam.slam.mapper import Slam, SlamConfig
from collabslam.slam.metrics import align_rigid, ate, returns_on_walls, rpe, wall_agreement
from collabslam.slam.offline import OdometryDrift, run_log

DATASETS = Path("../shared/datasets")
LOGS = {"intel": "intel-corrected", "aces": "aces-corrected"}


def relative_to_first(poses: np.ndarray) -> np.ndarray:
    p0 = poses[0]
    c, s = np.cos(p0[2]), np.sin(p0[2])
    dx, dy = poses[:, 0] - p0[0], poses[:, 1] - p0[1]
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, poses[:, 2] - p0[2]))


def reference_map(log, reference: np.ndarray, config: SlamConfig, usable: float):  # type: ignore[no-untyped-def]
    slam = Slam(replace(config, matching=False, loop_closure=False, laser_pose=log.laser_pose))
    for scan, p in zip(log.scans, reference, strict=True):
        slam.update(Pose2D(*p), scan.ranges, scan.angles, max_range=usable)
    return slam.grid()


def scan_returns(log, usable: float) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    """Every scan's returns shorter than ``usable`` as (K, 2) points in the base frame."""
    lp = log.laser_pose
    c, s = np.cos(lp.theta), np.sin(lp.theta)
    out = []
    for scan in log.scans:
        r = scan.ranges
        ok = np.isfinite(r) & (r > 0) & (r < usable)
        lx, ly = r[ok] * np.cos(scan.angles[ok]), r[ok] * np.sin(scan.angles[ok])
        out.append(np.column_stack((lp.x + c * lx - s * ly, lp.y + s * lx + c * ly)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", nargs="*", default=list(LOGS), choices=list(LOGS))
    ap.add_argument("--seeds", nargs="*", type=int, default=[1, 2, 3])
    ap.add_argument("--drift", default="0.05,0.05", help="odometry noise a,b (module doc)")
    ap.add_argument("--max-range", type=float, default=None, help="usable range, metres")
    ap.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="SlamConfig fields (YAML values)"
    )
    ap.add_argument(
        "--loop-only", action="store_true", help="only the SLAM + loop closure run (faster)"
    )
    ap.add_argument("--smoke", action="store_true", help="first 120 scans only (CI)")
    ap.add_argument("--json", type=Path, default=None, help="also write all rows here")
    args = ap.parse_args()
    if not DATASETS.is_dir():
        print(f"{DATASETS} not found: run from the repository root", file=sys.stderr)
        return 1
    a, b = (float(v) for v in args.drift.split(","))
    drift = OdometryDrift(a, b)
    base = read_config(
        SlamConfig,
        {k: yaml.safe_load(v) for k, _, v in (item.partition("=") for item in args.set)},
        where="--set",
    )
    variants = {
        "SLAM + loop closure": base,
        "SLAM, no loop closure": replace(base, loop_closure=False),
        "odometry only": replace(base, matching=False, loop_closure=False),
    }
    if args.loop_only:
        variants = {"SLAM + loop closure": base}
    rows = []
    for name in args.logs:
        stem = LOGS[name]
        log = read_scans(DATASETS / f"{stem}.log.gz", max_scans=120 if args.smoke else None)
        _stamps, ref_abs = read_tum(DATASETS / f"{stem}.gt.tum")
        ref = relative_to_first(ref_abs[: len(log.scans)])
        usable = log.range_max if args.max_range is None else min(args.max_range, log.range_max)
        truth = reference_map(log, ref, base, usable)
        returns = scan_returns(log, usable)
        ref_on_walls = returns_on_walls(truth, ref, returns)
        warm = replace(log, scans=log.scans[:200])
        run_log(warm, base, max_range=usable, drift=drift, rng=np.random.default_rng(0))
        print(
            f"{name}: {len(log.scans)} scans, {len(log.scans[0].ranges)} beams, range_max "
            f"{log.range_max:g} m, usable {usable:g} m, drift {a:g},{b:g}; reference map: "
            f"{100 * ref_on_walls:.1f} % of returns within one cell of its walls",
            flush=True,
        )
        for seed in args.seeds:
            for label, cfg in variants.items():
                run = run_log(
                    log, cfg, max_range=usable, drift=drift, rng=np.random.default_rng(seed)
                )
                est = run.trajectory
                grid = run.slam.grid()
                align = align_rigid(est, ref)
                row = {
                    "log": name,
                    "seed": seed,
                    "run": label,
                    "ate_m": ate(est, ref).rmse,
                    "rpe1_m": rpe(est, ref, 1.0).rmse,
                    "rpe10_m": rpe(est, ref, 10.0).rmse,
                    "walls": wall_agreement(grid, truth, align),
                    "on_walls": returns_on_walls(grid, est, returns),
                    "ms_per_scan": 1e3 * run.cpu_seconds / len(log.scans),
                    "wall_ms_per_scan": 1e3 * run.seconds / len(log.scans),
                    "end_odom_error_m": float(np.hypot(*(run.odometry[-1, :2] - ref[-1, :2]))),
                    "stats": run.slam.stats.to_json(),
                }
                rows.append(row)
                print(
                    f"  seed {seed} {label:22s} ATE {row['ate_m']:.3f} m  RPE 1 m "
                    f"{row['rpe1_m']:.3f} m  10 m {row['rpe10_m']:.3f} m  walls "
                    f"{100 * row['walls']:.1f} % (returns on own walls "
                    f"{100 * row['on_walls']:.1f} %)  "
                    f"{row['ms_per_scan']:.2f} ms CPU/scan "
                    f"({row['wall_ms_per_scan']:.2f} wall)  "
                    f"(odometry ends {row['end_odom_error_m']:.2f} m off; loops "
                    f"{row['stats']['loop_closures']}/{row['stats']['loop_attempts']}, "
                    f"rebuilds {row['stats']['rebuilds']}, degenerate "
                    f"{row['stats']['degenerate']})",
                    flush=True,
                )
    print("mean over seeds:")
    for name in args.logs:
        for label in variants:
            sel = [r for r in rows if r["log"] == name and r["run"] == label]
            if sel:
                keys = ("ate_m", "rpe1_m", "rpe10_m", "walls", "on_walls", "ms_per_scan")
                m = {k: float(np.mean([r[k] for r in sel])) for k in keys}
                print(
                    f"  {name:5s} {label:22s} ATE {m['ate_m']:.3f}  RPE1 {m['rpe1_m']:.3f}  "
                    f"RPE10 {m['rpe10_m']:.3f}  walls {100 * m['walls']:.1f} %  "
                    f"on own walls {100 * m['on_walls']:.1f} %  "
                    f"{m['ms_per_scan']:.2f} ms CPU/scan"
                )
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
