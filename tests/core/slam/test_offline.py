"""Seeded odometry drift and the SLAM loop over a recorded log."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.io.scans import ScanLog, TimedScan
from collabslam.slam.mapper import SlamConfig
from collabslam.slam.offline import OdometryDrift, run_log
from tests.helpers.rays import box_ranges


def straight(n: int = 200, step: float = 0.1) -> list[Pose2D]:
    return [Pose2D(i * step, 0.0, 0.0) for i in range(n)]


def test_drift_is_seeded_and_zero_drift_is_the_identity() -> None:
    poses = straight()
    a = OdometryDrift(0.05, 0.05).apply(poses, np.random.default_rng(3))
    b = OdometryDrift(0.05, 0.05).apply(poses, np.random.default_rng(3))
    c = OdometryDrift(0.05, 0.05).apply(poses, np.random.default_rng(4))
    assert [p.as_array().tolist() for p in a] == [p.as_array().tolist() for p in b]
    assert a[-1].as_array().tolist() != c[-1].as_array().tolist()
    assert OdometryDrift(0.0, 0.0).apply(poses, np.random.default_rng(0)) == poses
    assert a[0] == poses[0]


def test_drift_grows_with_the_distance_as_the_model_says() -> None:
    # 20 m straight in 0.1 m steps: per-step translation noise 0.05 * 0.1 m per axis, and a
    # heading random walk of 0.05 * 0.05 * 0.1 rad a step; the final heading error's
    # standard deviation is sqrt(200) of that.
    poses = straight()
    ends = np.array(
        [OdometryDrift(0.05, 0.05).apply(poses, np.random.default_rng(s))[-1].as_array()
         for s in range(300)]
    )  # fmt: skip
    expected = math.sqrt(200) * 0.05 * 0.05 * 0.1
    assert np.std(ends[:, 2]) == pytest.approx(expected, rel=0.2)
    assert np.std(ends[:, 0]) == pytest.approx(math.sqrt(200) * 0.005, rel=0.2)


def test_bad_drift_and_missing_generator() -> None:
    with pytest.raises(ValueError, match="translation must be a number >= 0"):
        OdometryDrift(-0.1, 0.0)
    with pytest.raises(ValueError, match="needs a random generator"):
        run_log(corridor_log(), SlamConfig(), drift=OdometryDrift(0.1, 0.1))


def corridor_log(n: int = 60) -> ScanLog:
    """A robot driving 0.1 m a scan along the middle of an 8 m x 4 m room, exact scans."""
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    scans = []
    for i in range(n):
        x = 1.0 + 0.1 * i
        ranges = box_ranges(x, 0.0, angles, (0.0, -2.0, 8.0, 2.0))
        scans.append(TimedScan(float(i), Pose2D(x, 0.0, 0.0), ranges, angles))
    return ScanLog(Path("box.log"), "FLASER", "laser", Pose2D(), 10.0, tuple(scans), 0, 0)


def test_run_log_recovers_the_path_under_drift() -> None:
    log = corridor_log()
    truth = np.array([[0.1 * i, 0.0, 0.0] for i in range(len(log.scans))])
    run = run_log(log, SlamConfig(), drift=OdometryDrift(0.2, 0.2),
                  rng=np.random.default_rng(0), max_range=50.0)  # fmt: skip
    assert run.trajectory.shape == (60, 3) and run.stamps.tolist() == list(range(60))
    assert run.max_range == 10.0  # never above the log's own limit
    odom_err = np.hypot(*(run.odometry[:, :2] - truth[:, :2]).T)
    slam_err = np.hypot(*(run.trajectory[:, :2] - truth[:, :2]).T)
    # the odometry ends 0.38 m off; SLAM stays within the dead-reckoning between fused scans
    assert odom_err[-1] > 0.3 and slam_err[-1] < 0.06
    assert np.sqrt(np.mean(slam_err**2)) < np.sqrt(np.mean(odom_err**2)) / 3
    assert run.update_s.shape == (60,) and run.seconds >= run.update_s.sum() * 0.99
