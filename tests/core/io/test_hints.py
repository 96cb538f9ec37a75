"""Tests of collabslam.io.hints: the file format, its validation, and rendezvous geometry."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, compose, invert, relative, wrap_angle
from collabslam.io import hints


def sighting(
    t: float,
    detector: str,
    target: str,
    pose_own: Pose2D,
    me_in_ref: Pose2D,
    other_in_ref: Pose2D,
    *,
    with_target: Pose2D | None = None,
) -> hints.Detection:
    """What ``detector`` measures of ``target``: both poses given in one reference frame,
    the detector's own-map pose ``pose_own`` written to the file."""
    rel = relative(me_in_ref, other_in_ref)
    return hints.Detection(
        t,
        detector,
        target,
        math.hypot(rel.x, rel.y),
        math.atan2(rel.y, rel.x),
        pose_own,
        with_target,
    )


def scene() -> tuple[Pose2D, Pose2D, Pose2D, Pose2D]:
    """True T_ab, the robots' poses in a's frame, and b's pose in b's own frame."""
    t_ab = Pose2D(4.0, -2.0, 1.1)
    a_in_a = Pose2D(1.0, 2.0, 0.5)
    b_in_a = Pose2D(3.0, 3.5, -2.0)
    b_in_b = compose(invert(t_ab), b_in_a)
    return t_ab, a_in_a, b_in_a, b_in_b


def test_mutual_detection_gives_the_transform() -> None:
    t_ab, a_in_a, b_in_a, b_in_b = scene()
    ab = sighting(10.0, "a", "b", a_in_a, a_in_a, b_in_a)
    ba = sighting(10.2, "b", "a", b_in_b, b_in_a, a_in_a)
    got = hints.mutual_transform(ab, ba)
    assert got.x == pytest.approx(t_ab.x) and got.y == pytest.approx(t_ab.y)
    assert wrap_angle(got.theta - t_ab.theta) == pytest.approx(0.0, abs=1e-12)


def test_pairing_window_and_one_way_anchors() -> None:
    t_ab, a_in_a, b_in_a, b_in_b = scene()
    ab = sighting(10.0, "a", "b", a_in_a, a_in_a, b_in_a, with_target=b_in_b)
    late = sighting(11.0, "b", "a", b_in_b, b_in_a, a_in_a)  # 1 s later: not mutual
    ph = hints.pair_hints([ab, late], "a", "b")
    assert ph.transforms == ()
    assert len(ph.anchors) == 1
    anchor = ph.anchors[0]
    assert anchor.p_a == pytest.approx((b_in_a.x, b_in_a.y))
    assert anchor.p_b == pytest.approx((b_in_b.x, b_in_b.y))
    assert len(hints.pair_hints([ab, late], "a", "b", max_dt=1.5).transforms) == 1
    # b saw a, one way: a's position in b's frame, a's own pose in a's frame
    a_in_b = compose(invert(t_ab), a_in_a)
    only_b = sighting(5.0, "b", "a", b_in_b, b_in_a, a_in_a, with_target=a_in_a)
    (anchor,) = hints.pair_hints([only_b], "a", "b").anchors
    assert anchor.p_a == pytest.approx((a_in_a.x, a_in_a.y))
    assert anchor.p_b == pytest.approx((a_in_b.x, a_in_b.y))
    # without target_pose a one-way detection carries nothing usable
    bare = sighting(5.0, "b", "a", b_in_b, b_in_a, a_in_a)
    assert hints.pair_hints([bare], "a", "b") == hints.PairHints((), ())


def test_file_round_trip(tmp_path: Path) -> None:
    _, a_in_a, b_in_a, b_in_b = scene()
    dets = (
        sighting(1.0, "robot_0", "robot_1", a_in_a, a_in_a, b_in_a),
        sighting(1.1, "robot_1", "robot_0", b_in_b, b_in_a, a_in_a, with_target=a_in_a),
    )
    path = tmp_path / "hints.json"
    path.write_text(json.dumps(hints.hints_json(dets)))
    assert hints.read_hints(path) == dets
    assert hints.robots_named(dets) == {"robot_0", "robot_1"}


def good_doc() -> dict[str, Any]:
    return {
        "format": "collabslam-hints",
        "version": 1,
        "detections": [
            {
                "t": 12.3,
                "detector": "robot_0",
                "target": "robot_1",
                "range": 2.1,
                "bearing": 0.31,
                "detector_pose": {"x": 1.0, "y": 2.0, "theta": 0.5},
            }
        ],
    }


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="other"), "not a hints file"),
        (lambda d: d.update(version=2), "unsupported hints version 2"),
        (lambda d: d.update(detections={}), "must be a list"),
        (lambda d: d["detections"][0].pop("range"), r"detections\[0\]\.range: is required"),
        (
            lambda d: d["detections"][0].update(rnage=1.0),
            r"detections\[0\]\.rnage: unknown key \(did you mean 'range'\?\)",
        ),
        (lambda d: d["detections"][0].update(range=-1.0), "range: must be >= 0"),
        (lambda d: d["detections"][0].update(bearing="left"), "bearing: must be a number"),
        (lambda d: d["detections"][0].update(target="robot_0"), "cannot detect itself"),
        (lambda d: d["detections"][0].update(target=""), "target: must be a non-empty robot"),
        (
            lambda d: d["detections"][0]["detector_pose"].pop("theta"),
            r"detector_pose\.theta: is required",
        ),
        (lambda d: d["detections"][0].update(target_pose=[1, 2]), "target_pose: must be"),
    ],
)
def test_bad_documents_name_the_problem(tmp_path: Path, edit: Any, message: str) -> None:
    doc = good_doc()
    edit(doc)
    path = tmp_path / "h.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(MergeError, match=message) as info:
        hints.read_hints(path)
    assert str(path) in str(info.value)


def test_unreadable_files(tmp_path: Path) -> None:
    with pytest.raises(MergeError, match="not found"):
        hints.read_hints(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(MergeError, match="not valid JSON"):
        hints.read_hints(bad)
