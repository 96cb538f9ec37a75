"""Laser scans with odometry from CARMEN logs (``.log``, ``.clf``, gzipped or not).

The CARMEN log format (CARMEN robot navigation toolkit, ``carmen/src/logger``; the format
of the Radish datasets such as Intel Research Lab and ACES) is one message per line, fields
separated by blanks, the last three fields ``timestamp host logger_timestamp``:

- ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta timestamp host logger_ts``
  (``RLASER`` the same for the rear laser): ``n`` readings over 180 degrees from -90
  degrees (step ``pi / n`` for even ``n``, ``pi / (n - 1)`` for odd ``n``: 180 readings
  end at +89 degrees, 181 at +90); ``odom_*`` is the robot's odometry at the scan. The
  laser sits ``robot_frontlaser_offset`` (``PARAM``, metres) ahead of the base
  (``robot_rearlaser_offset`` behind it, facing backwards, for ``RLASER``).
- ``ROBOTLASER1 type start_angle fov resolution max_range accuracy remission_mode n
  r_1 .. r_n m e_1 .. e_m laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
  forward_safety side_safety turn_axis timestamp host logger_ts`` (and ``ROBOTLASER2``):
  beam ``i`` at ``start_angle + i * resolution``; the odometry is ``robot_*`` and the
  laser's mounting is the laser pose relative to the robot pose.
- ``RAWLASER1 type start_angle fov resolution max_range accuracy remission_mode n
  r_1 .. r_n m e_1 .. e_m timestamp host logger_ts`` (``RAWLASER2..4``): no pose; the
  odometry is interpolated from the ``ODOM x y theta tv rv accel timestamp host
  logger_ts`` messages at the scan's timestamp.
- ``PARAM name value host timestamp``; comment lines start with ``#``; other messages
  (``NEFF``, ``TRUEPOS``, ``SYNC``, ...) are skipped.

No-return readings: a scan message's ``max_range`` (ROBOTLASER / RAWLASER) or, for
FLASER / RLASER, which carry none, the log's largest reading when at least
:data:`MIN_CLIP_BEAMS` beams read exactly it (SICK lasers report 81.83 m for no return;
some datasets clip at 50 m). Readings at or beyond it become ``inf``; readings ``<= 0``
become NaN (invalid). A malformed line is a :class:`CarmenError` naming the line.
"""

from __future__ import annotations

import gzip
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D, relative
from collabslam.io.scans import ScanLog, TimedScan

FloatArray = NDArray[np.float64]

#: Laser messages in the order they are picked when none is named.
LASER_MESSAGES = (
    "FLASER",
    "ROBOTLASER1",
    "RAWLASER1",
    "RLASER",
    "ROBOTLASER2",
    "RAWLASER2",
    "RAWLASER3",
    "RAWLASER4",
)
#: A FLASER log's largest reading counts as the no-return value if this many beams read it.
MIN_CLIP_BEAMS = 10


class CarmenError(CollabslamError):
    """A CARMEN log that cannot be read, has a malformed line, or has no laser records."""


@dataclass(frozen=True, slots=True)
class _Raw:
    """One laser record before the no-return value is known."""

    stamp: float
    odom: Pose2D | None  # None: interpolate from ODOM
    laser: Pose2D  # laser in the base frame
    readings: FloatArray
    angles: FloatArray
    max_range: float | None


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    try:
        if path.suffix.lower() == ".gz":
            with gzip.open(path, "rt", encoding="ascii", errors="replace") as fh:
                yield from enumerate(fh, start=1)
        else:
            with path.open("rt", encoding="ascii", errors="replace") as fh:
                yield from enumerate(fh, start=1)
    except FileNotFoundError:
        raise CarmenError("no such file", path=path) from None
    except (OSError, EOFError) as exc:
        raise CarmenError(f"cannot read the log ({exc})", path=path) from None


def _numbers(fields: list[str], count: int, where: str, path: Path) -> list[float]:
    if len(fields) < count:
        raise CarmenError(
            f"{where}: expected at least {count} fields, got {len(fields)}", path=path
        )
    try:
        values = [float(v) for v in fields[:count]]
    except ValueError:
        bad = next(v for v in fields[:count] if not _is_number(v))
        raise CarmenError(f"{where}: {bad!r} is not a number", path=path) from None
    if not all(math.isfinite(v) for v in values):
        raise CarmenError(f"{where}: non-finite value", path=path)
    return values


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _count(value: float, where: str, path: Path) -> int:
    if value != int(value) or value < 0 or value > 100_000:
        raise CarmenError(f"{where}: bad reading count {value:g}", path=path)
    return int(value)


