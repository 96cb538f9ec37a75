"""A run log (``collabslam-log`` version 1, docs/simulate.md) read into arrays for drawing,
with the maps found beside it.

What is read
------------
- ``header``: the robots (name, team, radius, detector, true start pose), the LIDAR's beam
  angles and range, the scenario map's frame (and the map itself when its file is found).
- ``tick``: per robot the true pose (world frame), the odometry and SLAM poses (the robot's
  own frame, which is its start pose: docs/architecture.md), and the fields collaborative
  exploration adds: ``team_pose`` (pose in the team map's frame, or null; absent = null),
  ``goal`` (chosen frontier, [x, y] or null) and ``path`` ([[x, y], ...] or null; both
  absent = unchanged since the last tick that had them).
- ``scan``, ``detection``, ``merge`` (``team``, ``robot``, ``pair``, ``old``, ``new``,
  ``omega``, ``source``, ``reason``) and ``summary``. Other types the reader accepts (the
  battle mode's ``shot`` and ``health``) are read as events; a ``hit`` record repeats what
  its ``shot`` (``hit: true``) and the next ``health`` say, and other kinds are counted and
  named in a note.

An unfinished log (no ``summary``: a run still going, or killed) and a log whose last line
was cut mid-way are read up to their last full line and say so in :attr:`Run.notes`; a log
of another schema version is a :class:`~collabslam.errors.LogFormatError`.

Maps beside the log (``RUN_DIR``): ``<robot>.yaml`` (each robot's final SLAM map, in its own
frame) and ``team_<team>.yaml`` (a team's final map, in the team frame).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError, LogFormatError
from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.io import log as runlog
from collabslam.io import mapio

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_NAN3 = (math.nan, math.nan, math.nan)


@dataclass(frozen=True, slots=True)
class LidarInfo:
    """The logged LIDAR: beam angles (B,) radians from the heading, range limit (m), the
    sensor's offset ahead of the robot centre (m) and its rate (Hz)."""

    angles: FloatArray
    max_range: float
    mount_x: float
    rate_hz: float


@dataclass(frozen=True, slots=True)
class RobotTrack:
    """One robot's logged states, one row per tick (T rows; NaN where the log has null).

    true : (T, 3) pose in the world (scenario map) frame.
    odom, slam : (T, 3) in the robot's own frame (its true start pose ``start``).
    team_pose : (T, 3) in its team map's frame.
    goal : (T, 2) chosen frontier, in the frame the robot plans in (below).
    paths : (tick index, (M, 2) path or None) whenever the logged path changed.

    Goals and paths are in the frame of the map the robot plans on: the team frame at ticks
    where ``team_pose`` is known, else the robot's own frame.
    """

    name: str
    team: str
    radius: float
    detector: bool
    start: Pose2D
    true: FloatArray
    odom: FloatArray
    slam: FloatArray
    team_pose: FloatArray
    goal: FloatArray
    paths: tuple[tuple[int, FloatArray | None], ...]

    @property
    def own(self) -> FloatArray:
        """(T, 3) the robot's own pose estimate: SLAM where logged, else odometry."""
        ok = np.isfinite(self.slam[:, 0])
        return np.where(ok[:, None], self.slam, self.odom)

    def path_at(self, tick: int) -> FloatArray | None:
        """The last path logged at or before tick index ``tick``."""
        keys = [k for k, _ in self.paths]
        i = bisect.bisect_right(keys, tick) - 1
        return None if i < 0 else self.paths[i][1]


@dataclass(frozen=True, slots=True)
class ScanLog:
    """One robot's logged scans: times (K,), the tick each belongs to (K,), ranges (K, B)
    float32 metres (inf = no return)."""

    t: FloatArray
    tick: IntArray
    ranges: NDArray[np.float32]


@dataclass(frozen=True, slots=True)
class DetectionEvent:
    """A detection: at time t, ``detector`` saw ``target`` at range (m) and bearing (rad)."""

    t: float
    detector: str
    target: str
    range: float
    bearing: float


