"""Exploration benchmark: one robot with SLAM and Algorithm 3 (or the local explorer alone).

For each map: the robot starts at the traversable cell with the most clearance in the
largest reachable region; the run uses the real simulator (core/sim/loop.py) and SLAM
(core/slam/mapper.py). Coverage at time t is the fraction of the *reachable free area* that the
robot's SLAM map shows as free, where the reachable free area is the map's free cells within
``SEEN_M`` of a cell the robot's body can reach from its start and connected to the start
through free cells (what a 5.6 m LIDAR can see from where it can go, but not space behind
glass, beyond gaps it cannot pass, or inside outlined obstacles). SLAM cells
are looked up through the known start pose (SLAM frame = start pose).

Also measured: the longest time the robot stays within ``STUCK_RADIUS_M`` of one point
("stuck"), and with ``--mode local`` the same for the local explorer alone (no SLAM) on every
map in ../shared/maps.

Usage (from the repo root; figures were taken with ``nice`` on a loaded 2-core machine)::

    nice python bench/explore_bench.py --mode explore \
        --maps seed_meeting stage_hospital_section stage_cave
    nice python bench/explore_bench.py --mode local --duration 600 --random-starts 2
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from collabslam.geometry import Pose2D, apply, invert
from collabslam.io import mapio
from collabslam.nav import costmap
from collabslam.nav.exploration import Algorithm3, ExplorationConfig
from collabslam.nav.explorer import LocalExplorer
from collabslam.robot import Controller, ControllerContext
from collabslam.sim import loop as sim
from collabslam.sim import scenario as scn

MAPS = Path("../shared/maps")
SEEN_M = 1.5
STUCK_RADIUS_M = 0.3
SAMPLE_S = 5.0


def start_pose(grid, radius: float) -> tuple[Pose2D, np.ndarray]:
    """Start at the most open cell of the largest region the body can reach; also return
    the reachable free mask (H, W)."""
    import cv2

    cm = costmap.build(grid, costmap.CostmapConfig(robot_radius_m=radius, inflation_radius_m=0))
    n, lab, stats, _ = cv2.connectedComponentsWithStats(cm.traversable.astype(np.uint8), 8)
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = lab == big
    i = int(np.argmax(np.where(region, cm.clearance_m, -1.0)))
    r, c = divmod(i, grid.width)
    x, y = grid.cell_to_world(np.array([[r, c]]))[0]
    near = cv2.distanceTransform((~region).astype(np.uint8), cv2.DIST_L2, 5) * grid.resolution
    # free space connected to the start (4-connected: no leaks through diagonal wall gaps),
    # so the hollow inside of an outlined obstacle does not count
    _, free_lab = cv2.connectedComponents(grid.free.astype(np.uint8), connectivity=4)
    reachable_free = (free_lab == free_lab[r, c]) & (near <= SEEN_M)
    return Pose2D(float(x), float(y), 0.0), reachable_free


def coverage(slam_grid, start: Pose2D, world_xy: np.ndarray) -> float:
    pts = apply(invert(start), world_xy)
    cells = slam_grid.world_to_cell(pts)
    ok = slam_grid.in_bounds(cells)
    free = np.zeros(len(pts), bool)
    free[ok] = slam_grid.free[cells[ok, 0], cells[ok, 1]]
    return float(free.mean())


def longest_stuck(t: np.ndarray, xy: np.ndarray, radius: float) -> float:
    """Longest span during which the robot stays within ``radius`` of where it began."""
    worst = 0.0
    j = 0
    n = len(t)
    for i in range(n):
        if j < i:
            j = i
        while j + 1 < n and math.hypot(*(xy[j + 1] - xy[i])) <= radius:
            j += 1
        worst = max(worst, t[j] - t[i])
        if j == n - 1:
            break
    return worst


def run_one(
    name: str, mode: str, duration: float, seed: int, random_start: bool = False
) -> dict[str, object]:
    yaml_path = (MAPS / f"{name}.yaml").resolve()
    grid = mapio.read(yaml_path)
    start, reach = start_pose(grid, 0.25)
    world_xy = grid.cell_to_world(np.argwhere(reach))
    data = {
        "map": str(yaml_path),
        "duration": duration,
        "dt": 0.1,
        "seed": seed,
        # random: the simulator draws a free start from the seed (anywhere free, so also in
        # rooms the most open start never reaches)
        "robots": [{"name": "r0"} if random_start else {"name": "r0", "start": start.to_json()}],
        "detection": {"enabled": False},
        "scans_every": 1000,
        "slam": {"enabled": mode == "explore"},
    }
    scenario = scn.parse(data, base=Path("."))
    controllers: list[object] = []

    def make(ctx: ControllerContext) -> Controller:
        ctrl: Controller
        if mode == "explore":
            ctrl = Algorithm3(ExplorationConfig(), rng=ctx.rng)
        else:
            ctrl = LocalExplorer(rng=ctx.rng)
        controllers.append(ctrl)
        return ctrl

    samples: list[tuple[float, float]] = []
    times: list[float] = []
    track: list[np.ndarray] = []

    def on_tick(state: sim.TickState) -> None:
        times.append(state.t)
        track.append(state.true[0, :2].copy())
        slam = state.slam[0]
        if slam is not None and (not samples or state.t - samples[-1][0] >= SAMPLE_S - 1e-9):
            samples.append((state.t, coverage(slam.grid(), start, world_xy)))

    wall = time.perf_counter()
    run_dir = Path("/tmp/collabslam_explore_bench") / f"{name}_{mode}"
    result = sim.run(
        scenario, run_dir, overwrite=True, hooks=sim.SimHooks(controller=make, on_tick=on_tick)
    )
    wall = time.perf_counter() - wall
    ctrl = controllers[0]
    end = len(times)
    if isinstance(ctrl, Algorithm3):  # standing still once exploration is done is not stuck
        done = [e.t for e in ctrl.events if e.what == "done"]
        if done:
            end = int(np.searchsorted(np.array(times), done[0]))
    stuck = longest_stuck(np.array(times[:end]), np.array(track[:end]), STUCK_RADIUS_M)
    out: dict[str, object] = {
        "map": name,
        "mode": mode,
        "sim_s": duration,
        "seed": seed,
        "start": "random" if random_start else "most open",
        "wall_s": round(wall, 1),
        "longest_stuck_s": round(stuck, 1),
        "reachable_free_m2": round(len(world_xy) * grid.resolution**2, 1),
        # seconds the robot body touched a wall (the simulator's contact metric, if present)
        "contact_s": getattr(result.robots["r0"], "contact_s", None),
    }
    ctrl = controllers[0]
    if mode == "explore":
        cov = np.array(samples)
        for level in (0.5, 0.8, 0.9, 0.95):
            hit = np.flatnonzero(cov[:, 1] >= level)
            out[f"t{int(level * 100)}_s"] = float(cov[hit[0], 0]) if hit.size else None
        out["final_coverage"] = round(float(cov[-1, 1]), 3)
        out["coverage"] = [[round(a, 1), round(b, 4)] for a, b in cov.tolist()]
        assert isinstance(ctrl, Algorithm3)
        kinds = [e.what for e in ctrl.events]
        out["events"] = {k: kinds.count(k) for k in sorted(set(kinds))}
        out["phase_end"] = ctrl.phase.value
        out["done_s"] = next((e.t for e in ctrl.events if e.what == "done"), None)
    else:
        assert isinstance(ctrl, LocalExplorer)
        out["recoveries"] = ctrl.recoveries
    return out


def plot(results: list[dict[str, object]], target: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for res in results:
        cov = np.array(res["coverage"])
        ax.plot(cov[:, 0], 100 * cov[:, 1], label=str(res["map"]))
    ax.axhline(90, color="grey", lw=0.8, ls="--")
    ax.axhline(95, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("reachable free area mapped (%)")
    ax.set_title("One robot, SLAM + Algorithm 3")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=120)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mode", choices=["explore", "local"], default="explore")
    ap.add_argument("--maps", nargs="*", default=None)
    ap.add_argument("--duration", type=float, default=900.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--plot", type=Path, default=Path("docs/figures/nav_coverage.png"))
    ap.add_argument("--json", type=Path, default=None, help="also write all results here")
    ap.add_argument(
        "--random-starts",
        type=int,
        default=0,
        help="local mode: also run from this many seeded random starts per map",
    )
    args = ap.parse_args()
    if not MAPS.exists():
        print("../shared/maps is not present", file=sys.stderr)
        return 1
    names = args.maps or sorted(p.stem for p in MAPS.glob("*.yaml"))
    results = []
    for name in names:
        runs = [(args.seed, False)]
        if args.mode == "local":
            runs += [(args.seed + 1 + k, True) for k in range(args.random_starts)]
        for seed, random_start in runs:
            res = run_one(name, args.mode, args.duration, seed, random_start)
            results.append(res)
            brief = {k: v for k, v in res.items() if k != "coverage"}
            print(json.dumps(brief), flush=True)
    if args.mode == "explore" and results:
        plot(results, args.plot)
        print(f"plot: {args.plot}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
