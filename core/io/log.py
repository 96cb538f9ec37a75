"""JSON Lines run logs: a writer that keeps the file valid after every tick, and a reader
that reports the line number of anything wrong.

Schema ``collabslam-log`` version 1 (full description in docs/simulate.md). One JSON
object per line, each with ``"type"`` and ``"t"`` (simulated seconds):

- ``header`` (first line): ``format``, ``version``, ``scenario``, ``map``, ``robots``,
  ``lidar``;
- ``tick``: ``step`` and per robot ``true``, ``odom``, ``slam`` poses ``[x, y, theta]``
  (``slam`` null without SLAM) and the executed ``cmd`` ``[v, omega]``;
- ``scan``: ``robot`` and ``ranges_mm`` (integer millimetres; ``null`` = no return within
  range, the LaserScan ``inf``), beams as in the header's ``lidar``;
- ``detection``: one Algorithm 1 detection (the hints fields);
- ``summary`` (last line of a finished or interrupted run): ``ticks``, ``interrupted``.

Record types written by later parts of the project, accepted by the reader so that their
logs stay readable by every command (a command ignores the types it has no use for;
``collabslam render`` draws ``merge``): ``merge`` (a map merge event of collaborative
exploration: ``team``, ``robot``, ``pair``, ``old``, ``new``, ``omega``, ``source``,
``reason``) and the battle mode's ``shot``, ``hit`` and ``health``. Any other type is an
error (it would mean another schema).

The lines of one tick (tick, scans, detections) are written with a single ``write`` and a
flush, so a crash or Ctrl-C leaves a log that ends at the last full tick. Nothing from the
wall clock goes in: the same scenario and seed give a byte-identical log.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import LogFormatError, OutputError, shown
from collabslam.io.config import read_config
from collabslam.io.mapio import atomic_path
from collabslam.io.outputs import check_target
from collabslam.io.textio import json_loads
from collabslam.robot import MAX_BEAMS, MAX_RANGE_M

LOG_FORMAT = "collabslam-log"
LOG_VERSION = 1
#: Types written by the simulator itself.
CORE_RECORD_TYPES = ("header", "tick", "scan", "detection", "summary")
#: Types of later parts (collaborative exploration; the battle mode): readers accept them.
EXTENSION_RECORD_TYPES = ("merge", "shot", "hit", "health")
RECORD_TYPES = CORE_RECORD_TYPES + EXTENSION_RECORD_TYPES
#: Decimals kept in the log for poses: 1e-6 m / rad. Ranges are whole millimetres (a tenth
#: of the default range noise; integers also encode about 3x faster than floats).
POSE_DECIMALS = 6
RANGE_SCALE = 1000.0


#: One encoder for every line (``json.dumps`` with options builds a new one per call).
_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def dumps(record: dict[str, Any]) -> str:
    """One compact JSON line (no NaN/inf: JSON has none)."""
    return _ENCODER.encode(record) + "\n"


def pose_list(x: float, y: float, theta: float) -> list[float]:
    return [
        round(float(x), POSE_DECIMALS),
        round(float(y), POSE_DECIMALS),
        round(float(theta), POSE_DECIMALS),
    ]


def ranges_list(ranges: NDArray[np.float64]) -> list[int | None]:
    """(B,) ranges in metres -> JSON list of millimetres, no return (``inf``/``nan``) as null."""
    finite = np.isfinite(ranges)
    mm = np.rint(np.where(finite, ranges, 0.0) * RANGE_SCALE).astype(np.int64).tolist()
    if finite.all():
        return mm
    return [v if ok else None for v, ok in zip(mm, finite.tolist(), strict=True)]


def ranges_array(values: list[int | None]) -> NDArray[np.float64]:
    """Inverse of :func:`ranges_list`: millimetres -> metres, null -> inf.

    Raises
    ------
    ValueError
        For anything but a list of non-negative integers and nulls.
    """
    if not isinstance(values, list):
        raise ValueError("ranges_mm must be a list")
    out = np.empty(len(values), dtype=np.float64)
    for k, v in enumerate(values):
        if v is None:
            out[k] = np.inf
        elif isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**53:
            out[k] = v
        else:
            raise ValueError(f"ranges_mm[{k}] must be a whole number of millimetres or null")
    return out / RANGE_SCALE


class LogWriter:
    """Context manager writing a run log; refuses to clobber unless ``overwrite``.

    The header is written to a temporary file beside the log, which is renamed into place
    once the header is on disk: a log file never exists without its header (a crash while
    starting leaves the previous file, or none, instead of a 0-byte log that blocks a rerun).
    Every block is written in one go; if a write fails (a full disk), the file is cut back
    to the last complete block, so it stays valid, and the error is an
    :class:`~collabslam.errors.OutputError`.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "log.jsonl"
    >>> with LogWriter(p, {"scenario": {}, "robots": [], "lidar": {}, "map": {}}) as log:
    ...     log.write_block([{"type": "tick", "t": 0.1, "step": 1, "robots": {}}])
    >>> [r["type"] for r in read_records(p)]
    ['header', 'tick']
    """

    def __init__(
        self, path: str | Path, header: dict[str, Any], *, overwrite: bool = False
    ) -> None:
        self.path = check_target(path, overwrite=overwrite)
        self.header = {
            "type": "header",
            "t": 0.0,
            "format": LOG_FORMAT,
            "version": LOG_VERSION,
            **header,
        }
        self._fd: int | None = None
        self._good = 0  # bytes of complete blocks

    def __enter__(self) -> LogWriter:
        header = dumps(self.header).encode("utf-8")
        with atomic_path(self.path) as tmp:
            fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC)
            try:
                self._write_all(fd, header, tmp)
            except BaseException:
                os.close(fd)
                raise
        self._fd, self._good = fd, len(header)
        return self

    def _write_all(self, fd: int, data: bytes, where: Path) -> None:
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(fd, view) :]
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(fd, self._good)
            raise OutputError(
                f"cannot write the log ({exc.strerror or exc}); it ends at the last complete tick",
                path=self.path if where != self.path else where,
            ) from None

    def write_block(self, records: list[dict[str, Any]]) -> None:
        """Write records as lines in one call (unbuffered: on disk when this returns)."""
        if self._fd is None:
            raise RuntimeError("LogWriter used outside its with-block")
        data = "".join(dumps(r) for r in records).encode("utf-8")
        self._write_all(self._fd, data, self.path)
        self._good += len(data)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class TruncatedLogError(LogFormatError):
    """The log's last line was cut off mid-way (a run killed while writing); every record
    before it was read. ``line`` is its number."""

    def __init__(self, message: str, *, path: str | Path, line: int) -> None:
        super().__init__(message, path=path)
        self.line = line


def read_records(path: str | Path) -> Iterator[dict[str, Any]]:
    """Yield every record of a log, checking each line.

    Raises
    ------
    LogFormatError
        Naming the file and line number: not JSON, not an object, no ``type``/``t``, a
        first line that is not a collabslam log header, or a newer schema version.
    TruncatedLogError
        (a LogFormatError) for a last line cut off mid-way, after the lines before it were
        yielded, so a reader that can use a partial log catches it and keeps them.
    """
    path = Path(path)
    try:
        handle = path.open("rb")
    except FileNotFoundError:
        raise LogFormatError("log file not found", path=path) from None
    except OSError as exc:
        raise LogFormatError(f"cannot read log ({exc.strerror})", path=path) from None
    with handle:
        number = 0
        for number, raw in enumerate(handle, start=1):  # noqa: B007 - used after the loop
            if not raw.endswith(b"\n"):
                raise TruncatedLogError(
                    f"line {number}: truncated mid-line (no newline at the end of the file)",
                    path=path,
                    line=number,
                )
            try:
                record = json_loads(raw)
            except (ValueError, RecursionError):  # JSONDecodeError, UnicodeDecodeError
                raise LogFormatError(f"line {number}: not valid JSON", path=path) from None
            if not isinstance(record, dict) or "type" not in record or "t" not in record:
                raise LogFormatError(
                    f"line {number}: not a log record (needs 'type' and 't')", path=path
                )
            if number == 1:
                _check_header(record, path)
            elif record["type"] not in RECORD_TYPES or record["type"] == "header":
                raise LogFormatError(
                    f"line {number}: unexpected record type {shown(record['type'])}", path=path
                )
            yield record
        if number == 0:
            raise LogFormatError("empty file (not a collabslam log)", path=path)


def _check_header(record: dict[str, Any], path: Path) -> None:
    if record.get("type") != "header" or record.get("format") != LOG_FORMAT:
        raise LogFormatError(
            f"line 1: not a collabslam log (expected a header with format {LOG_FORMAT!r})",
            path=path,
        )
    version = record.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= LOG_VERSION:
        raise LogFormatError(
            f"line 1: log schema version {shown(version)} is not supported "
            f"(this collabslam reads versions 1 to {LOG_VERSION})",
            path=path,
        )
    for key in ("robots", "lidar", "map"):
        if key not in record:
            raise LogFormatError(f"line 1: header has no {key!r}", path=path)


@dataclass(frozen=True, slots=True)
class HeaderMap:
    """The header's ``map``: the simulator's map (frame and size)."""

    path: str = ""
    resolution: float = field(default=0.05, metadata={"ge": 1e-4, "le": 1e3})
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    width: int = field(default=1, metadata={"ge": 1, "le": 2**28})
    height: int = field(default=1, metadata={"ge": 1, "le": 2**28})
    unknown_is_free: bool = False


@dataclass(frozen=True, slots=True)
class HeaderRobot:
    """One robot of the header: name, team, disc radius, detector, true start pose."""

    name: str
    radius: float = field(metadata={"gt": 0.0, "le": 100.0})
    team: str = "0"
    detector: bool = True
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class HeaderLidar:
    """The header's ``lidar`` (:class:`collabslam.robot.LidarConfig` plus its beam angles)."""

    beams: int = field(metadata={"ge": 1, "le": MAX_BEAMS})
    fov_deg: float = field(metadata={"gt": 0.0, "le": 360.0})
    max_range: float = field(metadata={"gt": 0.0, "le": MAX_RANGE_M})
    angle_min: float = field(metadata={"ge": -10.0, "le": 10.0})
    angle_increment: float = field(metadata={"ge": 0.0, "le": 10.0})
    range_std: float = field(default=0.0, metadata={"ge": 0.0})
    rate_hz: float = field(default=10.0, metadata={"gt": 0.0})
    mount_x: float = field(default=0.0, metadata={"ge": -100.0, "le": 100.0})

    def __post_init__(self) -> None:
        if self.beams > 1 and not 1e-6 <= self.angle_increment <= 2 * math.pi / (self.beams - 1):
            raise ValueError(
                f"angle_increment must be 1e-06 to 2 pi / (beams - 1) rad with {self.beams} "
                f"beams, got {self.angle_increment:g}"
            )


