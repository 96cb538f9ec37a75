from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.raycast import cast_rays, cast_rays_many, cast_rays_reference


def square_room(n: int = 40) -> np.ndarray:
    """n x n cells with a one-cell wall all round."""
    g = np.zeros((n, n), dtype=bool)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = True
    return g


def test_square_room_ranges_are_analytic() -> None:
    res = 0.1
    room = square_room(40)  # inner faces at 0.1 m and 3.9 m
    pose = Pose2D(2.0, 1.5, 0.0)
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])
    r = cast_rays(room, res, Pose2D(), pose, angles, 10.0)
    np.testing.assert_allclose(r, [1.9, 2.4, 1.9, 1.4], atol=1e-9)


def test_diagonal_beam_hits_corner_distance() -> None:
    room = square_room(40)
    r = cast_rays(room, 0.1, Pose2D(), Pose2D(2.0, 2.0, math.pi / 4), np.array([0.0]), 10.0)
    assert r[0] == pytest.approx(1.9 * math.sqrt(2), abs=1e-9)


def test_one_cell_wall_never_skipped() -> None:
    g = np.zeros((50, 50), dtype=bool)
    g[:, 25] = True  # one-cell vertical wall at x in [2.5, 2.6)
    angles = np.linspace(-0.9, 0.9, 2001)  # all of them reach the wall in-grid
    r = cast_rays(g, 0.1, Pose2D(), Pose2D(1.0, 2.5, 0.0), angles, 100.0)
    np.testing.assert_allclose(r, 1.5 / np.cos(angles), rtol=1e-9)


def test_max_range_and_outside() -> None:
    g = np.zeros((10, 10), dtype=bool)
    a = np.array([0.0])
    assert np.isinf(cast_rays(g, 0.1, Pose2D(), Pose2D(0.5, 0.5, 0.0), a, 0.3))[0]
    assert np.isinf(cast_rays(g, 0.1, Pose2D(), Pose2D(0.5, 0.5, 0.0), a, 5.0))[0]
    edge = cast_rays(g, 0.1, Pose2D(), Pose2D(0.5, 0.5, 0.0), a, 5.0, outside_blocked=True)
    assert edge[0] == pytest.approx(0.5)


def test_start_inside_wall_is_zero() -> None:
    room = square_room(20)
    r = cast_rays(room, 0.1, Pose2D(), Pose2D(0.05, 1.0, 0.0), np.array([0.0, 1.0]), 5.0)
    np.testing.assert_array_equal(r, [0.0, 0.0])


def test_rotated_origin_matches_unrotated_world() -> None:
    # The same room stored with an origin yaw of 90 degrees: rotating the sensor pose with it
    # must give the same ranges.
    rng = np.random.default_rng(3)
    g = rng.random((60, 80)) < 0.05
    origin = Pose2D(1.0, -2.0, math.pi / 2)
    local = Pose2D(3.1, 2.2, 0.4)
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    base = cast_rays(g, 0.05, Pose2D(), local, angles, 3.0)
    c, s = math.cos(origin.theta), math.sin(origin.theta)
    world = Pose2D(
        origin.x + c * local.x - s * local.y,
        origin.y + s * local.x + c * local.y,
        local.theta + origin.theta,
    )
    np.testing.assert_allclose(cast_rays(g, 0.05, origin, world, angles, 3.0), base, atol=1e-9)


def test_kernel_agrees_with_reference_on_random_maps() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        g = rng.random((60, 70)) < 0.04
        pose = Pose2D(*rng.uniform([0.5, 0.5, -3], [3.0, 2.5, 3]))
        if g[int(pose.y / 0.05), int(pose.x / 0.05)]:
            continue
        angles = np.linspace(-math.pi, math.pi, 73)
        fast = cast_rays(g, 0.05, Pose2D(), pose, angles, 2.5)
        slow = cast_rays_reference(g, 0.05, Pose2D(), pose, angles, 2.5, step_cells=0.002)
        both_inf = np.isinf(fast) & np.isinf(slow)
        assert np.array_equal(np.isinf(fast), np.isinf(slow))
        np.testing.assert_allclose(fast[~both_inf], slow[~both_inf], atol=0.05 * 0.003)


def test_many_equals_single() -> None:
    room = square_room(30)
    poses = np.array([[1.0, 1.0, 0.0], [2.0, 1.5, 1.0]])
    angles = np.linspace(-1, 1, 11)
    many = cast_rays_many(room, 0.1, Pose2D(), poses, angles, 5.0)
    for i, p in enumerate(poses):
        np.testing.assert_array_equal(
            many[i], cast_rays(room, 0.1, Pose2D(), Pose2D(*p), angles, 5.0)
        )
