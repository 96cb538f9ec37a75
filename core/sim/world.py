"""The physical world: a map_server map turned into pymunk static geometry, and
differential-drive robots as discs that collide with walls and with each other.

Walls: the blocked cells (occupied, and unknown unless ``unknown_is_free``) that touch a
passable cell are merged into axis-aligned rectangles (runs along rows, then identical runs
stacked over consecutive rows), one static box per rectangle, plus four segments around the
map's edge (Stage's ``boundary 1``). Inner blocked cells never touch a robot and are left
out. The same blocked mask feeds the LIDAR (:mod:`collabslam.sim.sensors`), so what robots see
is what they bump into.

Robots are dynamic pymunk discs servoed to the commanded ``(v, omega)`` along their heading
every physics sub-step (:class:`Robot`); contacts win over the servo, so walls stop or slide
them and robots push each other. Commands pass through speed and acceleration limits first
(:meth:`Robot.limit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pymunk
from numpy.typing import NDArray

from collabslam.errors import MapFormatError, ScenarioError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid, euclidean_distance
from collabslam.io import mapio
from collabslam.robot import RobotSpec
from collabslam.sim.scenario import Floorplan, Scenario

BoolGrid = NDArray[np.bool_]

#: Robots are heavy enough that contact impulses do not spin them up between sub-steps.
_ROBOT_MASS_KG = 20.0
#: Drive servo limits: enough to reach any commanded speed within one sub-step, far below
#: what would let a robot shove another through a wall.
_DRIVE_FORCE_N = 2000.0
_DRIVE_TORQUE_NM = 2000.0
#: Overlap pymunk tolerates between touching shapes, metres.
_COLLISION_SLOP_M = 0.002
#: Random starts keep this much free space (metres) beyond the robot's radius.
_START_MARGIN_M = 0.1
_START_TRIES = 2000
#: Collision categories: walls vs robots (both collide with robots).
_WALL_CATEGORY = 0b01
_ROBOT_CATEGORY = 0b10


def blocked_mask(grid: OccupancyGrid, *, unknown_is_free: bool = False) -> BoolGrid:
    """(H, W) bool, nav layout: cells a robot cannot enter and a beam cannot cross."""
    blocked = grid.occupied.copy()
    if not unknown_is_free:
        blocked |= grid.unknown
    return blocked


def wall_rectangles(blocked: BoolGrid) -> NDArray[np.int64]:
    """Cover the blocked cells that touch a passable cell with few rectangles.

    Returns
    -------
    (K, 4) int64 ``(row0, col0, row1, col1)``, inclusive cell bounds, nav layout. Together
    they cover every boundary cell (blocked with a passable 8-neighbour) exactly once.
    """
    passable = (~blocked).astype(np.uint8)
    near_free = cv2.dilate(passable, np.ones((3, 3), np.uint8), borderValue=0).astype(bool)
    edge = blocked & near_free
    rects: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (col0, col1) -> first row
    height = edge.shape[0]
    for row in range(height + 1):
        runs: set[tuple[int, int]] = set()
        if row < height:
            padded = np.concatenate(([False], edge[row], [False])).astype(np.int8)
            change = np.flatnonzero(np.diff(padded))
            runs = {(int(a), int(b) - 1) for a, b in zip(change[::2], change[1::2], strict=True)}
        for run in list(open_runs):
            if run not in runs:
                rects.append((open_runs.pop(run), run[0], row - 1, run[1]))
        for run in runs:
            open_runs.setdefault(run, row)
    rects.sort()
    return np.array(rects, dtype=np.int64).reshape(-1, 4)


@dataclass(frozen=True, slots=True)
class MapInfo:
    """The world map: grid, blocked mask and clearance (metres to the nearest blocked cell)."""

    grid: OccupancyGrid
    blocked: BoolGrid
    clearance: NDArray[np.float32]
    path: str


def load_map(scenario: Scenario) -> MapInfo:
    """Read the scenario's map (a map_server YAML, or a Stage floorplan bitmap) and build
    its blocked mask and clearance field."""
    try:
        if scenario.floorplan is None:
            grid = mapio.read(scenario.map_path)
        else:
            grid = floorplan_grid(scenario.map_path, scenario.floorplan)
    except MapFormatError as exc:  # names the map file; also say which scenario key led there
        raise ScenarioError(f"map: {exc}", path=scenario.source) from None
    return map_info(grid, unknown_is_free=scenario.unknown_is_free, path=str(scenario.map_path))


def floorplan_grid(bitmap: Path, plan: Floorplan) -> OccupancyGrid:
    """A Stage floorplan: the bitmap read with map_server's default trinary rules
    (thresholds 0.65 / 0.196), stretched over ``plan.size`` and centred at ``plan.pose``."""
    image = mapio.read_image(bitmap)
    height, width = image.shape
    res_x, res_y = plan.size_x / width, plan.size_y / height
    if abs(res_x - res_y) > 0.01 * max(res_x, res_y):
        raise MapFormatError(
            f"floorplan size [{plan.size_x:g} {plan.size_y:g}] stretches the "
            f"{width} x {height} bitmap unevenly ({res_x:.4f} vs {res_y:.4f} "
            "m/pixel); only square cells are supported",
            path=bitmap,
        )
    meta = mapio.MapMetadata(image=bitmap, resolution=res_x, origin=Pose2D())
    cells = mapio.interpret(image, meta)[::-1]
    p = plan.pose
    c, s = math.cos(p.theta), math.sin(p.theta)
    hx, hy = plan.size_x / 2.0, plan.size_y / 2.0
    origin = Pose2D(p.x - c * hx + s * hy, p.y - s * hx - c * hy, p.theta)
    return OccupancyGrid(np.ascontiguousarray(cells), res_x, origin)


def map_info(grid: OccupancyGrid, *, unknown_is_free: bool = False, path: str = "") -> MapInfo:
    """Blocked mask and clearance for an in-memory grid."""
    blocked = blocked_mask(grid, unknown_is_free=unknown_is_free)
    passable = np.pad((~blocked).astype(np.uint8), 1, constant_values=0)
    dist = euclidean_distance(passable)[1:-1, 1:-1]
    # Distance from a cell centre to the nearest blocked cell centre, minus half a cell: the
    # free space around the centre to the blocked cell's near face (conservative on axes).
    clearance = np.maximum(dist - 0.5, 0.0) * np.float32(grid.resolution)
    return MapInfo(grid, blocked, clearance.astype(np.float32), path)


def clearance_at(info: MapInfo, x: float, y: float) -> float:
    """Metres of free space around a map-frame point (0 inside walls and outside the map)."""
    rc = info.grid.world_to_cell(np.array([[x, y]]))
    if not bool(info.grid.in_bounds(rc)[0]):
        return 0.0
    return float(info.clearance[rc[0, 0], rc[0, 1]])


def resolve_starts(
    info: MapInfo, robots: tuple[RobotSpec, ...], rng: np.random.Generator, *, source: object = None
) -> list[Pose2D]:
    """Check given starts (not in a wall, not overlapping) and draw the random ones.

    Random starts are uniform over free cells with room for the robot plus a margin, and
    never overlap earlier robots; the draw depends only on ``rng``.
    """
    path = source if isinstance(source, str) or source is None else str(source)
    poses: list[Pose2D | None] = [r.start for r in robots]
    for i, (spec, pose) in enumerate(zip(robots, poses, strict=True)):
        if pose is None:
            continue
        room = clearance_at(info, pose.x, pose.y)
        if room < spec.radius:
            where = f"robots[{i}].start: robot {spec.name!r} at ({pose.x:g}, {pose.y:g})"
            rc = info.grid.world_to_cell(np.array([[pose.x, pose.y]]))
            if not bool(info.grid.in_bounds(rc)[0]):
                problem = "is outside the map"
            elif info.blocked[rc[0, 0], rc[0, 1]] and info.grid.unknown[rc[0, 0], rc[0, 1]]:
                problem = "is in unknown space (solid unless the scenario sets unknown_is_free)"
            else:
                problem = (
                    f"is inside or touching a wall (free space {room:.2f} m < radius "
                    f"{spec.radius:g} m)"
                )
            raise ScenarioError(f"{where} {problem}", path=path)
    fixed = [(i, p) for i, p in enumerate(poses) if p is not None]
    for a, (i, p) in enumerate(fixed):
        for j, q in fixed[a + 1 :]:
            gap = math.hypot(p.x - q.x, p.y - q.y)
            if gap < robots[i].radius + robots[j].radius:
                raise ScenarioError(
                    f"robots[{j}].start: robot {robots[j].name!r} overlaps robot "
                    f"{robots[i].name!r} (centres {gap:.2f} m apart)",
                    path=path,
                )
    out: list[Pose2D] = []
    for i, spec in enumerate(robots):
        pose = poses[i]
        if pose is None:
            pose = _random_start(
                info,
                spec,
                [(p, robots[k].radius) for k, p in enumerate(poses) if p is not None],
                rng,
            )
            if pose is None:
                raise ScenarioError(
                    f"robots[{i}].start: no free place for robot {spec.name!r} "
                    f"(size {spec.size:g} m) after {_START_TRIES} tries",
                    path=path,
                )
            poses[i] = pose
        out.append(pose)
    return out


def _random_start(
    info: MapInfo, spec: RobotSpec, others: list[tuple[Pose2D, float]], rng: np.random.Generator
) -> Pose2D | None:
    rows, cols = np.nonzero(info.clearance >= spec.radius + _START_MARGIN_M)
    if rows.size == 0:
        return None
    for _ in range(_START_TRIES):
        k = int(rng.integers(rows.size))
        xy = info.grid.cell_to_world(np.array([[rows[k], cols[k]]]))[0]
        theta = float(rng.uniform(-math.pi, math.pi))
        if all(
            math.hypot(xy[0] - p.x, xy[1] - p.y) >= spec.radius + r + _START_MARGIN_M
            for p, r in others
        ):
            return Pose2D(float(xy[0]), float(xy[1]), theta)
    return None


class Robot:
    """A differential-drive robot: a pymunk disc servoed to its commanded velocity.

    The drive is Chipmunk's "tank" arrangement: a kinematic control body moves at the
    commanded (v, omega) and pulls the robot through a pivot and a gear joint with finite
    force, so contacts (hard constraints) win and the robot stops at walls and pushes
    against other robots instead of passing through them.
    """

    __slots__ = ("spec", "body", "shape", "control", "joints", "v", "omega")

    def __init__(self, spec: RobotSpec, start: Pose2D) -> None:
        self.spec = spec
        moment = pymunk.moment_for_circle(_ROBOT_MASS_KG, 0.0, spec.radius)
        self.body = pymunk.Body(_ROBOT_MASS_KG, moment)
        self.body.position = (start.x, start.y)
        self.body.angle = start.theta
        self.shape = pymunk.Circle(self.body, spec.radius)
        self.shape.friction = 0.0
        self.shape.elasticity = 0.0
        self.shape.filter = pymunk.ShapeFilter(categories=_ROBOT_CATEGORY)
        self.control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.control.position = (start.x, start.y)
        pivot = pymunk.PivotJoint(self.control, self.body, (0.0, 0.0), (0.0, 0.0))
        pivot.max_bias = 0.0  # match velocities only; never pull towards the control body
        pivot.max_force = _DRIVE_FORCE_N
        gear = pymunk.GearJoint(self.control, self.body, 0.0, 1.0)
        gear.max_bias = 0.0
        gear.max_force = _DRIVE_TORQUE_NM
        self.joints = (pivot, gear)
        self.v = 0.0
        self.omega = 0.0

    @property
    def pose(self) -> Pose2D:
        """True pose in the map frame (theta wrapped to [-pi, pi))."""
        x, y = self.body.position
        a = self.body.angle
        return Pose2D(float(x), float(y), (a + math.pi) % (2.0 * math.pi) - math.pi)

    def limit(self, v: float, omega: float, dt: float) -> tuple[float, float]:
        """Clamp a command to the speed limits, then the change to the acceleration limits."""
        s = self.spec
        v = min(max(float(v), -s.max_speed), s.max_speed)
        omega = min(max(float(omega), -s.max_omega), s.max_omega)
        dv, dw = s.max_accel * dt, s.max_alpha * dt
        v = min(max(v, self.v - dv), self.v + dv)
        omega = min(max(omega, self.omega - dw), self.omega + dw)
        if not (math.isfinite(v) and math.isfinite(omega)):
            v, omega = 0.0, 0.0
        self.v, self.omega = v, omega
        return v, omega

    def in_contact(self) -> bool:
        """Whether the robot touches a wall or another robot after the last physics step."""
        touching: list[bool] = []
        self.body.each_arbiter(lambda arbiter: touching.append(True))
        return bool(touching)

    def drive(self) -> None:
        """Point the control body's velocity along the current heading."""
        a = self.body.angle
        self.control.velocity = (self.v * math.cos(a), self.v * math.sin(a))
        self.control.angular_velocity = self.omega