@dataclass(frozen=True, slots=True)
class HeaderNoise:
    """The scenario's ``detection`` noise as the header records it."""

    range_std: float = field(default=0.02, metadata={"ge": 0.0})
    bearing_std: float = field(default=0.01, metadata={"ge": 0.0})


@dataclass(frozen=True, slots=True)
class Header:
    """A log header, checked like a scenario (:func:`parse_header`)."""

    map: HeaderMap
    robots: tuple[HeaderRobot, ...]
    lidar: HeaderLidar
    scenario: Mapping[str, Any] = field(default_factory=dict)
    dt: float = field(default=0.1, metadata={"gt": 0.0})
    seed: int = field(default=0, metadata={"ge": 0})

    @property
    def detection(self) -> HeaderNoise:
        """The logged run's detection noise (defaults if the scenario has none)."""
        return read_config(
            HeaderNoise,
            self.scenario.get("detection") or {},
            where="header.scenario.detection",
            error=LogFormatError,
            ignore_unknown=True,
        )


def parse_header(record: Mapping[str, Any], path: str | Path | None = None) -> Header:
    """Check a log's header record like a scenario: every value the offline tools use has
    its type and bounds (a robot needs a name and a radius; names differ; the LIDAR's beams,
    angles and range are sensible). Keys a later writer adds are ignored.

    Raises
    ------
    LogFormatError
        ``log.jsonl: header.lidar.beams: must be >= 1, got -5``.
    """
    header = read_config(
        Header, record, where="header", source=path, error=LogFormatError, ignore_unknown=True
    )
    header.detection  # noqa: B018 - checked now, not when first used
    names = [r.name for r in header.robots]
    if not names:
        raise LogFormatError("must list at least one robot", path=path, key="header.robots")
    if len(set(names)) != len(names) or not all(names):
        raise LogFormatError(
            f"robot names must be non-empty and differ, got {shown(names)}",
            path=path,
            key="header.robots",
        )
    return header


