"""Laser records to draw: scans with odometry from ROS bags (CARMEN logs plug in the same
way), with the topic and frames chosen automatically; TUM trajectories.

A reader returns a :class:`ScanRecords` object -- what :func:`collabslam.io.bag.read_scans`
returns (:class:`~collabslam.io.bag.BagScans`): ``scans`` (each with ``stamp``, ``odom``,
``ranges``, ``angles``), ``laser_pose``, ``range_max``. :data:`READERS` maps file kinds to
readers; CARMEN logs are read by :func:`read_carmen` (core/io/carmen.py).

Automatic choices for bags (each printed by the CLI):

- the scan topic: the only ``sensor_msgs/LaserScan`` topic, else the one with the most
  messages (ties: alphabetical);
- the frames: from the first scan's ``frame_id``, the chain of ``/tf`` and ``/tf_static``
  parents is walked up; the odometry frame is the first frame on it named ``odom`` (or
  ending in ``odom``, e.g. ``robot_0/odom``) and the base frame the one just below it;
  without such a name, the chain's root and the frame below the root.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import BagError, RenderError
from collabslam.geometry import Pose2D, apply
from collabslam.io import bag as bagio

FloatArray = NDArray[np.float64]


class ScanLike(Protocol):
    """One scan: stamp (s), base pose in the odometry frame, ranges (B,) m (NaN invalid,
    inf no return) and angles (B,) rad in the laser frame."""

    @property
    def stamp(self) -> float: ...
    @property
    def odom(self) -> Pose2D: ...
    @property
    def ranges(self) -> FloatArray: ...
    @property
    def angles(self) -> FloatArray: ...


class ScanRecords(Protocol):
    """Laser records as :func:`collabslam.io.bag.read_scans` returns them."""

    @property
    def path(self) -> Path: ...
    @property
    def laser_pose(self) -> Pose2D: ...
    @property
    def range_max(self) -> float: ...
    @property
    def scans(self) -> Sequence[ScanLike]: ...


@dataclass(frozen=True, slots=True)
class SourceOptions:
    """Names given on the command line (None: choose automatically)."""

    scan_topic: str | None = None
    odom_frame: str | None = None
    base_frame: str | None = None


@dataclass(frozen=True, slots=True)
class Loaded:
    """Records and a description of every automatic choice made to read them."""

    records: ScanRecords
    chosen: tuple[str, ...] = field(default=())


Reader = Callable[[Path, SourceOptions], Loaded]


# -- bags ------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class BagChoice:
    """What :func:`choose_bag_names` picked."""

    topic: str
    odom_frame: str
    base_frame: str
    laser_frame: str
    notes: tuple[str, ...]


#: Transforms read to find the frame chain (they repeat; the first few thousand hold them).
_PROBE_TF_MESSAGES = 5000


def _frame(name: str) -> str:
    return name.lstrip("/")


def choose_bag_names(path: Path, options: SourceOptions) -> BagChoice:
    """The scan topic and odometry / base frames to read (module docstring); names given in
    ``options`` are kept as they are.

    Raises
    ------
    BagError
        Not a readable bag, no LaserScan topic, or the named topic is not one.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagError("no such bag file or directory", path=path)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except AnyReaderError as exc:
        raise BagError(f"not a readable ROS 1 or ROS 2 bag ({exc})", path=path) from None
    notes: list[str] = []
    try:
        counts: dict[str, int] = {}
        for c in reader.connections:
            if c.msgtype == bagio.LASER_SCAN:
                counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        if not counts:
            topics = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections}))
            raise BagError(
                f"no sensor_msgs/LaserScan topic to draw (topics: {topics or 'none'})", path=path
            )
        topic = options.scan_topic
        if topic is None:
            topic = sorted(counts, key=lambda k: (-counts[k], k))[0]
            how = "the only LaserScan topic"
            if len(counts) > 1:
                how = f"most messages of {len(counts)} LaserScan topics; --scan-topic picks another"
            notes.append(f"scans: {topic} ({counts[topic]} messages, {how})")
        elif topic not in counts:
            raise BagError(
                f"no LaserScan topic '{topic}' (LaserScan topics: {', '.join(sorted(counts))})",
                path=path,
            )
        parents: dict[str, str] = {}
        laser_frame = ""
        wanted = [
            c for c in reader.connections
            if c.topic == topic or (c.topic in bagio.TF_TOPICS and c.msgtype in bagio.TF_TYPES)
        ]  # fmt: skip
        seen_tf = 0
        for conn, _t, data in reader.messages(connections=wanted):
            msg: Any
            if conn.topic == topic:
                if not laser_frame:
                    msg = reader.deserialize(data, conn.msgtype)
                    laser_frame = _frame(msg.header.frame_id)
                continue
            if seen_tf >= _PROBE_TF_MESSAGES:
                if laser_frame:
                    break
                continue
            seen_tf += 1
            msg = reader.deserialize(data, conn.msgtype)
            for tf in msg.transforms:
                parents.setdefault(_frame(tf.child_frame_id), _frame(tf.header.frame_id))
    finally:
        reader.close()
    chain = [laser_frame]
    while chain[-1] in parents and parents[chain[-1]] not in chain:
        chain.append(parents[chain[-1]])
    odom, base = _odom_and_base(chain)
    if options.odom_frame is not None:
        odom = _frame(options.odom_frame)
        if options.base_frame is None and odom in chain and chain.index(odom) > 0:
            base = chain[chain.index(odom) - 1]
    if options.base_frame is not None:
        base = _frame(options.base_frame)
    if options.odom_frame is None or options.base_frame is None:
        shown = " -> ".join(reversed(chain)) if len(chain) > 1 else "none"
        notes.append(
            f"odometry: {odom} -> {base} (tf chain {shown}; "
            "--odom-frame / --base-frame pick others)"
        )
    return BagChoice(topic, odom, base, laser_frame, tuple(notes))


