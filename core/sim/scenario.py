"""Scenario files: the YAML schema of a simulation run, loaded into frozen dataclasses.

A scenario is data. Every key is checked: an unknown key at any depth is an error that
names the key and suggests the closest known one; impossible values (a zero time step, a
negative range) are errors that name the key. Paths inside a scenario (``map``) are
relative to the scenario file's folder. The full schema, with units, is in docs/simulate.md.

>>> s = parse({"map": "office.yaml", "robots": [{"name": "a", "start": [1, 2, 0]}]},
...           base=Path("/x"))
>>> s.map_path.as_posix(), s.robots[0].start, s.lidar.beams
('/x/office.yaml', Pose2D(x=1.0, y=2.0, theta=0.0), 500)
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.io.textio import load_yaml

#: The paper's robot: a Pioneer 3-DX, 0.45 m square (Stage model), simulated as a disc of
#: that diameter (detection and LIDAR treat robots as discs).
PIONEER_SIZE_M = 0.45


@dataclass(frozen=True, slots=True)
class LidarConfig:
    """A planar laser scanner, ROS ``sensor_msgs/LaserScan`` style.

    Beams are spread evenly over ``fov_deg`` centred on the robot's heading; with a full
    360-degree field of view the last beam stops one increment short of the first.
    Beams that hit nothing within ``max_range`` report ``inf`` (REP 117).
    """

    beams: int = 500
    fov_deg: float = 180.0
    max_range: float = 5.6  # metres
    rate_hz: float = 10.0  # scans per simulated second
    range_std: float = 0.01  # metres, Gaussian noise added to every return
    mount_x: float = 0.0  # metres ahead of the robot centre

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

    def angles(self) -> NDArray[np.float64]:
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
class OdometryNoise:
    """Wheel-odometry error model (per robot, seeded).

    Each tick the true motion increment (``d`` metres travelled, ``a`` radians turned) is
    measured with independent Gaussian errors whose variances grow linearly with the motion,
    so the error standard deviation after travelling ``D`` metres is ``std * sqrt(D)``:

    - ``translation_std``: metres of position error (each axis of the robot frame) per
      sqrt(metre) travelled;
    - ``rotation_std``: radians of heading error per sqrt(radian) turned;
    - ``heading_std``: radians of heading error per sqrt(metre) travelled;
    - ``scale_error``: like Stage's ``odom_error``: each robot draws a constant scale error
      uniform in ``[-scale_error, scale_error]`` for distance and another for rotation.
    """

    translation_std: float = 0.02
    rotation_std: float = 0.02
    heading_std: float = 0.01
    scale_error: float = 0.0

    def to_json(self) -> dict[str, float]:
        return {
            "translation_std": self.translation_std,
            "rotation_std": self.rotation_std,
            "heading_std": self.heading_std,
            "scale_error": self.scale_error,
        }


@dataclass(frozen=True, slots=True)
class RobotSpec:
    """One robot: identity, start and drive limits.

    ``start`` None means a seeded random free start, drawn when the world is built.
    """

    name: str
    team: str = "0"
    start: Pose2D | None = None
    size: float = PIONEER_SIZE_M  # metres, diameter of the robot's disc
    max_speed: float = 0.5  # m/s, |v|
    max_omega: float = 1.5  # rad/s, |omega|
    max_accel: float = 1.0  # m/s^2
    max_alpha: float = 3.0  # rad/s^2
    detector: bool = True  # runs Algorithm 1 on its scans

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


@dataclass(frozen=True, slots=True)
class DetectionConfig:
    """Algorithm 1 settings: noise on the measured range and bearing of a detection."""

    enabled: bool = True
    range_std: float = 0.02  # metres
    bearing_std: float = 0.01  # radians

    def to_json(self) -> dict[str, Any]:
        return {
            "enabled": self.enabled,
            "range_std": self.range_std,
            "bearing_std": self.bearing_std,
        }


@dataclass(frozen=True, slots=True)
class PluginConfig:
    """A pluggable part (controller, SLAM): a registry key and its own parameters.

    ``params`` is validated by the plug-in itself (it raises ScenarioError naming the key).
    """

    type: str
    enabled: bool = True
    params: Mapping[str, Any] = field(default_factory=dict)
    every: float = 0.0  # seconds between intermediate outputs (SLAM maps); 0 = end only

    def to_json(self) -> dict[str, Any]:
        return {
            "type": self.type,
            "enabled": self.enabled,
            "params": dict(self.params),
            "every": self.every,
        }


@dataclass(frozen=True, slots=True)
class Floorplan:
    """A bare bitmap placed like Stage's floorplan model (no map_server YAML): the image is
    stretched over ``size`` metres and centred at ``pose`` (yaw in radians). Cells must be
    square (size ratio = pixel ratio within 1%)."""

    size_x: float
    size_y: float
    pose: Pose2D = field(default_factory=Pose2D)

    def to_json(self) -> dict[str, Any]:
        return {"size": [self.size_x, self.size_y], "pose": self.pose.to_json()}


@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole simulation run. Times in seconds; ``map_path`` absolute or cwd-relative."""

    map_path: Path
    robots: tuple[RobotSpec, ...]
    unknown_is_free: bool = False
    duration: float = 120.0
    dt: float = 0.1
    physics_substeps: int = 2
    seed: int = 0
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    controller: PluginConfig = field(default_factory=lambda: PluginConfig("wander"))
    slam: PluginConfig = field(default_factory=lambda: PluginConfig("default", enabled=False))
    scans_every: int = 1
    source: Path | None = None
    #: Set for Stage worlds: ``map_path`` is then a bitmap, not a map_server YAML.
    floorplan: Floorplan | None = None

    @property
    def ticks(self) -> int:
        """Number of simulation steps in ``duration``."""
        return int(round(self.duration / self.dt))

    def with_overrides(
        self,
        *,
        duration: float | None = None,
        seed: int | None = None,
        scans_every: int | None = None,
        unknown_is_free: bool | None = None,
    ) -> Scenario:
        """The same scenario with command-line overrides applied (and checked)."""
        out = self
        if duration is not None:
            if not (math.isfinite(duration) and duration >= self.dt):
                raise ScenarioError(
                    f"duration: must be at least one time step ({self.dt:g} s), got {duration:g}"
                )
            out = replace(out, duration=float(duration))
        if seed is not None:
            if seed < 0:
                raise ScenarioError(f"seed: must be >= 0, got {seed}")
            out = replace(out, seed=int(seed))
        if scans_every is not None:
            if scans_every < 1:
                raise ScenarioError(f"scans_every: must be >= 1, got {scans_every}")
            out = replace(out, scans_every=int(scans_every))
        if unknown_is_free is not None:
            out = replace(out, unknown_is_free=unknown_is_free)
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "source": None if self.source is None else str(self.source),
            "map": str(self.map_path),
            "floorplan": None if self.floorplan is None else self.floorplan.to_json(),
            "unknown_is_free": self.unknown_is_free,
            "duration": self.duration,
            "dt": self.dt,
            "physics_substeps": self.physics_substeps,
            "seed": self.seed,
            "robots": [r.to_json() for r in self.robots],
            "lidar": self.lidar.to_json(),
            "odometry": self.odometry.to_json(),
            "detection": self.detection.to_json(),
            "controller": self.controller.to_json(),
            "slam": self.slam.to_json(),
            "scans_every": self.scans_every,
        }


