"""Tests for collabslam.merge.evaluation: partial maps, paths, pairs, the RMS metric."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.merge import evaluation as ev

MAPS = Path("../shared/maps")


def near(mask: np.ndarray, grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    """(N,) bool: which cells of ``grid`` have a ``mask`` cell within one cell (8-nbhd)."""
    out = np.zeros(len(cells), bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            rc = cells + [dr, dc]
            ok = grid.in_bounds(rc)
            out[ok] |= mask[rc[ok, 0], rc[ok, 1]]
    return out


def room(h: int = 80, w: int = 120, res: float = 0.05) -> OccupancyGrid:
    """A walled room with one inner wall stub, unknown outside the walls."""
    data = np.full((h, w), UNKNOWN, np.int8)
    data[5:-5, 5:-5] = OCCUPIED
    data[6:-6, 6:-6] = FREE
    data[6:40, 60] = OCCUPIED
    return OccupancyGrid(data, res, Pose2D(-1.0, 2.0, 0.0))


def test_lidar_angles_cover_fov() -> None:
    half = ev.LidarConfig(fov=math.pi, beams=5).angles()
    assert np.allclose(half, [-math.pi / 2, -math.pi / 4, 0, math.pi / 4, math.pi / 2])
    full = ev.LidarConfig(fov=2 * math.pi, beams=4).angles()
    assert np.allclose(full, [-math.pi, -math.pi / 2, 0, math.pi / 2])  # no duplicate beam
    with pytest.raises(ValueError, match="fov"):
        ev.LidarConfig(fov=0.0)


def test_partial_map_is_consistent_with_the_world() -> None:
    """Everything the robot marks is true: free cells are world-free, walls world walls."""
    world = room()
    centre = world.cell_to_world(np.array([[40, 30]]))[0]
    path = np.array([[centre[0], centre[1], 0.0], [centre[0] + 0.5, centre[1], math.pi]])
    lidar = ev.LidarConfig(fov=2 * math.pi, beams=720, max_range=10.0)
    part = ev.make_partial_map(world, path, lidar=lidar, rng=np.random.default_rng(0))
    assert part.occupied.sum() > 100 and part.free.sum() > 1000
    # Same lattice up to the origin's sub-cell shift: cells agree up to one cell.
    free = world.world_to_cell(part.cell_to_world(np.argwhere(part.free)))
    assert world.in_bounds(free).all()
    assert world.free[free[:, 0], free[:, 1]].mean() > 0.97
    assert near(world.free, world, free).all()
    walls = world.world_to_cell(part.cell_to_world(np.argwhere(part.occupied)))
    assert near(world.occupied, world, walls).all()
    # The inner wall stub hides the room's right part from a robot at the left.
    behind = world.cell_to_world(np.array([[20, 100]]))
    cell = part.world_to_cell(behind)
    assert not part.in_bounds(cell).all() or part.unknown[cell[0, 0], cell[0, 1]]


def test_partial_map_in_a_rotated_frame_is_the_same_map() -> None:
    """Drawing the scans in frame F gives the world-frame map moved by F^-1."""
    world = room()
    centre = world.cell_to_world(np.array([[40, 30]]))[0]
    path = np.array([[centre[0], centre[1], 0.3]])
    lidar = ev.LidarConfig(fov=2 * math.pi, beams=720, max_range=10.0)
    frame = Pose2D(3.0, -7.0, 2.2)
    rng = np.random.default_rng(1)
    plain = ev.make_partial_map(world, path, lidar=lidar, rng=rng)
    moved = ev.make_partial_map(world, path, lidar=lidar, frame=frame, rng=rng)
    assert moved.origin.theta == 0.0
    walls = apply(frame, moved.cell_to_world(np.argwhere(moved.occupied)))
    cells = plain.world_to_cell(walls)
    assert plain.in_bounds(cells).mean() > 0.99
    assert near(plain.occupied, plain, cells).mean() > 0.97
    # Zero true error for the true transform; a 1-cell shift costs 1 cell.
    assert ev.rms_error(moved, frame, frame) == 0.0
    shifted = compose(Pose2D(moved.resolution, 0.0, 0.0), frame)
    assert ev.rms_error(moved, shifted, frame) == pytest.approx(1.0)


def test_rms_error_rotation_known_answer() -> None:
    data = np.full((3, 3), FREE, np.int8)
    data[1, 2] = OCCUPIED  # one wall cell at (2.5, 1.5) cells from the origin
    b = OccupancyGrid(data, 1.0, Pose2D(-1.5, -1.5, 0.0))  # cell (1,1) centred on 0
    # Rotating by 90 degrees about the origin moves the point (1, 0) to (0, 1): sqrt(2).
    assert ev.rms_error(b, Pose2D(0, 0, math.pi / 2), Pose2D()) == pytest.approx(math.sqrt(2))
    with pytest.raises(MergeError, match="no occupied"):
        ev.rms_error(b.with_data(np.zeros((3, 3), np.int8)), Pose2D(), Pose2D())


def test_navigable_keeps_clearance_and_picks_the_inside() -> None:
    world = room()
    nav = ev.navigable(world, 0.3)
    assert nav.any()
    cells = np.argwhere(nav)
    # At least 0.3 m (6 cells) from the outer walls at rows/cols 5 and h-6 / w-6.
    assert cells[:, 0].min() >= 5 + 6 and cells[:, 1].max() <= 120 - 6 - 6
    with pytest.raises(MergeError, match="no free space"):
        ev.navigable(world, 5.0)


def test_tour_is_collision_free_and_long_enough() -> None:
    world = room(120, 160)
    cfg = ev.PathConfig(clearance=0.25, leg=3.0)
    tour = ev.random_tour(world, 12.0, rng=np.random.default_rng(3), cfg=cfg)
    steps = np.linalg.norm(np.diff(tour[:, :2], axis=0), axis=1)
    assert steps.sum() >= 11.0 and steps.max() <= cfg.step + 1e-6
    cells = world.world_to_cell(tour[:, :2])
    assert world.free[cells[:, 0], cells[:, 1]].all()
    again = ev.random_tour(world, 12.0, rng=np.random.default_rng(3), cfg=cfg)
    assert np.array_equal(tour, again)


@pytest.mark.skipif(not MAPS.is_dir(), reason="../shared/maps not available")
@pytest.mark.parametrize("target", [0.3, 0.7])
def test_make_pair_on_a_real_map(target: float) -> None:
    from collabslam.io import mapio

    world = mapio.read(MAPS / "stage_simple_rooms.yaml")
    case = ev.make_pair(world, overlap=target, rng=np.random.default_rng(7), name="rooms")
    assert abs(case.overlap - target) <= 0.1
    assert case.world == "rooms" and case.target_overlap == target
    # The recorded transform is the frames' relative pose, and it maps B's walls onto
    # world walls exactly where A's frame puts them.
    t = compose(invert(case.frame_a), case.frame_b)
    assert np.allclose(t.as_array(), case.transform.as_array())
    walls_b = apply(case.frame_b, case.b.cell_to_world(np.argwhere(case.b.occupied)))
    cells = world.world_to_cell(walls_b)
    assert world.in_bounds(cells).all() and near(world.occupied, world, cells).mean() > 0.99
    # Different frames and origins: the maps are not trivially aligned.
    assert abs(case.transform.theta) > 1e-3 or abs(case.transform.x) > 0.1
    again = ev.make_pair(world, overlap=target, rng=np.random.default_rng(7), name="rooms")
    assert np.array_equal(again.b.data, case.b.data) and again.transform == case.transform


def test_known_overlap_definition() -> None:
    a = np.zeros((4, 4), bool)
    b = np.zeros((4, 4), bool)
    a[:2] = True  # 8 cells
    b[1:] = True  # 12 cells, 4 shared
    assert ev.known_overlap(a, b) == pytest.approx(4 / 8)
    assert ev.known_overlap(a, np.zeros_like(a)) == 0.0


def test_mapper_noise_blurs_walls_but_keeps_them_close() -> None:
    world = room()
    centre = world.cell_to_world(np.array([[40, 30]]))[0]
    path = np.column_stack(
        [np.linspace(centre[0], centre[0] + 1.0, 9), np.full(9, centre[1]), np.zeros(9)]
    )
    lidar = ev.LidarConfig(fov=2 * math.pi, beams=720, max_range=10.0)
    clean = ev.make_partial_map(world, path, lidar=lidar, rng=np.random.default_rng(2))
    noise = ev.MapperNoise(xy=0.05, theta=math.radians(1.0))
    noisy = ev.make_partial_map(world, path, lidar=lidar, noise=noise, rng=np.random.default_rng(2))
    again = ev.make_partial_map(world, path, lidar=lidar, noise=noise, rng=np.random.default_rng(2))
    assert np.array_equal(noisy.data, again.data)
    assert noisy.occupied.sum() > 1.2 * clean.occupied.sum()  # blurred, thicker walls
    walls = world.world_to_cell(noisy.cell_to_world(np.argwhere(noisy.occupied)))
    dist = np.full(len(walls), np.inf)
    occ = np.argwhere(world.occupied)
    for k in range(0, len(walls), 500):  # chunked nearest-wall distance, cells
        d = np.linalg.norm(walls[k : k + 500, None, :] - occ[None, :, :], axis=2)
        dist[k : k + 500] = d.min(axis=1)
    # 5 cm = 1 cell per axis and 1 degree at up to 3 m: within a few cells.
    assert np.percentile(dist, 99) <= 4.0
    with pytest.raises(ValueError, match="noise"):
        ev.MapperNoise(xy=-1.0)


def test_iter_cases_seeds_each_case_independently() -> None:
    world = room(100, 140)
    paths = ev.PathConfig(clearance=0.2, leg=2.0, length=4.0)
    lidar = ev.LidarConfig(beams=90)
    two = list(ev.iter_cases({"room": world}, overlaps=(0.5,), cases=2, paths=paths, lidar=lidar))
    one = list(ev.iter_cases({"room": world}, overlaps=(0.5,), cases=1, paths=paths, lidar=lidar))
    assert [c.world for c in two] == ["room", "room"]
    assert np.array_equal(one[0].a.data, two[0].a.data)
    assert not np.array_equal(two[0].path_a, two[1].path_a)
    other = ev.case_rng(0, "other", 0.5, 0).random()
    assert other != ev.case_rng(0, "room", 0.5, 0).random()


def wavefront_reference(nav: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Slow, obvious 8-connected BFS with a queue."""
    from collections import deque

    dist = np.full(nav.shape, -1, np.int32)
    dist[start] = 0
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                inside = 0 <= rr < nav.shape[0] and 0 <= cc < nav.shape[1]
                if inside and nav[rr, cc] and dist[rr, cc] < 0:
                    dist[rr, cc] = dist[r, c] + 1
                    queue.append((rr, cc))
    return dist


