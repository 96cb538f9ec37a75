"""ATE and RPE against hand-computed cases (evo's definitions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.slam.metrics import (
    align_rigid,
    ate,
    path_pairs,
    returns_on_walls,
    rpe,
    transform,
    wall_agreement,
)


def square(n: int = 40) -> np.ndarray:
    s = np.linspace(0.0, 4.0, n, endpoint=False)
    x = np.concatenate((s, np.full(n, 4.0), 4.0 - s, np.zeros(n)))
    y = np.concatenate((np.zeros(n), s, np.full(n, 4.0), 4.0 - s))
    theta = np.repeat([0.0, math.pi / 2, math.pi, -math.pi / 2], n)
    return np.column_stack((x, y, theta))


def test_a_rigidly_moved_copy_has_no_error_after_alignment() -> None:
    ref = square()
    t = np.array([3.0, -1.0, 0.7])
    est = transform(ref, t)
    assert align_rigid(est, ref) == pytest.approx([*(-t[:2] @ [[math.cos(0.7), -math.sin(0.7)],
        [math.sin(0.7), math.cos(0.7)]]), -0.7], abs=1e-9)  # fmt: skip
    assert ate(est, ref).rmse == pytest.approx(0.0, abs=1e-9)
    assert ate(est, ref, align=False).rmse > 1.0
    assert rpe(est, ref, 1.0).rmse == pytest.approx(0.0, abs=1e-9)


def test_a_constant_offset_of_one_pose_is_seen_by_both() -> None:
    ref = square()
    est = ref.copy()
    est[10, 1] += 0.3
    a = ate(est, ref, align=False)
    assert a.max == pytest.approx(0.3) and a.rmse == pytest.approx(0.3 / math.sqrt(len(ref)))


def test_rpe_of_a_scale_error_is_the_scale_times_the_segment() -> None:
    ref = square()
    est = ref.copy()
    est[:, :2] *= 1.1  # every motion 10 % too long
    pairs = path_pairs(ref, 1.0)
    assert pairs and all(j > i for i, j in pairs)
    steps = np.hypot(*np.diff(ref[:, :2], axis=0).T)
    lengths = [steps[i:j].sum() for i, j in pairs]
    assert min(lengths) >= 1.0 - 1e-9
    r = rpe(est, ref, 1.0)
    assert r.count == len(pairs)
    assert r.rmse == pytest.approx(0.1 * math.sqrt(np.mean(np.square(lengths))), rel=1e-6)


def test_shapes_must_match_and_short_paths_give_no_pairs() -> None:
    with pytest.raises(ValueError, match="differ in shape"):
        ate(np.zeros((3, 3)), np.zeros((4, 3)))
    short = np.zeros((5, 3))
    r = rpe(short, short, 10.0)
    assert r.count == 0 and math.isnan(r.rmse)


def wall_grid(
    rows: list[int], shape: tuple[int, int] = (20, 20), res: float = 0.05
) -> OccupancyGrid:
    data = np.zeros(shape, np.int8)
    for r in rows:
        data[r, 2:18] = 100
    return OccupancyGrid(data, res, Pose2D(0.0, 0.0, 0.0))


def test_wall_agreement_counts_walls_within_one_cell_after_the_placement() -> None:
    truth = wall_grid([10])
    assert wall_agreement(wall_grid([10]), truth, np.zeros(3)) == 1.0
    # one cell off still agrees, two cells off does not
    assert wall_agreement(wall_grid([11]), truth, np.zeros(3)) == 1.0
    assert wall_agreement(wall_grid([12]), truth, np.zeros(3)) == 0.0
    # the placement moves the map: a map drawn two cells up, placed two cells down, agrees
    assert wall_agreement(wall_grid([12]), truth, np.array([0.0, -0.1, 0.0])) == 1.0
    # half of the walls on the reference's wall, half far from it
    assert wall_agreement(wall_grid([10, 16]), truth, np.zeros(3)) == pytest.approx(0.5)
    assert wall_agreement(wall_grid([]), truth, np.zeros(3)) == 0.0


def test_returns_on_walls_is_high_for_consistent_poses_and_drops_with_a_rotation() -> None:
    grid = wall_grid([10])  # a wall along x at y = 0.525 m, x from 0.1 to 0.9 m
    # a scan seeing that wall from (0.5, 0.1): points 0.425 m ahead along +y, base frame
    xs = np.linspace(-0.35, 0.35, 15)
    pts = np.column_stack((xs, np.full_like(xs, 0.425)))
    poses = np.array([[0.5, 0.1, 0.0], [0.5, 0.1, 0.0]])
    assert returns_on_walls(grid, poses, [pts, pts]) == 1.0
    # the second scan's pose three cells off: none of its returns is on the wall
    shifted = np.array([[0.5, 0.1, 0.0], [0.5, 0.25, 0.0]])
    assert returns_on_walls(grid, shifted, [pts, pts]) == pytest.approx(0.5)
    # rotated 0.3 rad: its returns far to the side leave the wall, the middle ones stay
    turned = np.array([[0.5, 0.1, 0.0], [0.5, 0.1, 0.3]])
    assert 0.5 < returns_on_walls(grid, turned, [pts, pts]) < 0.9
    assert returns_on_walls(grid, poses, [np.zeros((0, 2)), np.zeros((0, 2))]) == 0.0
    with pytest.raises(ValueError, match="2 poses but 1 scans"):
        returns_on_walls(grid, poses, [pts])
