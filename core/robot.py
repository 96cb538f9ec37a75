"""The robot interface: what a robot is, what its controller sees and returns, what its SLAM
takes, and what a controller or SLAM factory is given.

This module is on the ground floor (it imports only :mod:`collabslam.geometry` and
:mod:`collabslam.grid`), so the simulator (``sim/``), navigation (``nav/``) and SLAM
(``slam/``) all build on it without importing each other: the loop in ``sim/`` calls
controllers and SLAM through these protocols, and a controller in ``nav/`` never sees the
simulator. Frames: poses in a robot's own frame (its start pose, or SLAM's first pose);
ranges in metres, angles in radians CCW from the heading.

>>> lidar = LidarConfig(beams=3, fov_deg=180.0)
>>> [round(float(a), 4) for a in lidar.angles()]
[-1.5708, 0.0, 1.5708]
>>> RobotSpec("r0").radius
0.225
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]
T = TypeVar("T")

#: The paper's robot: a Pioneer 3-DX, 0.45 m square (Stage model), simulated as a disc of
#: that diameter (detection and LIDAR treat robots as discs).
PIONEER_SIZE_M = 0.45

#: Most beams a scan may have (a real planar LIDAR has a few thousand): beyond this a
#: scenario or a log would need absurd memory per scan.
MAX_BEAMS = 100_000
#: Longest LIDAR range, metres.
MAX_RANGE_M = 1000.0

# Field metadata (gt/ge/le bounds, none_if, theta_optional, read) is the vocabulary of the
# configuration reader, collabslam.io.config, which reads these records from scenarios.


@dataclass(frozen=True, slots=True)
class LidarConfig:
    """A planar laser scanner, ROS ``sensor_msgs/LaserScan`` style.

    Beams are spread evenly over ``fov_deg`` centred on the robot's heading; with a full
    360-degree field of view the last beam stops one increment short of the first.
    Beams that hit nothing within ``max_range`` report ``inf`` (REP 117).
    """

    beams: int = field(default=500, metadata={"ge": 1, "le": MAX_BEAMS})
    fov_deg: float = field(default=180.0, metadata={"gt": 0.0, "le": 360.0})
    max_range: float = field(default=5.6, metadata={"gt": 0.0, "le": MAX_RANGE_M})  # metres
    #: scans per simulated second
    rate_hz: float = field(default=10.0, metadata={"gt": 0.0, "le": 1000.0})
    range_std: float = field(default=0.01, metadata={"ge": 0.0, "le": 10.0})  # metres, noise
    #: metres ahead of the robot centre
    mount_x: float = field(default=0.0, metadata={"ge": -10.0, "le": 10.0})

    @property
    def fov(self) -> float:
        """Field of view in radians."""
        return math.radians(self.fov_deg)

    @property
    def full_circle(self) -> bool:
        return self.fov_deg >= 360.0 - 1e-9

    @property
    def angle_increment(self) -> float:
        """Radians between consecutive beams."""
        if self.beams == 1:
            return 0.0
        if self.full_circle:
            return 2.0 * math.pi / self.beams
        return self.fov / (self.beams - 1)

    @property
    def angle_min(self) -> float:
        """Angle of the first beam, radians relative to the heading."""
        return -math.pi if self.full_circle else -self.fov / 2.0

    def angles(self) -> FloatArray:
        """(beams,) beam angles in radians relative to the heading, increasing (CCW)."""
        return self.angle_min + self.angle_increment * np.arange(self.beams, dtype=np.float64)

    def to_json(self) -> dict[str, float | int]:
        return {
            "beams": self.beams,
            "fov_deg": self.fov_deg,
            "max_range": self.max_range,
            "rate_hz": self.rate_hz,
            "range_std": self.range_std,
            "mount_x": self.mount_x,
            "angle_min": self.angle_min,
            "angle_increment": self.angle_increment,
        }


@dataclass(frozen=True, slots=True)
class RobotSpec:
    """One robot: identity, start and drive limits.

    ``start`` None means a seeded random free start, drawn when the world is built (a
    scenario writes ``start: random`` or leaves it out). ``detector`` (runs Algorithm 1 on
    its scans) is set from the scenario's ``detectors`` list, not per robot.
    """

    name: str
    team: str = "0"
    start: Pose2D | None = field(
        default=None, metadata={"none_if": "random", "theta_optional": True}
    )
    size: float = field(default=PIONEER_SIZE_M, metadata={"gt": 0.0, "le": 100.0})  # m, disc
    max_speed: float = field(default=0.5, metadata={"gt": 0.0, "le": 100.0})  # m/s, |v|
    max_omega: float = field(default=1.5, metadata={"gt": 0.0, "le": 100.0})  # rad/s, |omega|
    max_accel: float = field(default=1.0, metadata={"gt": 0.0, "le": 1000.0})  # m/s^2
    max_alpha: float = field(default=3.0, metadata={"gt": 0.0, "le": 1000.0})  # rad/s^2
    detector: bool = field(default=True, metadata={"read": False})

    @property
    def radius(self) -> float:
        return self.size / 2.0

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "team": self.team,
            "start": None if self.start is None else self.start.to_json(),
            "size": self.size,
            "max_speed": self.max_speed,
            "max_omega": self.max_omega,
            "max_accel": self.max_accel,
            "max_alpha": self.max_alpha,
            "detector": self.detector,
        }


class MapSource(Protocol):
    """Anything that has a robot's current map (what a controller may read of its SLAM)."""

    def grid(self) -> OccupancyGrid: ...


