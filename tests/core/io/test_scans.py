"""The scans dispatcher (CARMEN or bag by the path) and TUM trajectories."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import BagError, LogFormatError, OutputExistsError
from collabslam.io.scans import is_carmen, read_scans, read_tum, write_tum


@pytest.mark.parametrize(
    ("name", "carmen"),
    [("a.log", True), ("a.CLF", True), ("a.log.gz", True), ("a.gz", True),
     ("a.carmen", True), ("a.bag", False), ("rosbag2_folder", False), ("a.db3", False)],
)  # fmt: skip
def test_the_reader_is_chosen_by_the_ending(name: str, carmen: bool) -> None:
    assert is_carmen(name) is carmen


def test_read_scans_dispatches(tmp_path: Path) -> None:
    log = tmp_path / "a.log"
    log.write_text("FLASER 3 1 2 3 0 0 0 0 0 0 1.0 h 1.0\n")
    assert read_scans(log).topic == "FLASER"
    not_bag = tmp_path / "a.bag"
    not_bag.write_bytes(b"not a bag")
    with pytest.raises(BagError):
        read_scans(not_bag)


def test_tum_round_trip_and_quaternions(tmp_path: Path) -> None:
    stamps = np.array([0.5, 1.0, 2.25])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, math.pi / 2], [3.0, 4.0, -3.0]])
    path = write_tum(tmp_path / "t.tum", stamps, poses)
    lines = path.read_text().splitlines()
    assert lines[0].startswith("#") and len(lines) == 4
    fields = [float(v) for v in lines[2].split()]
    # t x y z qx qy qz qw: yaw 90 degrees is qz = qw = sqrt(1/2)
    assert fields == pytest.approx([1.0, 1.0, -2.0, 0, 0, 0, math.sqrt(0.5), math.sqrt(0.5)])
    t, p = read_tum(path)
    assert t == pytest.approx(stamps) and p == pytest.approx(poses, abs=1e-6)


def test_tum_refuses_an_existing_file_and_bad_shapes(tmp_path: Path) -> None:
    path = tmp_path / "t.tum"
    path.write_text("keep\n")
    with pytest.raises(OutputExistsError, match="t.tum: exists$"):
        write_tum(path, np.zeros(1), np.zeros((1, 3)))
    assert path.read_text() == "keep\n"
    write_tum(path, np.zeros(1), np.zeros((1, 3)), overwrite=True)
    assert len(path.read_text().splitlines()) == 2
    with pytest.raises(ValueError, match="2 stamps for 1 poses"):
        write_tum(path, np.zeros(2), np.zeros((1, 3)), overwrite=True)


def test_read_tum_names_a_bad_line(tmp_path: Path) -> None:
    path = tmp_path / "t.tum"
    path.write_text("# header\n0 0 0 0 0 0 0 1\n1 2 3\n")
    with pytest.raises(LogFormatError, match=r"t\.tum: line 3: expected 't x y z qx qy qz qw'"):
        read_tum(path)
    path.write_text("# nothing\n")
    with pytest.raises(LogFormatError, match="no poses"):
        read_tum(path)
