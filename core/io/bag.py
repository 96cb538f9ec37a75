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
from collabslam.io.textio import printable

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

    if "\0" in str(path):
        raise BagError("bag path contains a NUL byte", path=printable(path))
    if not path.exists():
        raise BagError("no such bag file or directory", path=path)
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(
            "is a folder without metadata.yaml (a ROS 2 bag folder has one; a ROS 1 bag is "
            "a .bag file)",
            path=path,
        )
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except AnyReaderError as exc:
        raise BagError(f"not a readable ROS 1 or ROS 2 bag ({_one_line(exc)})", path=path) from None
    except Exception as exc:  # noqa: BLE001 - rosbags' parsers raise anything on a corrupt file
        raise BagError(
            f"not a readable ROS 1 or ROS 2 bag ({type(exc).__name__}: {_one_line(exc)})",
            path=path,
        ) from None
    return reader


def _one_line(exc: BaseException) -> str:
    """An exception's message as one short line."""
    text = " ".join(str(exc).split())
    return text if len(text) <= 160 else text[:157] + "..."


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
    deskew: bool = False,
) -> BagScans:
    """Read a bag's laser scans with interpolated odometry.

    Parameters
    ----------
    path : a ROS 1 ``.bag`` file or a ROS 2 bag directory.
    scan_topic : the LaserScan topic; None picks the only one.
    odom_frame, base_frame : the odometry transform's parent and child frames.
    max_scans : keep at most this many scans (the first ones); None keeps all.
    deskew : undo the motion during each sweep (beam ``i`` is measured at the header stamp
        plus ``i * time_increment``): every return is moved, with the interpolated
        odometry, into the laser frame at the middle beam's time, which becomes the scan's
        stamp. Scans without a usable ``time_increment`` are kept as they are.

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
        #: Samples (t, x, y, yaw) of every transform from the odometry frame, by child.
        from_odom: dict[str, list[tuple[float, float, float, float]]] = {}
        links: dict[str, tuple[str, Pose2D]] = {}
        raw_scans: list[tuple[float, float, FloatArray, FloatArray, str, float]] = []
        invalid_total = 0
        for conn, _t, data in reader.messages(connections=wanted):
            msg = reader.deserialize(data, conn.msgtype)
            if conn.topic == topic:
                if max_scans is not None and len(raw_scans) >= max_scans:
                    continue
                ranges, angles, invalid = _scan_arrays(msg, len(raw_scans), bag)
                invalid_total += invalid
                raw_scans.append(
                    (_stamp(msg.header.stamp), float(msg.time_increment), ranges, angles,
                     _frame(msg.header.frame_id), float(msg.range_max))
                )  # fmt: skip
                continue
            for tf in msg.transforms:
                parent, child = _frame(tf.header.frame_id), _frame(tf.child_frame_id)
                if parent == odom_frame:
                    p = _pose_of(tf)
                    from_odom.setdefault(child, []).append(
                        (_stamp(tf.header.stamp), p.x, p.y, p.theta)
                    )
                if child not in links and not (parent == odom_frame and child == base_frame):
                    links[child] = (parent, _pose_of(tf))
    finally:
        reader.close()

    if not raw_scans:
        raise BagError(f"topic '{topic}' has no messages", path=bag)
    odom = _odometry_samples(from_odom, links, odom_frame, base_frame)
    if not odom:
        seen = ", ".join(f"{p} -> {c}" for c, (p, _) in sorted(links.items())) or "none"
        raise BagError(
            f"no transform {odom_frame} -> {base_frame} on /tf (transforms seen: {seen})",
            path=bag,
        )
    laser_frame = raw_scans[0][4]
    laser_pose = _chain(links, base_frame, laser_frame, bag)

    table = np.array(sorted(odom))
    times = table[:, 0]
    scans: list[BagScan] = []
    dropped = 0
    odometry = _Odometry(table[:, 0], table[:, 1], table[:, 2], np.unwrap(table[:, 3]))
    for first, increment, ranges, angles, _frame_id, _rmax in raw_scans:
        sweep = increment * (ranges.size - 1)
        if not (deskew and math.isfinite(sweep) and 0.0 < sweep < 1.0):
            sweep = 0.0
        # The header stamps the first beam; a de-skewed scan is seen from its middle beam.
        stamp = first + 0.5 * sweep
        if stamp < times[0] - _STAMP_TOLERANCE_S or stamp > times[-1] + _STAMP_TOLERANCE_S:
            dropped += 1
            continue
        pose = odometry.at(np.array([stamp]))
        if sweep > 0.0:
            beam_times = first + increment * np.arange(ranges.size, dtype=np.float64)
            ranges, angles = _deskew(ranges, angles, odometry.at(beam_times), pose, laser_pose)
        scans.append(
            BagScan(stamp, Pose2D(float(pose[0, 0]), float(pose[0, 1]),
                                  math.remainder(float(pose[0, 2]), 2 * math.pi)),
                    ranges, angles)
        )  # fmt: skip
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
        range_max=max(s[5] for s in raw_scans),
        scans=tuple(scans),
        dropped=dropped,
        invalid_beams=invalid_total,
    )


@dataclass(frozen=True, slots=True)
class _Odometry:
    """Odometry samples (times s, x m, y m, unwrapped yaw rad), interpolated linearly."""

    t: FloatArray
    x: FloatArray
    y: FloatArray
    yaw: FloatArray

    def at(self, times: FloatArray) -> FloatArray:
        """(N, 3) poses at (N,) times (clamped to the ends)."""
        return np.column_stack(
            (np.interp(times, self.t, self.x), np.interp(times, self.t, self.y),
             np.interp(times, self.t, self.yaw))
        )  # fmt: skip


def _deskew(
    ranges: FloatArray, angles: FloatArray, beam_poses: FloatArray, ref: FloatArray,
    laser: Pose2D,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Re-express each beam, measured with the base at ``beam_poses[i]`` (odometry frame),
    in the laser frame of the base pose ``ref`` (1, 3). Returns new (ranges, angles)."""
    x0, y0, yaw0 = ref[0]
    c0, s0 = math.cos(yaw0), math.sin(yaw0)
    dx, dy = beam_poses[:, 0] - x0, beam_poses[:, 1] - y0
    bx, by, bt = c0 * dx + s0 * dy, -s0 * dx + c0 * dy, beam_poses[:, 2] - yaw0
    # laser pose at each beam, in the reference base frame
    lx = bx + np.cos(bt) * laser.x - np.sin(bt) * laser.y
    ly = by + np.sin(bt) * laser.x + np.cos(bt) * laser.y
    heading = bt + laser.theta + angles
    finite = np.isfinite(ranges)
    r = np.where(finite, ranges, 0.0)
    px, py = lx + r * np.cos(heading) - laser.x, ly + r * np.sin(heading) - laser.y
    cl, sl = math.cos(laser.theta), math.sin(laser.theta)
    qx, qy = cl * px + sl * py, -sl * px + cl * py
    new_ranges = np.where(finite, np.hypot(qx, qy), ranges)
    new_angles = np.where(finite, np.arctan2(qy, qx), angles + bt)
    return new_ranges, new_angles


def _odometry_samples(
    from_odom: dict[str, list[tuple[float, float, float, float]]],
    links: dict[str, tuple[str, Pose2D]],
    odom_frame: str,
    base_frame: str,
) -> list[tuple[float, float, float, float]]:
    """Base poses (t, x, y, yaw) in the odometry frame: the direct transform if there is
    one, else a moving ``odom -> X`` composed with a fixed chain ``X -> ... -> base``
    (e.g. ``odom -> base_footprint -> base_link``); empty if neither exists."""
    if base_frame in from_odom:
        return from_odom[base_frame]
    for child, samples in sorted(from_odom.items()):
        try:
            fixed = _chain(links, child, base_frame, Path())
        except BagError:
            continue
        out = []
        for t, x, y, yaw in samples:
            p = compose(Pose2D(x, y, yaw), fixed)
            out.append((t, p.x, p.y, p.theta))
        return out
    return []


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