class SlamLike(MapSource, Protocol):
    """Per-robot SLAM (``collabslam.slam.mapper.Slam``): ``update`` takes the base's
    odometry pose and the scan (laser frame, the laser ``lidar.mount_x`` ahead of the base)
    and returns the base pose in the robot's own start frame; ``grid`` is the map so far."""

    def update(
        self, odom: Pose2D, ranges: FloatArray, angles: FloatArray, *, max_range: float
    ) -> Pose2D: ...


class SharedCache(Protocol):
    """Products derived from one version of a team map, computed once for the whole team
    (e.g. the costmap): ``get(key, build)`` returns the cached value or stores ``build()``."""

    def get(self, key: Any, build: Callable[[], T]) -> T: ...


@dataclass(frozen=True, slots=True)
class TeamView:
    """What a robot merged into its team's map knows of the team (collaborative
    exploration; ``None`` in :attr:`Observation.team` otherwise).

    ``map`` is the team map (team frame); ``transform`` is ``T_team_own``, the robot's own
    (SLAM) frame placed in the team frame, so its team-frame pose is
    ``compose(transform, slam_pose)``; ``version`` changes whenever the map or the
    transform does. ``claims`` are the goals (team frame) teammates are driving to and
    ``mates`` where they are, given only when frontier coordination is on. ``cache``
    holds what is derived from this map version once for all teammates (one shared
    costmap).
    """

    team: str
    version: int
    map: MapSource
    transform: Pose2D
    cache: SharedCache
    claims: tuple[tuple[float, float], ...] = ()
    #: Teammates' positions (team frame), given only when frontier coordination is on.
    mates: tuple[tuple[float, float], ...] = ()


@runtime_checkable
class PlanReporter(Protocol):
    """A controller that tells the simulator what it plans (logged and used to coordinate
    teammates): its goal and path in the frame it plans in (the team frame when
    :attr:`plans_in_team_frame`, else its own), and why it stopped exploring (``None``
    while exploring)."""

    @property
    def goal(self) -> tuple[float, float] | None: ...

    @property
    def path(self) -> FloatArray | None: ...

    @property
    def plans_in_team_frame(self) -> bool: ...

    @property
    def end_reason(self) -> str | None: ...


