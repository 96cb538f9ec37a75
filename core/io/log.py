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

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import LogFormatError, OutputExistsError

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
    """Inverse of :func:`ranges_list`: millimetres -> metres, null -> inf."""
    return np.array([np.inf if v is None else v for v in values], dtype=np.float64) / RANGE_SCALE


class LogWriter:
    """Context manager writing a run log; refuses to clobber unless ``overwrite``.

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
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise OutputExistsError("exists", path=self.path)
        self.header = {
            "type": "header",
            "t": 0.0,
            "format": LOG_FORMAT,
            "version": LOG_VERSION,
            **header,
        }
        self._file: IO[str] | None = None

    def __enter__(self) -> LogWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w", encoding="utf-8", newline="\n")
        self.write_block([self.header])
        return self

    def write_block(self, records: list[dict[str, Any]]) -> None:
        """Write records as lines in one call, then flush."""
        if self._file is None:
            raise RuntimeError("LogWriter used outside its with-block")
        self._file.write("".join(dumps(r) for r in records))
        self._file.flush()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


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
                record = json.loads(raw)
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise LogFormatError(f"line {number}: not valid JSON", path=path) from None
            if not isinstance(record, dict) or "type" not in record or "t" not in record:
                raise LogFormatError(
                    f"line {number}: not a log record (needs 'type' and 't')", path=path
                )
            if number == 1:
                _check_header(record, path)
            elif record["type"] not in RECORD_TYPES or record["type"] == "header":
                raise LogFormatError(
                    f"line {number}: unexpected record type {record['type']!r}", path=path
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
    if not isinstance(version, int) or version > LOG_VERSION:
        raise LogFormatError(
            f"line 1: log schema version {version!r} is not supported "
            f"(this collabslam reads up to {LOG_VERSION})",
            path=path,
        )
    for key in ("robots", "lidar", "map"):
        if key not in record:
            raise LogFormatError(f"line 1: header has no {key!r}", path=path)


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
                f"line {tick_line}: tick record without robot poses", path=path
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
            except (KeyError, TypeError, ValueError):
                raise LogFormatError(
                    f"line {number}: scan record without robot and ranges_mm", path=path
                ) from None
    step = flush()
    if step is not None:
        yield step


def _triple(values: Any) -> tuple[float, float, float]:
    x, y, theta = (float(v) for v in values)
    return (x, y, theta)