class World:
    """Static walls from a map plus robots, stepped by pymunk.

    Parameters
    ----------
    info : the map (see :func:`map_info`).
    robots : specs and their (already checked) start poses.
    substeps : physics steps per :meth:`step`; keeps contacts stable at top speed.
    """

    def __init__(
        self, info: MapInfo, robots: list[tuple[RobotSpec, Pose2D]], *, substeps: int = 2
    ) -> None:
        self.info = info
        self.substeps = substeps
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.damping = 1.0
        # pymunk's defaults are for pixels (0.1 of overlap allowed); ours are metres.
        self.space.collision_slop = _COLLISION_SLOP_M
        self.wall_count = self._add_walls()
        self.robots = [Robot(spec, pose) for spec, pose in robots]
        for robot in self.robots:
            self.space.add(robot.body, robot.shape, robot.control, *robot.joints)

    def _add_walls(self) -> int:
        grid = self.info.grid
        static = self.space.static_body
        shapes: list[pymunk.Shape] = []
        rects = wall_rectangles(self.info.blocked).astype(np.float64)
        if rects.size:
            r0, c0, r1, c1 = (
                rects[:, 0] - 0.5,
                rects[:, 1] - 0.5,
                rects[:, 2] + 0.5,
                rects[:, 3] + 0.5,
            )
            corners = (
                grid.cell_to_world(
                    np.stack(
                        [np.c_[r0, c0], np.c_[r0, c1], np.c_[r1, c1], np.c_[r1, c0]], axis=1
                    ).reshape(-1, 2)
                )
                .reshape(-1, 4, 2)
                .tolist()
            )
            shapes += [pymunk.Poly(static, [(v[0], v[1]) for v in box]) for box in corners]
        h, w = grid.shape
        ring = grid.cell_to_world(
            np.array(
                [[-0.5, -0.5], [-0.5, w - 0.5], [h - 0.5, w - 0.5], [h - 0.5, -0.5]],
                dtype=np.float64,
            )
        )
        for k in range(4):
            a, b = ring[k], ring[(k + 1) % 4]
            shapes.append(
                pymunk.Segment(
                    static, (float(a[0]), float(a[1])), (float(b[0]), float(b[1])), grid.resolution
                )
            )
        for shape in shapes:
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.filter = pymunk.ShapeFilter(categories=_WALL_CATEGORY)
        self.space.add(*shapes)
        return len(shapes)

    def step(self, commands: list[tuple[float, float]], dt: float) -> None:
        """Advance ``dt`` seconds with one (v m/s, omega rad/s) command per robot."""
        for robot, (v, omega) in zip(self.robots, commands, strict=True):
            robot.limit(v, omega, dt)
        h = dt / self.substeps
        for _ in range(self.substeps):
            for robot in self.robots:
                robot.drive()
            self.space.step(h)

    def poses(self) -> NDArray[np.float64]:
        """(R, 3) true poses (x m, y m, theta rad) in the map frame."""
        out = np.array(
            [(*r.body.position, r.body.angle) for r in self.robots], dtype=np.float64
        ).reshape(-1, 3)
        out[:, 2] = (out[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
        return out
