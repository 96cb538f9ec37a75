"""World: wall geometry from a grid, collisions at top speed, drive limits, starts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.robot import RobotSpec
from collabslam.sim import world
from collabslam.sim.scenario import Floorplan

RES = 0.05


def room(
    width_m: float = 6.0,
    height_m: float = 4.0,
    *,
    wall_x: float | None = None,
    unknown_outside: bool = False,
) -> OccupancyGrid:
    """A closed room with one-cell walls (and an optional one-cell wall at x = wall_x)."""
    w, h = int(round(width_m / RES)), int(round(height_m / RES))
    data = np.zeros((h, w), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    if wall_x is not None:
        data[:, int(wall_x / RES)] = 100
    if unknown_outside:
        data = np.pad(data, 4, constant_values=-1)
        return OccupancyGrid(data, RES, Pose2D(-4 * RES, -4 * RES, 0.0))
    return OccupancyGrid(data, RES, Pose2D())


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_wall_rectangles_cover_boundary_cells_exactly_once(seed: int) -> None:
    rng = np.random.default_rng(seed)
    blocked = rng.random((17, 23)) < rng.uniform(0.1, 0.9)
    rects = world.wall_rectangles(blocked)
    count = np.zeros(blocked.shape, int)
    for r0, c0, r1, c1 in rects:
        count[r0 : r1 + 1, c0 : c1 + 1] += 1
    padded = np.pad(~blocked, 1, constant_values=False)
    near_free = np.zeros_like(blocked)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near_free |= padded[1 + dr : 1 + dr + 17, 1 + dc : 1 + dc + 23]
    assert np.array_equal(count, (blocked & near_free).astype(int))


def test_solid_walls_become_few_boxes() -> None:
    info = world.map_info(room())
    rects = world.wall_rectangles(info.blocked)
    assert len(rects) == 4  # four one-cell walls, not one box per cell


def drive_into_wall(speed: float, substeps: int) -> float:
    info = world.map_info(room(wall_x=3.0))
    spec = RobotSpec("r", start=Pose2D(2.0, 2.0, 0.0), max_speed=speed, max_accel=100.0)
    w = world.World(info, [(spec, spec.start)], substeps=substeps)  # type: ignore[list-item]
    for _ in range(60):
        w.step([(speed, 0.0)], 0.1)
    return w.robots[0].pose.x


def test_contact_is_reported_at_a_wall_and_not_in_the_open() -> None:
    info = world.map_info(room(wall_x=3.0))
    spec = RobotSpec("r", start=Pose2D(2.0, 2.0, 0.0), max_accel=100.0)
    w = world.World(info, [(spec, spec.start)])  # type: ignore[list-item]
    w.step([(0.5, 0.0)], 0.1)
    assert not w.robots[0].in_contact()
    for _ in range(30):
        w.step([(0.5, 0.0)], 0.1)
    assert w.robots[0].in_contact()


@pytest.mark.parametrize("speed, substeps", [(0.5, 2), (2.0, 1), (2.0, 2), (5.0, 2)])
def test_robot_cannot_pass_a_one_cell_wall_at_top_speed(speed: float, substeps: int) -> None:
    x = drive_into_wall(speed, substeps)
    wall_face = 3.0  # the wall cell spans x in [3.0, 3.05]
    assert x <= wall_face - 0.225 + 0.005  # stopped at the face (2 mm slop allowed)
    assert x > wall_face - 0.225 - 0.05  # and really got there


def test_robots_collide_with_each_other() -> None:
    info = world.map_info(room())
    a = RobotSpec("a", start=Pose2D(2.0, 2.0, 0.0), max_speed=1.0)
    b = RobotSpec("b", start=Pose2D(4.0, 2.0, math.pi), max_speed=1.0)
    w = world.World(info, [(a, a.start), (b, b.start)])  # type: ignore[list-item]
    closest = math.inf
    for _ in range(50):
        w.step([(1.0, 0.0), (1.0, 0.0)], 0.1)
        p, q = w.robots[0].pose, w.robots[1].pose
        assert p.x < q.x  # never through each other
        closest = min(closest, q.x - p.x)
    # Contacts are found once discs overlap: at most one sub-step of closing (2 m/s * 0.05 s)
    # deep, then pushed apart to within pymunk's slop while both still drive forward.
    assert closest >= 0.45 - 0.1 - 0.005
    assert q.x - p.x == pytest.approx(0.45, abs=0.005)


def test_limits_clamp_speed_and_acceleration() -> None:
    info = world.map_info(room())
    spec = RobotSpec(
        "r", start=Pose2D(3.0, 2.0, 0.0), max_speed=0.5, max_accel=1.0, max_omega=1.0, max_alpha=2.0
    )
    w = world.World(info, [(spec, spec.start)])  # type: ignore[list-item]
    robot = w.robots[0]
    assert robot.limit(9.0, -9.0, 0.1) == pytest.approx((0.1, -0.2))
    for _ in range(10):
        robot.limit(9.0, -9.0, 0.1)
    assert (robot.v, robot.omega) == pytest.approx((0.5, -1.0))
    assert robot.limit(float("nan"), 0.0, 0.1) == (0.0, 0.0)


def test_straight_drive_covers_the_commanded_distance() -> None:
    info = world.map_info(room())
    spec = RobotSpec("r", start=Pose2D(1.0, 2.0, 0.0), max_accel=100.0)
    w = world.World(info, [(spec, spec.start)])  # type: ignore[list-item]
    for _ in range(20):
        w.step([(0.5, 0.0)], 0.1)
    # 1 m, less at most one physics sub-step of lag (0.05 s at 0.5 m/s) from the servo
    assert 2.0 - 0.026 <= w.robots[0].pose.x <= 2.0 + 1e-6
    assert w.robots[0].pose.y == pytest.approx(2.0, abs=1e-9)


def test_unknown_cells_are_solid_unless_free_like_stage() -> None:
    grid = room(unknown_outside=True)
    assert world.map_info(grid).blocked[0, 0]
    assert not world.map_info(grid, unknown_is_free=True).blocked[0, 0]


def test_start_in_wall_or_overlapping_is_an_error() -> None:
    info = world.map_info(room())
    rng = np.random.default_rng(0)
    in_wall = (RobotSpec("a", start=Pose2D(0.1, 2.0, 0.0)),)
    with pytest.raises(ScenarioError, match=r"robots\[0\]\.start: .*inside"):
        world.resolve_starts(info, in_wall, rng)
    overlap = (
        RobotSpec("a", start=Pose2D(2.0, 2.0, 0.0)),
        RobotSpec("b", start=Pose2D(2.3, 2.0, 0.0)),
    )
    with pytest.raises(ScenarioError, match=r"robots\[1\]\.start: .*overlaps robot 'a'"):
        world.resolve_starts(info, overlap, rng)


def test_random_starts_are_free_apart_and_seeded() -> None:
    info = world.map_info(room())
    robots = tuple(RobotSpec(f"r{i}") for i in range(6))
    first = world.resolve_starts(info, robots, np.random.default_rng(5))
    again = world.resolve_starts(info, robots, np.random.default_rng(5))
    assert first == again
    for i, p in enumerate(first):
        assert world.clearance_at(info, p.x, p.y) >= 0.225
        for q in first[i + 1 :]:
            assert math.hypot(p.x - q.x, p.y - q.y) >= 0.45


def test_no_room_for_a_random_start() -> None:
    info = world.map_info(room(1.0, 1.0))
    with pytest.raises(ScenarioError, match="no free place"):
        world.resolve_starts(info, (RobotSpec("big", size=0.9),), np.random.default_rng(0))


def test_floorplan_is_centred_on_its_pose(tmp_path: Path) -> None:
    image = tmp_path / "plan.pgm"
    image.write_bytes(b"P5\n4 2\n255\n" + bytes([0, 254, 254, 254, 254, 254, 254, 205]))
    grid = world.floorplan_grid(image, Floorplan(2.0, 1.0, Pose2D(1.0, 1.0, 0.0)))
    assert grid.resolution == 0.5
    assert (grid.origin.x, grid.origin.y) == (0.0, 0.5)
    assert grid.data[1, 0] == 100 and grid.data[0, 3] == -1  # image top row = high y
    with pytest.raises(Exception, match="unevenly"):
        world.floorplan_grid(image, Floorplan(2.0, 3.0))


SHARED_MAPS = sorted(Path("../shared/maps").glob("*.yaml"))


@pytest.mark.skipif(not SHARED_MAPS, reason="../shared/maps is not available")
@pytest.mark.parametrize("path", SHARED_MAPS, ids=lambda p: p.stem)
def test_every_shared_map_becomes_a_world_robots_stay_in(path: Path) -> None:
    from collabslam.io import mapio

    info = world.map_info(mapio.read(path))
    spec = RobotSpec("r", max_speed=1.0, max_accel=10.0)
    (start,) = world.resolve_starts(info, (spec,), np.random.default_rng(1))
    w = world.World(info, [(spec, start)])
    assert 0 < w.wall_count < info.blocked.sum() / 4  # merged boxes, not one per cell
    for k in range(40):  # straight at full speed, turning now and then: walls stop it
        w.step([(1.0, 1.5 if k % 10 == 0 else 0.0)], 0.1)
        p = w.robots[0].pose
        assert world.clearance_at(info, p.x, p.y) >= spec.radius - 0.05