@dataclass(frozen=True, slots=True)
class EnemyReport:
    """Where an enemy was seen (battle mode): ``(x, y)`` metres in the *receiving* robot's
    own frame, at time ``t``, by ``reporter`` (the receiver itself or a teammate)."""

    target: str
    x: float
    y: float
    t: float
    reporter: str


@dataclass(frozen=True, slots=True)
class Teammate:
    """A teammate still in play (battle mode): where it believes it is, ``(x, y)`` metres
    in the receiving robot's own frame (teammates share their pose estimates), and its
    health."""

    name: str
    x: float
    y: float
    health: float


@dataclass(frozen=True, slots=True)
class GameView:
    """What a robot knows of the game (battle mode; ``None`` in :attr:`Observation.game`
    without one).

    health / max_health : its own. cooldown_left : seconds until it may fire again.
    fire_range : metres; fire_fov : radians (the gun's field of view on the heading).
    enemies : the freshest report of each enemy still in play (reports age out).
    team_hits : hits the robot's team has landed on each enemy (for focus fire).
    teammates : the teammates still in play, in this robot's own frame.
    """

    team: str
    health: float
    max_health: float
    cooldown_left: float
    fire_range: float
    fire_fov: float
    enemies: tuple[EnemyReport, ...] = ()
    team_hits: Mapping[str, int] = field(default_factory=dict)
    teammates: tuple[Teammate, ...] = ()


@runtime_checkable
class Aiming(Protocol):
    """A controller that names the enemy it wants to shoot (battle mode): the game fires
    at that robot when it is in the gun's view, else at the nearest enemy in view."""

    @property
    def target(self) -> str | None: ...


@dataclass(frozen=True, slots=True)
class Observation:
    """What one robot knows at time ``t``.

    ranges : (B,) latest scan, metres (``inf`` = no return), taken at ``scan_t`` (-inf
        before the first scan, with ranges all ``inf``). angles : (B,) radians from the
        heading. odom : odometry pose in the robot's start frame. slam_pose / slam: the
        SLAM estimate and map (``slam.grid()``) when SLAM runs.
    v, omega : the velocity executed in the last tick (after limits).
    game : battle mode's view of this robot (health, cooldown, enemy reports).
    team : the team map and this robot's place in it, once merged (:class:`TeamView`).
    """

    t: float
    robot: str
    ranges: FloatArray
    angles: FloatArray
    scan_t: float
    max_range: float
    odom: Pose2D
    slam_pose: Pose2D | None = None
    slam: MapSource | None = None
    v: float = 0.0
    omega: float = 0.0
    game: GameView | None = None
    team: TeamView | None = None

    @property
    def pose(self) -> Pose2D:
        """Best own-frame pose estimate: SLAM if it runs, else odometry."""
        return self.slam_pose if self.slam_pose is not None else self.odom


class Controller(Protocol):
    """Turns observations into commands: (v m/s, omega rad/s), limited by the world."""

    def command(self, obs: Observation) -> tuple[float, float]: ...


@dataclass(frozen=True, slots=True)
class ControllerContext:
    """What a controller factory gets: the robot, its sensor, the time step, its own
    parameters (the scenario's ``controller.params``; the factory reads them with
    :func:`collabslam.io.config.read_config`, which rejects unknown keys) and its own
    random generator. ``source`` is the scenario file, for messages."""

    spec: RobotSpec
    lidar: LidarConfig
    dt: float
    params: Mapping[str, Any]
    rng: np.random.Generator
    source: Path | None = None


@dataclass(frozen=True, slots=True)
class SlamContext:
    """What a SLAM factory gets (same conventions as :class:`ControllerContext`)."""

    spec: RobotSpec
    lidar: LidarConfig
    params: Mapping[str, Any]
    rng: np.random.Generator
    source: Path | None = None


ControllerFactory = Callable[[ControllerContext], Controller]
SlamFactory = Callable[[SlamContext], SlamLike]