@dataclass(frozen=True, slots=True)
class ShotEvent:
    """A battle-mode shot at time t from ``shooter`` at ``target``; ``hit`` whether it hit."""

    t: float
    shooter: str
    target: str
    hit: bool


@dataclass(frozen=True, slots=True)
class HealthEvent:
    """A robot's health from time t on (``eliminated``: out of the game)."""

    t: float
    robot: str
    health: float
    eliminated: bool


@dataclass(frozen=True, slots=True)
class MergeEvent:
    """A map merge event of collaborative exploration (``old``/``new``: the merged map's
    transform before and after, None when there was none; ``new`` None = rejected)."""

    t: float
    team: str
    robot: str
    pair: tuple[str, str]
    old: Pose2D | None
    new: Pose2D | None
    omega: float | None
    source: str
    reason: str

    @property
    def accepted(self) -> bool:
        return self.new is not None


@dataclass(frozen=True, slots=True)
class MapInfo:
    """The scenario map's frame as the header gives it."""

    path: str
    resolution: float
    origin: Pose2D
    width: int
    height: int

    def bounds(self) -> tuple[float, float, float, float]:
        g = OccupancyGrid(np.zeros((1, 1), np.int8), self.resolution, self.origin)
        return g.block_extent(0, 0, self.height - 1, self.width - 1)


@dataclass(frozen=True, slots=True)
class Run:
    """A run log read for drawing (module docstring)."""

    path: Path
    header: dict[str, Any]
    map_info: MapInfo
    lidar: LidarInfo
    times: FloatArray
    robots: tuple[RobotTrack, ...]
    scans: dict[str, ScanLog]
    detections: tuple[DetectionEvent, ...]
    merges: tuple[MergeEvent, ...]
    #: Ground truth (the scenario map), when its file was found.
    truth: OccupancyGrid | None
    #: Final maps beside the log: robot name -> map (own frame); team -> map (team frame).
    robot_maps: dict[str, OccupancyGrid]
    team_maps: dict[str, OccupancyGrid]
    #: A summary line ends the log.
    finished: bool
    #: Counts of record types read but not drawn.
    ignored: dict[str, int]
    notes: tuple[str, ...] = field(default=())
    #: Battle mode: shots and health changes, in time order.
    shots: tuple[ShotEvent, ...] = field(default=())
    health: tuple[HealthEvent, ...] = field(default=())

    def health_at(self, robot: str, t: float) -> HealthEvent | None:
        """The last health record of ``robot`` at or before ``t`` (None: no game, or none yet)."""
        last = None
        for h in self.health:
            if h.t > t:
                break
            if h.robot == robot:
                last = h
        return last

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.robots]

    @property
    def t_start(self) -> float:
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        return float(self.times[-1])

    @property
    def teams(self) -> list[str]:
        """Distinct teams in robot order."""
        return list(dict.fromkeys(r.team for r in self.robots))

    @property
    def has_team_poses(self) -> bool:
        return any(np.isfinite(r.team_pose[:, 0]).any() for r in self.robots)

    def tick_at(self, t: float) -> int:
        """Index of the last tick at or before ``t`` (the first tick before the start)."""
        return max(0, int(np.searchsorted(self.times, t + 1e-9, side="right")) - 1)

    def team_frame(self, team: str) -> Pose2D | None:
        """World pose of a team map's frame, estimated from the ticks where robots of the
        team logged a ``team_pose``: each gives ``true * inverse(team_pose)``; the median x,
        y and the circular mean heading of those. None without any team pose."""
        samples = []
        for r in self.robots:
            if r.team != team:
                continue
            ok = np.flatnonzero(np.isfinite(r.team_pose[:, 0]))
            for i in ok:
                samples.append(
                    compose(Pose2D(*r.true[i]), invert(Pose2D(*r.team_pose[i]))).as_array()
                )
        if not samples:
            return None
        arr = np.array(samples)
        theta = math.atan2(float(np.sin(arr[:, 2]).mean()), float(np.cos(arr[:, 2]).mean()))
        return Pose2D(float(np.median(arr[:, 0])), float(np.median(arr[:, 1])), theta)


