"""The simulation loop: scenario in; log, detections, metrics and (with SLAM) maps out.

Each tick of ``dt`` seconds: every robot's controller turns its latest
:class:`Observation` into a command ``(v, omega)``; the world applies drive limits and
steps the physics; odometry integrates the true motion with noise; when a scan is due
(``lidar.rate_hz``) all robots scan at once, SLAM (if enabled) updates, and Algorithm 1
runs for the detector robots; then the tick's lines go to the log in one write.

Plug-in points (no need to edit this module):

- controllers implement :class:`Controller`; the scenario's ``controller.type`` names one
  in :data:`CONTROLLERS` (:func:`register_controller`) or is an import path
  ``"package.module:factory"``; a factory takes a :class:`ControllerContext`;
- SLAM implements :class:`SlamLike`; ``slam.type`` names a factory in :data:`SLAM_BACKENDS`
  or an import path; the factory takes a :class:`SlamContext`;
- :class:`SimHooks` passes factories (and a per-tick callback) directly, overriding both.

Random streams are spawned from the scenario seed in a fixed order (starts, LIDAR noise,
detection noise, then per robot: odometry, controller, SLAM), so a seed gives one run.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import OutputExistsError, ScenarioError
from collabslam.geometry import Pose2D, relative
from collabslam.grid import OccupancyGrid
from collabslam.io import log as runlog
from collabslam.io import mapio
from collabslam.io.hints import Detection, hints_json
from collabslam.sim.detect import DetectorConfig, detect_step
from collabslam.sim.scenario import LidarConfig, PluginConfig, RobotSpec, Scenario
from collabslam.sim.sensors import Lidar, Odometry, sensor_poses
from collabslam.sim.world import MapInfo, World, load_map, resolve_starts

FloatArray = NDArray[np.float64]

METRICS_FORMAT = "collabslam-metrics"
LOG_NAME = "log.jsonl"
DETECTIONS_NAME = "detections.json"
METRICS_NAME = "metrics.json"


# --------------------------------------------------------------------------------------
# plug-in protocols
# --------------------------------------------------------------------------------------
class SlamLike(Protocol):
    """Per-robot SLAM (core/slam/mapper.py's ``Slam``): ``update`` takes the base's odometry pose
    and the scan (laser frame, the laser ``lidar.mount_x`` ahead of the base) and returns
    the base pose in the robot's own start frame."""

    def update(
        self, odom: Pose2D, ranges: FloatArray, angles: FloatArray, *, max_range: float
    ) -> Pose2D: ...

    def grid(self) -> OccupancyGrid: ...


@dataclass(frozen=True, slots=True)
class Observation:
    """What one robot knows at time ``t``.

    ranges : (B,) latest scan, metres (``inf`` = no return), taken at ``scan_t`` (-inf
        before the first scan, with ranges all ``inf``). angles : (B,) radians from the
        heading. odom : odometry pose in the robot's start frame. slam_pose / slam: the
        SLAM estimate and instance (call ``slam.grid()`` for the map) when SLAM runs.
    v, omega : the velocity executed in the last tick (after limits).
    """

    t: float
    robot: str
    ranges: FloatArray
    angles: FloatArray
    scan_t: float
    max_range: float
    odom: Pose2D
    slam_pose: Pose2D | None = None
    slam: SlamLike | None = None
    v: float = 0.0
    omega: float = 0.0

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
    parameters (from the scenario; the factory must reject unknown keys with
    ScenarioError) and its own random generator."""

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


@dataclass(frozen=True, slots=True)
class TickState:
    """Passed to :attr:`SimHooks.on_tick` after every tick (read-only use)."""

    t: float
    step: int
    names: tuple[str, ...]
    true: FloatArray  # (R, 3) map frame
    odom: tuple[Pose2D, ...]
    slam: tuple[SlamLike | None, ...]
    detections: tuple[Detection, ...]


@dataclass(frozen=True, slots=True)
class SimHooks:
    """Direct plug-ins for callers (the collaborative loop, tests, benches)."""

    controller: ControllerFactory | None = None
    slam: SlamFactory | None = None
    on_tick: Callable[[TickState], None] | None = None


# --------------------------------------------------------------------------------------
# the default controller
# --------------------------------------------------------------------------------------
class WanderController:
    """A reactive driver so runs move: go ahead, veer to the roomier side, turn in place
    (one way, until clear) when something is close in front. Not exploration.

    Parameters (scenario ``controller.params``): ``speed`` m/s (0.4), ``turn_rate``
    rad/s (1.0), ``safe_distance`` m (0.7), ``jitter`` rad/s of random steering (0.2).
    """

    KEYS = ("speed", "turn_rate", "safe_distance", "jitter")

    def __init__(
        self,
        *,
        rng: np.random.Generator,
        speed: float = 0.4,
        turn_rate: float = 1.0,
        safe_distance: float = 0.7,
        jitter: float = 0.2,
    ) -> None:
        self.rng = rng
        self.speed = speed
        self.turn_rate = turn_rate
        self.safe = safe_distance
        self.jitter = jitter
        self._turning = 0.0
        self._bias = 0.0
        self._sectors: tuple[slice, slice, slice] | None = None

    @staticmethod
    def from_context(ctx: ControllerContext) -> WanderController:
        values: dict[str, float] = {}
        for key, value in ctx.params.items():
            if key not in WanderController.KEYS:
                import difflib

                close = difflib.get_close_matches(str(key), WanderController.KEYS, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ScenarioError(
                    f"controller.params.{key}: unknown key{hint}; known keys: "
                    f"{', '.join(WanderController.KEYS)}",
                    path=ctx.source,
                )
            if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
                raise ScenarioError(
                    f"controller.params.{key}: must be a number >= 0, got {value!r}",
                    path=ctx.source,
                )
            values[key] = float(value)
        return WanderController(rng=ctx.rng, **values)

    def command(self, obs: Observation) -> tuple[float, float]:
        if not math.isfinite(obs.scan_t):
            return 0.0, 0.0
        if self._sectors is None:
            # Beams are sorted by angle, so each sector is a contiguous slice.
            a = obs.angles
            edge = math.radians(25.0)
            i0, i1 = np.searchsorted(a, [-edge, edge + 1e-12])
            j0, j1 = np.searchsorted(a, [-math.pi / 2, math.pi / 2 + 1e-12])
            self._sectors = (
                slice(int(i0), int(i1)),
                slice(int(i1), int(j1)),
                slice(int(j0), int(i0)),
            )
        front_s, left_s, right_s = self._sectors
        r = np.minimum(obs.ranges, obs.max_range)
        front = float(r[front_s].min()) if front_s.stop > front_s.start else obs.max_range
        left = float(r[left_s].sum()) / max(left_s.stop - left_s.start, 1)
        right = float(r[right_s].sum()) / max(right_s.stop - right_s.start, 1)
        if front < self.safe:
            if self._turning == 0.0:
                self._turning = 1.0 if left >= right else -1.0
            return 0.0, self._turning * self.turn_rate
        self._turning = 0.0
        if self.rng.random() < 0.05:
            self._bias = float(self.rng.normal(0.0, self.jitter))
        steer = 0.5 * (left - right) / max(obs.max_range, 1e-9) + self._bias
        slow = min(1.0, (front - self.safe) / max(self.safe, 1e-9) + 0.3)
        return self.speed * slow, max(-1.0, min(1.0, steer)) * self.turn_rate


#: Controllers by name: a factory, or the import path of one (imported on first use, so a
#: built-in name costs nothing until a scenario asks for it).
CONTROLLERS: dict[str, ControllerFactory | str] = {
    "wander": WanderController.from_context,
    "explore": "collabslam.nav.exploration:from_context",  # Algorithm 3 (core/nav/exploration.py)
}


def _default_slam(ctx: SlamContext) -> SlamLike:
    """``slam.type: default``: core/slam/mapper.py's ``Slam`` built from ``SlamConfig(**params)``,
    with the laser mounted ``lidar.mount_x`` ahead of the base."""
    try:
        slam_module = importlib.import_module("collabslam.slam.mapper")
    except ImportError as exc:
        raise ScenarioError(
            f"slam: SLAM is enabled but collabslam.slam.mapper is not available ({exc})",
            path=ctx.source,
        ) from None
    config_type = getattr(slam_module, "SlamConfig", None)
    slam_type = getattr(slam_module, "Slam", None)
    if config_type is None or slam_type is None:
        raise ScenarioError("slam: collabslam.slam.mapper has no Slam/SlamConfig", path=ctx.source)
    try:
        params = {"laser_pose": Pose2D(ctx.lidar.mount_x, 0.0, 0.0), **dict(ctx.params)}
        config = config_type(**params)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"slam.params: {exc}", path=ctx.source) from None
    return slam_type(config)


SLAM_BACKENDS: dict[str, SlamFactory | str] = {"default": _default_slam}


def register_controller(name: str, factory: ControllerFactory) -> None:
    """Make ``controller.type: name`` available to scenarios."""
    CONTROLLERS[name] = factory


def register_slam(name: str, factory: SlamFactory) -> None:
    """Make ``slam.type: name`` available to scenarios."""
    SLAM_BACKENDS[name] = factory


def resolve_factory(
    kind: str, config: PluginConfig, registry: Mapping[str, Any], source: Path | None
) -> Any:
    """A factory by registry name, or by ``"module:attribute"`` import path."""
    target = registry.get(config.type, config.type)
    if not isinstance(target, str):
        return target
    if ":" in target:
        module_name, _, attr = target.partition(":")
        try:
            return getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError) as exc:
            raise ScenarioError(
                f"{kind}.type: cannot import {target!r} ({exc})", path=source
            ) from None
    raise ScenarioError(
        f"{kind}.type: unknown {kind} {config.type!r}; known: "
        f"{', '.join(sorted(registry))} or 'module:factory'",
        path=source,
    )


# --------------------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class RobotMetrics:
    """Per-robot summary: metres driven, seconds spent touching walls or robots, final
    odometry/SLAM position and heading errors (own frame vs truth relative to the start)."""

    distance_m: float
    contact_s: float
    odom_error_m: float
    odom_heading_error_rad: float
    slam_error_m: float | None
    detections: int

    def to_json(self) -> dict[str, Any]:
        return {
            "distance_m": round(self.distance_m, 4),
            "contact_s": round(self.contact_s, 3),
            "odom_error_m": round(self.odom_error_m, 4),
            "odom_heading_error_rad": round(self.odom_heading_error_rad, 4),
            "slam_error_m": None if self.slam_error_m is None else round(self.slam_error_m, 4),
            "detections": self.detections,
        }


@dataclass(frozen=True, slots=True)
class RunResult:
    """What :func:`run` did. ``wall_s`` and ``cpu_s`` are the loop's wall-clock and process
    CPU times (not in the log)."""

    run_dir: Path
    ticks: int
    t_end: float
    interrupted: bool
    detections: tuple[Detection, ...]
    robots: dict[str, RobotMetrics]
    wall_s: float
    cpu_s: float = 0.0
    maps: tuple[Path, ...] = field(default_factory=tuple)

    @property
    def real_time_factor(self) -> float:
        return self.t_end / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self) -> str:
        """A few human-readable lines (what ``simulate`` prints)."""
        lines = [
            f"{self.run_dir}: {self.ticks} ticks, {self.t_end:g} s simulated in "
            f"{self.wall_s:.1f} s ({self.real_time_factor:.0f}x real time), "
            f"{len(self.detections)} detections"
        ]
        for name, m in self.robots.items():
            slam = "" if m.slam_error_m is None else f", SLAM error {m.slam_error_m:.2f} m"
            lines.append(
                f"  {name}: drove {m.distance_m:.1f} m, odometry error "
                f"{m.odom_error_m:.2f} m{slam}, {m.detections} detections"
            )
        return "\n".join(lines)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": METRICS_FORMAT,
            "version": 1,
            "interrupted": self.interrupted,
            "ticks": self.ticks,
            "t_end": round(self.t_end, 6),
            "detections": len(self.detections),
            "robots": {n: m.to_json() for n, m in self.robots.items()},
            "maps": [p.name for p in self.maps],
            "wall_s": round(self.wall_s, 3),
            "cpu_s": round(self.cpu_s, 3),
            "real_time_factor": round(self.real_time_factor, 1),
        }


def output_paths(run_dir: Path, scenario: Scenario) -> list[Path]:
    """Every file :func:`run` may write in ``run_dir``."""
    paths = [run_dir / LOG_NAME, run_dir / DETECTIONS_NAME, run_dir / METRICS_NAME]
    if scenario.slam.enabled:
        for r in scenario.robots:
            paths += [run_dir / f"{r.name}.yaml", run_dir / f"{r.name}.pgm"]
    return paths


def _header(scenario: Scenario, info: MapInfo, starts: list[Pose2D]) -> dict[str, Any]:
    g = info.grid
    return {
        "scenario": scenario.to_json(),
        "map": {
            "path": info.path,
            "resolution": g.resolution,
            "origin": [g.origin.x, g.origin.y, g.origin.theta],
            "width": g.width,
            "height": g.height,
            "unknown_is_free": scenario.unknown_is_free,
        },
        "robots": [
            {
                "name": r.name,
                "team": r.team,
                "radius": r.radius,
                "detector": r.detector,
                "start": runlog.pose_list(p.x, p.y, p.theta),
            }
            for r, p in zip(scenario.robots, starts, strict=True)
        ],
        "lidar": scenario.lidar.to_json(),
        "dt": scenario.dt,
        "seed": scenario.seed,
    }


class _Run:
    """The state of one run (kept out of :func:`run` so the tick stays readable)."""

    def __init__(self, scenario: Scenario, hooks: SimHooks) -> None:
        self.scenario = scenario
        self.hooks = hooks
        source = scenario.source
        self.info = load_map(scenario)
        n = len(scenario.robots)
        seeds = np.random.SeedSequence(scenario.seed).spawn(3 + 3 * n)
        rngs = [np.random.default_rng(s) for s in seeds]
        self.starts = resolve_starts(self.info, scenario.robots, rngs[0], source=source)
        self.rng_lidar, self.rng_detect = rngs[1], rngs[2]
        self.world = World(
            self.info,
            list(zip(scenario.robots, self.starts, strict=True)),
            substeps=scenario.physics_substeps,
        )
        self.lidar = Lidar(scenario.lidar, self.info)
        self.names = [r.name for r in scenario.robots]
        self.radii = np.array([r.radius for r in scenario.robots], dtype=np.float64)
        self.odoms = [Odometry(scenario.odometry, rngs[3 + 3 * i]) for i in range(n)]
        make_ctrl = hooks.controller or resolve_factory(
            "controller", scenario.controller, CONTROLLERS, source
        )
        self.controllers: list[Controller] = [
            make_ctrl(
                ControllerContext(
                    spec,
                    scenario.lidar,
                    scenario.dt,
                    scenario.controller.params,
                    rngs[4 + 3 * i],
                    source,
                )
            )
            for i, spec in enumerate(scenario.robots)
        ]
        self.slams: list[SlamLike | None] = [None] * n
        if scenario.slam.enabled:
            make_slam = hooks.slam or resolve_factory("slam", scenario.slam, SLAM_BACKENDS, source)
            self.slams = [
                make_slam(
                    SlamContext(spec, scenario.lidar, scenario.slam.params, rngs[5 + 3 * i], source)
                )
                for i, spec in enumerate(scenario.robots)
            ]
        lid = scenario.lidar
        self.detector = DetectorConfig(
            fov=lid.fov,
            max_range=lid.max_range,
            tolerance=max(3.0 * lid.range_std, self.info.grid.resolution),
            range_std=scenario.detection.range_std,
            bearing_std=scenario.detection.bearing_std,
        )
        self.detectors = [r.detector and scenario.detection.enabled for r in scenario.robots]
        self.slam_poses: list[Pose2D | None] = [None] * n
        self.scan = np.full((n, lid.beams), np.inf)
        self.scan_t = -math.inf
        self.scans_taken = 0
        self.detections: list[Detection] = []
        self.maps_written: list[Path] = []
        self.contacts = [False] * n
        self.contact_s = [0.0] * n

    def note_contacts(self, dt: float) -> None:
        """Which robots touch a wall or another robot now; seconds spent touching."""
        for i, robot in enumerate(self.world.robots):
            self.contacts[i] = robot.in_contact()
            if self.contacts[i]:
                self.contact_s[i] += dt

    def observation(self, i: int, t: float) -> Observation:
        robot = self.world.robots[i]
        return Observation(
            t=t,
            robot=self.names[i],
            ranges=self.scan[i],
            angles=self.lidar.angles,
            scan_t=self.scan_t,
            max_range=self.scenario.lidar.max_range,
            odom=self.odoms[i].pose,
            slam_pose=self.slam_poses[i],
            slam=self.slams[i],
            v=robot.v,
            omega=robot.omega,
        )

    def sense(self, t: float, poses: FloatArray) -> list[Detection]:
        """Scan with every robot, update SLAM, run Algorithm 1."""
        truth = self.lidar.true_ranges(poses, self.radii)
        self.scan = self.lidar.measure(truth, self.rng_lidar)
        self.scan_t = t
        self.scans_taken += 1
        max_range = self.scenario.lidar.max_range
        for i, slam in enumerate(self.slams):
            if slam is not None:
                self.slam_poses[i] = slam.update(
                    self.odoms[i].pose, self.scan[i], self.lidar.angles, max_range=max_range
                )
        if not any(self.detectors):
            return []
        own = [
            s if s is not None else o.pose for s, o in zip(self.slam_poses, self.odoms, strict=True)
        ]
        found = detect_step(
            t,
            self.names,
            sensor_poses(poses, self.scenario.lidar.mount_x),
            self.scan,
            self.lidar.angles,
            poses[:, :2],
            self.radii,
            self.detectors,
            own,
            self.detector,
            self.rng_detect,
        )
        self.detections.extend(found)
        return found

    def scan_due(self, t: float) -> bool:
        return math.floor(t * self.scenario.lidar.rate_hz + 1e-6) >= self.scans_taken

    def records(
        self, t: float, step: int, poses: FloatArray, scanned: bool, found: list[Detection]
    ) -> list[dict[str, Any]]:
        robots: dict[str, Any] = {}
        true = np.round(poses, runlog.POSE_DECIMALS).tolist()
        for i, name in enumerate(self.names):
            o = self.odoms[i].pose
            s = self.slam_poses[i]
            r = self.world.robots[i]
            robots[name] = {
                "true": true[i],
                "odom": runlog.pose_list(o.x, o.y, o.theta),
                "slam": None if s is None else runlog.pose_list(s.x, s.y, s.theta),
                "cmd": [round(r.v, 6), round(r.omega, 6)],
                "contact": self.contacts[i],
            }
        out: list[dict[str, Any]] = [
            {"type": "tick", "t": round(t, 6), "step": step, "robots": robots}
        ]
        if scanned and (self.scans_taken - 1) % self.scenario.scans_every == 0:
            out += [
                {
                    "type": "scan",
                    "t": round(t, 6),
                    "robot": name,
                    "ranges_mm": runlog.ranges_list(self.scan[i]),
                }
                for i, name in enumerate(self.names)
            ]
        out += [{"type": "detection", **d.to_json()} for d in found]
        return out

    def write_maps(self, run_dir: Path) -> None:
        for name, slam in zip(self.names, self.slams, strict=True):
            if slam is not None:
                target = run_dir / f"{name}.yaml"
                mapio.write(target, slam.grid())
                if target not in self.maps_written:
                    self.maps_written.append(target)

    def metrics(self) -> dict[str, RobotMetrics]:
        out: dict[str, RobotMetrics] = {}
        for i, name in enumerate(self.names):
            truth = relative(self.starts[i], self.world.robots[i].pose)
            odom = self.odoms[i].pose
            slam = self.slam_poses[i]
            out[name] = RobotMetrics(
                distance_m=self.odoms[i].distance,
                contact_s=self.contact_s[i],
                odom_error_m=math.hypot(odom.x - truth.x, odom.y - truth.y),
                odom_heading_error_rad=abs(float(relative(truth, odom).theta)),
                slam_error_m=None
                if slam is None
                else math.hypot(slam.x - truth.x, slam.y - truth.y),
                detections=sum(1 for d in self.detections if d.detector == name),
            )
        return out


class _StopRequest:
    """SIGINT handler: the first Ctrl-C asks the loop to stop after the current tick (so the
    log ends at a full tick); a second one interrupts at once."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


@contextlib.contextmanager
def _deferred_ctrl_c() -> Iterator[_StopRequest]:
    """Install :class:`_StopRequest` for SIGINT while the loop runs (main thread only, and
    not where SIGINT is ignored); restore the previous handler afterwards."""
    stop = _StopRequest()
    previous = signal.getsignal(signal.SIGINT)
    install = (
        threading.current_thread() is threading.main_thread() and previous is not signal.SIG_IGN
    )
    if install:
        signal.signal(signal.SIGINT, stop)
    try:
        yield stop
    finally:
        if install:
            signal.signal(signal.SIGINT, previous)


def run(
    scenario: Scenario,
    run_dir: str | Path,
    *,
    overwrite: bool = False,
    hooks: SimHooks | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunResult:
    """Run a scenario and write RUN_DIR/log.jsonl, detections.json, metrics.json (and
    ``<robot>.yaml/.pgm`` when SLAM runs, at the end and every ``slam.every`` seconds).

    Everything is checked (outputs, map, starts, plug-ins) before the first file is
    written. Ctrl-C (SIGINT) stops the run after the tick in progress (a second Ctrl-C at
    once): the log gets a summary line,
    metrics.json says ``"interrupted": true``, and the result has ``interrupted`` set. Any
    other exception is recorded the same way and re-raised.

    Parameters
    ----------
    progress : called with the simulated time every few ticks (for a progress bar).
    """
    run_dir = Path(run_dir)
    hooks = hooks or SimHooks()
    if not overwrite:
        for path in output_paths(run_dir, scenario):
            if path.exists():
                raise OutputExistsError("exists (pass --overwrite to replace it)", path=path)
    state = _Run(scenario, hooks)
    dt, ticks = scenario.dt, scenario.ticks
    map_every = scenario.slam.every if scenario.slam.enabled else 0.0
    next_map = map_every
    written, committed = -1, 0  # last tick written to the log; detections it holds
    interrupted = False
    failure: BaseException | None = None
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with (
        runlog.LogWriter(
            run_dir / LOG_NAME, _header(scenario, state.info, state.starts), overwrite=True
        ) as writer,
        _deferred_ctrl_c() as stop,
    ):
        try:
            poses = state.world.poses()
            for step in range(ticks + 1):
                if stop.requested:
                    interrupted = True
                    break
                t = round(step * dt, 9)  # no 0.30000000000000004 in records
                if step > 0:
                    t_obs = round((step - 1) * dt, 9)
                    commands = [
                        c.command(state.observation(i, t_obs))
                        for i, c in enumerate(state.controllers)
                    ]
                    before = poses
                    state.world.step(commands, dt)
                    poses = state.world.poses()
                    for i, odom in enumerate(state.odoms):
                        odom.update(Pose2D(*before[i]), Pose2D(*poses[i]))
                    state.note_contacts(dt)
                scanned = state.scan_due(t)
                found = state.sense(t, poses) if scanned else []
                writer.write_block(state.records(t, step, poses, scanned, found))
                written, committed = step, len(state.detections)
                if hooks.on_tick is not None:
                    hooks.on_tick(
                        TickState(
                            t,
                            step,
                            tuple(state.names),
                            poses,
                            tuple(o.pose for o in state.odoms),
                            tuple(state.slams),
                            tuple(found),
                        )
                    )
                if map_every > 0 and t + 1e-9 >= next_map:
                    state.write_maps(run_dir)
                    next_map += map_every
                if progress is not None and step % 10 == 0:
                    progress(t)
        except KeyboardInterrupt:
            interrupted = True
        except BaseException as exc:
            interrupted, failure = True, exc
        del state.detections[committed:]  # a tick cut short never reached the log
        last_t = max(written, 0) * dt
        writer.write_block(
            [
                {
                    "type": "summary",
                    "t": round(last_t, 6),
                    "ticks": max(written, 0),
                    "interrupted": interrupted,
                    "detections": committed,
                }
            ]
        )
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if failure is None:
        state.write_maps(run_dir)
    result = RunResult(
        run_dir=run_dir,
        ticks=max(written, 0),
        t_end=last_t,
        interrupted=interrupted,
        detections=tuple(state.detections),
        robots=state.metrics(),
        wall_s=wall,
        cpu_s=cpu,
        maps=tuple(state.maps_written),
    )
    mapio.write_bytes_atomic(
        run_dir / DETECTIONS_NAME,
        (json.dumps(hints_json(list(state.detections)), indent=1) + "\n").encode(),
    )
    metrics = result.to_json()
    if failure is not None:
        metrics["error"] = f"{type(failure).__name__}: {failure}"
    mapio.write_bytes_atomic(
        run_dir / METRICS_NAME, (json.dumps(metrics, indent=1) + "\n").encode()
    )
    if failure is not None:
        raise failure
    return result
