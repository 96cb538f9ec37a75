"""Benchmark of the per-robot SLAM (issue 5): simulated drive and the real bag.

Simulation: a robot drives 5 minutes through ../shared/maps/seed_meeting along A* legs
between random goals (true path through free space with clearance), a 360-beam LIDAR at
5.6 m is cast with :func:`collabslam.raycast.cast_rays` (Gaussian range noise), and wheel
odometry drifts with per-metre and per-radian noise plus constant scale errors like Stage's
``odom_error``. Printed: SLAM vs odometry-only trajectory RMSE, the acceptance index omega
of the robot's map placed in the world by its true start pose, and the cost of one update.

Real bag: ../shared/bags/seed_lgfloor2.bag is mapped with and without scan matching; each
map is fitted to ../shared/maps/seed_lgfloor by a brute-force rigid search (rotation grid,
translation by correlation) maximising the number of its wall cells within one cell of the
truth's walls. Printed: that fraction and omega at the fit; the figure goes to
docs/figures/slam_lgfloor.png.

Run (figures in docs/slam.md were taken this way, on a shared, loaded machine)::

    nice python bench/slam_bench.py            # both parts
    nice python bench/slam_bench.py --smoke    # 20 s of driving and 200 bag scans, no figures
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, compose, relative
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.io.bag import read_scans
from collabslam.merge.pair import merge_pair
from collabslam.raycast import cast_rays
from collabslam.slam.mapper import Slam, SlamConfig

SHARED = Path("../shared")
MEETING = SHARED / "maps" / "seed_meeting.yaml"
LGFLOOR = SHARED / "maps" / "seed_lgfloor.yaml"
BAG = SHARED / "bags" / "seed_lgfloor2.bag"
FIGURES = Path("docs/figures")

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------------------
# Map comparison
# --------------------------------------------------------------------------------------
def resample_into(src: OccupancyGrid, transform: Pose2D, dst: OccupancyGrid) -> NDArray[np.int8]:
    """``src`` drawn on ``dst``'s cells (nearest cell), where ``transform`` maps src's frame
    into dst's frame. Unknown (-1) where src has no cell."""
    rows, cols = np.indices(dst.shape)
    centres = dst.cell_to_world(np.column_stack((rows.ravel(), cols.ravel())))
    inv = relative(transform, Pose2D())
    c, s = math.cos(inv.theta), math.sin(inv.theta)
    pts = np.column_stack(
        (
            c * centres[:, 0] - s * centres[:, 1] + inv.x,
            s * centres[:, 0] + c * centres[:, 1] + inv.y,
        )
    )
    cells = src.world_to_cell(pts)
    inside = src.in_bounds(cells)
    out = np.full(rows.size, -1, np.int8)
    out[inside] = src.data[cells[inside, 0], cells[inside, 1]]
    return out.reshape(dst.shape)


def acceptance(a: NDArray[np.int8], b: NDArray[np.int8]) -> float:
    """Carpin's acceptance index agr / (agr + dis) over cells known in both (same layout)."""
    a_occ, a_free = a >= 65, (a >= 0) & (a <= 19)
    b_occ, b_free = b >= 65, (b >= 0) & (b <= 19)
    agr = np.count_nonzero(a_occ & b_occ) + np.count_nonzero(a_free & b_free)
    dis = np.count_nonzero(a_occ & b_free) + np.count_nonzero(a_free & b_occ)
    return agr / (agr + dis) if agr + dis else 0.0