def _triple(values: Any) -> tuple[float, float, float]:
    if values is None:
        return _NAN3
    x, y, th = (float(v) for v in values)
    return (x, y, th)


def _pose_or_none(obj: Any) -> Pose2D | None:
    if obj is None:
        return None
    if isinstance(obj, dict):
        return Pose2D.from_json(obj)
    return Pose2D(*_triple(obj))


def find_truth_map(path: str, log_path: Path) -> Path | None:
    """The scenario map named in a header: as written (relative to where ``simulate`` ran,
    usually the repository root), else relative to the log's folder or any folder above it."""
    p = Path(path)
    if p.is_absolute():
        return p if p.exists() else None
    candidates = [p, log_path.parent / p] + [a / p for a in log_path.resolve().parents]
    return next((c for c in candidates if c.exists()), None)


def read_run(
    path: str | Path,
    *,
    truth: str | Path | None = None,
    load_maps: bool = True,
) -> Run:
    """Read a run log and the maps beside it.

    Parameters
    ----------
    path : the run's ``log.jsonl`` (or its folder).
    truth : the ground-truth map YAML instead of the header's ``map.path``.
    load_maps : read the final robot and team maps beside the log.

    Raises
    ------
    LogFormatError
        A log of another schema version, not a collabslam log, an empty file, a malformed
        line (other than a cut-off last line), or records without the fields drawn.
    """
    log_path = Path(path)
    if log_path.is_dir():
        log_path = log_path / "log.jsonl"
    notes: list[str] = []
    records = runlog.read_records(log_path)
    number = 1
    try:
        header = next(records)
        if header.get("version") != runlog.LOG_VERSION:
            raise LogFormatError(
                f"line 1: log schema version {header.get('version')!r}; render reads "
                f"version {runlog.LOG_VERSION}",
                path=log_path,
            )
        builder = _Builder(header, log_path)
        for number, record in enumerate(records, start=2):
            builder.add(record, number)
    except runlog.TruncatedLogError as exc:
        notes.append(f"line {exc.line} is cut off mid-way; read the {exc.line - 1} lines before it")
        if number == 1:  # the header itself was cut
            raise
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise LogFormatError(
            f"line {number}: record without the fields render needs ({exc!r})", path=log_path
        ) from None
    run = builder.build(truth=truth, load_maps=load_maps, notes=notes)
    return run


