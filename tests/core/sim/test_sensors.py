"""LIDAR against analytic answers (square room, discs), and odometry drift statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from collabslam.geometry import Pose2D, relative, wrap_angle
from collabslam.grid import OccupancyGrid
from collabslam.raycast import cast_rays_many
from collabslam.robot import LidarConfig
from collabslam.sim import sensors, world
from collabslam.sim.scenario import OdometryNoise
from tests.helpers.rays import box_ranges

RES = 0.05


def square_room(side_m: float = 4.0) -> world.MapInfo:
    """Free inside [0, side] x [0, side] (cell faces), one-cell walls just outside."""
    n = int(round(side_m / RES))
    data = np.full((n + 2, n + 2), 100, np.int8)
    data[1:-1, 1:-1] = 0
    return world.map_info(OccupancyGrid(data, RES, Pose2D(-RES, -RES, 0.0)))


def test_ranges_in_a_square_room_match_the_analytic_answer() -> None:
    info = square_room(4.0)
    cfg = LidarConfig(beams=360, fov_deg=360, max_range=10.0, range_std=0.0)
    lidar = sensors.Lidar(cfg, info)
    x, y, theta = 1.3, 2.2, 0.4
    ranges = lidar.true_ranges(np.array([[x, y, theta]]), np.array([0.225]))[0]
    expected = box_ranges(x, y, theta + cfg.angles(), (0.0, 0.0, 4.0, 4.0))
    assert np.abs(ranges - expected).max() < 1e-9  # walls are cell faces: exact


def test_out_of_range_beams_are_inf_and_noise_stays_in_range() -> None:
    info = square_room(4.0)
    cfg = LidarConfig(beams=180, fov_deg=360, max_range=1.0, range_std=0.05)
    lidar = sensors.Lidar(cfg, info)
    true = lidar.true_ranges(np.array([[2.0, 2.0, 0.0], [0.5, 2.0, 0.0]]), np.full(2, 0.2))
    assert np.isinf(true[0]).all()  # 2 m to every wall > 1 m
    assert np.isfinite(true[1]).any() and np.isinf(true[1]).any()
    noisy = lidar.measure(true, np.random.default_rng(0))
    assert np.array_equal(np.isinf(noisy), np.isinf(true))
    finite = noisy[np.isfinite(noisy)]
    assert (finite >= 0).all() and (finite <= cfg.max_range).all()


def test_other_robots_appear_in_scans_at_their_surface() -> None:
    info = square_room(6.0)
    cfg = LidarConfig(beams=361, fov_deg=180, max_range=5.6, range_std=0.0)
    lidar = sensors.Lidar(cfg, info)
    poses = np.array([[1.0, 3.0, 0.0], [3.0, 3.0, math.pi]])
    ranges = lidar.true_ranges(poses, np.array([0.225, 0.3]))
    centre = cfg.beams // 2  # the beam straight ahead
    assert ranges[0, centre] == pytest.approx(2.0 - 0.3, abs=1e-12)
    assert ranges[1, centre] == pytest.approx(2.0 - 0.225, abs=1e-12)
    # The disc subtends asin(0.3 / 2) either side; beams outside it see the far wall.
    half = math.asin(0.3 / 2.0)
    a = cfg.angles()
    assert np.all(ranges[0, np.abs(a) < half - 0.01] < 2.0)
    assert np.all(ranges[0, (np.abs(a) > half + 0.01) & (np.abs(a) < 0.5)] > 2.0)


def test_mount_offset_moves_the_sensor_ahead() -> None:
    info = square_room(4.0)
    cfg = LidarConfig(beams=3, fov_deg=180, max_range=10.0, range_std=0.0, mount_x=0.135)
    r = sensors.Lidar(cfg, info).true_ranges(np.array([[2.0, 2.0, 0.0]]), np.array([0.2]))[0]
    assert r == pytest.approx([2.0, 2.0 - 0.135, 2.0])


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_sphere_traced_walls_match_the_plain_traversal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    blocked = rng.random((60, 80)) < rng.uniform(0.0, 0.05)
    blocked[20:40, 30:33] = True  # a thick wall and open space around it
    origin = Pose2D(-1.0, 0.5, float(rng.uniform(-0.5, 0.5)))
    free = np.argwhere(~blocked)
    cells = free[rng.integers(len(free), size=6)].astype(float) + rng.uniform(0, 1, (6, 2))
    c, s_ = math.cos(origin.theta), math.sin(origin.theta)
    gx, gy = cells[:, 1] * RES, cells[:, 0] * RES
    poses = np.c_[
        origin.x + c * gx - s_ * gy, origin.y + s_ * gx + c * gy, rng.uniform(-math.pi, math.pi, 6)
    ]
    angles = LidarConfig(beams=120, fov_deg=360).angles()
    max_range = float(rng.uniform(0.5, 6.0))
    fast = sensors.cast_walls(
        blocked, sensors.free_radius(blocked), RES, origin, poses, angles, max_range
    )
    plain = cast_rays_many(blocked, RES, origin, poses, angles, max_range, outside_blocked=True)
    assert np.array_equal(np.isinf(fast), np.isinf(plain))
    finite = np.isfinite(plain)
    assert np.abs(fast[finite] - plain[finite]).max(initial=0.0) < 1e-9


def test_sphere_traced_walls_match_on_seed_meeting() -> None:
    from pathlib import Path

    from collabslam.io import mapio

    path = Path("../shared/maps/seed_meeting.yaml")
    if not path.exists():
        pytest.skip("../shared/maps/seed_meeting.yaml is not available")
    info = world.map_info(mapio.read(path))
    rng = np.random.default_rng(0)
    free = np.argwhere(~info.blocked)
    xy = info.grid.cell_to_world(free[rng.integers(len(free), size=40)])
    poses = np.c_[xy, rng.uniform(-math.pi, math.pi, 40)]
    angles = LidarConfig(beams=360, fov_deg=360).angles()
    g = info.grid
    fast = sensors.cast_walls(
        info.blocked, sensors.free_radius(info.blocked), g.resolution, g.origin, poses, angles, 5.6
    )
    plain = cast_rays_many(
        info.blocked, g.resolution, g.origin, poses, angles, 5.6, outside_blocked=True
    )
    assert np.array_equal(np.isinf(fast), np.isinf(plain))
    assert np.abs(fast[np.isfinite(plain)] - plain[np.isfinite(plain)]).max() < 1e-9


def test_disc_kernel_matches_the_reference() -> None:
    rng = np.random.default_rng(3)
    for fov, beams in ((360.0, 360), (180.0, 101), (359.0, 50)):
        angles = LidarConfig(beams=beams, fov_deg=fov).angles()
        origins = np.c_[rng.uniform(0, 4, (7, 2)), rng.uniform(-math.pi, math.pi, 7)]
        radii = rng.uniform(0.1, 0.4, 7)
        fast = sensors.disc_ranges(origins, angles, origins[:, :2], radii)
        for p in range(7):
            for k, a in enumerate(angles):
                ref = min(
                    sensors.disc_ranges_reference(
                        Pose2D(*origins[p]), a, tuple(origins[j, :2]), radii[j]
                    )
                    for j in range(7)
                    if j != p
                )
                assert fast[p, k] == pytest.approx(ref, abs=1e-9) or (
                    math.isinf(ref) and math.isinf(fast[p, k])
                )


def drive(noise: OdometryNoise, steps: list[Pose2D], n: int = 400) -> np.ndarray:
    """Final odometry errors (x, y, theta) of n robots following the same true path."""
    out = np.empty((n, 3))
    for i in range(n):
        odom = sensors.Odometry(noise, np.random.default_rng(1000 + i))
        for before, after in zip(steps[:-1], steps[1:], strict=True):
            pose = odom.update(before, after)
        truth = steps[-1]
        out[i] = (pose.x - truth.x, pose.y - truth.y, wrap_angle(pose.theta - truth.theta))
    return out


def test_translation_error_grows_with_sqrt_distance() -> None:
    path = [Pose2D(0.05 * k, 0.0, 0.0) for k in range(81)]  # 4 m straight
    err = drive(OdometryNoise(translation_std=0.05, rotation_std=0.0, heading_std=0.0), path)
    expected = 0.05 * math.sqrt(4.0)
    assert np.std(err[:, 0]) == pytest.approx(expected, rel=0.15)
    assert abs(np.mean(err[:, 0])) < 3 * expected / math.sqrt(len(err))
    assert np.allclose(err[:, 2], 0.0)


def test_heading_error_from_distance_and_from_turning() -> None:
    straight = [Pose2D(0.05 * k, 0.0, 0.0) for k in range(81)]
    err = drive(OdometryNoise(translation_std=0.0, rotation_std=0.0, heading_std=0.02), straight)
    assert np.std(err[:, 2]) == pytest.approx(0.02 * math.sqrt(4.0), rel=0.15)
    spin = [Pose2D(0.0, 0.0, 0.1 * k) for k in range(31)]  # 3 rad on the spot
    err = drive(OdometryNoise(translation_std=0.0, rotation_std=0.03, heading_std=0.0), spin)
    assert np.std(err[:, 2]) == pytest.approx(0.03 * math.sqrt(3.0), rel=0.15)
    assert np.allclose(err[:, :2], 0.0, atol=1e-12)


def test_scale_error_is_a_constant_uniform_bias_per_robot() -> None:
    path = [Pose2D(0.1 * k, 0.0, 0.0) for k in range(21)]  # 2 m
    noise = OdometryNoise(translation_std=0.0, rotation_std=0.0, heading_std=0.0, scale_error=0.1)
    err = drive(noise, path)[:, 0] / 2.0  # relative distance error = the robot's scale error
    assert err.min() >= -0.1 and err.max() <= 0.1
    assert np.std(err) == pytest.approx(0.1 / math.sqrt(3.0), rel=0.15)


def test_noise_free_odometry_is_exact_in_the_start_frame() -> None:
    odom = sensors.Odometry(OdometryNoise(0.0, 0.0, 0.0, 0.0), np.random.default_rng(0))
    start = Pose2D(5.0, -2.0, 1.0)
    pose = start
    for _ in range(30):
        nxt = Pose2D(
            pose.x + 0.1 * math.cos(pose.theta),
            pose.y + 0.1 * math.sin(pose.theta),
            pose.theta + 0.05,
        )
        odom.update(pose, nxt)
        pose = nxt
    rel = relative(start, pose)
    assert odom.pose.x == pytest.approx(rel.x) and odom.pose.y == pytest.approx(rel.y)
    assert odom.distance == pytest.approx(3.0, rel=1e-3)
