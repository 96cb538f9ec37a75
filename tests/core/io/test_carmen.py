"""CARMEN logs: every laser message we read, the no-return value, and the bad-input cases."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.io.carmen import CarmenError, read_scans
from tests.conftest import SHARED

DATASETS = SHARED / "datasets"


def flaser(ranges: list[float], odom: tuple[float, float, float], t: float) -> str:
    body = " ".join(f"{r:g}" for r in ranges)
    x, y, th = odom
    return f"FLASER {len(ranges)} {body} {x} {y} {th} {x} {y} {th} {t} host {t}\n"


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_flaser_angles_offset_odometry_and_no_return(tmp_path: Path) -> None:
    ranges = [1.0] * 170 + [81.83] * 10  # ten beams at the log's maximum: no return
    text = "# a comment\nPARAM robot_frontlaser_offset 0.2 host 0\n"
    text += flaser(ranges, (1.0, 2.0, 0.5), 10.0) + flaser([0.0] + ranges[1:], (1.5, 2, 0.5), 11)
    log = read_scans(write(tmp_path / "a.log", text))
    assert log.topic == "FLASER" and len(log.scans) == 2
    assert log.laser_pose.x == pytest.approx(0.2) and log.laser_pose.theta == 0.0
    first = log.scans[0]
    assert first.stamp == 10.0 and first.odom.as_array() == pytest.approx([1.0, 2.0, 0.5])
    # 180 readings over 180 degrees: from -90 in steps of one degree (the last at +89)
    assert first.angles[0] == pytest.approx(-math.pi / 2)
    assert np.diff(first.angles) == pytest.approx(np.full(179, math.pi / 180))
    assert np.isinf(first.ranges[170:]).all() and (first.ranges[:170] == 1.0).all()
    assert log.range_max == pytest.approx(81.83)
    assert math.isnan(log.scans[1].ranges[0]) and log.invalid_beams == 1


def test_flaser_without_a_clipped_maximum_keeps_every_reading(tmp_path: Path) -> None:
    log = read_scans(write(tmp_path / "a.log", flaser([1.0, 2.0, 3.0], (0, 0, 0), 1.0)))
    assert log.scans[0].ranges.tolist() == [1.0, 2.0, 3.0] and log.range_max == 3.0
    # odd count: the readings span exactly 180 degrees
    assert log.scans[0].angles[-1] == pytest.approx(math.pi / 2)


def test_robotlaser_mounting_and_max_range(tmp_path: Path) -> None:
    # robot at (1, 1, 90 deg); laser 0.3 m ahead of it: at (1, 1.3, 90 deg) in the world
    r = [2.0, 4.0, 8.0]
    line = (
        f"ROBOTLASER1 0 -1.5 3.0 1.0 8.0 0.01 0 3 {' '.join(map(str, r))} 0 "
        f"1 1.3 {math.pi / 2} 1 1 {math.pi / 2} 0 0 0.5 0.5 0.1 5.0 host 5.0\n"
    )
    log = read_scans(write(tmp_path / "r.clf", line))
    assert log.topic == "ROBOTLASER1"
    assert log.laser_pose.as_array() == pytest.approx([0.3, 0.0, 0.0])
    scan = log.scans[0]
    assert scan.angles == pytest.approx([-1.5, -0.5, 0.5])
    assert scan.ranges[:2].tolist() == [2.0, 4.0] and np.isinf(scan.ranges[2])  # 8 = max
    assert scan.odom.as_array() == pytest.approx([1.0, 1.0, math.pi / 2])


def test_rawlaser_odometry_is_interpolated_from_odom_lines(tmp_path: Path) -> None:
    text = (
        "ODOM 0 0 0 0 0 0 1.0 h 1.0\n"
        "RAWLASER1 0 -1 2 1 5 0.01 0 3 1 2 3 0 1.5 h 1.5\n"
        "ODOM 1 2 0.2 0 0 0 2.0 h 2.0\n"
    )
    log = read_scans(write(tmp_path / "raw.log", text))
    assert log.scans[0].odom.as_array() == pytest.approx([0.5, 1.0, 0.1])


def test_gzipped_log_and_message_choice(tmp_path: Path) -> None:
    text = flaser([1.0] * 4, (0, 0, 0), 1.0) + "RLASER 4 2 2 2 2 0 0 0 0 0 0 1.0 h 1.0\n"
    path = tmp_path / "a.log.gz"
    with gzip.open(path, "wt") as fh:
        fh.write(text)
    assert read_scans(path).topic == "FLASER"
    rear = read_scans(path, message="rlaser")
    assert rear.topic == "RLASER" and rear.laser_pose.theta == pytest.approx(math.pi)
    assert len(read_scans(path, max_scans=1).scans) == 1


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("ODOM 0 0 0 0 0 0 1 h 1\nFLASER 3 1 2 x 0 0 0 0 0 0 1 h 1\n", "line 2 (FLASER): 'x'"),
        ("FLASER 3 1 2 3 0 0\n", "line 1 (FLASER): expected at least 11 fields, got 6"),
        ("FLASER 2.5 1 2\n", "line 1 (FLASER): bad reading count 2.5"),
        ("ODOM 0 0 nan 0 0 0 1 h 1\n", "line 1 (ODOM): non-finite value"),
        ("PARAM x\n", "line 1 (PARAM): expected 'PARAM name value ...'"),
    ],
)
def test_a_malformed_line_is_named(tmp_path: Path, text: str, expected: str) -> None:
    path = write(tmp_path / "bad.log", text)
    with pytest.raises(CarmenError, match="^" + str(path).replace(".", r"\.")) as err:
        read_scans(path)
    assert expected in str(err.value)


def test_a_log_without_laser_records_says_what_it_holds(tmp_path: Path) -> None:
    path = write(tmp_path / "odom.log", "ODOM 0 0 0 0 0 0 1 h 1\nODOM 1 0 0 0 0 0 2 h 2\n")
    with pytest.raises(CarmenError, match="no FLASER or ROBOTLASER1 or RAWLASER1 laser records"
                       r" \(the log holds: 2 ODOM\)"):  # fmt: skip
        read_scans(path)
    with pytest.raises(CarmenError, match="no RLASER laser records"):
        read_scans(write(tmp_path / "f.log", flaser([1.0], (0, 0, 0), 1)), message="RLASER")
    with pytest.raises(CarmenError, match="unknown laser message 'LIDAR'"):
        read_scans(path, message="LIDAR")


def test_rawlaser_without_odom_and_unreadable_files(tmp_path: Path) -> None:
    raw = write(tmp_path / "raw.log", "RAWLASER1 0 -1 2 1 5 0.01 0 3 1 2 3 0 1.5 h 1.5\n")
    with pytest.raises(CarmenError, match="carry no pose and the log has no ODOM"):
        read_scans(raw)
    with pytest.raises(CarmenError, match="no such file"):
        read_scans(tmp_path / "missing.log")
    (tmp_path / "dir.log").mkdir()
    with pytest.raises(CarmenError, match="is a folder"):
        read_scans(tmp_path / "dir.log")
    broken = tmp_path / "broken.log.gz"
    broken.write_bytes(b"\x1f\x8b\x08\x00garbage")
    with pytest.raises(CarmenError, match="cannot read the log"):
        read_scans(broken)


def test_the_intel_log() -> None:
    path = DATASETS / "intel-corrected.log.gz"
    if not path.exists():
        pytest.skip(f"{path} not present (the datasets live in ../shared, see README)")
    log = read_scans(path)
    assert len(log.scans) == 910 and log.topic == "FLASER"
    assert all(s.ranges.shape == (180,) for s in log.scans)
    assert log.range_max == pytest.approx(81.83)
    stamps = np.array([s.stamp for s in log.scans])
    # the log's own stamps step back four times, by less than a second
    back = np.diff(stamps)[np.diff(stamps) < 0]
    assert back.size == 4 and back.min() > -1.0
    assert log.duration == pytest.approx(2651, abs=5)