def read_log_header(path: str | Path) -> Header:
    """The first line of a log, checked (:func:`parse_header`)."""
    return parse_header(read_header(path), path)


def log_end(path: str | Path) -> dict[str, Any] | None:
    """The log's ``summary`` record if it ends with one (a finished or interrupted run),
    else None (the run was killed, crashed, or is still running)."""
    with Path(path).open("rb") as handle:
        handle.seek(0, 2)
        size = handle.tell()
        handle.seek(max(0, size - 4096))
        tail = handle.read()
    lines = tail.rstrip(b"\n").rsplit(b"\n", 1)
    if not tail.endswith(b"\n") or not lines[-1]:
        return None
    try:
        record = json_loads(lines[-1])
    except (ValueError, RecursionError):
        return None
    if isinstance(record, dict) and record.get("type") == "summary":
        return record
    return None


@dataclass(frozen=True, slots=True)
class ScanStep:
    """What offline detection needs at one scan: time, true poses of all robots, the scans
    that were logged then, and each robot's own pose estimate (SLAM, else odometry)."""

    t: float
    true: dict[str, tuple[float, float, float]]
    own: dict[str, tuple[float, float, float]]
    scans: dict[str, NDArray[np.float64]]


def read_header(path: str | Path) -> dict[str, Any]:
    """The first line of a log, checked."""
    return next(read_records(path))