def _flaser(fields: list[str], offset: float, rear: bool, where: str, path: Path) -> _Raw:
    n = _count(_numbers(fields, 1, where, path)[0], where, path)
    # n readings, 6 pose values, timestamp (host and logger timestamp follow)
    values = _numbers(fields, 1 + n + 7, where, path)
    readings = np.array(values[1 : 1 + n])
    odom = Pose2D(values[n + 4], values[n + 5], values[n + 6])
    step = math.pi / n if n % 2 == 0 else math.pi / max(n - 1, 1)
    angles = -0.5 * math.pi + step * np.arange(n, dtype=np.float64)
    laser = Pose2D(-offset, 0.0, math.pi) if rear else Pose2D(offset, 0.0, 0.0)
    return _Raw(values[n + 7], odom, laser, readings, angles, None)


def _laser_block(fields: list[str], where: str, path: Path) -> tuple[int, list[float]]:
    """Parse ``type start fov res max acc mode n r.. m e..``; returns (index after, values)."""
    head = _numbers(fields, 8, where, path)
    n = _count(head[7], where, path)
    with_ranges = _numbers(fields, 8 + n + 1, where, path)
    m = _count(with_ranges[8 + n], where, path)
    return 8 + n + 1 + m, with_ranges


def _rangefinder(values: list[float]) -> tuple[FloatArray, FloatArray, float]:
    n = int(values[7])
    readings = np.array(values[8 : 8 + n])
    angles = values[1] + values[3] * np.arange(n, dtype=np.float64)
    return readings, angles, values[4]


def _robotlaser(fields: list[str], where: str, path: Path) -> _Raw:
    after, values = _laser_block(fields, where, path)
    tail = _numbers(fields[after:], 12, where, path)
    readings, angles, max_range = _rangefinder(values)
    laser_world = Pose2D(tail[0], tail[1], tail[2])
    robot = Pose2D(tail[3], tail[4], tail[5])
    return _Raw(tail[11], robot, relative(robot, laser_world), readings, angles, max_range)


def _rawlaser(fields: list[str], offset: float, where: str, path: Path) -> _Raw:
    after, values = _laser_block(fields, where, path)
    stamp = _numbers(fields[after:], 1, where, path)[0]
    readings, angles, max_range = _rangefinder(values)
    return _Raw(stamp, None, Pose2D(offset, 0.0, 0.0), readings, angles, max_range)


def read_scans(
    path: str | Path, *, message: str | None = None, max_scans: int | None = None
) -> ScanLog:
    """Read a CARMEN log's laser scans with the robot's odometry at each scan.

    Parameters
    ----------
    path : ``.log`` / ``.clf`` file, or the same gzipped (``.gz``).
    message : the laser message to use (``FLASER``, ``ROBOTLASER1``, ...); None picks the
        first present in :data:`LASER_MESSAGES` order.
    max_scans : keep at most this many scans (the first ones).

    Returns
    -------
    ScanLog with ``topic`` the message name and ``laser_frame`` ``"laser"``.

    Raises
    ------
    CarmenError
        Unreadable file, a malformed line of a message that is read (the message names the
        line), no laser records (the message lists what the log holds), a RAWLASER log
        without ODOM to place its scans.
    """
    src = Path(path)
    if src.is_dir():
        raise CarmenError("is a folder, not a CARMEN log", path=src)
    wanted = None if message is None else message.upper()
    if wanted is not None and wanted not in LASER_MESSAGES:
        raise CarmenError(
            f"unknown laser message {message!r} (known: {', '.join(LASER_MESSAGES)})", path=src
        )
    params: dict[str, str] = {}
    counts: dict[str, int] = {}
    records: dict[str, list[_Raw]] = {}
    odom_rows: list[tuple[float, float, float, float]] = []
    for number, line in _lines(src):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        kind = fields[0].upper()
        counts[kind] = counts.get(kind, 0) + 1
        where = f"line {number} ({kind})"
        if kind == "PARAM":
            if len(fields) < 3:
                raise CarmenError(f"{where}: expected 'PARAM name value ...'", path=src)
            params[fields[1]] = fields[2]
            continue
        if kind == "ODOM":
            v = _numbers(fields[1:], 7, where, src)
            odom_rows.append((v[6], v[0], v[1], v[2]))
            continue
        if kind not in LASER_MESSAGES or (wanted is not None and kind != wanted):
            continue
        bucket = records.setdefault(kind, [])
        if max_scans is not None and len(bucket) >= max_scans:
            continue
        body = fields[1:]
        if kind in ("FLASER", "RLASER"):
            name = "robot_rearlaser_offset" if kind == "RLASER" else "robot_frontlaser_offset"
            bucket.append(_flaser(body, _offset(params, name, src), kind == "RLASER", where, src))
        elif kind.startswith("ROBOTLASER"):
            bucket.append(_robotlaser(body, where, src))
        else:
            offset = _offset(params, "robot_frontlaser_offset", src)
            bucket.append(_rawlaser(body, offset, where, src))
    present = (k for k in LASER_MESSAGES if k in records)
    chosen = wanted if wanted is not None else next(present, None)
    if chosen is None or not records.get(chosen):
        held = ", ".join(f"{n} {k}" for k, n in sorted(counts.items())) or "nothing"
        what = chosen if wanted is not None else " or ".join(LASER_MESSAGES[:3])
        raise CarmenError(f"no {what} laser records (the log holds: {held})", path=src)
    raws = records[chosen]
    return _assemble(src, chosen, raws, odom_rows)