def test_wavefront_matches_plain_bfs() -> None:
    rng = np.random.default_rng(4)
    nav = rng.random((40, 50)) > 0.35
    nav[5, 7] = True
    fast = ev._wavefront(nav, (5, 7))
    assert np.array_equal(fast, wavefront_reference(nav, (5, 7)))
    path = ev._backtrack(fast, tuple(np.argwhere(fast == fast.max())[0]))
    assert tuple(path[0]) == (5, 7) and nav[path[:, 0], path[:, 1]].all()
    assert (np.abs(np.diff(path, axis=0)).max(axis=1) == 1).all()  # 8-connected steps


def test_pair_with_a_coarser_map_b() -> None:
    world = room(120, 160)
    paths = ev.PathConfig(clearance=0.25, leg=3.0, length=6.0)
    case = ev.make_pair(
        world, overlap=0.6, rng=np.random.default_rng(8), paths=paths, resolution_b=0.1
    )
    assert case.a.resolution == world.resolution and case.b.resolution == 0.1
    walls = apply(case.frame_b, case.b.cell_to_world(np.argwhere(case.b.occupied)))
    cells = world.world_to_cell(walls)
    # A 0.1 m cell centre is within one 0.05 m world cell of the wall it was drawn from.
    assert near(world.occupied, world, cells).mean() > 0.95