def wall_fraction(grid: OccupancyGrid, transform: Pose2D, truth: OccupancyGrid) -> float:
    """Fraction of ``grid``'s wall cells within one cell of ``truth``'s walls."""
    near = cv2.dilate(truth.occupied.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    pts = grid.cell_to_world(np.argwhere(grid.occupied))
    c, s = math.cos(transform.theta), math.sin(transform.theta)
    world = np.column_stack(
        (c * pts[:, 0] - s * pts[:, 1] + transform.x, s * pts[:, 0] + c * pts[:, 1] + transform.y)
    )
    cells = truth.world_to_cell(world)
    inside = truth.in_bounds(cells)
    hit = np.zeros(len(cells), bool)
    hit[inside] = near[cells[inside, 0], cells[inside, 1]]
    return float(hit.mean()) if len(hit) else 0.0


def _best_shift(
    points: FloatArray, target: NDArray[np.float32], res: float, corner: tuple[float, float]
) -> tuple[float, float, float]:
    """Best translation of (N, 2) points onto a float target image (nav layout, lower-left
    corner ``corner``, cell ``res``) by correlation: (score, tx, ty)."""
    qmin = points.min(axis=0)
    cells = np.floor((points - qmin) / res).astype(np.int64)
    h_t, w_t = int(cells[:, 1].max()) + 1, int(cells[:, 0].max()) + 1
    tmpl = np.zeros((h_t, w_t), np.float32)
    np.add.at(tmpl, (cells[:, 1], cells[:, 0]), 1.0)
    pad = cv2.copyMakeBorder(target, h_t, h_t, w_t, w_t, cv2.BORDER_CONSTANT, value=0)
    resp = cv2.matchTemplate(pad, tmpl, cv2.TM_CCORR)
    _, best, _, (c0, r0) = cv2.minMaxLoc(resp)
    tx = corner[0] + (c0 - w_t) * res - qmin[0]
    ty = corner[1] + (r0 - h_t) * res - qmin[1]
    return float(best), float(tx), float(ty)


def fit_rigid(grid: OccupancyGrid, truth: OccupancyGrid) -> Pose2D:
    """Brute-force rigid transform (grid frame -> truth frame) maximising the number of the
    grid's wall cells on the truth's (dilated) walls: 2-degree steps at 4x coarser cells, then
    0.2-degree steps around the best at full resolution."""
    pts = grid.cell_to_world(np.argwhere(grid.occupied))
    ox, oy = truth.origin.x, truth.origin.y
    near = cv2.dilate(truth.occupied.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(np.float32)
    coarse = cv2.resize(near, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)

    def search(thetas: FloatArray, target: NDArray[np.float32], res: float) -> Pose2D:
        best = (-1.0, Pose2D())
        for th in thetas:
            c, s = math.cos(th), math.sin(th)
            rot = np.column_stack((c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]))
            score, tx, ty = _best_shift(rot, target, res, (ox, oy))
            if score > best[0]:
                best = (score, Pose2D(tx, ty, float(th)))
        return best[1]

    first = search(np.radians(np.arange(0.0, 360.0, 2.0)), coarse, truth.resolution * 4)
    return search(first.theta + np.radians(np.arange(-3.0, 3.01, 0.2)), near, truth.resolution)


# --------------------------------------------------------------------------------------
# Simulated drive
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Drive:
    true: FloatArray  # (N, 3) world poses
    odom: FloatArray  # (N, 3) odometry poses (odometry frame = start pose)


def drive(
    world: OccupancyGrid,
    rng: np.random.Generator,
    *,
    duration: float,
    dt: float,
    clearance: float = 0.4,
    speed: float = 0.4,
    turn_rate: float = 1.0,
) -> FloatArray:
    """True poses (N, 3) of a robot following A* legs between random goals."""
    import pyastar2d

    free = world.free.astype(np.uint8)
    dist = cv2.distanceTransform(free, cv2.DIST_L2, 5) * world.resolution
    ok = dist >= clearance
    n_lab, labels = cv2.connectedComponents(ok.astype(np.uint8))
    biggest = np.argmax(np.bincount(labels[ok]))
    ok &= labels == biggest
    weights = np.where(ok, 1.0 + 2.0 / np.maximum(dist, 0.05), np.inf).astype(np.float32)
    cells = np.argwhere(ok)
    here = tuple(int(v) for v in cells[rng.integers(len(cells))])
    xy = world.cell_to_world(np.array([here]))[0]
    pose = np.array([xy[0], xy[1], rng.uniform(-math.pi, math.pi)])
    out = [pose.copy()]
    steps = int(round(duration / dt))
    path: FloatArray = np.empty((0, 2))
    k = 0
    while len(out) <= steps:
        if k >= len(path):
            goal = tuple(int(v) for v in cells[rng.integers(len(cells))])
            rc = pyastar2d.astar_path(weights, here, goal, allow_diagonal=True)
            if rc is None or len(rc) < 20:
                continue
            here = goal
            path = world.cell_to_world(rc)[::4]
            k = 0
        target = path[k]
        dx, dy = target[0] - pose[0], target[1] - pose[1]
        if math.hypot(dx, dy) < 0.15:
            k += 1
            continue
        err = math.remainder(math.atan2(dy, dx) - pose[2], 2 * math.pi)
        w = float(np.clip(2.0 * err, -turn_rate, turn_rate))
        v = speed * max(0.0, math.cos(err)) ** 4
        pose = pose + np.array([v * dt * math.cos(pose[2]), v * dt * math.sin(pose[2]), w * dt])
        pose[2] = math.remainder(pose[2], 2 * math.pi)
        out.append(pose.copy())
    return np.array(out)


def odometry(
    true: FloatArray,
    rng: np.random.Generator,
    *,
    translation_std: float = 0.02,
    rotation_std: float = 0.02,
    heading_std: float = 0.01,
    scale_error: float = 0.03,
) -> FloatArray:
    """Odometry poses (N, 3) in the start frame, from the simulator's own odometry model
    (:class:`collabslam.sim.sensors.Odometry`: per-step Gaussian errors with variance linear in
    the metres and radians moved, constant scale errors as Stage's odom_error)."""
    from collabslam.sim.scenario import OdometryNoise
    from collabslam.sim.sensors import Odometry

    noise = OdometryNoise(
        translation_std=translation_std,
        rotation_std=rotation_std,
        heading_std=heading_std,
        scale_error=scale_error,
    )
    model = Odometry(noise, rng)
    out = [model.pose.as_array()]
    for a, b in zip(true[:-1], true[1:], strict=True):
        out.append(model.update(Pose2D(*a), Pose2D(*b)).as_array())
    return np.array(out)


def rmse(est: FloatArray, truth: FloatArray) -> float:
    return float(np.sqrt(np.mean(np.sum((est[:, :2] - truth[:, :2]) ** 2, axis=1))))


def bench_sim(duration: float, seed: int, figures: Path | None) -> None:
    world = mapio.read(MEETING)
    rng = np.random.default_rng(seed)
    dt = 0.1
    true = drive(world, rng, duration=duration, dt=dt)
    odom = odometry(true, rng)
    start = Pose2D(*true[0])
    truth_rel = np.array([relative(start, Pose2D(*p)).as_array() for p in true])
    blocked = world.occupied | world.unknown
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    max_range = 5.6
    scans = []
    for p in true:
        r = cast_rays(
            blocked,
            world.resolution,
            world.origin,
            Pose2D(*p),
            angles,
            max_range,
            outside_blocked=True,
        )
        finite = np.isfinite(r)
        r[finite] = np.clip(r[finite] + rng.normal(0.0, 0.01, finite.sum()), 0.0, max_range)
        scans.append(r)
    length = float(np.sum(np.hypot(*np.diff(true[:, :2], axis=0).T)))
    print(
        f"sim: seed_meeting, {duration:.0f} s, {len(true)} scans of 360 beams, "
        f"path {length:.1f} m, seed {seed}"
    )
    results = {}
    for matching in (True, False):
        slam = Slam(SlamConfig(matching=matching))
        times = []  # (wall s, process CPU s) of the updates that fused their scan
        for o, r in zip(odom, scans, strict=True):
            coasted = slam.stats.coasted
            t0, c0 = time.perf_counter(), time.process_time()
            slam.update(Pose2D(*o), r, angles, max_range=max_range)
            if slam.stats.coasted == coasted:
                times.append((time.perf_counter() - t0, time.process_time() - c0))
        grid = slam.grid()
        omega = acceptance(grid.data, resample_into(world, relative(start, Pose2D()), grid))
        results[matching] = (rmse(slam.trajectory, truth_rel), omega, np.array(times), slam)
    s_rmse, s_omega, s_times, slam = results[True]
    o_rmse, o_omega, o_times, _ = results[False]
    print(
        f"  trajectory RMSE: SLAM {s_rmse:.3f} m, odometry only {o_rmse:.3f} m "
        f"(ratio {o_rmse / max(s_rmse, 1e-9):.1f}x; target >= 3x)"
    )
    print(
        f"  map at true start pose: omega SLAM {s_omega:.3f}, odometry only {o_omega:.3f} "
        f"(target >= 0.95)"
    )
    wall, cpu = s_times[1:, 0] * 1e3, s_times[1:, 1] * 1e3
    print(
        f"  cost of one fused update (matching + mapping, 360 beams), {len(wall)} updates: "
        f"median {np.median(wall):.2f} ms wall / {np.median(cpu):.2f} ms CPU, "
        f"p90 {np.percentile(wall, 90):.2f} ms wall (target <= 5 ms); "
        f"mapping only median {np.median(o_times[1:, 0]) * 1e3:.2f} ms"
    )
    print(f"  matcher: {slam.stats.to_json()}")
    if figures is not None:
        _figure_sim(world, start, slam, true, figures / "slam_meeting.png")


def _figure_sim(
    world: OccupancyGrid, start: Pose2D, slam: Slam, true: FloatArray, out: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = slam.grid()
    placed = resample_into(grid, start, world)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.5))
    for ax, data, title in (
        (axes[0], world.data, "seed_meeting (truth) + true path"),
        (axes[1], placed, "SLAM map placed by the true start pose"),
    ):
        ax.imshow(
            _shade(data),
            origin="lower",
            cmap="gray",
            vmin=0,
            vmax=255,
            extent=world.extent()[::2] + world.extent()[1::2],
        )
        ax.set_title(title)
    traj = np.array([compose(start, Pose2D(*p)).as_array() for p in slam.trajectory])
    axes[0].plot(true[:, 0], true[:, 1], "b-", lw=0.6)
    axes[1].plot(traj[:, 0], traj[:, 1], "r-", lw=0.6)
    _save(fig, out)


