"""Laser scans with odometry from any recorded source, through one function.

:func:`read_scans` picks the reader by the path: CARMEN logs (``.log``, ``.clf``, either
gzipped as ``.gz``) go to :mod:`collabslam.io.carmen`; ROS 1 ``.bag`` files and ROS 2 bag
folders go to :mod:`collabslam.io.bag`. Both return a :class:`ScanLog` of
:class:`TimedScan` records (``collabslam.io.bag.BagScans`` / ``BagScan`` are the same
classes under their old names).

Range conventions (REP 117, shared by both readers): NaN is an invalid reading (ignored),
``inf`` is "no return" (free space along the beam, no wall).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D

FloatArray = NDArray[np.float64]

#: File endings read as CARMEN logs (case-insensitive; ``.gz`` of any of them too).
CARMEN_SUFFIXES = (".log", ".clf", ".carmen")


@dataclass(frozen=True, slots=True)
class TimedScan:
    """One scan with the odometry pose of the base at its stamp.

    stamp : seconds. odom : base pose in the odometry frame.
    ranges : (B,) metres; NaN invalid, inf no return. angles : (B,) radians, laser frame.
    """

    stamp: float
    odom: Pose2D
    ranges: FloatArray
    angles: FloatArray


@dataclass(frozen=True, slots=True)
class ScanLog:
    """Everything a SLAM run needs from a recording (a bag or a CARMEN log).

    path : the file read. topic : the scan topic (bags) or message type (CARMEN, e.g.
    ``FLASER``). laser_frame : the scan's frame name (CARMEN: ``laser``).
    laser_pose : pose of the laser in the base frame. range_max : the sensor's range
    limit (metres; readings beyond it are ``inf`` in ``ranges``). scans : the records in
    time order. dropped : scans left out (bags: no odometry at their stamp).
    invalid_beams : beams marked NaN over all kept scans.
    """

    path: Path
    topic: str
    laser_frame: str
    laser_pose: Pose2D
    range_max: float
    scans: tuple[TimedScan, ...]
    dropped: int
    invalid_beams: int

    @property
    def duration(self) -> float:
        """Seconds from the first to the last kept scan."""
        return self.scans[-1].stamp - self.scans[0].stamp if self.scans else 0.0


def is_carmen(path: str | Path) -> bool:
    """Whether ``path`` names a CARMEN log (by its ending: .log, .clf, .carmen, or .gz)."""
    suffixes = [s.lower() for s in Path(path).suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
        if not suffixes:
            return True  # a bare .gz: only CARMEN logs are read gzipped
    return bool(suffixes) and suffixes[-1] in CARMEN_SUFFIXES


def read_scans(
    path: str | Path,
    *,
    scan_topic: str | None = None,
    odom_frame: str = "odom",
    base_frame: str = "base_link",
    max_scans: int | None = None,
    deskew: bool = False,
) -> ScanLog:
    """Read scans and odometry from a CARMEN log or a ROS bag (chosen by the path).

    Parameters
    ----------
    path : ``*.log``, ``*.clf`` (optionally ``.gz``): CARMEN; anything else: a ROS 1
        ``.bag`` file or a ROS 2 bag folder.
    scan_topic : bags: the LaserScan topic; CARMEN: the laser message (``FLASER``,
        ``ROBOTLASER1``, ...). None picks the only one (CARMEN: the first present of
        ``FLASER``, ``ROBOTLASER1``).
    odom_frame, base_frame, deskew : bags only (see :func:`collabslam.io.bag.read_scans`).
    max_scans : keep at most this many scans (the first ones).

    Raises
    ------
    collabslam.errors.BagError, collabslam.io.carmen.CarmenError
        The source cannot be read or has no usable scans (one line naming the file).
    """
    if is_carmen(path):
        from collabslam.io import carmen

        return carmen.read_scans(path, message=scan_topic, max_scans=max_scans)
    from collabslam.io import bag

    return bag.read_scans(
        path,
        scan_topic=scan_topic,
        odom_frame=odom_frame,
        base_frame=base_frame,
        max_scans=max_scans,
        deskew=deskew,
    )


def write_tum(
    path: str | Path,
    stamps: FloatArray,
    poses: FloatArray,
    *,
    overwrite: bool = False,
) -> Path:
    """Write a trajectory as TUM text: ``t x y z qx qy qz qw`` per line (z = 0, yaw only).

    stamps : (N,) seconds; poses : (N, 3) x m, y m, theta rad. Written atomically (temp
    file in the same folder, then renamed); an existing file is refused unless
    ``overwrite``.
    """
    from collabslam.errors import OutputExistsError
    from collabslam.io.mapio import write_bytes_atomic

    target = Path(path)
    if not overwrite and target.exists():
        raise OutputExistsError("exists", path=target)
    write_bytes_atomic(target, encode_tum(stamps, poses))
    return target


def encode_tum(stamps: FloatArray, poses: FloatArray) -> bytes:
    """The TUM text of a trajectory (see :func:`write_tum`) as bytes."""
    t = np.asarray(stamps, dtype=np.float64).ravel()
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if t.shape[0] != p.shape[0]:
        raise ValueError(f"{t.shape[0]} stamps for {p.shape[0]} poses")
    half = 0.5 * p[:, 2]
    lines = ["# t x y z qx qy qz qw\n"]
    lines += [
        f"{ti:.6f} {x:.6f} {y:.6f} 0 0 0 {qz:.9f} {qw:.9f}\n"
        for ti, x, y, qz, qw in zip(t, p[:, 0], p[:, 1], np.sin(half), np.cos(half), strict=True)
    ]
    return "".join(lines).encode("ascii")


def read_tum(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """Read a TUM trajectory: (N,) stamps and (N, 3) poses (x, y, yaw from the quaternion).

    Lines starting with ``#`` and blank lines are skipped. Raises
    :class:`~collabslam.errors.LogFormatError` naming the line for a malformed line.
    """
    from collabslam.errors import LogFormatError

    src = Path(path)
    try:
        text = src.read_text(encoding="utf-8")
    except OSError as exc:
        raise LogFormatError(f"cannot read ({exc.strerror})", path=src) from None
    rows: list[list[float]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        try:
            values = [float(v) for v in fields]
        except ValueError:
            values = []
        if len(values) != 8:
            raise LogFormatError(
                f"line {number}: expected 't x y z qx qy qz qw' (8 numbers)", path=src
            )
        rows.append(values)
    if not rows:
        raise LogFormatError("no poses", path=src)
    a = np.array(rows)
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return a[:, 0].copy(), np.column_stack((a[:, 1], a[:, 2], yaw))