def test_group_of_three_robots() -> None:
    world = room(120, 160)
    paths = ev.PathConfig(clearance=0.25, leg=3.0, length=5.0)
    g = ev.make_group(world, robots=3, overlap=0.5, rng=np.random.default_rng(9), paths=paths)
    assert len(g.maps) == 3 and len(g.overlaps) == 2
    assert g.transforms[0] == Pose2D(0.0, 0.0, 0.0) or np.allclose(g.transforms[0].as_array(), 0.0)
    for grid, t, frame in zip(g.maps, g.transforms, g.frames, strict=True):
        assert np.allclose(compose(g.frames[0], t).as_array(), frame.as_array())
        walls = apply(frame, grid.cell_to_world(np.argwhere(grid.occupied)))
        assert near(world.occupied, world, world.world_to_cell(walls)).mean() > 0.99
    with pytest.raises(ValueError, match="2 robots"):
        ev.make_group(world, robots=1, overlap=0.5, rng=np.random.default_rng(0))


@pytest.mark.parametrize("target", [0.3, 0.7])
def test_window_pair_overlaps_as_asked_and_keeps_the_world(target: float) -> None:
    world = room(120, 200)
    case = ev.make_window_pair(world, overlap=target, rng=np.random.default_rng(5), name="room")
    assert abs(case.overlap - target) <= ev.OVERLAP_TOLERANCE
    assert np.allclose(
        compose(invert(case.frame_a), case.frame_b).as_array(), case.transform.as_array()
    )
    # every known cell of B is the world's cell under it (nearest neighbour)
    rc = np.argwhere(case.b.data != UNKNOWN)
    src = world.world_to_cell(apply(case.frame_b, case.b.cell_to_world(rc)))
    assert world.in_bounds(src).all()
    same = world.data[src[:, 0], src[:, 1]] == case.b.data[rc[:, 0], rc[:, 1]]
    assert same.mean() > 0.97  # cells on a window's edge may sample a neighbour
    assert case.a.occupied.any() and case.b.occupied.any()
    with pytest.raises(ValueError):
        ev.make_window_pair(world, overlap=1.0, rng=np.random.default_rng(0))
