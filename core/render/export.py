"""A run exported as a ROS 2 bag in MCAP storage (what Foxglove opens directly and ``ros2
bag play`` plays) or as a ROS 1 bag, written with ``rosbags``.

Message definitions come from rosbags' type stores: ROS 2 Humble for MCAP (CDR, schemas
``ros2msg``), ROS 1 Noetic for ``.bag`` (with ``tf2_msgs/TFMessage`` added from its
Noetic definition, which the store lacks: MD5 ``94810edda583a504dfda3829e70d7eec``, as
ROS 1 computes it). The MCAP bag is written as a rosbag2 bag (version 8 metadata, which
Humble reads) whose single ``.mcap`` file becomes the output; the file carries the
metadata itself, so it plays without ``metadata.yaml``.

Topics (``R`` is a robot's name, ``T`` a team's), stamps = simulated seconds:

===========================  =================================  ==========================
topic                        type                               frame / when
===========================  =================================  ==========================
``/tf_static``               ``tf2_msgs/msg/TFMessage``         at the start, latched
                                                                (transient local):
                                                                ``world -> R/map`` (R's
                                                                true start pose),
                                                                ``R/base_link -> R/laser``,
                                                                ``world -> team_T/map``
``/tf``                      ``tf2_msgs/msg/TFMessage``         every tick:
                                                                ``R/map -> R/odom`` (SLAM
                                                                times inverse odometry),
                                                                ``R/odom -> R/base_link``,
                                                                ``world -> R/ground_truth``
``/R/scan``                  ``sensor_msgs/msg/LaserScan``      ``R/laser``, every logged
                                                                scan (inf = no return)
``/map``                     ``nav_msgs/msg/OccupancyGrid``     ``world``, the scenario
                                                                map, at the start, latched
``/R/map``                   ``nav_msgs/msg/OccupancyGrid``     ``R/map``, every
                                                                ``map_every_s`` and at the
                                                                end
``/team_T/map``              ``nav_msgs/msg/OccupancyGrid``     ``team_T/map``, same
``/detections``              ``visualization_msgs/msg/          an arrow in the detector's
                             MarkerArray``                      ``R/laser`` frame to the
                                                                measured range and bearing
``/merges``                  ``visualization_msgs/msg/          ``world``: a line between
                             MarkerArray``                      the pair and a text
``/shots``                   ``visualization_msgs/msg/          ``world`` (battle mode): a
                             MarkerArray``                      line from shooter to
                                                                target (the shooter's
                                                                colour on a hit, grey on a
                                                                miss) and a text, 0.5 s
``/R/health``                ``std_msgs/msg/Float32``           battle mode: R's health at
                                                                the start and after every
                                                                hit (0 = eliminated)
===========================  =================================  ==========================

Robot maps are rebuilt from the logged scans at the logged SLAM (else odometry) poses in
the robot's own frame (:mod:`~collabslam.render.raster`), team maps from the scans at the
logged team poses; without logged scans the final maps beside the log are published once
at the end. ``world -> team_T/map`` is the estimate of :meth:`Run.team_frame`.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.errors import RenderError
from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.render import draw
from collabslam.render.raster import Lattice, ScanRaster
from collabslam.render.run import Run
from collabslam.render.scene import SHOT_MISS

WORLD = "world"
TF = "tf2_msgs/msg/TFMessage"
SCAN = "sensor_msgs/msg/LaserScan"
GRID = "nav_msgs/msg/OccupancyGrid"
MARKERS = "visualization_msgs/msg/MarkerArray"
FLOAT = "std_msgs/msg/Float32"

#: The Noetic definition of tf2_msgs/TFMessage (not in rosbags' Noetic store).
_TF2_MSG_ROS1 = "geometry_msgs/TransformStamped[] transforms"
#: Seconds a merge event's markers stay.
_MERGE_LIFETIME_S = 3.0
#: Seconds a shot's markers stay (as long as render draws it).
_SHOT_LIFETIME_S = 0.5

Progress = Callable[[int, int], None]

#: numpy dtypes of ROS primitive types (rosbags holds primitive sequences as numpy arrays).
_NUMPY: dict[str, Any] = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}  # fmt: skip


@dataclass(frozen=True, slots=True)
class ExportOptions:
    """map_every_s : seconds between OccupancyGrid messages of each robot / team map.
    detection_lifetime_s : how long a detection marker stays."""

    map_every_s: float = 5.0
    detection_lifetime_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.map_every_s > 0:
            raise RenderError(f"map_every_s must be > 0, got {self.map_every_s}")
        if not self.detection_lifetime_s >= 0:
            raise RenderError(f"detection_lifetime_s must be >= 0, got {self.detection_lifetime_s}")


@dataclass(frozen=True, slots=True)
class ExportSummary:
    """Per topic: (message type, messages written)."""

    topics: dict[str, tuple[str, int]]
    duration_s: float

    @property
    def messages(self) -> int:
        return sum(n for _, n in self.topics.values())


def typestore(*, ros1: bool) -> Any:
    """rosbags' type store for ROS 2 Humble, or ROS 1 Noetic with tf2_msgs/TFMessage."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(_TF2_MSG_ROS1, TF))
    return store