def scan_steps(path: str | Path) -> Iterator[ScanStep]:
    """Group a log's scans with the tick they belong to (the tick line comes first)."""
    current: dict[str, Any] | None = None
    tick_line = 0
    scans: dict[str, NDArray[np.float64]] = {}

    def flush() -> ScanStep | None:
        if current is None or not scans:
            return None
        try:
            robots = current["robots"]
            return ScanStep(
                t=float(current["t"]),
                true={n: _triple(r["true"]) for n, r in robots.items()},
                own={
                    n: _triple(r["slam"] if r.get("slam") is not None else r["odom"])
                    for n, r in robots.items()
                },
                scans=dict(scans),
            )
        except (KeyError, TypeError, ValueError, AttributeError):
            raise LogFormatError(
                f"line {tick_line}: tick record without valid robot poses", path=path
            ) from None

    for number, record in enumerate(read_records(path), start=1):
        kind = record["type"]
        if kind == "tick":
            step = flush()
            if step is not None:
                yield step
            current, scans, tick_line = record, {}, number
        elif kind == "scan" and current is not None:
            try:
                scans[str(record["robot"])] = ranges_array(record["ranges_mm"])
            except (KeyError, TypeError, ValueError) as exc:
                raise LogFormatError(
                    f"line {number}: scan record without valid robot and ranges_mm ({exc})",
                    path=path,
                ) from None
    step = flush()
    if step is not None:
        yield step


def _triple(values: Any) -> tuple[float, float, float]:
    """A logged pose ``[x, y, theta]``: three finite numbers (ValueError otherwise)."""
    if not isinstance(values, list) or len(values) != 3:
        raise ValueError("a pose must be [x, y, theta]")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        raise ValueError("a pose must hold numbers")
    x, y, theta = (float(v) for v in values)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
        raise ValueError("a pose must be finite")
    return (x, y, theta)
