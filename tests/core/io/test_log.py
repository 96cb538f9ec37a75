"""JSON Lines log: round trip, null ranges, and every malformed-log error with its line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import LogFormatError, OutputExistsError
from collabslam.io import log

HEADER = {"robots": [{"name": "a"}], "lidar": {"beams": 3}, "map": {"resolution": 0.05}}


def write(path: Path) -> None:
    with log.LogWriter(path, HEADER) as w:
        w.write_block(
            [
                {
                    "type": "tick",
                    "t": 0.1,
                    "step": 1,
                    "robots": {"a": {"true": [1, 2, 0], "odom": [0, 0, 0], "slam": None}},
                },
                {
                    "type": "scan",
                    "t": 0.1,
                    "robot": "a",
                    "ranges_mm": log.ranges_list(np.array([1.0, np.inf, 2.5])),
                },
            ]
        )
        w.write_block([{"type": "summary", "t": 0.1, "ticks": 1, "interrupted": False}])


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    write(path)
    records = list(log.read_records(path))
    assert [r["type"] for r in records] == ["header", "tick", "scan", "summary"]
    assert records[0]["format"] == log.LOG_FORMAT and records[0]["version"] == log.LOG_VERSION
    assert records[2]["ranges_mm"] == [1000, None, 2500]
    (step,) = log.scan_steps(path)
    assert step.true == {"a": (1.0, 2.0, 0.0)} and step.own == {"a": (0.0, 0.0, 0.0)}
    assert np.array_equal(step.scans["a"], [1.0, np.inf, 2.5])


def test_writer_refuses_to_clobber(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    write(path)
    with pytest.raises(OutputExistsError):
        log.LogWriter(path, HEADER)


def lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True)


def test_truncated_mid_line_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    write(path)
    data = lines(path)
    path.write_bytes(b"".join(data[:2]) + data[2][:20])
    with pytest.raises(LogFormatError, match=r"log\.jsonl: line 3: truncated mid-line"):
        list(log.read_records(path))


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d[:1] + [b"{not json\n"] + d[2:], "line 2: not valid JSON"),
        (lambda d: d[:1] + [b"[1, 2]\n"] + d[2:], "line 2: not a log record"),
        (lambda d: d[:1] + [b'{"type": "tick"}\n'] + d[2:], "line 2: not a log record"),
        (lambda d: d[:2] + [b'{"type": "weird", "t": 0}\n'], "line 3: unexpected record type"),
        (lambda d: [b'{"type": "tick", "t": 0}\n'] + d[1:], "line 1: not a collabslam log"),
        (lambda d: [d[0].replace(b'"version":1', b'"version":99')] + d[1:], "version 99"),
        (lambda d: [], "empty file"),
    ],
)
def test_malformed_logs(tmp_path: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "log.jsonl"
    write(path)
    path.write_bytes(b"".join(mutate(lines(path))))
    with pytest.raises(LogFormatError, match=message):
        list(log.read_records(path))


def test_missing_log(tmp_path: Path) -> None:
    with pytest.raises(LogFormatError, match="not found"):
        list(log.read_records(tmp_path / "none.jsonl"))


def test_tick_without_poses_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    with log.LogWriter(path, HEADER) as w:
        w.write_block(
            [
                {"type": "tick", "t": 0.1, "robots": {"a": {}}},
                {"type": "scan", "t": 0.1, "robot": "a", "ranges_mm": [1, 2, 3]},
            ]
        )
    with pytest.raises(LogFormatError, match="line 2: tick record without valid robot poses"):
        list(log.scan_steps(path))


def test_records_of_later_parts_are_read(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    write(path)
    extra = [
        b'{"type": "merge", "t": 0.1, "team": "t", "pair": ["a", "b"], "new": null}\n',
        b'{"type": "shot", "t": 0.1}\n{"type": "hit", "t": 0.1}\n{"type": "health", "t": 0.1}\n',
    ]
    path.write_bytes(b"".join(lines(path)[:-1] + extra + lines(path)[-1:]))
    kinds = [r["type"] for r in log.read_records(path)]
    assert kinds[3:7] == ["merge", "shot", "hit", "health"]
    assert [s.t for s in log.scan_steps(path)] == [0.1]  # scan steps skip them


def test_cut_last_line_is_a_truncated_log_error_after_the_full_lines(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    write(path)
    data = lines(path)
    path.write_bytes(b"".join(data[:3]) + data[3][:10])
    seen = []
    with pytest.raises(log.TruncatedLogError) as info:
        for record in log.read_records(path):
            seen.append(record["type"])
    assert seen == ["header", "tick", "scan"] and info.value.line == 4
    assert isinstance(info.value, LogFormatError)