def _odom_and_base(chain: list[str]) -> tuple[str, str]:
    """(odometry frame, base frame) on a chain [laser, parent, grandparent, ...]."""
    for k, name in enumerate(chain):
        if k > 0 and name.split("/")[-1].endswith("odom"):
            return name, chain[k - 1]
    if len(chain) >= 2:
        return chain[-1], chain[-2]
    return "odom", "base_link"  # no tf at all: read_scans says what is missing


def read_bag(path: Path, options: SourceOptions) -> Loaded:
    """A ROS 1 or ROS 2 bag's scans with odometry, names chosen by :func:`choose_bag_names`."""
    choice = choose_bag_names(path, options)
    records = bagio.read_scans(
        path, scan_topic=choice.topic, odom_frame=choice.odom_frame, base_frame=choice.base_frame
    )
    return Loaded(records, choice.notes)


def read_carmen(path: Path, options: SourceOptions) -> Loaded:
    """A CARMEN log's laser records (``FLASER``, ``ROBOTLASER1``, ``RAWLASER1``) with the
    log's own odometry; ``options.scan_topic`` names the laser message (default: the first
    present). Frame names do not apply: a CARMEN log has one robot and one laser."""
    from collabslam.io import carmen

    records = carmen.read_scans(path, message=options.scan_topic)
    notes = [f"scans: {records.topic} ({len(records.scans)} records of a CARMEN log)"]
    if options.odom_frame is not None or options.base_frame is not None:
        notes.append("frame names ignored: a CARMEN log carries its odometry in its records")
    return Loaded(records, tuple(notes))


#: Readers of bags by file ending ("/" = a folder, i.e. a ROS 2 bag). CARMEN logs are
#: recognised by :func:`collabslam.io.scans.is_carmen`, the rule ``slam`` uses.
READERS: tuple[tuple[tuple[str, ...], Reader], ...] = (((".bag", ".mcap", ".db3", "/"), read_bag),)


def reader_for(path: Path) -> Reader | None:
    """The reader of a laser-record file, or None if no reader takes that kind of file."""
    from collabslam.io.scans import is_carmen

    if not path.is_dir() and is_carmen(path):
        return read_carmen
    name = path.name.lower()
    for endings, reader in READERS:
        if ("/" in endings and path.is_dir()) or any(name.endswith(e) for e in endings if e != "/"):
            return reader
    return None


def read_records(path: Path, options: SourceOptions) -> Loaded:
    """Laser records from any file kind in :data:`READERS`.

    Raises
    ------
    RenderError
        No reader takes this kind of file.
    BagError
        (or a reader's own error) for a file that cannot be read.
    """
    reader = reader_for(path)
    if reader is None:
        raise RenderError(
            "not a run log (.jsonl), a ROS bag (.bag, .mcap, .db3, a ROS 2 bag folder) or "
            "a CARMEN log (.log, .clf, gzipped or not)",
            path=path,
        )
    return reader(path, options)


# -- trajectories ----------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Trajectory:
    """Timed poses: times (N,) s (increasing), poses (N, 3) (x, y, theta) in some frame."""

    t: FloatArray
    poses: FloatArray

    def at(self, times: FloatArray) -> FloatArray:
        """(M, 3) poses linearly interpolated at times (clamped to the ends)."""
        yaw = np.unwrap(self.poses[:, 2])
        return np.column_stack(
            [np.interp(times, self.t, self.poses[:, 0]), np.interp(times, self.t, self.poses[:, 1]),
             np.interp(times, self.t, yaw)]
        )  # fmt: skip

    def placed(self, pose: Pose2D) -> Trajectory:
        """The same trajectory with its frame placed at ``pose``."""
        xy = apply(pose, self.poses[:, :2])
        return Trajectory(self.t, np.column_stack([xy, self.poses[:, 2] + pose.theta]))


def read_tum(path: str | Path) -> Trajectory:
    """A TUM trajectory file: ``t x y z qx qy qz qw`` per line (``#`` comments), read as
    planar poses (yaw of the quaternion).

    Raises
    ------
    RenderError
        Unreadable file, a line that is not 8 numbers (named by number), no poses, or times
        that go backwards.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RenderError("trajectory file not found", path=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RenderError(f"cannot read trajectory ({exc})", path=p) from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        try:
            values = [float(v) for v in body.replace(",", " ").split()]
        except ValueError:
            values = []
        if len(values) != 8 or not all(math.isfinite(v) for v in values):
            raise RenderError(f"line {number}: expected 't x y z qx qy qz qw'", path=p)
        t, x, y, _z, qx, qy, qz, qw = values
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        rows.append((t, x, y, yaw))
    if not rows:
        raise RenderError("no poses in the trajectory file", path=p)
    arr = np.array(rows)
    if np.any(np.diff(arr[:, 0]) < 0):
        raise RenderError("trajectory times go backwards", path=p)
    return Trajectory(arr[:, 0], arr[:, 1:])


def alignment(trajectory: Trajectory, records: ScanRecords) -> Pose2D:
    """The pose of a trajectory's frame in the odometry frame that puts its pose at the
    first scan's stamp on the odometry pose there (for a SLAM trajectory, whose frame is
    the base pose at its first scan, that is the first scan's odometry)."""
    from collabslam.geometry import compose, invert

    first = records.scans[0]
    tx, ty, tth = trajectory.at(np.array([first.stamp]))[0]
    return compose(first.odom, invert(Pose2D(float(tx), float(ty), float(tth))))
