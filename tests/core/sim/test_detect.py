"""Algorithm 1: true and false cases in a small world, edges, occlusion, reference check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import hints
from collabslam.robot import LidarConfig
from collabslam.sim import detect, sensors, world
from collabslam.sim.detect import DetectorConfig

RES = 0.05
LIDAR = LidarConfig(beams=500, fov_deg=180.0, max_range=5.6, range_std=0.0)
CONFIG = DetectorConfig(
    fov=LIDAR.fov, max_range=LIDAR.max_range, tolerance=RES, range_std=0.0, bearing_std=0.0
)
DETECTOR = (2.0, 4.0, 0.0)
RADIUS = 0.225


def scene(
    target: tuple[float, float], wall: tuple[float, float, float, float] | None = None
) -> tuple[list[detect.Detection], np.ndarray]:
    """Detector at DETECTOR, one target; optional wall box (x0, y0, x1, y1) in metres."""
    data = np.zeros((int(8 / RES), int(12 / RES)), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    if wall is not None:
        x0, y0, x1, y1 = (int(round(v / RES)) for v in wall)
        data[y0:y1, x0:x1] = 100
    info = world.map_info(OccupancyGrid(data, RES))
    poses = np.array([DETECTOR, (*target, 1.0)])
    radii = np.full(2, RADIUS)
    scans = sensors.Lidar(LIDAR, info).true_ranges(poses, radii)
    own = [Pose2D(0.1, 0.2, 0.3), Pose2D(-1.0, 0.0, 0.0)]
    found = detect.detect_step(
        4.5,
        ["d", "r"],
        poses,
        scans,
        LIDAR.angles(),
        poses[:, :2],
        radii,
        [True, False],
        own,
        CONFIG,
        np.random.default_rng(0),
    )
    return found, scans


def test_clear_line_of_sight_is_detected_with_range_bearing_and_own_pose() -> None:
    found, _ = scene((5.0, 4.5))
    assert len(found) == 1
    d = found[0]
    assert (d.detector, d.target, d.t) == ("d", "r", 4.5)
    assert d.range == pytest.approx(math.hypot(3.0, 0.5))
    assert d.bearing == pytest.approx(math.atan2(0.5, 3.0))
    assert d.detector_pose == Pose2D(0.1, 0.2, 0.3)
    assert d.target_pose == Pose2D(-1.0, 0.0, 0.0)


def test_behind_a_wall_is_not_detected() -> None:
    found, _ = scene((6.0, 4.0), wall=(4.0, 2.0, 4.05, 6.0))
    assert found == []


def test_outside_the_field_of_view_is_not_detected() -> None:
    assert scene((0.8, 4.0))[0] == []  # behind a 180-degree sensor
    assert scene((1.9, 6.0))[0] == []  # just past the left edge


def test_beyond_range_is_not_detected() -> None:
    assert scene((2.0 + 5.61, 4.0))[0] == []


def test_exactly_at_the_range_and_field_of_view_edges_is_detected() -> None:
    assert len(scene((2.0 + 5.6, 4.0))[0]) == 1  # D == range_max
    found, _ = scene((2.0, 6.0))  # bearing == +fov/2 exactly: the last beam
    assert len(found) == 1 and found[0].bearing == pytest.approx(math.pi / 2)


def test_partly_occluded_counts_by_the_centre_beam() -> None:
    angles = LIDAR.angles()
    # A wall below the line of sight hides the target's lower part; the centre beam is clear.
    found, scans = scene((6.0, 4.0), wall=(4.0, 1.0, 4.05, 3.9))
    assert len(found) == 1
    # A wall reaching just above the centre line hides the centre, not the top of the body.
    found, scans = scene((6.0, 4.0), wall=(4.0, 1.0, 4.05, 4.05))
    assert found == []
    top = math.atan2(RADIUS * 0.9, 4.0)
    k = int(np.argmin(np.abs(angles - top)))
    assert 4.0 - RADIUS <= scans[0, k] < 4.0  # the beam over the wall ends on the target


def test_the_target_surface_not_its_centre_is_what_the_beam_reaches() -> None:
    # With zero tolerance the beam, stopped at D - radius by the target itself, still counts.
    found, scans = scene((5.0, 4.0))
    assert scans[0, LIDAR.beams // 2] < 3.0  # the centre beam stops at the surface
    assert len(found) == 1


def test_non_detectors_do_not_detect() -> None:
    found, _ = scene((5.0, 4.0))
    assert all(d.detector == "d" for d in found)


def test_noise_is_applied_with_the_configured_spread() -> None:
    cfg = DetectorConfig(fov=math.pi, max_range=10.0, range_std=0.05, bearing_std=0.02)
    sensors_ = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    scans = np.full((2, 181), np.inf)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    rng = np.random.default_rng(1)
    ranges, bearings = [], []
    for _ in range(400):
        (d,) = detect.detect_step(
            0.0,
            ["a", "b"],
            sensors_,
            scans,
            angles,
            sensors_[:, :2],
            np.full(2, 0.2),
            [True, False],
            [Pose2D()] * 2,
            cfg,
            rng,
        )
        ranges.append(d.range)
        bearings.append(d.bearing)
    assert np.mean(ranges) == pytest.approx(3.0, abs=0.01)
    assert np.std(ranges) == pytest.approx(0.05, rel=0.15)
    assert np.std(bearings) == pytest.approx(0.02, rel=0.15)


def test_vectorised_test_matches_the_reference() -> None:
    rng = np.random.default_rng(7)
    for fov_deg, beams in ((180.0, 91), (360.0, 120), (90.0, 31)):
        angles = LidarConfig(beams=beams, fov_deg=fov_deg).angles()
        cfg = DetectorConfig(fov=math.radians(fov_deg), max_range=4.0, tolerance=0.05)
        n = 6
        poses = np.c_[rng.uniform(0, 6, (n, 2)), rng.uniform(-math.pi, math.pi, n)]
        scans = rng.choice([1.0, 3.0, 5.0, np.inf], size=(n, beams))
        radii = rng.uniform(0.1, 0.3, n)
        seen, _, _ = detect.visible(
            poses, scans, angles, poses[:, :2], radii, np.ones(n, bool), cfg
        )
        for i in range(n):
            for j in range(n):
                if i == j:
                    assert not seen[i, j]
                    continue
                ref = detect.visible_reference(
                    Pose2D(*poses[i]),
                    list(scans[i]),
                    list(angles),
                    tuple(poses[j, :2]),
                    radii[j],
                    cfg,
                )
                assert seen[i, j] == ref, (fov_deg, i, j)


def test_hints_document_format() -> None:
    found, _ = scene((5.0, 4.0))
    doc = hints.hints_json(found)
    assert doc["format"] == "collabslam-hints" and doc["version"] == 1
    detections = doc["detections"]
    assert isinstance(detections, list)
    (item,) = detections
    assert set(item) == {
        "t",
        "detector",
        "target",
        "range",
        "bearing",
        "detector_pose",
        "target_pose",
    }
    assert set(item["detector_pose"]) == {"x", "y", "theta"}