def _offset(params: dict[str, str], name: str, path: Path) -> float:
    text = params.get(name, "0")
    try:
        value = float(text)
    except ValueError:
        raise CarmenError(f"PARAM {name}: {text!r} is not a number", path=path) from None
    return value if math.isfinite(value) else 0.0


def _assemble(
    src: Path, chosen: str, raws: list[_Raw], odom_rows: list[tuple[float, float, float, float]]
) -> ScanLog:
    if any(r.odom is None for r in raws):
        if not odom_rows:
            raise CarmenError(f"{chosen} records carry no pose and the log has no ODOM", path=src)
        table = np.array(sorted(odom_rows))
        yaw = np.unwrap(table[:, 3])
    clip = _clip_value(raws)
    scans: list[TimedScan] = []
    invalid = 0
    range_max = 0.0
    for raw in raws:
        limit = raw.max_range if raw.max_range is not None and raw.max_range > 0 else clip
        ranges = raw.readings.astype(np.float64, copy=True)
        bad = ~(ranges > 0)
        invalid += int(np.count_nonzero(bad))
        ranges[bad] = np.nan
        if limit is not None:
            with np.errstate(invalid="ignore"):
                ranges[ranges >= limit] = np.inf
            range_max = max(range_max, limit)
        else:
            finite = ranges[np.isfinite(ranges)]
            range_max = max(range_max, float(finite.max()) if finite.size else 0.0)
        odom = raw.odom
        if odom is None:
            t = raw.stamp
            odom = Pose2D(
                float(np.interp(t, table[:, 0], table[:, 1])),
                float(np.interp(t, table[:, 0], table[:, 2])),
                math.remainder(float(np.interp(t, table[:, 0], yaw)), 2 * math.pi),
            )
        # Angles stay in the laser frame; the ScanLog's laser_pose is the first record's
        # mounting (fixed on a robot, so every record of a log carries the same).
        scans.append(TimedScan(raw.stamp, odom, ranges, raw.angles))
    if not range_max > 0:
        raise CarmenError(f"{chosen} records have no positive reading", path=src)
    return ScanLog(
        path=src,
        topic=chosen,
        laser_frame="laser",
        laser_pose=raws[0].laser,
        range_max=range_max,
        scans=tuple(scans),
        dropped=0,
        invalid_beams=invalid,
    )


def _clip_value(raws: list[_Raw]) -> float | None:
    """FLASER's no-return value: the largest reading, if at least MIN_CLIP_BEAMS read it."""
    if all(r.max_range is not None for r in raws):
        return None
    flat = np.concatenate([r.readings for r in raws if r.max_range is None])
    flat = flat[np.isfinite(flat)]
    if flat.size == 0:
        return None
    top = float(flat.max())
    return top if np.count_nonzero(flat == top) >= MIN_CLIP_BEAMS and top > 0 else None