class _Msgs:
    """Message constructors on one type store."""

    def __init__(self, ts: Any, *, ros1: bool) -> None:
        self.ts = ts
        self.ros1 = ros1
        self.T = ts.types
        self._seq: dict[str, int] = {}

    def time(self, t: float) -> Any:
        ns = int(round(t * 1e9))
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000,
                                                     nanosec=ns % 1_000_000_000)  # fmt: skip

    def duration(self, s: float) -> Any:
        ns = int(round(s * 1e9))
        return self.T["builtin_interfaces/msg/Duration"](sec=ns // 1_000_000_000,
                                                         nanosec=ns % 1_000_000_000)  # fmt: skip

    def header(self, t: float, frame: str) -> Any:
        if self.ros1:
            seq = self._seq.get(frame, 0)
            self._seq[frame] = seq + 1
            return self.T["std_msgs/msg/Header"](seq=seq, stamp=self.time(t), frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=self.time(t), frame_id=frame)

    def quaternion(self, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)
        )

    def point(self, x: float, y: float, z: float = 0.0) -> Any:
        return self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def pose(self, p: Pose2D) -> Any:
        return self.T["geometry_msgs/msg/Pose"](
            position=self.point(p.x, p.y), orientation=self.quaternion(p.theta)
        )

    def transform(self, t: float, parent: str, child: str, p: Pose2D) -> Any:
        g = "geometry_msgs/msg/"
        tr = self.T[g + "Transform"](
            translation=self.T[g + "Vector3"](x=float(p.x), y=float(p.y), z=0.0),
            rotation=self.quaternion(p.theta),
        )
        return self.T[g + "TransformStamped"](
            header=self.header(t, parent), child_frame_id=child, transform=tr
        )

    def tf(self, transforms: list[Any]) -> Any:
        return self.T[TF](transforms=transforms)

    def scan(self, t: float, frame: str, run: Run, ranges: np.ndarray) -> Any:
        a = run.lidar.angles
        inc = float(a[1] - a[0]) if a.size > 1 else 0.0
        return self.T[SCAN](
            header=self.header(t, frame),
            angle_min=float(a[0]), angle_max=float(a[-1]), angle_increment=inc,
            time_increment=0.0, scan_time=1.0 / max(run.lidar.rate_hz, 1e-9),
            range_min=0.0, range_max=float(run.lidar.max_range),
            ranges=np.asarray(ranges, np.float32), intensities=np.zeros(0, np.float32),
        )  # fmt: skip

    def grid(self, t: float, frame: str, grid: OccupancyGrid) -> Any:
        info = self.T["nav_msgs/msg/MapMetaData"](
            map_load_time=self.time(t), resolution=float(grid.resolution),
            width=grid.width, height=grid.height, origin=self.pose(grid.origin),
        )  # fmt: skip
        data = np.ascontiguousarray(grid.data, dtype=np.int8).reshape(-1)
        return self.T[GRID](header=self.header(t, frame), info=info, data=data)

    def colour(self, rgb: draw.RGB, alpha: float = 1.0) -> Any:
        r, g, b = (c / 255.0 for c in rgb)
        return self.T["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=alpha)

    def make(self, msgtype: str, **given: Any) -> Any:
        """A message with the ``given`` fields and every other field at its zero value
        (empty string, 0, False, empty sequence), whatever the distribution's definition
        holds (Humble's Marker has texture and mesh-file fields Noetic's has not)."""
        from rosbags.interfaces import Nodetype

        _, fields = self.ts.fielddefs[msgtype]
        values = {}
        for name, (node, spec) in fields:
            if name in given:
                values[name] = given[name]
            elif node == Nodetype.BASE:
                kind = spec[0]
                values[name] = "" if kind == "string" else False if kind == "bool" else (
                    0.0 if kind.startswith("float") else 0
                )  # fmt: skip
            elif node == Nodetype.NAME:
                values[name] = self.make(spec)
            elif node == Nodetype.SEQUENCE:
                sub, _ = spec
                values[name] = (
                    np.zeros(0, _NUMPY.get(sub[1][0], np.uint8)) if sub[0] == Nodetype.BASE
                    and sub[1][0] in _NUMPY else []
                )  # fmt: skip
            else:  # fixed-size array
                sub, length = spec
                if sub[0] == Nodetype.BASE and sub[1][0] in _NUMPY:
                    values[name] = np.zeros(length, _NUMPY[sub[1][0]])
                else:
                    values[name] = [self.make(sub[1]) for _ in range(length)]
        return self.T[msgtype](**values)

    def marker(
        self, t: float, frame: str, ns: str, mid: int, kind: int, *, points: list[Any],
        colour: Any, scale: tuple[float, float, float], lifetime: float, text: str = "",
        pose: Pose2D | None = None,
    ) -> Any:  # fmt: skip
        return self.make(
            "visualization_msgs/msg/Marker",
            header=self.header(t, frame), ns=ns, id=mid, type=kind, action=0,
            pose=self.pose(pose or Pose2D()),
            scale=self.T["geometry_msgs/msg/Vector3"](x=scale[0], y=scale[1], z=scale[2]),
            color=colour, lifetime=self.duration(lifetime), frame_locked=False, points=points,
            text=text,
        )  # fmt: skip

    def markers(self, markers: list[Any]) -> Any:
        return self.T[MARKERS](markers=markers)


class _Sink:
    """One bag writer with its connections, for both ROS versions."""

    def __init__(self, path: Path, *, ros1: bool) -> None:
        self.ros1 = ros1
        self.ts = typestore(ros1=ros1)
        self.path = path
        self.conns: dict[str, Any] = {}
        self.counts: dict[str, tuple[str, int]] = {}
        if ros1:
            from rosbags.rosbag1 import Writer as Writer1

            self.writer: Any = Writer1(path)
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            self.writer = Writer2(path, version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()

    def add(self, topic: str, msgtype: str, *, latched: bool = False) -> None:
        if self.ros1:
            self.conns[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.ts, latching=1 if latched else 0
            )
        else:
            self.conns[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.ts, offered_qos_profiles=[_qos(latched=latched)]
            )
        self.counts[topic] = (msgtype, 0)

    def write(self, topic: str, t: float, msg: Any) -> None:
        msgtype, n = self.counts[topic]
        data = (self.ts.serialize_ros1 if self.ros1 else self.ts.serialize_cdr)(msg, msgtype)
        self.writer.write(self.conns[topic], int(round(t * 1e9)), data)
        self.counts[topic] = (msgtype, n + 1)

    def close(self) -> None:
        self.writer.close()

    def abort(self) -> None:
        abort = getattr(self.writer, "abort", None)
        if abort is not None:
            abort()


def _qos(*, latched: bool) -> Any:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, 1 if latched else 10, QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False,
    )  # fmt: skip


def _bounds_own(run: Run, name: str, poses: np.ndarray) -> tuple[float, float, float, float]:
    ok = np.isfinite(poses[:, 0])
    if not ok.any():
        return (-1.0, -1.0, 1.0, 1.0)
    xy = poses[ok, :2]
    reach = run.lidar.max_range + abs(run.lidar.mount_x) + 0.5
    lo, hi = xy.min(axis=0) - reach, xy.max(axis=0) + reach
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def export_run(
    run: Run,
    path: Path,
    *,
    ros1: bool,
    options: ExportOptions | None = None,
    progress: Progress | None = None,
) -> ExportSummary:
    """Write ``run`` as a ROS 1 bag (``ros1``) or a ROS 2 MCAP file at ``path`` (which must
    not exist). Topics, frames and types: module docstring.

    Raises
    ------
    RenderError
        The bag writer fails.
    """
    opts = options or ExportOptions()
    bag_dir = path.parent / f".{path.stem}.rosbag2"
    if ros1:
        sink = _Sink(path, ros1=True)
        bag_file = path
    else:
        sink = _Sink(bag_dir, ros1=False)
        bag_file = bag_dir / f"{bag_dir.name}.mcap"
    try:
        try:
            summary = _write(run, sink, opts, progress)
            sink.close()
        except BaseException:
            sink.abort()
            raise
        if not ros1:
            bag_file.replace(path)
    finally:
        if not ros1:  # the rosbag2 folder's metadata.yaml: the .mcap file carries it too
            shutil.rmtree(bag_dir, ignore_errors=True)
    return summary


def _write(run: Run, sink: _Sink, opts: ExportOptions, progress: Progress | None) -> ExportSummary:
    m = _Msgs(sink.ts, ros1=sink.ros1)
    res = run.truth.resolution if run.truth is not None else run.map_info.resolution
    teams = [r.team for r in run.robots]
    colours = draw.robot_colours(teams)
    team_colours = draw.team_colours(teams)
    t0, t_end = run.t_start, run.t_end
    mount = Pose2D(run.lidar.mount_x, 0.0, 0.0)
    rebuilt = any(s.t.size for s in run.scans.values())
    team_frames = {team: run.team_frame(team) for team in run.teams}

    sink.add("/tf_static", TF, latched=True)
    sink.add("/tf", TF)
    if run.truth is not None:
        sink.add("/map", GRID, latched=True)
    for r in run.robots:
        if run.scans[r.name].t.size:
            sink.add(f"/{r.name}/scan", SCAN)
        if rebuilt or r.name in run.robot_maps:
            sink.add(f"/{r.name}/map", GRID)
    team_rasters: dict[str, ScanRaster] = {}
    for team in run.teams:
        has_poses = any(np.isfinite(r.team_pose[:, 0]).any() for r in run.robots if r.team == team)
        if (rebuilt and has_poses) or team in run.team_maps:
            sink.add(f"/team_{team}/map", GRID)
        if rebuilt and has_poses:
            poses = np.concatenate([r.team_pose for r in run.robots if r.team == team])
            team_rasters[team] = ScanRaster(Lattice.around(_bounds_own(run, team, poses), res))
    if run.detections:
        sink.add("/detections", MARKERS)
    if run.merges:
        sink.add("/merges", MARKERS)
    if run.shots:
        sink.add("/shots", MARKERS)
    for name in dict.fromkeys(h.robot for h in run.health):
        sink.add(f"/{name}/health", FLOAT)

    statics = []
    for r in run.robots:
        statics.append(m.transform(t0, WORLD, f"{r.name}/map", r.start))
        statics.append(m.transform(t0, f"{r.name}/base_link", f"{r.name}/laser", mount))
    for team, frame in team_frames.items():
        if frame is not None and f"/team_{team}/map" in sink.conns:
            statics.append(m.transform(t0, WORLD, f"team_{team}/map", frame))
    sink.write("/tf_static", t0, m.tf(statics))
    if run.truth is not None:
        sink.write("/map", t0, m.grid(t0, WORLD, run.truth))

    rasters = {
        r.name: ScanRaster(Lattice.around(_bounds_own(run, r.name, r.own), res))
        for r in run.robots
    } if rebuilt else {}  # fmt: skip
    owns = {r.name: r.own for r in run.robots}
    cursors = {r.name: 0 for r in run.robots}
    by_tick_det: dict[int, list[Any]] = {}
    for k, d in enumerate(run.detections):
        by_tick_det.setdefault(run.tick_at(d.t), []).append((k, d))
    by_tick_merge: dict[int, list[Any]] = {}
    for k, ev in enumerate(run.merges):
        by_tick_merge.setdefault(run.tick_at(ev.t), []).append((k, ev))
    by_tick_shot: dict[int, list[Any]] = {}
    for k, shot in enumerate(run.shots):
        by_tick_shot.setdefault(run.tick_at(shot.t), []).append((k, shot))
    by_tick_health: dict[int, list[Any]] = {}
    for h in run.health:
        by_tick_health.setdefault(run.tick_at(h.t), []).append(h)
    index = {r.name: i for i, r in enumerate(run.robots)}
    next_map = t0
    n = len(run.times)
    for tick, t in enumerate(run.times.tolist()):
        transforms = []
        for r in run.robots:
            odom, own, true = r.odom[tick], owns[r.name][tick], r.true[tick]
            if np.isfinite(odom[0]):
                o = Pose2D(*odom)
                s = Pose2D(*own) if np.isfinite(own[0]) else o
                transforms.append(m.transform(t, f"{r.name}/map", f"{r.name}/odom",
                                              compose(s, invert(o))))  # fmt: skip
                transforms.append(m.transform(t, f"{r.name}/odom", f"{r.name}/base_link", o))
            if np.isfinite(true[0]):
                transforms.append(m.transform(t, WORLD, f"{r.name}/ground_truth", Pose2D(*true)))
        sink.write("/tf", t, m.tf(transforms))
        for r in run.robots:
            scans = run.scans[r.name]
            while cursors[r.name] < scans.t.size and scans.tick[cursors[r.name]] <= tick:
                j = cursors[r.name]
                cursors[r.name] += 1
                ts = float(scans.t[j])
                sink.write(f"/{r.name}/scan", ts, m.scan(ts, f"{r.name}/laser", run,
                                                          scans.ranges[j]))  # fmt: skip
                _add_to_maps(run, r, int(scans.tick[j]), scans.ranges[j], mount, rasters,
                             team_rasters, team_frames)  # fmt: skip
        if tick in by_tick_det:
            ms = []
            for k, d in by_tick_det[tick]:
                if d.detector not in index:
                    continue
                end = m.point(d.range * math.cos(d.bearing), d.range * math.sin(d.bearing))
                ms.append(m.marker(
                    d.t, f"{d.detector}/laser", f"detections/{d.detector}", k, 0,
                    points=[m.point(0.0, 0.0), end], colour=m.colour(colours[index[d.detector]]),
                    scale=(0.05, 0.12, 0.15), lifetime=opts.detection_lifetime_s,
                    text=f"{d.detector} -> {d.target}",
                ))  # fmt: skip
            if ms:
                sink.write("/detections", t, m.markers(ms))
        if tick in by_tick_merge:
            ms = []
            for k, ev in by_tick_merge[tick]:
                if ev.pair[0] not in index or ev.pair[1] not in index:
                    continue
                a = run.robots[index[ev.pair[0]]].true[tick]
                b = run.robots[index[ev.pair[1]]].true[tick]
                c = m.colour(team_colours.get(ev.team, draw.DARK) if ev.accepted else draw.DARK)
                ms.append(m.marker(ev.t, WORLD, "merges", 2 * k, 5,
                                   points=[m.point(a[0], a[1]), m.point(b[0], b[1])], colour=c,
                                   scale=(0.08, 0.0, 0.0), lifetime=_MERGE_LIFETIME_S))  # fmt: skip
                mid = Pose2D(0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.0)
                label = f"{ev.pair[0]} + {ev.pair[1]}: {'merged' if ev.accepted else 'rejected'}"
                if ev.omega is not None:
                    label += f" (omega {ev.omega:.2f})"
                ms.append(m.marker(ev.t, WORLD, "merges", 2 * k + 1, 9, points=[], colour=c,
                                   scale=(0.0, 0.0, 0.4), lifetime=_MERGE_LIFETIME_S, text=label,
                                   pose=mid))  # fmt: skip
            if ms:
                sink.write("/merges", t, m.markers(ms))
        if tick in by_tick_shot:
            ms = []
            for k, shot in by_tick_shot[tick]:
                if shot.shooter not in index or shot.target not in index:
                    continue
                a = run.robots[index[shot.shooter]].true[tick]
                b = run.robots[index[shot.target]].true[tick]
                c = m.colour(colours[index[shot.shooter]] if shot.hit else SHOT_MISS)
                ms.append(m.marker(shot.t, WORLD, "shots", 2 * k, 5,
                                   points=[m.point(a[0], a[1]), m.point(b[0], b[1])], colour=c,
                                   scale=(0.06, 0.0, 0.0), lifetime=_SHOT_LIFETIME_S))  # fmt: skip
                label = f"{shot.shooter} -> {shot.target}: {'hit' if shot.hit else 'miss'}"
                ms.append(m.marker(shot.t, WORLD, "shots", 2 * k + 1, 9, points=[], colour=c,
                                   scale=(0.0, 0.0, 0.3), lifetime=_SHOT_LIFETIME_S, text=label,
                                   pose=Pose2D(float(b[0]), float(b[1]), 0.0)))  # fmt: skip
            if ms:
                sink.write("/shots", t, m.markers(ms))
        for h in by_tick_health.get(tick, ()):
            sink.write(f"/{h.robot}/health", h.t, m.make(FLOAT, data=h.health))
        last = tick == n - 1
        if rebuilt and (t >= next_map - 1e-9 or last):
            next_map = t + opts.map_every_s
            for name, raster in rasters.items():
                if raster.scans:
                    sink.write(f"/{name}/map", t, m.grid(t, f"{name}/map", raster.grid()))
            for team, raster in team_rasters.items():
                if raster.scans:
                    sink.write(f"/team_{team}/map", t,
                               m.grid(t, f"team_{team}/map", raster.grid()))  # fmt: skip
        if progress is not None:
            progress(tick + 1, n)
    if not rebuilt:
        for name, grid in run.robot_maps.items():
            sink.write(f"/{name}/map", t_end, m.grid(t_end, f"{name}/map", grid))
    for team, grid in run.team_maps.items():
        if not (rebuilt and team in team_rasters) and f"/team_{team}/map" in sink.conns:
            sink.write(f"/team_{team}/map", t_end, m.grid(t_end, f"team_{team}/map", grid))
    return ExportSummary(dict(sink.counts), t_end - t0)


def _add_to_maps(
    run: Run, r: Any, tick: int, ranges: np.ndarray, mount: Pose2D,
    rasters: dict[str, ScanRaster], team_rasters: dict[str, ScanRaster],
    team_frames: dict[str, Pose2D | None],
) -> None:  # fmt: skip
    """One scan into the robot's own map (at its own pose) and, when it logged a team pose,
    into its team's map (at that pose)."""
    targets = []
    own = r.own[tick]
    if r.name in rasters and np.isfinite(own[0]):
        targets.append((rasters[r.name], Pose2D(*own)))
    tp = r.team_pose[tick]
    if r.team in team_rasters and np.isfinite(tp[0]):
        targets.append((team_rasters[r.team], Pose2D(*tp)))
    for raster, pose in targets:
        s = compose(pose, mount)
        raster.add_scan((s.x, s.y, s.theta), ranges, run.lidar.angles,
                        max_range=run.lidar.max_range)  # fmt: skip
