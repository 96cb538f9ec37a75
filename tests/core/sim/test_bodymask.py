"""Beams at detected robots are dropped from SLAM's scans (sim.bodymask), and the loop
uses it in team runs: the anchor of a team that starts together no longer slides."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.geometry import Pose2D
from collabslam.io import log
from collabslam.io.hints import Detection
from collabslam.sim import bodymask
from collabslam.sim import loop as sim
from tests.helpers.teams import MEET, office_team

ANGLES = np.linspace(-math.pi / 2, math.pi / 2, 181)


def _det(detector: str, target: str, rng: float, bearing: float) -> Detection:
    return Detection(0.0, detector, target, rng, bearing, Pose2D())


def test_beams_ending_at_the_detected_body_are_dropped_and_no_others() -> None:
    # robot b (radius 0.2) 2 m straight ahead of a: beams near 0 rad end on its surface
    ranges = np.full(ANGLES.size, 4.0)
    body = np.abs(2.0 * np.sin(ANGLES)) < 0.2
    ranges[body] = 1.8
    ranges[0] = np.inf
    scans = np.stack([ranges, np.full(ANGLES.size, 3.0)])
    out, n = bodymask.drop_detected(
        scans, ANGLES, [_det("a", "b", 2.0, 0.0)], ["a", "b"], np.array([0.2, 0.2])
    )
    assert n == int(body.sum()) and n > 5
    assert np.isnan(out[0, body]).all()
    assert np.array_equal(out[0, ~body], ranges[~body])  # walls behind and beside stay
    assert np.array_equal(out[1], scans[1])  # b detected nothing
    assert np.array_equal(scans[0], ranges), "the input scan (the controller's) is unchanged"


def test_no_detection_nothing_dropped_and_poses_are_refilled() -> None:
    scans = np.full((2, ANGLES.size), 1.0)
    out, n = bodymask.drop_detected(scans, ANGLES, [], ["a", "b"], np.array([0.2, 0.2]))
    assert n == 0 and out is scans
    d = bodymask.with_poses(
        [_det("b", "a", 1.0, 0.3)], ["a", "b"], [Pose2D(1, 2, 3), Pose2D(4, 5, 6)]
    )
    assert d[0].detector_pose == Pose2D(4, 5, 6) and d[0].target_pose == Pose2D(1, 2, 3)
    assert (d[0].range, d[0].bearing) == (1.0, 0.3)


def _run(tmp_path: Path, mask: bool) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    robots = [MEET[0], {**MEET[1], "start": [2.2, 13.0, 3.14159]}]
    s = office_team({"interval": 2.0, "mask_robots": mask}, robots=robots, duration=4.0, seed=3)
    out = tmp_path / f"run{mask}"
    sim.run(s, out)
    metrics = json.loads((out / "metrics.json").read_text())
    return metrics, list(log.read_records(out / "log.jsonl"))


def test_a_team_run_masks_its_teammates_and_keeps_detections_at_the_slam_poses(
    tmp_path: Path,
) -> None:
    on, records = _run(tmp_path, True)
    off, _ = _run(tmp_path, False)
    assert on["team_map_service"]["masked_beams"] > 100
    assert off["team_map_service"]["masked_beams"] == 0
    assert on["detections"] == off["detections"] > 0  # the same detections either way
    # every detection carries the detector's SLAM pose of its tick (after the update)
    slam: dict[str, list[float]] = {}
    checked = 0
    for r in records:
        if r["type"] == "tick":
            slam = {k: v["slam"] for k, v in r["robots"].items() if v.get("slam") is not None}
        elif r["type"] == "detection":
            pose = [r["detector_pose"][k] for k in ("x", "y", "theta")]
            assert np.allclose(pose, slam[r["detector"]], atol=1e-3)
            checked += 1
    assert checked == on["detections"]