# --------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------
class _Section:
    """Reads one mapping of a scenario, remembering which keys were used."""

    def __init__(self, data: Any, where: str, path: Path | None) -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ScenarioError(
                f"{where or 'scenario'}: must be a mapping, got {type(data).__name__}", path=path
            )
        self.data = data
        self.where = where
        self.path = path
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def error(self, name: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.key(name)}: {problem}", path=self.path)

    def raw(self, name: str, default: Any = None) -> Any:
        self.used.add(name)
        return self.data.get(name, default)

    def number(
        self,
        name: str,
        default: float,
        *,
        minimum: float | None = None,
        strict: bool = False,
        maximum: float | None = None,
    ) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        if minimum is not None and (value <= minimum if strict else value < minimum):
            raise self.error(name, f"must be {'>' if strict else '>='} {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be <= {maximum:g}, got {value:g}")
        return value

    def integer(self, name: str, default: int, *, minimum: int) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        if value < minimum:
            raise self.error(name, f"must be >= {minimum}, got {value}")
        return int(value)

    def flag(self, name: str, default: bool) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"must be true or false, got {value!r}")
        return value

    def text(self, name: str, default: str | None) -> str:
        value = self.raw(name, default)
        if value is None:
            raise self.error(name, "is required")
        if isinstance(value, bool) or not isinstance(value, str | int):
            raise self.error(name, f"must be a string, got {value!r}")
        return str(value)

    def section(self, name: str) -> _Section:
        return _Section(self.raw(name), self.key(name), self.path)

    def done(self) -> None:
        """Refuse keys nobody read, with a did-you-mean suggestion."""
        for name in self.data:
            if name not in self.used:
                close = difflib.get_close_matches(str(name), sorted(self.used), n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                known = ", ".join(sorted(self.used))
                raise self.error(str(name), f"unknown key{hint}; known keys: {known}")


def _pose(value: Any, where: str, path: Path | None) -> Pose2D | None:
    """A start pose: [x, y, theta], {x, y, theta} (theta optional) or "random"."""
    if value is None or value == "random":
        return None
    if isinstance(value, Mapping):
        sec = _Section(value, where, path)
        pose = Pose2D(
            sec.number("x", math.nan), sec.number("y", math.nan), sec.number("theta", 0.0)
        )
        sec.done()
        return pose
    if isinstance(value, list | tuple) and len(value) in (2, 3):
        nums = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ScenarioError(f"{where}: must hold numbers, got {value!r}", path=path)
            nums.append(float(v))
        return Pose2D(nums[0], nums[1], nums[2] if len(nums) == 3 else 0.0)
    raise ScenarioError(
        f"{where}: must be [x, y, theta], {{x, y, theta}} or 'random', got {value!r}", path=path
    )


def _lidar(sec: _Section) -> LidarConfig:
    d = LidarConfig()
    cfg = LidarConfig(
        beams=sec.integer("beams", d.beams, minimum=1),
        fov_deg=sec.number("fov_deg", d.fov_deg, minimum=0.0, strict=True, maximum=360.0),
        max_range=sec.number("max_range", d.max_range, minimum=0.0, strict=True),
        rate_hz=sec.number("rate_hz", d.rate_hz, minimum=0.0, strict=True),
        range_std=sec.number("range_std", d.range_std, minimum=0.0),
        mount_x=sec.number("mount_x", d.mount_x),
    )
    sec.done()
    return cfg


def _odometry(sec: _Section) -> OdometryNoise:
    d = OdometryNoise()
    cfg = OdometryNoise(
        translation_std=sec.number("translation_std", d.translation_std, minimum=0.0),
        rotation_std=sec.number("rotation_std", d.rotation_std, minimum=0.0),
        heading_std=sec.number("heading_std", d.heading_std, minimum=0.0),
        scale_error=sec.number("scale_error", d.scale_error, minimum=0.0, maximum=0.5),
    )
    sec.done()
    return cfg


def _detection(sec: _Section) -> DetectionConfig:
    d = DetectionConfig()
    cfg = DetectionConfig(
        enabled=sec.flag("enabled", d.enabled),
        range_std=sec.number("range_std", d.range_std, minimum=0.0),
        bearing_std=sec.number("bearing_std", d.bearing_std, minimum=0.0),
    )
    sec.done()
    return cfg


def _plugin(sec: _Section, default_type: str, default_enabled: bool) -> PluginConfig:
    params = sec.raw("params", {})
    if not isinstance(params, Mapping):
        raise sec.error("params", f"must be a mapping, got {params!r}")
    cfg = PluginConfig(
        type=sec.text("type", default_type),
        enabled=sec.flag("enabled", default_enabled),
        params=dict(params),
        every=sec.number("every", 0.0, minimum=0.0),
    )
    sec.done()
    return cfg


def _robots(sec: _Section, path: Path | None) -> tuple[RobotSpec, ...]:
    items = sec.raw("robots")
    if not isinstance(items, list) or not items:
        raise sec.error("robots", "must be a non-empty list of robots")
    detectors = sec.raw("detectors")
    if detectors is not None and (
        not isinstance(detectors, list) or not all(isinstance(n, str) for n in detectors)
    ):
        raise sec.error("detectors", f"must be a list of robot names, got {detectors!r}")
    robots: list[RobotSpec] = []
    for i, item in enumerate(items):
        r = _Section(item, f"robots[{i}]", path)
        d = RobotSpec(name="")
        name = r.text("name", f"robot_{i}")
        spec = RobotSpec(
            name=name,
            team=r.text("team", d.team),
            start=_pose(r.raw("start"), r.key("start"), path),
            size=r.number("size", d.size, minimum=0.0, strict=True),
            max_speed=r.number("max_speed", d.max_speed, minimum=0.0, strict=True),
            max_omega=r.number("max_omega", d.max_omega, minimum=0.0, strict=True),
            max_accel=r.number("max_accel", d.max_accel, minimum=0.0, strict=True),
            max_alpha=r.number("max_alpha", d.max_alpha, minimum=0.0, strict=True),
            detector=True if detectors is None else name in detectors,
        )
        r.done()
        robots.append(spec)
    names = [r.name for r in robots]
    for name in names:
        if names.count(name) > 1:
            raise sec.error("robots", f"robot name {name!r} is used twice")
    for name in detectors or []:
        if name not in names:
            raise sec.error("detectors", f"no robot named {name!r} (robots: {', '.join(names)})")
    return tuple(robots)


def parse(data: Any, *, base: Path, source: Path | None = None) -> Scenario:
    """Validate a scenario mapping (as loaded from YAML); relative paths are against ``base``.

    Raises
    ------
    ScenarioError
        Naming ``source`` and the key, for unknown keys and impossible values.
    """
    sec = _Section(data, "", source)
    map_value = sec.text("map", None)
    dt = sec.number("dt", 0.1, minimum=0.0, strict=True)
    scenario = Scenario(
        map_path=base / map_value,
        robots=_robots(sec, source),
        unknown_is_free=sec.flag("unknown_is_free", False),
        duration=sec.number("duration", 120.0, minimum=0.0, strict=True),
        dt=dt,
        physics_substeps=sec.integer("physics_substeps", 2, minimum=1),
        seed=sec.integer("seed", 0, minimum=0),
        lidar=_lidar(sec.section("lidar")),
        odometry=_odometry(sec.section("odometry")),
        detection=_detection(sec.section("detection")),
        controller=_plugin(sec.section("controller"), "wander", True),
        slam=_plugin(sec.section("slam"), "default", False),
        scans_every=sec.integer("scans_every", 1, minimum=1),
        source=source,
    )
    sec.done()
    if scenario.duration < dt:
        raise ScenarioError(
            f"duration: {scenario.duration:g} s is shorter than one time step (dt = {dt:g} s)",
            path=source,
        )
    return scenario


def load(path: str | Path) -> Scenario:
    """Read a scenario YAML file (paths inside it are relative to its folder)."""
    path = Path(path)
    data = load_yaml(path, error=ScenarioError, what="scenario file")
    return parse(data, base=path.parent, source=path)
