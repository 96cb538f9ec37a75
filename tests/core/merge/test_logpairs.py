"""Tests of collabslam.merge.logpairs: the CARMEN reader, halves, warps, truth, pairs."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, compose
from collabslam.io import mapio
from collabslam.io.carmen import CarmenError
from collabslam.merge import evaluation as ev
from collabslam.merge import logpairs as lp
from collabslam.merge.pair import merge_pair
from collabslam.raycast import cast_rays_many
from tests.helpers.maps import OFFICE

INTEL = Path("../shared/datasets/intel-corrected.log.gz")


def synthetic_log(path: Path, *, beams: int = 180) -> lp.LaserLog:
    """A CARMEN log of a tour through the office map, written to ``path`` (.gz) and read."""
    world = mapio.read(OFFICE)
    tour = ev.random_tour(world, 60.0, rng=np.random.default_rng(3), cfg=ev.PathConfig())[::2]
    angles = -math.pi / 2 + math.pi / beams * np.arange(beams)
    blocked = world.occupied | world.unknown
    ranges = cast_rays_many(blocked, world.resolution, world.origin, tour, angles, 30.0)
    ranges = np.where(np.isfinite(ranges), ranges, 81.0)
    lines = ["# message formats defined: PARAM SYNC ODOM FLASER", "PARAM robot_use_laser on x 0"]
    for k, (pose, r) in enumerate(zip(tour, ranges, strict=True)):
        values = " ".join(f"{v:.3f}" for v in r)
        p = " ".join(f"{v:.6f}" for v in pose)
        lines.append(f"ODOM {p} 0 0 0 {k:.2f} host {k:.2f}")
        lines.append(f"FLASER {beams} {values} {p} {p} {k:.2f} host {k:.2f}")
    with gzip.open(path, "wt") as f:
        f.write("\n".join(lines) + "\n")
    return lp.read_log(path)


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> lp.LaserLog:
    return synthetic_log(tmp_path_factory.mktemp("log") / "office-corrected.log.gz")


def test_reader_keeps_every_scan_and_its_pose(log: lp.LaserLog) -> None:
    assert log.name == "office-corrected" and log.scans > 50
    assert log.ranges.shape == (log.scans, 180) and log.poses.shape == (log.scans, 3)
    assert log.angles[0] == pytest.approx(-math.pi / 2) and np.all(np.diff(log.angles) > 0)
    assert np.all(np.diff(log.times) > 0)


def test_reader_names_the_bad_line(tmp_path: Path) -> None:
    # the project's CARMEN reader (io.carmen) reads the log: its errors name the line
    bad = tmp_path / "bad.log"
    bad.write_text("FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0 1.0 host 1.0\nFLASER 3 1.0 x\n")
    with pytest.raises(CarmenError, match=r"bad\.log.*line 2"):
        lp.read_log(bad)
    empty = tmp_path / "empty.log"
    empty.write_text("ODOM 0 0 0 0 0 0 0 host 0\n")
    with pytest.raises(CarmenError, match="no FLASER"):
        lp.read_log(empty)
    with pytest.raises(CarmenError, match="no such file"):
        lp.read_log(tmp_path / "missing.log")


def test_reader_is_io_carmen_with_the_laser_mounting(tmp_path: Path) -> None:
    # poses are the base poses composed with robot_frontlaser_offset; no-return readings
    # (the log's clip value, read by >= 10 beams) are inf, as io.carmen reads them
    p = tmp_path / "mount.log"
    lines = ["PARAM robot_frontlaser_offset 0.5 host 0"]
    for k in range(3):
        ranges = " ".join(["81.83"] * 12 + ["2.0"] * 8)
        lines.append(f"FLASER 20 {ranges} 1 2 {math.pi / 2} 1 2 {math.pi / 2} {k} host {k}")
    p.write_text("\n".join(lines) + "\n")
    log = lp.read_log(p)
    assert log.poses[0] == pytest.approx([1.0, 2.5, math.pi / 2])
    assert np.isinf(log.ranges[:, :12]).all() and (log.ranges[:, 12:] == 2.0).all()
    assert log.times.tolist() == [0.0, 1.0, 2.0]


def test_halves_overlap_as_asked() -> None:
    assert lp.halves(100, 0.5, 0.2) == ((0, 60), (40, 100))
    assert lp.halves(100, 0.3, 0.0) == ((0, 30), (30, 100))
    with pytest.raises(MergeError):
        lp.halves(100, 0.05, 0.0)


def test_placement_recovers_a_rigid_transform_exactly() -> None:
    rng = np.random.default_rng(0)
    believed = np.column_stack([rng.uniform(-5, 5, (40, 2)), rng.uniform(-3, 3, 40)])
    w = Pose2D(2.0, -1.0, 0.7)
    reference = np.array([compose(w, Pose2D(*p)).as_array() for p in believed])
    found, rms = lp.placement(believed, reference)
    assert rms < 1e-9
    assert found.x == pytest.approx(2.0) and found.theta == pytest.approx(0.7)


def test_warp_bends_smoothly_and_zero_is_identity(log: lp.LaserLog) -> None:
    rng = np.random.default_rng(1)
    same = lp.warped(log.poses, lp.Warp(), rng)
    np.testing.assert_array_equal(same, log.poses)
    bent = lp.warped(log.poses, lp.Warp(scale=0.01, bend=0.002), rng)
    _, rms = lp.placement(bent, log.poses)
    assert 0.0 < rms < 0.5  # distorted, not destroyed
    step = np.linalg.norm(np.diff(bent[:, :2] - log.poses[:, :2], axis=0), axis=1)
    assert step.max() < 0.05  # neighbouring scans move together


def test_drawn_halves_merge_back_to_the_truth(log: lp.LaserLog) -> None:
    lc = lp.make_log_pair(log, split=0.5, shared=0.2, warp=lp.Warp(), rng=np.random.default_rng(2))
    case = lc.case
    assert lc.distortion == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9))
    assert 0.2 < case.overlap <= 1.0
    # without warp the truth is the relative pose of the halves' first scans
    first_b = Pose2D(*log.poses[lc.halves[1][0]])
    assert compose(Pose2D(*log.poses[0]), case.transform).x == pytest.approx(first_b.x)
    r = merge_pair(case.a, case.b)
    assert ev.rms_error(case.b, r.transform, case.transform) < 1.0
    assert case.a.occupied.sum() > 200 and case.a.free.sum() > 5000


@pytest.mark.skipif(not INTEL.exists(), reason="../shared/datasets is not available")
def test_reads_the_intel_log() -> None:
    intel = lp.read_log(INTEL)
    assert intel.scans == 910 and intel.ranges.shape[1] == 180
    assert np.ptp(intel.poses[:, 0]) > 15.0
