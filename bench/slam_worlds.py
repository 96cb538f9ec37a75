"""SLAM end error over many worlds: generated floor plans of every kind plus the shared maps.

Every run is the real simulator (core/sim/loop.py, as ``collabslam simulate`` runs it) with
the default scenario's sensors (scenarios/office_2robots.yaml: 500 beams over 180 degrees,
5.6 m, 10 Hz, 0.01 m range noise; its odometry noise) and two robots at seeded random
starts, each exploring alone with Algorithm 3 on its own SLAM map. Printed per run: each
robot's SLAM end error and odometry end error (metres, own start frame vs the simulator's
truth) and the SLAM statistics; then a table per world kind.

Held out: generated worlds with seeds >= 100 (``--split heldout``) were never used while
choosing parameters; seeds 0-99 (``--split tuned``) were. The shared maps are reported
separately.

Run from the repository root (figures in docs/slam.md were taken this way)::

    nice python bench/slam_worlds.py --split heldout --seeds 100 101 102
    nice python bench/slam_worlds.py --split tuned --seeds 0 1
    nice python bench/slam_worlds.py --shared
    nice python bench/slam_worlds.py --smoke          # one short run (CI)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import yaml

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.robot import SlamContext, SlamLike
from collabslam.sim import loop as sim
from collabslam.sim import scenario as scn
from collabslam.sim.plugins import default_slam
from collabslam.sim.worldgen import WorldKind, generate
from collabslam.slam.mapper import Slam, SlamStats

SHARED_MAPS = Path("../shared/maps")
DEFAULT_SCENARIO = Path("scenarios/office_2robots.yaml")
HELD_OUT_FROM = 100
SIZE_M = {WorldKind.CAMPUS: 40.0}


class TimedSlam:
    """The default SLAM with the CPU time of its updates counted (loop closure included)."""

    def __init__(self, inner: Slam, *, record: bool = False) -> None:
        self.inner = inner
        self.cpu = 0.0
        self.updates = 0
        #: With ``record``: (odometry (3,), ranges (B,)) of every update, and the angles.
        self.inputs: list[tuple[np.ndarray, np.ndarray]] | None = [] if record else None
        self.angles: np.ndarray | None = None

    def update(
        self, odom: Pose2D, ranges: np.ndarray, angles: np.ndarray, *, max_range: float
    ) -> Pose2D:
        if self.inputs is not None:
            self.inputs.append((odom.as_array(), np.array(ranges, dtype=np.float64)))
            self.angles = np.array(angles, dtype=np.float64)
        t0 = time.process_time()
        out = self.inner.update(odom, ranges, angles, max_range=max_range)
        self.cpu += time.process_time() - t0
        self.updates += 1
        return out

    def grid(self) -> OccupancyGrid:
        return self.inner.grid()

    @property
    def stats(self) -> SlamStats:
        return self.inner.stats


def run_world(
    map_path: Path,
    seed: int,
    duration: float,
    slam_params: dict[str, Any],
    on_tick: Any = None,
    record: bool = False,
) -> dict:
    base = scn.load(DEFAULT_SCENARIO)
    data = {
        "map": str(map_path.resolve()),
        "duration": duration,
        "dt": base.dt,
        "seed": seed,
        "robots": [{"name": "r0", "start": "random"}, {"name": "r1", "start": "random"}],
        "lidar": {
            "beams": base.lidar.beams,
            "fov_deg": float(np.degrees(base.lidar.fov)),
            "max_range": base.lidar.max_range,
            "mount_x": base.lidar.mount_x,
            "range_std": base.lidar.range_std,
            "rate_hz": base.lidar.rate_hz,
        },
        "odometry": {
            "translation_std": base.odometry.translation_std,
            "rotation_std": base.odometry.rotation_std,
            "heading_std": base.odometry.heading_std,
            "scale_error": base.odometry.scale_error,
        },
        "detection": {"enabled": False},
        "controller": {"type": "explore"},
        "slam": {"enabled": True, "every": 0.0, "params": slam_params},
        "scans_every": 100000,
    }
    scenario = scn.parse(data, base=Path("."))
    slams: list[TimedSlam] = []

    def factory(ctx: SlamContext) -> SlamLike:
        timed = TimedSlam(cast(Slam, default_slam(ctx)), record=record)
        slams.append(timed)
        return timed

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        hooks = sim.SimHooks(slam=factory, on_tick=on_tick)
        result = sim.run(scenario, Path(tmp), overwrite=True, hooks=hooks)
        wall = time.perf_counter() - t0
    robots = []
    for (name, m), s in zip(result.robots.items(), slams, strict=True):
        robots.append(
            {
                "robot": name,
                "slam_m": m.slam_error_m,
                "odom_m": m.odom_error_m,
                "distance_m": m.distance_m,
                "stats": s.stats.to_json(),
            }
        )
    return {
        "robots": robots,
        "slams": slams,
        "wall_s": wall,
        "slam_ms_per_update": 1e3
        * sum(t.cpu for t in slams)
        / max(sum(t.updates for t in slams), 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("heldout", "tuned"), default="heldout")
    ap.add_argument("--seeds", nargs="*", type=int, default=None)
    ap.add_argument("--kinds", nargs="*", default=[k.value for k in WorldKind])
    ap.add_argument("--shared", action="store_true", help="the shared maps instead")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--no-loop-closure", action="store_true")
    ap.add_argument(
        "--set", nargs="*", default=[], metavar="KEY=VALUE", help="slam.params (YAML values)"
    )
    ap.add_argument("--smoke", action="store_true", help="one 30 s run (CI)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if not SHARED_MAPS.is_dir() or not DEFAULT_SCENARIO.exists():
        print("run from the repository root with ../shared present", file=sys.stderr)
        return 1
    params: dict[str, Any] = {"loop_closure": False} if args.no_loop_closure else {}
    for item in args.set:
        key, _, value = item.partition("=")
        params[key] = yaml.safe_load(value)
    seeds = args.seeds
    if seeds is None:
        seeds = [HELD_OUT_FROM, HELD_OUT_FROM + 1] if args.split == "heldout" else [0, 1]
    if args.split == "heldout" and min(seeds) < HELD_OUT_FROM:
        print(f"held-out seeds are >= {HELD_OUT_FROM}", file=sys.stderr)
        return 2
    if args.split == "tuned" and max(seeds) >= HELD_OUT_FROM:
        print(f"tuning seeds are < {HELD_OUT_FROM}", file=sys.stderr)
        return 2
    duration = 30.0 if args.smoke else args.duration
    jobs: list[tuple[str, Path | None, WorldKind | None]] = []
    if args.shared:
        jobs = [(p.stem, p, None) for p in sorted(SHARED_MAPS.glob("*.yaml"))]
        seeds = seeds if args.seeds is not None else [1]
    else:
        jobs = [(k, None, WorldKind(k)) for k in args.kinds]
    if args.smoke:
        jobs, seeds = jobs[:1], seeds[:1]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, path, kind in jobs:
            for seed in seeds:
                if kind is not None:
                    grid = generate(kind, seed=seed, size_m=SIZE_M.get(kind, 30.0))
                    path = Path(tmp) / f"{kind.value}_{seed}.yaml"
                    mapio.write(path, grid)
                assert path is not None
                out = run_world(path, seed, duration, params)
                for r in out["robots"]:
                    row = {"world": name, "seed": seed, **{k: v for k, v in r.items()}}
                    rows.append(row)
                    print(
                        f"{name:24s} seed {seed:3d} {r['robot']}: SLAM {r['slam_m']:.3f} m, "
                        f"odometry {r['odom_m']:.3f} m, drove {r['distance_m']:.0f} m, loops "
                        f"{r['stats']['loop_closures']}/{r['stats']['loop_attempts']}, "
                        f"degenerate {r['stats']['degenerate']}/{r['stats']['matched']}",
                        flush=True,
                    )
                print(
                    f"  ({out['wall_s']:.0f} s wall, SLAM {out['slam_ms_per_update']:.2f} ms "
                    "CPU per update incl. loop closure)",
                    flush=True,
                )
                rows[-1]["slam_ms_per_update"] = out["slam_ms_per_update"]
    print(f"per world ({'shared maps' if args.shared else args.split}), {duration:.0f} s:")
    total = ok = worse = 0
    for name, _p, _k in jobs:
        sel = [r for r in rows if r["world"] == name]
        s = np.array([r["slam_m"] for r in sel])
        o = np.array([r["odom_m"] for r in sel])
        good = int(np.count_nonzero(s <= 0.15))
        bad = int(np.count_nonzero(s > o))
        total, ok, worse = total + len(s), ok + good, worse + bad
        print(
            f"  {name:24s} SLAM median {np.median(s):.3f} m, max {s.max():.3f} m; odometry "
            f"median {np.median(o):.3f} m; <= 0.15 m: {good}/{len(s)}; worse than odometry: "
            f"{bad}"
        )
    print(f"  all: <= 0.15 m in {ok}/{total} ({100 * ok / max(total, 1):.0f} %), "
          f"worse than odometry in {worse}")  # fmt: skip
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
