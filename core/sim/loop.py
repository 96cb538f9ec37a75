"""The simulation loop: scenario in; log, detections, metrics and (with SLAM) maps out.

Each tick of ``dt`` seconds: every robot's controller turns its latest
:class:`Observation` into a command ``(v, omega)``; the world applies drive limits and
steps the physics; odometry integrates the true motion with noise; when a scan is due
(``lidar.rate_hz``) all robots scan at once, SLAM (if enabled) updates, and Algorithm 1
runs for the detector robots; then the tick's lines go to the log in one write.

Plug-in points (no need to edit this module): controllers and SLAM implement the protocols
of :mod:`collabslam.robot`; the scenario's ``controller.type`` and ``slam.type`` name a
factory (:mod:`collabslam.sim.plugins`); :class:`SimHooks` passes factories (and a
per-tick callback) directly, overriding both.

Random streams are spawned from the scenario seed in a fixed order (starts, LIDAR noise,
detection noise, then per robot: odometry, controller, SLAM), so a seed gives one run.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError, OutputError
from collabslam.geometry import Pose2D, relative
from collabslam.io import log as runlog
from collabslam.io import mapio, outputs
from collabslam.io.hints import Detection, hints_json
from collabslam.robot import (
    Controller,
    ControllerContext,
    ControllerFactory,
    Observation,
    SlamContext,
    SlamFactory,
    SlamLike,
)
from collabslam.sim import bodymask
from collabslam.sim import team as teamrun
from collabslam.sim.detect import DetectorConfig, detect_step
from collabslam.sim.game import Game, GameResult
from collabslam.sim.plugins import controller_factory, slam_factory
from collabslam.sim.scenario import Scenario
from collabslam.sim.sensors import Lidar, Odometry, sensor_poses
from collabslam.sim.world import MapInfo, World, load_map, resolve_starts

FloatArray = NDArray[np.float64]

METRICS_FORMAT = "collabslam-metrics"
LOG_NAME = "log.jsonl"
DETECTIONS_NAME = "detections.json"
METRICS_NAME = "metrics.json"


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
    #: each team's latest coverage fraction (with a ``team_map`` section; sampled every
    #: 5 s, :mod:`collabslam.sim.coverage`), so a caller need not measure it again
    coverage: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class SimHooks:
    """Direct plug-ins for callers (the collaborative loop, tests, benches)."""

    controller: ControllerFactory | None = None
    slam: SlamFactory | None = None
    on_tick: Callable[[TickState], None] | None = None
    #: Asked after every tick: True ends the run there (as if its time were up).
    stop: Callable[[TickState], bool] | None = None
    #: Let the scenario's ``controller.type`` / ``slam.type`` be an import path
    #: ("module:factory"); off by default, as a scenario file is data (sim.plugins).
    allow_imports: bool = False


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
    game: GameResult | None = None
    #: Collaborative exploration's metrics (coverage, team_maps, ...); empty without it.
    team: dict[str, Any] = field(default_factory=dict)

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
        if self.game is not None:
            lines.append(self.game.summary())
        if self.team:
            lines += teamrun.summary_lines(self.team)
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
            **({} if self.game is None else {"game": self.game.to_json()}),
            **self.team,
        }


def output_paths(run_dir: Path, scenario: Scenario) -> list[Path]:
    """Every file :func:`run` may write in ``run_dir``."""
    paths = [run_dir / LOG_NAME, run_dir / DETECTIONS_NAME, run_dir / METRICS_NAME]
    if scenario.slam.enabled:
        for r in scenario.robots:
            paths += [run_dir / f"{r.name}.yaml", run_dir / f"{r.name}.pgm"]
    return paths + teamrun.output_paths(run_dir, scenario)


def stale_outputs(run_dir: Path, scenario: Scenario) -> list[Path]:
    """Files an earlier run left in ``run_dir`` that a run of ``scenario`` would not write:
    the robot maps its metrics.json lists and those of its log's robots (so an overwritten
    SLAM run does not leave old maps beside a new run without SLAM)."""
    keep = set(output_paths(run_dir, scenario))
    names: set[str] = set()
    with contextlib.suppress(OSError, ValueError, CollabslamError):
        old = json.loads((run_dir / METRICS_NAME).read_text(encoding="utf-8"))
        names |= {Path(str(m)).stem for m in old.get("maps", [])}
    with contextlib.suppress(OSError, ValueError, CollabslamError, TypeError, KeyError):
        names |= {str(r["name"]) for r in runlog.read_header(run_dir / LOG_NAME)["robots"]}
    stale = []
    for name in sorted(names):
        if not name or Path(name).name != name:
            continue
        for suffix in (".yaml", ".pgm"):
            path = run_dir / f"{name}{suffix}"
            if path not in keep and path.is_file():
                stale.append(path)
    return stale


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


class RunState:
    """The state of one run (kept out of :func:`run` so the tick stays readable).

    Built from a scenario and hooks before anything is written; :func:`run` drives it tick
    by tick. Public for the benchmarks and tests that time or inspect one part of a tick
    (``bench/sim_speed.py``: physics, odometry, LIDAR, detection); the attributes are the
    run's parts (``world``, ``lidar``, ``odoms``, ``names``, ``radii``, ``detectors``, ...).
    """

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
        self.controllers: list[Controller] = []
        for i, spec in enumerate(scenario.robots):
            section = scenario.controller_for(spec.team)  # a game team may have its own
            make_ctrl = hooks.controller or controller_factory(
                section, source=source, allow_imports=hooks.allow_imports
            )
            self.controllers.append(
                make_ctrl(
                    ControllerContext(
                        spec, scenario.lidar, scenario.dt, section.params, rngs[4 + 3 * i], source
                    )
                )
            )
        self.slams: list[SlamLike | None] = [None] * n
        if scenario.slam.enabled:
            make_slam = hooks.slam or slam_factory(
                scenario.slam, source=source, allow_imports=hooks.allow_imports
            )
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
        self.game = (
            None
            if scenario.game is None
            else Game(scenario, self.starts, self.controllers, tolerance=self.detector.tolerance)
        )
        self.team = (
            None
            if scenario.team_map is None
            else teamrun.TeamRun(scenario, self.info.grid, self.starts, self.slams)
        )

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
            game=None if self.game is None else self.game.view(i, t),
            team=None if self.team is None else self.team.view(i),
        )

    def command(self, i: int, t: float) -> tuple[float, float]:
        """Robot ``i``'s command for the tick after ``t`` (an eliminated robot stops)."""
        if self.game is not None and not self.game.active(i):
            return 0.0, 0.0
        return self.controllers[i].command(self.observation(i, t))

    def sense(self, t: float, poses: FloatArray) -> list[Detection]:
        """Scan with every robot, update SLAM, run Algorithm 1."""
        truth = self.lidar.true_ranges(poses, self.radii)
        self.scan = self.lidar.measure(truth, self.rng_lidar)
        self.scan_t = t
        self.scans_taken += 1
        max_range = self.scenario.lidar.max_range
        # With a team map, the beams that end at a robot Algorithm 1 detects are dropped
        # from the scan SLAM sees (sim.bodymask); the detections are made first, from the
        # same scan, and take the SLAM poses after the update.
        masking = self.team is not None and self.team.masks_robots and any(self.detectors)
        found = self.detect(t, poses) if masking else []
        slam_scan = self.scan
        if masking and self.team is not None:
            slam_scan, dropped = bodymask.drop_detected(
                self.scan, self.lidar.angles, found, self.names, self.radii
            )
            self.team.masked_beams += dropped
        for i, slam in enumerate(self.slams):
            if slam is not None:
                self.slam_poses[i] = slam.update(
                    self.odoms[i].pose, slam_scan[i], self.lidar.angles, max_range=max_range
                )
        if not any(self.detectors):
            return []
        if masking:
            found = bodymask.with_poses(found, self.names, self.own_poses())
        else:
            found = self.detect(t, poses)
        self.detections.extend(found)
        return found

    def own_poses(self) -> list[Pose2D]:
        """Each robot's pose estimate in its own frame (SLAM, else odometry)."""
        return [
            s if s is not None else o.pose for s, o in zip(self.slam_poses, self.odoms, strict=True)
        ]

    def detect(self, t: float, poses: FloatArray) -> list[Detection]:
        """Algorithm 1 on the current scans."""
        return detect_step(
            t,
            self.names,
            sensor_poses(poses, self.scenario.lidar.mount_x),
            self.scan,
            self.lidar.angles,
            poses[:, :2],
            self.radii,
            self.detectors,
            self.own_poses(),
            self.detector,
            self.rng_detect,
        )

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
        if self.game is not None:
            own = [
                s if s is not None else o.pose
                for s, o in zip(self.slam_poses, self.odoms, strict=True)
            ]
            frames = (
                None
                if self.team is None
                else [self.team.service.transform(i) for i in range(len(self.names))]
            )
            out += self.game.step(t, poses, self.scan, found, scanned, own, frames)
        if self.team is not None:
            self.team.add_records(out, self.controllers, self.slam_poses)
        return out

    def write_maps(self, run_dir: Path) -> None:
        for name, slam in zip(self.names, self.slams, strict=True):
            if slam is not None:
                target = run_dir / f"{name}.yaml"
                mapio.write(target, slam.grid())
                if target not in self.maps_written:
                    self.maps_written.append(target)
        if self.team is not None:
            for target in self.team.write_maps(run_dir):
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
    """SIGINT and SIGTERM handler: the first Ctrl-C (or the SIGTERM that timeout and job
    schedulers send) asks the loop to stop after the current tick (so the log ends at a full
    tick, with its summary, and metrics.json is written); a second one interrupts at once."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True


@contextlib.contextmanager
def _deferred_ctrl_c() -> Iterator[_StopRequest]:
    """Install :class:`_StopRequest` for SIGINT and SIGTERM while the loop runs (main thread
    only, and not for a signal that is ignored); restore the previous handlers afterwards."""
    stop = _StopRequest()
    main = threading.current_thread() is threading.main_thread()
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    installed = [sig for sig, old in previous.items() if main and old is not signal.SIG_IGN]
    for sig in installed:
        signal.signal(sig, stop)
    try:
        yield stop
    finally:
        for sig in installed:
            signal.signal(sig, previous[sig])


@contextlib.contextmanager
def _one_opencv_thread() -> Iterator[None]:
    """OpenCV on one thread while a run lasts, the previous count restored afterwards.

    Some of OpenCV's parallel kernels round differently with the thread count, so a team
    run (merges, costmaps) was not the same for a seed on machines with different core
    counts (office_team, 120 s: log.jsonl differed between 1 and 2 or 8 threads, from
    t = 99.8 s; 2 and 8 agreed). One thread makes a seed's run the same everywhere, at no
    measured cost (the run's CPU time 4.2 s with one thread, 4.6 s with two). The sweep's
    workers use one thread too (:func:`collabslam.sweep.tasks.worker_setup`).
    """
    import cv2

    previous = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(previous)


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
    written. Ctrl-C (SIGINT) or SIGTERM stops the run after the tick in progress (a second
    one at once): the log gets a summary line,
    metrics.json says ``"interrupted": true``, and the result has ``interrupted`` set. Any
    other exception is recorded the same way and re-raised.

    Parameters
    ----------
    progress : called with the simulated time every few ticks (for a progress bar).
    """
    with _one_opencv_thread():
        return _run(scenario, run_dir, overwrite=overwrite, hooks=hooks, progress=progress)


def _run(
    scenario: Scenario,
    run_dir: str | Path,
    *,
    overwrite: bool,
    hooks: SimHooks | None,
    progress: Callable[[float], None] | None,
) -> RunResult:
    run_dir = Path(run_dir)
    hooks = hooks or SimHooks()
    if run_dir.exists() and not run_dir.is_dir():
        raise OutputError("is not a folder (the run folder to write)", path=run_dir)
    outputs.check_outputs(output_paths(run_dir, scenario), overwrite=overwrite)
    state = RunState(scenario, hooks)
    if overwrite:  # an earlier run's files that this run does not replace go first
        outputs.remove_stale(stale_outputs(run_dir, scenario))
    dt, ticks = scenario.dt, scenario.ticks
    map_every = scenario.slam.every if scenario.slam.enabled else 0.0
    next_map = map_every
    written, committed = -1, 0  # last tick written to the log; detections it holds
    interrupted = False
    failure: BaseException | None = None
    # load the ray caster's compiled kernels (numba's first call, ~3 s on a loaded machine)
    # before the clock starts: the real-time factor is the simulation's, not the start-up's
    state.lidar.true_ranges(state.world.poses(), state.radii)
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
                    commands = [state.command(i, t_obs) for i in range(len(state.controllers))]
                    before = poses
                    if state.team is not None:
                        state.team.note_goals(state.controllers)
                    state.world.step(commands, dt)
                    poses = state.world.poses()
                    for i, odom in enumerate(state.odoms):
                        odom.update(Pose2D(*before[i]), Pose2D(*poses[i]))
                    state.note_contacts(dt)
                scanned = state.scan_due(t)
                found = state.sense(t, poses) if scanned else []
                if state.team is not None:
                    state.team.update(t, poses, found, state.slam_poses)
                writer.write_block(state.records(t, step, poses, scanned, found))
                written, committed = step, len(state.detections)
                if hooks.on_tick is not None or hooks.stop is not None:
                    tick_state = TickState(
                        t,
                        step,
                        tuple(state.names),
                        poses,
                        tuple(o.pose for o in state.odoms),
                        tuple(state.slams),
                        tuple(found),
                        {} if state.team is None else state.team.coverage.latest(),
                    )
                    if hooks.on_tick is not None:
                        hooks.on_tick(tick_state)
                    if hooks.stop is not None and hooks.stop(tick_state):
                        if state.team is not None:
                            state.team.stopped = True
                        break
                if map_every > 0 and t + 1e-9 >= next_map:
                    state.write_maps(run_dir)
                    next_map += map_every
                if progress is not None and step % 10 == 0:
                    progress(t)
                if state.game is not None and state.game.over:
                    break  # one team left
                if state.team is not None and state.team.finished(state.controllers, t):
                    break
        except KeyboardInterrupt:
            interrupted = True
        except BaseException as exc:
            interrupted, failure = True, exc
        del state.detections[committed:]  # a tick cut short never reached the log
        last_t = max(written, 0) * dt
        summary: dict[str, Any] = {
            "type": "summary",
            "t": round(last_t, 6),
            "ticks": max(written, 0),
            "interrupted": interrupted,
            "detections": committed,
        }
        if state.team is not None:
            summary["end_reason"] = state.team.end_reason(interrupted)
        try:
            writer.write_block([summary])
        except CollabslamError as exc:  # a full disk: the log stays valid, unfinished
            failure = failure or exc
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if failure is None:
        try:
            state.write_maps(run_dir)
        except CollabslamError as exc:
            failure = exc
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
        game=None if state.game is None else state.game.result(state.info.grid, state.slams),
        team={} if state.team is None else state.team.metrics(last_t, interrupted),
    )
    metrics = result.to_json()
    if failure is not None:
        metrics["error"] = f"{type(failure).__name__}: {failure}"
    try:
        outputs.write_bytes(
            run_dir / DETECTIONS_NAME,
            (json.dumps(hints_json(list(state.detections)), indent=1) + "\n").encode(),
        )
        outputs.write_bytes(run_dir / METRICS_NAME, (json.dumps(metrics, indent=1) + "\n").encode())
    except CollabslamError as exc:
        failure = failure or exc
    if failure is not None:
        raise failure
    return result