def _shade(data: NDArray[np.int8]) -> NDArray[np.uint8]:
    img = np.full(data.shape, 160, np.uint8)
    img[(data >= 0) & (data <= 19)] = 255
    img[data >= 65] = 0
    return img


def _save(fig: object, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()  # type: ignore[attr-defined]
    fig.savefig(out, dpi=110)  # type: ignore[attr-defined]
    print(f"  figure: {out}")


# --------------------------------------------------------------------------------------
# Real bag
# --------------------------------------------------------------------------------------
def bench_bag(max_scans: int | None, figures: Path | None) -> None:
    truth = mapio.read(LGFLOOR)
    t0 = time.perf_counter()
    bag = read_scans(BAG, max_scans=max_scans)
    read_s = time.perf_counter() - t0
    print(
        f"bag: {BAG.name}, {len(bag.scans)} scans on {bag.topic} over {bag.duration:.0f} s "
        f"(read in {read_s:.1f} s), laser at {bag.laser_pose.to_json()}, "
        f"{bag.invalid_beams} invalid beams"
    )
    maps = {}
    for matching in (True, False):
        slam = Slam(SlamConfig(matching=matching, laser_pose=bag.laser_pose))
        t0 = time.perf_counter()
        for scan in bag.scans:
            slam.update(scan.odom, scan.ranges, scan.angles, max_range=bag.range_max)
        per_scan = (time.perf_counter() - t0) / len(bag.scans)
        grid = slam.grid()
        fit = fit_rigid(grid, truth)
        walls = wall_fraction(grid, fit, truth)
        omega = acceptance(grid.data, resample_into(truth, relative(fit, Pose2D()), grid))
        name = "SLAM" if matching else "odometry only"
        print(
            f"  {name}: walls within one cell {walls * 100:.1f}% (target >= 70%), "
            f"omega {omega:.3f} (target >= 0.95), fit {fit.to_json()}, "
            f"{per_scan * 1e3:.2f} ms/scan of {len(bag.scans[0].ranges)} beams"
        )
        merged = merge_pair(truth, grid)
        m_walls = wall_fraction(grid, merged.transform, truth)
        m_omega = acceptance(
            grid.data, resample_into(truth, relative(merged.transform, Pose2D()), grid)
        )
        print(
            f"    cross-check, fit by merge_pair (confident {merged.confident}):"
            f" walls {m_walls * 100:.1f}%, omega {m_omega:.3f}, fit {merged.transform.to_json()}"
        )
        maps[matching] = (grid, fit)
    if figures is not None:
        _figure_bag(truth, maps, figures / "slam_lgfloor.png")


def bench_bag_sensitivity() -> None:
    """The bag's figures for other fusing thresholds and with sweep de-skew."""
    truth = mapio.read(LGFLOOR)
    print("bag sensitivity: min_travel m / min_turn rad, de-skew -> walls within one cell, omega")
    for deskew in (False, True):
        bag = read_scans(BAG, deskew=deskew)
        for travel, turn in ((0.0, 0.0), (0.1, 0.05), (0.2, 0.1), (0.3, 0.15), (0.4, 0.2)):
            cfg = SlamConfig(laser_pose=bag.laser_pose, min_travel=travel, min_turn=turn)
            slam = Slam(cfg)
            for scan in bag.scans:
                slam.update(scan.odom, scan.ranges, scan.angles, max_range=bag.range_max)
            grid = slam.grid()
            fit = fit_rigid(grid, truth)
            omega = acceptance(grid.data, resample_into(truth, relative(fit, Pose2D()), grid))
            print(
                f"  {travel:.1f} / {turn:.2f}, de-skew {'on ' if deskew else 'off'}: "
                f"{wall_fraction(grid, fit, truth) * 100:.1f}%, {omega:.3f}"
            )


def _figure_bag(
    truth: OccupancyGrid, maps: dict[bool, tuple[OccupancyGrid, Pose2D]], out: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 10.5))
    extent = truth.extent()[::2] + truth.extent()[1::2]
    axes[0, 0].imshow(_shade(truth.data), origin="lower", cmap="gray", vmin=0, vmax=255,
                      extent=extent)  # fmt: skip
    axes[0, 0].set_title("seed_lgfloor (ground truth)")
    grid, fit = maps[True]
    axes[0, 1].imshow(_shade(resample_into(grid, fit, truth)), origin="lower", cmap="gray",
                      vmin=0, vmax=255, extent=extent)  # fmt: skip
    axes[0, 1].set_title("SLAM map of seed_lgfloor2.bag (fitted rigidly)")
    for ax, matching in ((axes[1, 0], True), (axes[1, 1], False)):
        grid, fit = maps[matching]
        placed = resample_into(grid, fit, truth)
        rgb = np.stack([_shade(truth.data)] * 3, axis=-1) // 2 + 100
        rgb[placed >= 65] = (220, 30, 30)
        ax.imshow(rgb, origin="lower", extent=extent)
        ax.set_title(("SLAM" if matching else "odometry-only") + " walls (red) on the truth")
    _save(fig, out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny sizes (CI smoke run)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--only", choices=("sim", "bag"), default=None)
    parser.add_argument(
        "--figures", type=Path, default=FIGURES,
        help="folder for the figures (default docs/figures; none with --smoke)",
    )  # fmt: skip
    parser.add_argument(
        "--sensitivity",
        action="store_true",
        help="also map the bag with other fusing thresholds and de-skew",
    )
    args = parser.parse_args()
    if not SHARED.is_dir():
        print(f"{SHARED} not found: run from the repository root", file=sys.stderr)
        return 1
    if args.only in (None, "sim"):
        bench_sim(20.0 if args.smoke else 300.0, args.seed, None if args.smoke else args.figures)
    if args.only in (None, "bag"):
        bench_bag(200 if args.smoke else None, None if args.smoke else args.figures)
    if args.sensitivity:
        bench_bag_sensitivity()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