class _Builder:
    """Accumulates records into lists, then arrays."""

    def __init__(self, header: dict[str, Any], log_path: Path) -> None:
        self.header = header
        self.path = log_path
        try:
            self.robots = [
                (str(r["name"]), str(r.get("team", "0")), float(r["radius"]),
                 bool(r.get("detector", False)), Pose2D(*_triple(r["start"])))
                for r in header["robots"]
            ]  # fmt: skip
            lidar = header["lidar"]
            beams = int(lidar["beams"])
            self.lidar = LidarInfo(
                angles=float(lidar["angle_min"])
                + float(lidar["angle_increment"]) * np.arange(beams, dtype=np.float64),
                max_range=float(lidar["max_range"]),
                mount_x=float(lidar.get("mount_x", 0.0)),
                rate_hz=float(lidar.get("rate_hz", 10.0)),
            )
            m = header["map"]
            self.map_info = MapInfo(
                path=str(m.get("path", "")),
                resolution=float(m["resolution"]),
                origin=Pose2D(*_triple(m["origin"])),
                width=int(m["width"]),
                height=int(m["height"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise LogFormatError(
                f"line 1: header without the robots, lidar or map fields render needs ({exc!r})",
                path=log_path,
            ) from None
        if not self.robots:
            raise LogFormatError("line 1: the header lists no robots", path=log_path)
        self.names = [r[0] for r in self.robots]
        n = len(self.names)
        self.times: list[float] = []
        self.poses: list[list[list[tuple[float, ...]]]] = [[[], [], [], [], []] for _ in range(n)]
        self.paths: list[list[tuple[int, FloatArray | None]]] = [[] for _ in range(n)]
        self.goal_now: list[tuple[float, float]] = [(math.nan, math.nan)] * n
        self.scans: dict[str, tuple[list[float], list[int], list[NDArray[np.int32]]]] = {
            name: ([], [], []) for name in self.names
        }
        self.detections: list[DetectionEvent] = []
        self.merges: list[MergeEvent] = []
        self.shots: list[ShotEvent] = []
        self.health: list[HealthEvent] = []
        self.ignored: dict[str, int] = {}
        self.finished = False

    def add(self, record: dict[str, Any], number: int) -> None:
        kind = record["type"]
        if kind == "tick":
            self._tick(record)
        elif kind == "scan":
            self._scan(record, number)
        elif kind == "detection":
            self.detections.append(
                DetectionEvent(float(record["t"]), str(record["detector"]), str(record["target"]),
                               float(record["range"]), float(record["bearing"]))
            )  # fmt: skip
        elif kind == "merge":
            pair = record.get("pair") or [record.get("robot", ""), ""]
            omega = record.get("omega")
            self.merges.append(
                MergeEvent(
                    t=float(record["t"]), team=str(record.get("team", "")),
                    robot=str(record.get("robot", "")), pair=(str(pair[0]), str(pair[1])),
                    old=_pose_or_none(record.get("old")), new=_pose_or_none(record.get("new")),
                    omega=None if omega is None else float(omega),
                    source=str(record.get("source", "")), reason=str(record.get("reason", "")),
                )
            )  # fmt: skip
        elif kind == "shot":
            self.shots.append(ShotEvent(float(record["t"]), str(record["shooter"]),
                                        str(record["target"]), bool(record["hit"])))  # fmt: skip
        elif kind == "health":
            self.health.append(HealthEvent(float(record["t"]), str(record["robot"]),
                                           float(record["health"]),
                                           bool(record.get("eliminated", False))))  # fmt: skip
        elif kind == "hit":
            pass  # the shot's ``hit`` and the next health record carry it
        elif kind == "summary":
            self.finished = True
        else:
            self.ignored[kind] = self.ignored.get(kind, 0) + 1

    def _tick(self, record: dict[str, Any]) -> None:
        k = len(self.times)
        self.times.append(float(record["t"]))
        robots = record["robots"]
        for i, name in enumerate(self.names):
            r = robots.get(name)
            true, odom, slam, team, goal = self.poses[i]
            if r is None:
                for lst in (true, odom, slam, team):
                    lst.append(_NAN3)
                goal.append(self.goal_now[i])
                continue
            true.append(_triple(r["true"]))
            odom.append(_triple(r["odom"]))
            slam.append(_triple(r.get("slam")))
            team.append(_triple(r.get("team_pose")))
            if "goal" in r:
                g = r["goal"]
                self.goal_now[i] = (math.nan, math.nan) if g is None else (float(g[0]), float(g[1]))
            goal.append(self.goal_now[i])
            if "path" in r:
                p = r["path"]
                arr = None if p is None else np.asarray(p, dtype=np.float64).reshape(-1, 2)
                self.paths[i].append((k, arr))

    def _scan(self, record: dict[str, Any], number: int) -> None:
        name = str(record["robot"])
        if name not in self.scans or not self.times:
            return  # a scan of an unknown robot, or before the first tick: nothing to place
        # whole millimetres, null (no return) as -1; metres and inf once, for all scans, in build
        ranges = np.array([-1 if v is None else v for v in record["ranges_mm"]], np.int32)
        if ranges.shape != self.lidar.angles.shape:
            raise LogFormatError(
                f"line {number}: scan of {name} has {ranges.size} ranges, the header's lidar "
                f"has {self.lidar.angles.size} beams",
                path=self.path,
            )
        t, tick, rs = self.scans[name]
        t.append(float(record["t"]))
        tick.append(len(self.times) - 1)
        rs.append(ranges)

    def build(self, *, truth: str | Path | None, load_maps: bool, notes: list[str]) -> Run:
        if not self.times:  # header only: the robots at their starts
            notes.append("the log has no ticks yet; drawing the start poses")
            self.times.append(0.0)
            for i, (_, _, _, _, start) in enumerate(self.robots):
                true_l, odom_l, slam_l, team_l, goal_l = self.poses[i]
                true_l.append((start.x, start.y, start.theta))
                odom_l.append((0.0, 0.0, 0.0))
                slam_l.append(_NAN3)
                team_l.append(_NAN3)
                goal_l.append((math.nan, math.nan))
        if not self.finished:
            notes.append(
                f"unfinished log (no summary line): rendering the {self.times[-1]:.1f} s logged"
            )
        if self.ignored:
            kinds = ", ".join(f"{k} ({v})" for k, v in sorted(self.ignored.items()))
            notes.append(f"records not drawn: {kinds}")
        tracks = []
        for i, (name, team, radius, detector, start) in enumerate(self.robots):
            true, odom, slam, team_pose, goal = (np.array(v, np.float64) for v in self.poses[i])
            tracks.append(
                RobotTrack(name=name, team=team, radius=radius, detector=detector, start=start,
                           true=true, odom=odom, slam=slam, team_pose=team_pose, goal=goal,
                           paths=tuple(self.paths[i]))
            )  # fmt: skip
        beams = self.lidar.angles.size
        scans = {}
        for name, (t, tick, rs) in self.scans.items():
            mm = np.array(rs, np.int32).reshape(-1, beams)
            ranges = mm.astype(np.float32) / np.float32(runlog.RANGE_SCALE)
            ranges[mm < 0] = np.inf
            scans[name] = ScanLog(np.array(t, np.float64), np.array(tick, np.int64), ranges)
        truth_grid = None
        truth_path = Path(truth) if truth is not None else None
        if truth_path is None and self.map_info.path:
            truth_path = find_truth_map(self.map_info.path, self.path)
            if truth_path is None:
                notes.append(
                    f"ground-truth map {self.map_info.path} not found (pass --map): "
                    "no walls underneath, no coverage"
                )
        if truth_path is not None:
            truth_grid = mapio.read(truth_path)
        robot_maps: dict[str, OccupancyGrid] = {}
        team_maps: dict[str, OccupancyGrid] = {}
        if load_maps:
            folder = self.path.parent
            for name in self.names:
                robot_maps.update(_maybe_map(folder / f"{name}.yaml", name, notes))
            for team_name in dict.fromkeys(r[1] for r in self.robots):
                team_maps.update(_maybe_map(folder / f"team_{team_name}.yaml", team_name, notes))
        return Run(
            path=self.path,
            header=self.header,
            map_info=self.map_info,
            lidar=self.lidar,
            times=np.array(self.times, np.float64),
            robots=tuple(tracks),
            scans=scans,
            detections=tuple(self.detections),
            merges=tuple(self.merges),
            truth=truth_grid,
            robot_maps=robot_maps,
            team_maps=team_maps,
            finished=self.finished,
            ignored=dict(self.ignored),
            notes=tuple(notes),
            shots=tuple(self.shots),
            health=tuple(self.health),
        )


def _maybe_map(path: Path, key: str, notes: list[str]) -> dict[str, OccupancyGrid]:
    if not path.exists():
        return {}
    try:
        return {key: mapio.read(path)}
    except CollabslamError as exc:  # a map being rewritten by a live run, say
        notes.append(f"skipped {exc}")
        return {}
