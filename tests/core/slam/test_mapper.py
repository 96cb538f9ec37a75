"""Per-robot SLAM: inverse sensor model vs a slow reference, matcher, known-answer runs."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import OutputExistsError
from collabslam.geometry import Pose2D, compose, relative, wrap_angle
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.raycast import cast_rays
from collabslam.slam.mapper import (
    Slam,
    SlamConfig,
    _integrate_kernel,
    _match_kernel,
    _response3_kernel,
    _response_kernel,
    coarse_table,
    integrate_scan_reference,
    joint_response_covariance,
    lookup_tables,
    response_covariance,
    split_information,
    write_probabilities,
)

RES = 0.05
ANGLES = np.linspace(-math.pi, math.pi, 360, endpoint=False)
MAX_RANGE = 5.6


def room(size_m: float = 6.0, *, pillar: bool = True) -> np.ndarray:
    """(H, W) bool blocked cells: a square room with 2-cell walls and an off-centre pillar
    (so the room has no symmetry a matcher could slip along). Origin (0, 0), 0.05 m cells."""
    n = int(round(size_m / RES))
    blocked = np.zeros((n, n), bool)
    blocked[:2, :] = blocked[-2:, :] = blocked[:, :2] = blocked[:, -2:] = True
    if pillar:
        blocked[70:82, 30:36] = True  # y 3.5-4.1, x 1.5-1.8
        blocked[20:24, 84:100] = True  # y 1.0-1.2, x 4.2-5.0
    return blocked


def scan(blocked: np.ndarray, pose: Pose2D) -> np.ndarray:
    return cast_rays(blocked, RES, Pose2D(), pose, ANGLES, MAX_RANGE, outside_blocked=True)


# -- inverse sensor model -----------------------------------------------------------------
def test_integration_kernel_matches_the_slow_reference() -> None:
    rng = np.random.default_rng(3)
    cfg = SlamConfig()
    fast = np.zeros((60, 70), np.float32)
    slow = fast.copy()
    mark = np.zeros(fast.shape, np.uint8)
    for _ in range(6):
        start = rng.uniform([20, 20], [40, 50])
        n = 80
        ang = rng.uniform(-math.pi, math.pi, n)
        dist = rng.uniform(0.5, 35.0, n)  # cells; some beams leave the grid
        ends = start + np.column_stack((dist * np.sin(ang), dist * np.cos(ang)))
        hit = rng.random(n) < 0.7
        _integrate_kernel(fast, mark, start, ends, hit, cfg.l_free, cfg.l_occ, cfg.l_min, cfg.l_max)
        integrate_scan_reference(slow, start, ends, hit, cfg)
    np.testing.assert_allclose(fast, slow, atol=1e-6)
    assert not mark.any()  # the scratch array is left clean
    assert (fast > 0).any() and (fast < 0).any()
    assert fast.max() <= cfg.l_max and fast.min() >= cfg.l_min


def test_one_beam_frees_its_path_marks_its_hit_and_nothing_beyond() -> None:
    cfg = SlamConfig()
    lo = np.zeros((10, 20), np.float32)
    mark = np.zeros(lo.shape, np.uint8)
    _integrate_kernel(lo, mark, np.array([5.5, 2.5]), np.array([[5.5, 12.5]]),
                      np.array([True]), cfg.l_free, cfg.l_occ, cfg.l_min, cfg.l_max)  # fmt: skip
    row = lo[5]
    assert np.allclose(row[2:12], cfg.l_free)
    assert row[12] == pytest.approx(cfg.l_occ)
    assert np.all(row[13:] == 0) and np.all(row[:2] == 0)
    assert np.count_nonzero(lo) == 11


def test_no_return_beams_clear_only_up_to_the_limit_and_nan_is_ignored() -> None:
    cfg = SlamConfig(max_clear_range=1.0, matching=False, min_travel=0.0, min_turn=0.0)
    slam = Slam(cfg)
    ranges = np.array([np.inf, 9.0, np.nan, -1.0])
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2])
    slam.update(Pose2D(), ranges, angles, max_range=5.6)
    for _ in range(2):
        slam.update(Pose2D(), ranges, angles, max_range=5.6)
    g = slam.grid()
    # Known cells: two beams of ~1 m (20 cells + the robot's), nothing occupied.
    assert not g.occupied.any()
    free = g.cell_to_world(np.argwhere(g.free))
    assert np.hypot(free[:, 0], free[:, 1]).max() <= 1.0 + RES
    assert free[:, 0].min() >= -RES and free[:, 1].min() >= -RES  # NaN and <=0 ignored


# -- matcher ------------------------------------------------------------------------------
def test_coarse_table_bounds_every_fine_cell_of_its_block() -> None:
    occ = room(3.0)
    fine, coarse = lookup_tables(occ, RES, 0.05, 4)
    h, w = fine.shape
    for r in range(h):
        for c in range(w):
            assert coarse[r, c] == pytest.approx(fine[r : r + 4, c : c + 4].max())


def test_branch_and_bound_finds_the_exhaustive_optimum() -> None:
    occ = room()
    fine, coarse = lookup_tables(occ, RES, 0.05, 4)
    pose = Pose2D(2.0, 2.5, 0.3)
    r = scan(occ, pose)
    hit = np.isfinite(r)
    pts = np.column_stack((r[hit] * np.cos(ANGLES[hit]), r[hit] * np.sin(ANGLES[hit]))) / RES
    prior = np.array([pose.x / RES + 3.3, pose.y / RES - 2.2, pose.theta + 0.04])
    args = (pts, prior, 8, 0.01, 6)
    bb = _match_kernel(fine, coarse, *args, 4, 0.01, 0.5)
    exhaustive = _match_kernel(fine, fine, *args, 1, 0.01, 0.5)
    assert bb[:3] == exhaustive[:3]
    assert bb[3] == pytest.approx(exhaustive[3])
    # and it is the right answer: undo the prior's offset to within a cell and a step
    assert (bb[1], bb[2]) in {(-3, 2), (-4, 2), (-3, 3), (-4, 3)}
    assert abs(bb[0] * 0.01 + 0.04) <= 0.011


# -- whole-system known answers -----------------------------------------------------------
def drive_in_room(matching: bool, steps: int = 60) -> tuple[Slam, list[Pose2D]]:
    """Robot circles in the room; odometry over-reads distance by 8 % and turning by 15 %."""
    occ = room()
    start = Pose2D(3.0, 1.8, 0.0)
    slam = Slam(SlamConfig(matching=matching))
    true, odom = start, Pose2D(10.0, -4.0, 1.0)  # odometry frame is arbitrary
    truths = []
    for k in range(steps):
        if k:
            true = compose(true, Pose2D(0.05, 0.0, 0.04))
            odom = compose(odom, Pose2D(0.05 * 1.08, 0.0, 0.04 * 1.15))
        slam.update(odom, scan(occ, true), ANGLES, max_range=MAX_RANGE)
        truths.append(relative(start, true))
    return slam, truths


def test_slam_corrects_a_known_odometry_error_within_a_cell() -> None:
    slam, truths = drive_in_room(matching=True)
    odo, _ = drive_in_room(matching=False)
    truth = np.array([p.as_array() for p in truths])
    err = np.hypot(*(slam.trajectory[:, :2] - truth[:, :2]).T)
    odo_err = np.hypot(*(odo.trajectory[:, :2] - truth[:, :2]).T)
    # within about a cell over the whole run (the fused pose keeps a small share of this
    # odometry's 8 % / 15 % bias: the match and the prediction are combined by information)
    assert err.max() <= 1.2 * RES
    assert odo_err[-1] > 5 * RES  # while odometry alone is off by many cells
    heading = np.abs(
        np.remainder(slam.trajectory[:, 2] - truth[:, 2] + math.pi, 2 * math.pi) - math.pi
    )
    assert heading.max() < 0.03  # dead-reckoned updates between fused scans drift a little
    stats = slam.stats
    assert stats.coasted > 0 and stats.rejected == 0 and stats.skipped == 0
    assert stats.matched == stats.updates - stats.coasted - 1  # the first scan has no map


def test_map_walls_land_on_the_true_walls() -> None:
    slam, _ = drive_in_room(matching=True, steps=30)
    g = slam.grid()
    start = Pose2D(3.0, 1.8, 0.0)
    occ = room()
    walls = g.cell_to_world(np.argwhere(g.occupied))
    world = walls + np.array([[start.x, start.y]])  # the start pose has theta 0
    truth = OccupancyGrid(np.where(occ, 100, 0).astype(np.int8), RES)
    cells = truth.world_to_cell(world)
    ok = truth.in_bounds(cells)
    near = np.zeros(len(cells), bool)
    padded = np.pad(occ, 1)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near[ok] |= padded[cells[ok, 0] + 1 + dr, cells[ok, 1] + 1 + dc]
    assert near.mean() > 0.98


def test_first_update_is_the_origin_and_grid_grows() -> None:
    slam = Slam(SlamConfig(matching=False, occupied_above=0.5))  # one hit makes a wall
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    ranges = np.full(90, 1.0)
    assert slam.update(Pose2D(7.0, -3.0, 2.0), ranges, angles, max_range=5.6) == Pose2D()
    first = slam.grid()
    wall = first.cell_to_world(np.argwhere(first.occupied))[:1]
    # drive 20 m (past the initial grid) and map there too
    p = slam.update(compose(Pose2D(7.0, -3.0, 2.0), Pose2D(20.0, 0.0, 0.0)), ranges, angles,
                    max_range=5.6)  # fmt: skip
    assert p.x == pytest.approx(20.0) and p.y == pytest.approx(0.0, abs=1e-9)
    grown = slam.grid()
    assert grown.width * RES > 20.0
    cell = grown.world_to_cell(wall)
    assert grown.occupied[cell[0, 0], cell[0, 1]]  # old walls stay where they were
    probs = slam.probabilities()
    assert probs.data.shape == grown.shape and probs.origin == grown.origin
    assert (probs.data[grown.occupied] > 0.6).all() and (probs.data[grown.free] < 0.4).all()


def test_probabilities_round_trip_through_a_scale_mode_map(tmp_path: Path) -> None:
    slam, _ = drive_in_room(matching=True, steps=12)
    probs = slam.probabilities()
    write_probabilities(tmp_path / "p.yaml", probs)
    back = mapio.read(tmp_path / "p.yaml")
    assert back.shape == probs.data.shape
    assert (back.origin.x, back.origin.y) == pytest.approx(
        (probs.origin.x, probs.origin.y), abs=1e-6
    )
    p = probs.data
    assert (back.data[p == 0.5] == -1).all()
    assert (back.data[p > 0.66] == 100).all() and (back.data[(p < 0.19) & (p != 0.5)] == 0).all()
    mid = (p > 0.21) & (p < 0.64) & (p != 0.5)
    expected = np.rint((p[mid] - 0.196) / (0.65 - 0.196) * 100)
    assert np.abs(back.data[mid] - expected).max() <= 1  # 8-bit grey quantisation
    with pytest.raises(OutputExistsError):
        write_probabilities(tmp_path / "p.yaml", probs, overwrite=False)


def test_bad_arguments() -> None:
    slam = Slam()
    with pytest.raises(ValueError, match="shape"):
        slam.update(Pose2D(), np.ones(3), np.ones(4), max_range=5.0)
    with pytest.raises(ValueError, match="max_range"):
        slam.update(Pose2D(), np.ones(3), np.ones(3), max_range=0.0)
    with pytest.raises(ValueError, match="angles"):
        slam.update(Pose2D(), np.ones(3), np.array([0.0, np.nan, 1.0]), max_range=5.0)
    with pytest.raises(ValueError, match="resolution"):
        SlamConfig(resolution=0.0)
    with pytest.raises(ValueError, match="l_free"):
        SlamConfig(l_free=0.3)


def test_small_motions_dead_reckon_until_the_fusing_threshold() -> None:
    slam = Slam(SlamConfig(matching=False, min_travel=0.3, min_turn=0.15))
    angles = np.linspace(-1.0, 1.0, 50)
    for x in (0.0, 0.1, 0.2, 0.31, 0.35):
        slam.update(Pose2D(x, 0.0, 0.0), np.full(50, 2.0), angles, max_range=5.0)
    assert slam.stats.coasted == 3  # 0.1, 0.2 (from 0.0) and 0.35 (from 0.31)
    np.testing.assert_allclose(slam.trajectory[:, 0], [0.0, 0.1, 0.2, 0.31, 0.35], atol=1e-12)


def test_all_invalid_scan_keeps_the_odometry_and_does_not_crash() -> None:
    slam = Slam()
    angles = np.linspace(-1.0, 1.0, 50)
    slam.update(Pose2D(), np.full(50, 2.0), angles, max_range=5.0)
    p = slam.update(Pose2D(0.3, 0.0, 0.1), np.full(50, np.nan), angles, max_range=5.0)
    assert p.as_array() == pytest.approx([0.3, 0.0, 0.1])
    assert slam.stats.skipped == 1


# -- incremental lookup tables, degeneracy, pose graph ---------------------------------------
def test_incremental_tables_equal_the_tables_of_the_final_map() -> None:
    slam, _ = drive_in_room(matching=True, steps=40)
    walls = slam._log_odds > slam.config.match_occupied_above
    fine, coarse = lookup_tables(walls, RES, slam.config.sigma_hit, slam.config.coarse_factor)
    assert (slam._occ == walls).all()
    # equal but at the truncation radius (distance 4 cells, value 3.4e-4), where OpenCV's
    # transform on the walls' bounding box may round a boundary cell the other way
    np.testing.assert_allclose(slam._fine, fine, atol=4e-4)
    np.testing.assert_allclose(slam._coarse, coarse_table(slam._fine, 4), atol=0)
    assert not slam._mark.any()


def corridor(length_m: float = 12.0, width_m: float = 2.0) -> np.ndarray:
    """(H, W) blocked cells: two long parallel walls and nothing else (closed far away)."""
    h, w = int(round((width_m + 0.4) / RES)), int(round(length_m / RES))
    blocked = np.zeros((h, w), bool)
    blocked[:4, :] = blocked[-4:, :] = True
    return blocked


def _covariance_at(occ: np.ndarray, pose: Pose2D) -> np.ndarray:
    fine, _ = lookup_tables(occ, RES, 0.05, 4)
    r = cast_rays(occ, RES, Pose2D(), pose, ANGLES, MAX_RANGE, outside_blocked=False)
    hit = np.isfinite(r)
    pts = np.column_stack((r[hit] * np.cos(ANGLES[hit]), r[hit] * np.sin(ANGLES[hit]))) / RES
    at = np.array([pose.x / RES, pose.y / RES, pose.theta])
    step = RES / MAX_RANGE
    xy, th = _response_kernel(fine, np.ascontiguousarray(pts), at, 5, 16, step)
    return response_covariance(xy, th, RES, step, SlamConfig().response_temperature)


def test_a_corridor_match_constrains_across_but_not_along_the_corridor() -> None:
    cfg = SlamConfig()
    cov = _covariance_at(corridor(), Pose2D(6.0, 1.2, 0.1))
    info, flat, degenerate = split_information(
        cov, cfg.degenerate_sigma_xy, cfg.degenerate_sigma_theta
    )
    assert degenerate and flat.shape == (3, 1)
    assert abs(flat[0, 0]) > 0.99  # the free direction is the corridor's axis (x)
    assert np.linalg.matrix_rank(info, tol=1e-6) == 2  # across and rotation only
    assert math.sqrt(cov[1, 1]) < 0.04 < 0.08 < math.sqrt(cov[0, 0])
    # the same scan in a room with features is constrained in every direction
    room_cov = _covariance_at(room(), Pose2D(2.0, 2.5, 0.3))
    room_info, _, room_flat = split_information(
        room_cov, cfg.degenerate_sigma_xy, cfg.degenerate_sigma_theta
    )
    assert not room_flat and np.linalg.matrix_rank(room_info) == 3


def drive_out_and_back(slam: Slam, occ: np.ndarray, start: Pose2D) -> Pose2D:
    """Drive 4.5 m along x from ``start``, turn round on the spot, drive 4.5 m back, with
    odometry that over-turns by 4 %, scanning ``occ`` at every step; the true end pose."""
    true, odom = start, Pose2D()
    steps = [Pose2D(0.1, 0.0, 0.0)] * 45 + [Pose2D(0.0, 0.0, math.pi / 20)] * 20
    steps += [Pose2D(0.1, 0.0, 0.0)] * 45
    for k, step in enumerate([Pose2D()] + steps):
        if k:
            true = compose(true, step)
            odom = compose(odom, Pose2D(step.x, step.y, step.theta * 1.04))
        slam.update(odom, scan(occ, true), ANGLES, max_range=MAX_RANGE)
    return true


def test_in_a_featureless_corridor_slam_keeps_odometry_along_it_instead_of_sliding() -> None:
    occ = corridor(length_m=30.0)
    slam = Slam(SlamConfig(loop_closure=False))
    true, odom = Pose2D(2.0, 1.2, 0.0), Pose2D()
    for k in range(120):
        if k:
            true = compose(true, Pose2D(0.1, 0.0, 0.0))
            # odometry over-reads by 3 % and drifts sideways 1 cm per step
            odom = compose(odom, Pose2D(0.103, 0.01, 0.0))
        r = cast_rays(occ, RES, Pose2D(), true, ANGLES, MAX_RANGE, outside_blocked=False)
        slam.update(odom, r, ANGLES, max_range=MAX_RANGE)
    moved = slam.pose
    assert slam.stats.degenerate > 10
    # along: odometry's 11.9 * 1.03 m (a matcher sliding would stay near the start)
    assert moved.x == pytest.approx(11.9 * 1.03, abs=0.15)
    assert abs(moved.y) < 0.05  # across: the walls hold it (odometry alone: 1.19 m)


def test_loop_closure_pulls_a_drifted_return_back_onto_the_start() -> None:
    """A robot drives out along a corridor of a room with features and comes back; the
    turn-around has a heading error the matcher cannot see at once. With loop closure the
    graph must end closer to the truth than without."""
    occ = room(8.0)
    ends = {}
    for closure in (True, False):
        cfg = SlamConfig(loop_closure=closure, loop_min_path=3.0, loop_every=0.5,
                         search_theta=0.05)  # fmt: skip
        slam = Slam(cfg)
        true = drive_out_and_back(slam, occ, Pose2D(1.5, 2.0, 0.0))
        truth = relative(Pose2D(1.5, 2.0, 0.0), true)
        ends[closure] = math.hypot(slam.pose.x - truth.x, slam.pose.y - truth.y)
        if closure:
            assert slam.stats.loop_closures > 0
    # (with the match fused with the prediction the front end alone already ends ~3 cm
    # off here; the closures must not make it worse)
    assert ends[True] <= ends[False] + 0.005
    assert ends[True] < 0.05


# -- loop closure: back faces of walls ------------------------------------------------------
def _corridor_and_room() -> np.ndarray:
    """(H, W) blocked cells, 0.05 m, origin (0, 0): a corridor (y 2-4 m) under a room
    (y 4.2-8.5 m), between them a 0.2 m wall with a door at x 4.5-5.5 m; a box in the room."""
    b = np.zeros((180, 200), bool)
    b[:2, :] = b[-2:, :] = b[:, :2] = b[:, -2:] = True
    b[80:84, 20:180] = True
    b[80:84, 90:110] = False
    b[38:40, 20:180] = True
    b[40:170, 20:22] = b[40:170, 178:180] = True
    b[120:124, 60:70] = True
    return b


@pytest.mark.parametrize("facing", [False, True])
def test_loop_search_ignores_the_back_faces_of_walls(facing: bool) -> None:
    # A chain driven along the corridor saw the wall's corridor face; a scan from the room
    # sees its room face, a wall's thickness (0.2 m) north. Matched against every old
    # return, the room face snaps onto the corridor face (0.2 m wrong, sharply in y);
    # against the surfaces that face the laser only, the match is right.
    blocked = _corridor_and_room()
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    cfg = SlamConfig(
        matching=False, loop_facing=facing, min_travel=0.2, loop_min_score=0.2,
        loop_max_sigma_xy=1.0, loop_max_sigma_theta=1.0,
    )  # fmt: skip
    slam = Slam(cfg)
    for x in np.arange(1.5, 8.6, 0.25):
        p = Pose2D(float(x), 3.0, 0.0)
        ranges = cast_rays(blocked, RES, Pose2D(), p, angles, MAX_RANGE, outside_blocked=True)
        slam.update(p, ranges, angles, max_range=MAX_RANGE)
    truth = Pose2D(5.0 - 1.5, 4.9 - 3.0, 0.3)  # in the SLAM frame (the first pose)
    ranges = cast_rays(
        blocked, RES, Pose2D(), Pose2D(5.0, 4.9, 0.3), angles, MAX_RANGE, outside_blocked=True
    )
    hit = np.isfinite(ranges)
    pts = np.column_stack((ranges[hit] * np.cos(angles[hit]), ranges[hit] * np.sin(angles[hit])))
    guess = np.array([truth.x + 0.1, truth.y - 0.1, truth.theta + 0.02])
    found = slam._match_chain(guess, np.arange(len(slam._nodes)), pts, 0.5, 0.15)
    assert found is not None
    dy = found[0].y - truth.y
    if facing:
        assert abs(found[0].x - truth.x) < 0.06 and abs(dy) < 0.06
    else:
        assert dy < -0.1  # the failure the facing test removes


def test_surface_normals_face_the_sensor_and_fall_back_on_isolated_returns() -> None:
    from collabslam.slam.mapper import surface_normals

    wall = np.column_stack((np.linspace(-1.0, 1.0, 41), np.full(41, 2.0)))  # y = 2 line
    lone = np.array([[3.0, -3.0]])
    normals = surface_normals(np.vstack((wall, lone)), np.zeros(2), max_gap=0.3)
    np.testing.assert_allclose(normals[:41], np.tile([0.0, -1.0], (41, 1)), atol=1e-9)
    np.testing.assert_allclose(normals[41], [-math.sqrt(0.5), math.sqrt(0.5)], atol=1e-9)


@pytest.mark.parametrize("total_check", [True, False])
def test_a_wrong_loop_closure_is_rejected_and_leaves_the_trajectory_alone(
    total_check: bool,
) -> None:
    # A confident closure 0.58 m / 0.08 rad off after 9.8 m of scan-matched edges: spread
    # over the 44 edges it raises none of them by more than 1 (the per-edge check cannot
    # see it), but the total chi^2 rises by about 20 (its Mahalanobis distance under the
    # graph), above loop_max_total_chi2. The check must undo it; a right one is kept.
    occ = room(8.0)
    cfg = SlamConfig(loop_every=1e9, loop_max_total_chi2=16.3 if total_check else 1e9)
    slam = Slam(cfg)  # loop_every: no closure searches of its own
    true, start = Pose2D(1.5, 2.0, 0.0), Pose2D(1.5, 2.0, 0.0)
    steps = [Pose2D(0.1, 0.0, 0.0)] * 40 + [Pose2D(0.0, 0.0, math.pi / 20)] * 20
    steps += [Pose2D(0.1, 0.0, 0.0)] * 38
    for k, step in enumerate([Pose2D()] + steps):
        if k:
            true = compose(true, step)
        slam.update(true, scan(occ, true), ANGLES, max_range=MAX_RANGE)
    k = slam.node_poses.shape[0] - 1
    here = slam.node_poses[k]
    before = slam.node_poses
    info = np.diag([1.0 / 0.03**2, 1.0 / 0.03**2, 1.0 / 0.01**2])
    chain = np.arange(0, 5)
    wrong = Pose2D(here[0] + 0.5, here[1] - 0.3, here[2] + 0.08)
    if not total_check:
        assert slam._add_loop(k, chain, wrong, info)  # what the per-edge check lets through
        return
    assert not slam._add_loop(k, chain, wrong, info)
    np.testing.assert_array_equal(slam.node_poses, before)
    assert slam._graph.n_edges == k  # the sequential edges only
    assert slam._add_loop(k, chain, Pose2D(*here), info)
    end = relative(start, true)
    assert math.hypot(slam.pose.x - end.x, slam.pose.y - end.y) < 0.05


#: The simulator's odometry model (sim.sensors.Odometry with the default scenario's noise).
SIM_ODOMETRY = SlamConfig(odom_sigma_xy=0.02, odom_sigma_theta=0.02, odom_sigma_theta_per_m=0.01)


def _open_hall_scans(shift_y: float) -> tuple[list[Pose2D], list[np.ndarray]]:
    """A 40 m hall (walls out of the 5.6 m range) holding two 1.2 m boxes, ahead and to the
    left; the robot drives 0.35 m forward, and for the second scan the boxes sit
    ``shift_y`` to the side (look-alikes: the scan says what the odometry contradicts)."""
    n = int(40.0 / RES)
    poses = [Pose2D(20.0, 20.0, 0.0), Pose2D(20.35, 20.0, 0.0)]
    scans = []
    for pose, dy in zip(poses, (0.0, shift_y), strict=True):
        blocked = np.zeros((n, n), bool)
        r0 = int(round((19.4 + dy) / RES))
        blocked[r0 : r0 + 24, int(22.5 / RES) : int(22.5 / RES) + 24] = True  # ahead
        r1 = int(round((22.0 + dy) / RES))
        blocked[r1 : r1 + 24, int(19.0 / RES) : int(19.0 / RES) + 24] = True  # left
        scans.append(cast_rays(blocked, RES, Pose2D(), pose, ANGLES, MAX_RANGE))
    return poses, scans


@pytest.mark.parametrize("gate", [None, 11.3])
def test_a_match_contradicting_the_odometry_does_not_move_the_pose_with_the_gate(
    gate: float | None,
) -> None:
    poses, scans = _open_hall_scans(shift_y=0.2)
    # the simulator's odometry model (2 cm/sqrt(m)): 0.2 m sideways is 17 of its sigmas;
    # no fusion with the prediction, so the gate alone stands between the match and the pose
    cfg = replace(SIM_ODOMETRY, loop_closure=False, match_gate_chi2=gate, fuse_odometry=False)
    slam = Slam(cfg)
    for pose, r in zip(poses, scans, strict=True):
        out = slam.update(pose, r, ANGLES, max_range=MAX_RANGE)
    assert np.count_nonzero(np.isfinite(scans[1])) < 100  # few returns: a hall
    truth = relative(poses[0], poses[1])
    off = math.hypot(out.x - truth.x, out.y - truth.y)
    if gate is None:
        assert off > 0.1  # the look-alikes drag the pose sideways
        assert slam.stats.gated == 0
    else:
        assert off < 0.01  # the gate keeps the (exact) odometry prediction
        assert slam.stats.gated == 1 and slam.stats.matched == 0


def test_a_consistent_match_passes_the_gate() -> None:
    poses, scans = _open_hall_scans(shift_y=0.0)
    slam = Slam(replace(SIM_ODOMETRY, loop_closure=False, match_gate_chi2=11.3))
    for pose, r in zip(poses, scans, strict=True):
        slam.update(pose, r, ANGLES, max_range=MAX_RANGE)
    assert slam.stats.gated == 0 and slam.stats.matched == 1


def test_loop_rejections_name_the_check_that_refused() -> None:
    # a robot driving 12 m out along an empty corridor and back: the old nodes are near,
    # but a featureless corridor match is not constrained along it ("sigma")
    occ = corridor(length_m=30.0)
    slam = Slam(SlamConfig(loop_min_path=5.0))
    true = Pose2D(2.0, 1.2, 0.0)
    for k in range(200):
        if k:
            true = compose(true, Pose2D(0.1, 0.0, 0.0 if k != 100 else math.pi))
        r = cast_rays(occ, RES, Pose2D(), true, ANGLES, MAX_RANGE, outside_blocked=False)
        slam.update(true, r, ANGLES, max_range=MAX_RANGE)
    why = slam.loop_rejections
    assert slam.stats.loop_attempts > 0
    assert sum(why.values()) >= slam.stats.loop_rejected > 0
    assert set(why) <= {"points", "score", "edge", "sigma", "chi2"}
    assert why.get("sigma", 0) > 0


def test_mahalanobis_sum_ignores_degenerate_directions() -> None:
    from collabslam.slam.mapper import _mahalanobis_sum

    info_m = np.diag([1.0 / 0.01**2, 0.0, 1.0 / 0.01**2])  # free along y (a corridor)
    info_o = np.diag([1.0 / 0.02**2, 1.0 / 0.02**2, 1.0 / 0.02**2])
    prior = Pose2D()
    # 5 m along the free direction counts nothing; 0.05 m across counts under both sigmas
    assert _mahalanobis_sum(Pose2D(0.0, 5.0, 0.0), prior, info_m, info_o) == pytest.approx(0.0)
    expected = 0.05**2 / (0.01**2 + 0.02**2)
    assert _mahalanobis_sum(Pose2D(0.05, 0.0, 0.0), prior, info_m, info_o) == pytest.approx(
        expected
    )


def test_fuse_points_zero_keeps_the_match_and_a_large_limit_fuses_it() -> None:
    poses, scans = _open_hall_scans(shift_y=0.2)
    offs = []
    for fuse_points in (0, 10_000):
        slam = Slam(replace(SIM_ODOMETRY, loop_closure=False, fuse_points=fuse_points))
        for pose, r in zip(poses, scans, strict=True):
            out = slam.update(pose, r, ANGLES, max_range=MAX_RANGE)
        offs.append(abs(out.y))
    # the unfused look-alike match drags the pose sideways; fused with a 2 cm/sqrt(m)
    # odometry it moves a fraction of that
    assert offs[0] > 0.1
    assert offs[1] < 0.5 * offs[0]
    with pytest.raises(ValueError, match="fuse_points"):
        SlamConfig(fuse_points=-1)
    with pytest.raises(ValueError, match="match_gate_chi2"):
        SlamConfig(match_gate_chi2=0.0)
    with pytest.raises(ValueError, match="joint_points"):
        SlamConfig(joint_points=-1)


# -- joint (x, y, theta) response covariance -----------------------------------------------
def test_response_volume_holds_the_two_slices() -> None:
    occ = room()
    fine, _ = lookup_tables(occ, RES, 0.05, 4)
    pose = Pose2D(2.0, 2.5, 0.3)
    r = cast_rays(occ, RES, Pose2D(), pose, ANGLES, MAX_RANGE, outside_blocked=False)
    hit = np.isfinite(r)
    pts = np.column_stack((r[hit] * np.cos(ANGLES[hit]), r[hit] * np.sin(ANGLES[hit]))) / RES
    pts = np.ascontiguousarray(pts)
    at = np.array([pose.x / RES, pose.y / RES, pose.theta])
    step = RES / MAX_RANGE
    xy, th = _response_kernel(fine, pts, at, 5, 16, step)
    vol = _response3_kernel(fine, pts, at, 5, 16, step)
    assert vol.shape == (33, 11, 11)
    np.testing.assert_allclose(vol[16], xy, atol=1e-12)  # the x-y slice at the best angle
    np.testing.assert_allclose(vol[:, 5, 5], th, atol=1e-12)  # the angle profile


def test_joint_covariance_sees_a_rotation_traded_for_a_shift() -> None:
    # a response ridge along x = 2 m * theta: sharp across the ridge, loose along it
    m, n, res, step, temperature = 20, 10, 0.02, 0.005, 0.05
    dt, dy, dx = np.mgrid[-m : m + 1, -n : n + 1, -n : n + 1].astype(np.float64)
    across = (dx * res - 2.0 * dt * step) / 0.1
    vol = 0.5 * np.exp(-(across**2) - (dt * step / 0.15) ** 2 - (dy * res / 0.1) ** 2)
    cov = joint_response_covariance(vol, res, step, temperature)
    corr = cov[0, 2] / math.sqrt(cov[0, 0] * cov[2, 2])
    assert corr > 0.8  # x and theta move together
    assert abs(cov[1, 2]) < 1e-9 and abs(cov[0, 1]) < 1e-9  # y is independent
    # the slices through the best pose call x and theta sharp (conditional variances)
    sliced = response_covariance(vol[m], vol[:, n, n], res, step, temperature)
    assert cov[2, 2] > 4 * sliced[2, 2]
    assert cov[0, 0] > 4 * sliced[0, 0]
    # the information is small along the ridge, large across it
    cfg = SlamConfig()
    info, _, degenerate = split_information(
        cov, cfg.degenerate_sigma_xy, cfg.degenerate_sigma_theta
    )
    assert not degenerate
    np.testing.assert_allclose(info @ cov, np.eye(3), atol=1e-6)
    loose = np.array([2.0, 0.0, 1.0]) / math.sqrt(5.0)  # along the ridge
    sharp = np.array([1.0, 0.0, -2.0]) / math.sqrt(5.0)
    assert float(loose @ info @ loose) < 0.05 * float(sharp @ info @ sharp)


def _short_wall(dy: float) -> np.ndarray:
    """A 40 m hall with one 2.5 m wall 3 m to the left and ahead of (20, 20): the scan sees
    a short segment off to the side, whose offset can be traded for a rotation."""
    n = int(40.0 / RES)
    blocked = np.zeros((n, n), bool)
    r = int(round((23.0 + dy) / RES))
    blocked[r : r + 3, int(21.0 / RES) : int(23.5 / RES)] = True
    return blocked


@pytest.mark.parametrize("joint", [False, True])
def test_a_short_wall_to_the_side_does_not_move_the_pose_with_the_joint_covariance(
    joint: bool,
) -> None:
    # exact odometry; for the second scan the wall sits 0.15 m further left (a look-alike)
    cfg = replace(
        SIM_ODOMETRY, loop_closure=False, fuse_odometry=False, joint_points=150 if joint else 0
    )
    slam = Slam(cfg)
    poses = [Pose2D(20.0, 20.0, 0.0), Pose2D(20.35, 20.0, 0.0)]
    for pose, dy in zip(poses, (0.0, 0.15), strict=True):
        r = cast_rays(_short_wall(dy), RES, Pose2D(), pose, ANGLES, MAX_RANGE)
        out = slam.update(pose, r, ANGLES, max_range=MAX_RANGE)
    assert np.count_nonzero(np.isfinite(r)) < 150
    assert slam.stats.matched == 1
    if joint:
        # the volume sees the offset traded for a rotation: sideways is degenerate, the
        # pose keeps the odometry's
        assert abs(out.y) < 0.01
    else:
        # the two slices claim the offset to 3.5 cm: the look-alike drags the pose
        assert out.y < -0.08


# -- local submaps ----------------------------------------------------------------------------
def _wall_and_stub(stub_x: float) -> np.ndarray:
    """A 40 m hall holding a long wall along x (y 17, x 5-35) and a 2.5 m stub wall across
    it at ``stub_x`` (y 17-19.5): the long wall pins y and the heading, only the stub pins x."""
    n = int(40.0 / RES)
    blocked = np.zeros((n, n), bool)
    r = int(17.0 / RES)
    blocked[r : r + 3, int(5.0 / RES) : int(35.0 / RES)] = True
    c = int(round(stub_x / RES))
    blocked[r : int(19.5 / RES), c : c + 3] = True
    return blocked


def _drive_past_a_moved_stub(submap_nodes: int) -> tuple[Slam, Pose2D]:
    """Exact odometry, along y 20.5. Out from x 13 (the stub in view) to x 26 and back;
    from x 18.5 on (the stub out of range) it stands 0.15 m further on: the map drawn on
    the way out is an old, shifted copy, as if drawn from differently drifted poses.
    Returns the SLAM and the true final pose in the SLAM frame."""
    cfg = replace(SIM_ODOMETRY, loop_closure=False, submap_nodes=submap_nodes)
    slam = Slam(cfg)
    worlds = {False: _wall_and_stub(12.0), True: _wall_and_stub(12.15)}
    start = Pose2D(13.0, 20.5, 0.0)
    true = start
    moved = False
    steps = [Pose2D(0.3, 0.0, 0.0)] * 43 + [Pose2D(0.0, 0.0, math.pi / 16)] * 16
    steps += [Pose2D(0.3, 0.0, 0.0)] * 40
    for k, step in enumerate([Pose2D()] + steps):
        if k:
            true = compose(true, step)
        moved = moved or true.x >= 18.5
        r = cast_rays(worlds[moved], RES, Pose2D(), true, ANGLES, MAX_RANGE)
        slam.update(true, r, ANGLES, max_range=MAX_RANGE)
    return slam, relative(start, true)


@pytest.mark.parametrize("submap_nodes", [0, 5])
def test_a_local_submap_does_not_snap_onto_an_old_shifted_copy_of_a_wall(
    submap_nodes: int,
) -> None:
    slam, truth = _drive_past_a_moved_stub(submap_nodes)
    err = abs(slam.pose.x - truth.x)
    if submap_nodes:
        # the recent submap never held the old copy: the stub pins x where it stands now
        # (within the map drawing's half-cell)
        assert err < 0.04
    else:
        # the whole grid holds the old copy: the pose snaps onto it, about 0.15 m off
        assert err > 0.12


def test_a_frozen_submap_constraint_recovers_a_known_offset() -> None:
    """Out along a room and back with a 4 % heading bias in the odometry, matched against
    local submaps of 5 / 10 nodes. The global constraints come from finished submaps only
    (never from a node an active submap holds), and the graph ends on the truth."""
    occ = room(8.0)
    cfg = SlamConfig(submap_nodes=5, loop_min_path=3.0, loop_every=0.5, search_theta=0.05)
    slam = Slam(cfg)
    start = Pose2D(1.5, 2.0, 0.0)
    true = drive_out_and_back(slam, occ, start)
    graph = slam._graph
    loops = [(a, b) for a, b in zip(graph._ei, graph._ej, strict=True) if b - a != 1]
    assert loops
    # the older end of every global constraint lay in a submap finished before node b
    # (the active submaps then started at the last two multiples of K up to b)
    n = cfg.submap_nodes
    assert all(a < (b // n - 1) * n for a, b in loops)
    end = relative(start, true)
    assert math.hypot(slam.pose.x - end.x, slam.pose.y - end.y) < 0.05
    # a finished submap (drawn at the first nodes' poses, which the odometry's heading bias
    # has not reached yet), searched from a pose 0.3 m and 0.1 rad off, gives the truth
    k = slam.node_poses.shape[0] - 1
    here = slam.node_poses[k]
    node = slam._nodes[k]
    pts = node.ends[node.hit].astype(np.float64)
    old = np.arange(0, 2 * cfg.submap_nodes, dtype=np.int64)
    off = here + np.array([0.25, -0.15, 0.1])
    found = slam._match_chain(off, old, pts, 0.5, 0.15)
    assert found is not None
    matched, _info = found
    assert math.hypot(matched.x - end.x, matched.y - end.y) < 0.02
    assert abs(wrap_angle(matched.theta - end.theta)) < 0.01
