"""Laser records from bags with automatic topic / frame choice; TUM trajectories."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import BagError, RenderError
from collabslam.geometry import Pose2D
from collabslam.render import sources
from collabslam.render.sources import SourceOptions
from tests.helpers.bags import BagSpec, write_bag


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_names_found_automatically(tmp_path: Path, ros1: bool) -> None:
    bag = write_bag(tmp_path, BagSpec(), ros1=ros1)
    choice = sources.choose_bag_names(bag, SourceOptions())
    assert (choice.topic, choice.odom_frame, choice.base_frame, choice.laser_frame) == (
        "/scan", "odom", "base_link", "laser")  # fmt: skip
    assert any("only LaserScan topic" in n for n in choice.notes)
    assert any("odom -> base_link -> mount -> laser" in n for n in choice.notes)
    loaded = sources.read_records(bag, SourceOptions())
    assert len(loaded.records.scans) == 3 and loaded.chosen == choice.notes
    # the laser sits 0.2 m ahead of the base (two links), found through the chain
    assert loaded.records.laser_pose.x == pytest.approx(0.2)


def test_base_below_odom_and_given_names_kept(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(odom_child="/base_footprint"), ros1=True)
    choice = sources.choose_bag_names(bag, SourceOptions())
    assert (choice.odom_frame, choice.base_frame) == ("odom", "base_footprint")
    given = sources.choose_bag_names(bag, SourceOptions(odom_frame="odom", base_frame="base_link"))
    assert (given.odom_frame, given.base_frame) == ("odom", "base_link")
    assert not any("odometry:" in n for n in given.notes)  # nothing chosen, nothing said


def test_several_scan_topics_and_missing_ones(tmp_path: Path) -> None:
    for sub in ("two", "none", "notf"):
        (tmp_path / sub).mkdir()
    two = write_bag(tmp_path / "two", BagSpec(scan_topics=("/front", "/back")), ros1=True)
    choice = sources.choose_bag_names(two, SourceOptions())
    assert choice.topic == "/back" and any("2 LaserScan topics" in n for n in choice.notes)
    assert sources.choose_bag_names(two, SourceOptions(scan_topic="/front")).topic == "/front"
    with pytest.raises(BagError, match="no LaserScan topic '/side'"):
        sources.choose_bag_names(two, SourceOptions(scan_topic="/side"))
    none = write_bag(tmp_path / "none", BagSpec(scan_topics=()), ros1=True)
    with pytest.raises(BagError, match="no sensor_msgs/LaserScan topic to draw.*topics: /tf"):
        sources.read_records(none, SourceOptions())
    no_tf = write_bag(tmp_path / "notf", BagSpec(odom_times=(), with_laser_tf=False), ros1=True)
    with pytest.raises(BagError, match="no transform odom -> base_link"):
        sources.read_records(no_tf, SourceOptions())


def test_unknown_kinds_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(RenderError, match="not a run log"):
        sources.read_records(tmp_path / "x.txt", SourceOptions())
    with pytest.raises(BagError, match="no such bag"):
        sources.read_records(tmp_path / "x.bag", SourceOptions())
    assert sources.reader_for(tmp_path) is sources.read_bag  # a folder: a ROS 2 bag


def test_tum_reading_and_alignment(tmp_path: Path) -> None:
    path = tmp_path / "t.tum"
    yaw = 0.5
    path.write_text(
        "# t x y z qx qy qz qw\n"
        f"10.0 1.0 2.0 0.0 0.0 0.0 {math.sin(yaw / 2)} {math.cos(yaw / 2)}\n"
        "\n"
        "11.0 2.0 2.0 0.0 0 0 0 1\n"
    )
    traj = sources.read_tum(path)
    assert traj.t.tolist() == [10.0, 11.0] and traj.poses[0] == pytest.approx([1.0, 2.0, yaw])
    assert traj.at(np.array([10.5]))[0] == pytest.approx([1.5, 2.0, 0.25])
    placed = traj.placed(Pose2D(0.0, 0.0, math.pi / 2))
    assert placed.poses[0] == pytest.approx([-2.0, 1.0, yaw + math.pi / 2])

    class Records:
        scans = [type("S", (), {"stamp": 10.0, "odom": Pose2D(5.0, 5.0, 0.0)})()]

    t = sources.alignment(traj, Records())  # type: ignore[arg-type]
    moved = traj.placed(t).at(np.array([10.0]))[0]
    assert moved == pytest.approx([5.0, 5.0, 0.0], abs=1e-9)  # on the odometry at 10 s


@pytest.mark.parametrize(
    "text, message",
    [("1 2 3\n", "line 1: expected"), ("# nothing\n", "no poses"),
     ("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", "backwards"), ("1 a 0 0 0 0 0 1\n", "line 1")],
)  # fmt: skip
def test_bad_tum_files(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "t.tum"
    path.write_text(text)
    with pytest.raises(RenderError, match=message):
        sources.read_tum(path)
    with pytest.raises(RenderError, match="not found"):
        sources.read_tum(tmp_path / "missing.tum")
