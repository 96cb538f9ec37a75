"""Bag reading: synthetic ROS 1 and ROS 2 bags written with rosbags, then the real bag."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import BagError
from collabslam.io.bag import read_scans
from tests.conftest import SHARED_BAGS
from tests.helpers.bags import BEAMS, BagSpec, write_bag


@pytest.fixture(params=[True, False], ids=["ros1", "ros2"])
def ros1(request: pytest.FixtureRequest) -> bool:
    return bool(request.param)


def test_scans_with_interpolated_odometry_and_laser_chain(tmp_path: Path, ros1: bool) -> None:
    ranges = [1.0, float("nan"), float("inf"), float("-inf"), 0.0, 0.05, 7.0, 2.5, 4.99]
    bag = write_bag(tmp_path, BagSpec(ranges=ranges), ros1=ros1)
    data = read_scans(bag)
    assert data.topic == "/scan" and data.laser_frame == "laser"
    assert data.laser_pose.x == pytest.approx(0.2) and data.laser_pose.theta == pytest.approx(0)
    assert len(data.scans) == 3 and data.dropped == 0
    scan = data.scans[1]
    assert scan.stamp == pytest.approx(0.15)
    # Odometry moves 1 m/s, 1 rad/s: halfway between the 0.1 s and 0.2 s transforms.
    assert scan.odom.x == pytest.approx(0.15, abs=1e-6)
    assert scan.odom.theta == pytest.approx(0.15, abs=1e-6)
    np.testing.assert_allclose(scan.angles, -math.pi / 2 + math.pi / 8 * np.arange(BEAMS))
    # REP 117: NaN / -inf / below range_min are invalid; +inf / above range_max: no return.
    r = scan.ranges
    assert np.isnan(r[[1, 3, 4, 5]]).all()
    assert np.isinf(r[[2, 6]]).all() and (r[[2, 6]] > 0).all()
    np.testing.assert_allclose(r[[0, 7, 8]], [1.0, 2.5, 4.99], rtol=1e-6)
    assert data.invalid_beams == 3 * 4


def test_deskew_moves_every_return_into_the_middle_beams_frame(tmp_path: Path) -> None:
    from collabslam.geometry import Pose2D, apply, compose, invert

    spec = BagSpec(
        time_increment=0.01, scan_times=(0.1,), ranges=[1.0 + 0.1 * i for i in range(BEAMS)]
    )
    bag = write_bag(tmp_path, spec, ros1=True)
    plain = read_scans(bag).scans[0]
    fixed = read_scans(bag, deskew=True).scans[0]
    assert plain.stamp == pytest.approx(0.1) and fixed.stamp == pytest.approx(0.14)
    laser = Pose2D(0.2, 0.0, 0.0)
    ref = compose(Pose2D(0.14, 0.0, 0.14), laser)  # odometry: x = t m, yaw = t rad
    for i in range(BEAMS):
        t = 0.1 + 0.01 * i
        seen = compose(Pose2D(t, 0.0, t), laser)
        a = plain.angles[i]
        world = apply(
            seen, np.array([[plain.ranges[i] * math.cos(a), plain.ranges[i] * math.sin(a)]])
        )
        want = apply(invert(ref), world)[0]
        got = fixed.ranges[i] * np.array([math.cos(fixed.angles[i]), math.sin(fixed.angles[i])])
        np.testing.assert_allclose(got, want, atol=1e-5)
    assert fixed.odom.theta == pytest.approx(0.14)


def test_odometry_through_a_fixed_footprint_link(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(odom_child="base_footprint"), ros1=False)
    scan = read_scans(bag).scans[1]
    # odom -> base_footprint at (0.15, 0, 0.15 rad), then base_link 0.1 m ahead of it
    # (base_link poses are interpolated between the composed samples: 1e-4 m off the arc)
    assert scan.odom.x == pytest.approx(0.15 + 0.1 * math.cos(0.15), abs=1e-3)
    assert scan.odom.y == pytest.approx(0.1 * math.sin(0.15), abs=1e-3)
    assert scan.odom.theta == pytest.approx(0.15, abs=1e-6)


def test_scans_outside_the_odometry_are_dropped(tmp_path: Path) -> None:
    spec = BagSpec(scan_times=(0.05, 0.15, 0.9), odom_times=(0.0, 0.1, 0.2))
    data = read_scans(write_bag(tmp_path, spec, ros1=True))
    assert len(data.scans) == 2 and data.dropped == 1


def test_no_laser_scan_topic(tmp_path: Path, ros1: bool) -> None:
    bag = write_bag(tmp_path, BagSpec(scan_topics=()), ros1=ros1)
    with pytest.raises(BagError, match="no sensor_msgs/LaserScan topic"):
        read_scans(bag)


def test_missing_odometry_tf_names_the_frames(tmp_path: Path, ros1: bool) -> None:
    bag = write_bag(tmp_path, BagSpec(odom_frame="world"), ros1=ros1)
    with pytest.raises(BagError, match="no transform odom -> base_link") as err:
        read_scans(bag)
    assert "world -> base_link" in str(err.value)
    assert read_scans(bag, odom_frame="/world").scans  # frames are configurable


def test_missing_laser_tf(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(with_laser_tf=False), ros1=True)
    with pytest.raises(BagError, match="no transform base_link -> laser"):
        read_scans(bag)


def test_zero_angle_increment_is_a_bad_scan(tmp_path: Path, ros1: bool) -> None:
    bag = write_bag(tmp_path, BagSpec(angle_increment=0.0), ros1=ros1)
    with pytest.raises(BagError, match="scan 0 .*angle_increment 0.0"):
        read_scans(bag)


def test_several_scan_topics_need_a_choice(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(scan_topics=("/front", "/rear")), ros1=True)
    with pytest.raises(BagError, match="several LaserScan topics"):
        read_scans(bag)
    assert read_scans(bag, scan_topic="/rear").topic == "/rear"
    with pytest.raises(BagError, match="no LaserScan topic '/side'"):
        read_scans(bag, scan_topic="/side")


def test_not_a_bag(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="junk.bag"):
        read_scans(junk)
    with pytest.raises(BagError, match="no such bag"):
        read_scans(tmp_path / "missing.bag")


def test_real_bag_first_scans() -> None:
    bag = SHARED_BAGS / "seed_lgfloor2.bag"
    if not bag.exists():
        pytest.skip(f"{bag} not present (the real bag lives in ../shared, see README)")
    data = read_scans(bag, max_scans=20)
    assert data.topic == "/base_scan" and len(data.scans) == 20
    assert data.laser_pose.x == pytest.approx(0.135)
    scan = data.scans[0]
    assert scan.ranges.shape == (512,)
    assert scan.angles[0] == pytest.approx(-math.pi / 2, abs=1e-6)
    assert scan.angles[-1] - scan.angles[0] == pytest.approx(math.pi, abs=0.01)
    # The Hokuyo reports 0 for beams without a usable return: invalid, not walls.
    assert np.isnan(scan.ranges).sum() > 0
    assert np.nanmax(scan.ranges) <= 5.6
    assert (scan.odom.x, scan.odom.y) == pytest.approx((-1.577, -7.415), abs=1e-3)
