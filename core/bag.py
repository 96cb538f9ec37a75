"""Laser scans with odometry from ROS 1 and ROS 2 bags, read with the ``rosbags`` package.

What is read
------------
- One ``sensor_msgs/LaserScan`` topic (the only one in the bag, or the one named).
- The odometry chain ``odom_frame -> base_frame`` from ``/tf`` (``tf/tfMessage`` or
  ``tf2_msgs/TFMessage``), linearly interpolated at each scan's header stamp (yaw
  unwrapped first). Scans more than ``_STAMP_TOLERANCE_S`` outside the odometry's time span
  are dropped and counted.
- The laser's mounting, ``base_frame -> <scan frame_id>``, from ``/tf_static`` or ``/tf``
  (the first transform seen of each link; a chain of links is composed), taken as fixed.

Frame names are compared without a leading ``/`` (ROS 1 bags often write ``/odom``).

Ranges follow REP 117: values below ``range_min`` (including 0, -inf and NaN) are invalid
and become NaN (the SLAM ignores them); values above ``range_max`` and +inf mean "no return"
and become ``inf``. A scan with ``angle_increment`` 0 or non-finite angles is a
:class:`~collabslam.errors.BagError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import BagError
from collabslam.geometry import Pose2D, compose

FloatArray = NDArray[np.float64]

LASER_SCAN = "sensor_msgs/msg/LaserScan"
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
TF_TOPICS = ("/tf", "/tf_static")
#: Scans this far (seconds) outside the odometry's time span still get its end pose.
_STAMP_TOLERANCE_S = 0.2


@dataclass(frozen=True, slots=True)
class BagScan:
    """One scan with the odometry pose of the base at its stamp.

    stamp : seconds (header stamp). odom : base pose in the odometry frame.
    ranges : (B,) metres; NaN invalid, inf no return. angles : (B,) radians, laser frame.
    """

    stamp: float
    odom: Pose2D
    ranges: FloatArray
    angles: FloatArray


@dataclass(frozen=True, slots=True)
class BagScans:
    """Everything a SLAM run needs from a bag."""

    path: Path
    topic: str
    laser_frame: str
    #: Pose of the laser in the base frame.
    laser_pose: Pose2D
    #: The largest ``range_max`` of the scans, metres.
    range_max: float
    scans: tuple[BagScan, ...]
    #: Scans dropped because no odometry covers their stamp.
    dropped: int
    #: Beams marked invalid (NaN) over all kept scans.
    invalid_beams: int

    @property
    def duration(self) -> float:
        """Seconds from the first to the last kept scan."""
        return self.scans[-1].stamp - self.scans[0].stamp if self.scans else 0.0


def _frame(name: str) -> str:
    return name.lstrip("/")


def _stamp(header_stamp: Any) -> float:
    return float(header_stamp.sec) + 1e-9 * float(header_stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _pose_of(transform: Any) -> Pose2D:
    t = transform.transform
    return Pose2D(float(t.translation.x), float(t.translation.y), _yaw(t.rotation))


def _open(path: Path) -> Any:
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise BagError("no such bag file or directory", path=path)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except AnyReaderError as exc:
        raise BagError(f"not a readable ROS 1 or ROS 2 bag ({exc})", path=path) from None
    return reader


def _scan_topic(reader: Any, scan_topic: str | None, path: Path) -> str:
    scans = sorted({c.topic for c in reader.connections if c.msgtype == LASER_SCAN})
    if scan_topic is not None:
        if scan_topic not in scans:
            found = ", ".join(scans) if scans else "none"
            raise BagError(
                f"no LaserScan topic '{scan_topic}' (LaserScan topics: {found})", path=path
            )
        return scan_topic
    if not scans:
        topics = ", ".join(sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections}))
        raise BagError(f"no sensor_msgs/LaserScan topic (topics: {topics or 'none'})", path=path)
    if len(scans) > 1:
        raise BagError(f"several LaserScan topics ({', '.join(scans)}): pick one", path=path)
    return scans[0]


def _scan_arrays(msg: Any, index: int, path: Path) -> tuple[FloatArray, FloatArray, int]:
    inc = float(msg.angle_increment)
    a0 = float(msg.angle_min)
    where = f"scan {index} (stamp {_stamp(msg.header.stamp):.3f})"
    if not (math.isfinite(inc) and math.isfinite(a0)) or inc == 0.0:
        raise BagError(f"{where}: bad angles (angle_min {a0}, angle_increment {inc})", path=path)
    raw = np.asarray(msg.ranges, dtype=np.float64)
    if raw.size == 0:
        raise BagError(f"{where}: no ranges", path=path)
    lo, hi = float(msg.range_min), float(msg.range_max)
    if not (math.isfinite(hi) and hi > 0):
        raise BagError(f"{where}: bad range_max {hi}", path=path)
    ranges = raw.copy()
    with np.errstate(invalid="ignore"):
        invalid = np.isnan(raw) | (raw < lo)
        ranges[raw > hi] = np.inf
    ranges[invalid] = np.nan
    angles = a0 + inc * np.arange(raw.size, dtype=np.float64)
    return ranges, angles, int(np.count_nonzero(invalid))


def read_scans(
    path: str | Path,
    *,
    scan_topic: str | None = None,
    odom_frame: str = "odom",
    base_frame: str = "base_link",
    max_scans: int | None = None,
    mid_beam: bool = False,
) -> BagScans:
    """Read a bag's laser scans with interpolated odometry.

    Parameters
    ----------
    path : a ROS 1 ``.bag`` file or a ROS 2 bag directory.
    scan_topic : the LaserScan topic; None picks the only one.
    odom_frame, base_frame : the odometry transform's parent and child frames.
    max_scans : keep at most this many scans (the first ones); None keeps all.
    mid_beam : take the odometry at the middle beam's time (header stamp plus half the
        sweep, from ``time_increment``) rather than at the header stamp (what tf lookups in
        gmapping do).

    Raises
    ------
    BagError
        Unreadable bag, no (or ambiguous) LaserScan topic, no odometry transform, no
        transform from the base to the laser, or a scan with bad angles.
    """
    bag = Path(path)
    odom_frame, base_frame = _frame(odom_frame), _frame(base_frame)
    reader = _open(bag)
    try:
        topic = _scan_topic(reader, scan_topic, bag)
        wanted = [
            c
            for c in reader.connections
            if c.topic == topic or (c.topic in TF_TOPICS and c.msgtype in TF_TYPES)
        ]
        odom: list[tuple[float, float, float, float]] = []
        links: dict[str, tuple[str, Pose2D]] = {}
        raw_scans: list[tuple[float, FloatArray, FloatArray, str, float]] = []
        invalid_total = 0
        for conn, _t, data in reader.messages(connections=wanted):
            msg = reader.deserialize(data, conn.msgtype)
            if conn.topic == topic:
                if max_scans is not None and len(raw_scans) >= max_scans:
                    continue
                ranges, angles, invalid = _scan_arrays(msg, len(raw_scans), bag)
                invalid_total += invalid
                # The header stamps the first beam; odometry is taken at the middle beam.
                sweep = float(msg.time_increment) * (ranges.size - 1) if mid_beam else 0.0
                sweep = sweep if math.isfinite(sweep) and abs(sweep) < 1.0 else 0.0
                raw_scans.append(
                    (_stamp(msg.header.stamp) + 0.5 * sweep, ranges, angles,
                     _frame(msg.header.frame_id), float(msg.range_max))
                )  # fmt: skip
                continue
            for tf in msg.transforms:
                parent, child = _frame(tf.header.frame_id), _frame(tf.child_frame_id)
                if parent == odom_frame and child == base_frame:
                    p = _pose_of(tf)
                    odom.append((_stamp(tf.header.stamp), p.x, p.y, p.theta))
                elif child not in links:
                    links[child] = (parent, _pose_of(tf))
    finally:
        reader.close()

    if not raw_scans:
        raise BagError(f"topic '{topic}' has no messages", path=bag)
    if not odom:
        seen = ", ".join(f"{p} -> {c}" for c, (p, _) in sorted(links.items())) or "none"
        raise BagError(
            f"no transform {odom_frame} -> {base_frame} on /tf (transforms seen: {seen})",
            path=bag,
        )
    laser_frame = raw_scans[0][3]
    laser_pose = _chain(links, base_frame, laser_frame, bag)

    table = np.array(sorted(odom))
    times = table[:, 0]
    yaw = np.unwrap(table[:, 3])
    scans: list[BagScan] = []
    dropped = 0
    for stamp, ranges, angles, _frame_id, _rmax in raw_scans:
        if stamp < times[0] - _STAMP_TOLERANCE_S or stamp > times[-1] + _STAMP_TOLERANCE_S:
            dropped += 1
            continue
        pose = Pose2D(
            float(np.interp(stamp, times, table[:, 1])),
            float(np.interp(stamp, times, table[:, 2])),
            math.remainder(float(np.interp(stamp, times, yaw)), 2 * math.pi),
        )
        scans.append(BagScan(stamp, pose, ranges, angles))
    if not scans:
        raise BagError(
            f"no scan on '{topic}' lies within the odometry's time span "
            f"({times[0]:.3f} .. {times[-1]:.3f} s)",
            path=bag,
        )
    return BagScans(
        path=bag,
        topic=topic,
        laser_frame=laser_frame,
        laser_pose=laser_pose,
        range_max=max(s[4] for s in raw_scans),
        scans=tuple(scans),
        dropped=dropped,
        invalid_beams=invalid_total,
    )


def _chain(links: dict[str, tuple[str, Pose2D]], base: str, laser: str, path: Path) -> Pose2D:
    """Pose of ``laser`` in ``base`` by walking child -> parent links up to ``base``."""
    pose = Pose2D()
    frame = laser
    for _ in range(len(links) + 1):
        if frame == base:
            return pose
        if frame not in links:
            break
        parent, link = links[frame]
        pose = compose(link, pose)
        frame = parent
    raise BagError(f"no transform {base} -> {laser} on /tf or /tf_static", path=path)
