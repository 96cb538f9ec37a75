"""ATE and RPE against hand-computed cases (evo's definitions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.slam.metrics import align_rigid, ate, path_pairs, rpe, transform


def square(n: int = 40) -> np.ndarray:
    s = np.linspace(0.0, 4.0, n, endpoint=False)
    x = np.concatenate((s, np.full(n, 4.0), 4.0 - s, np.zeros(n)))
    y = np.concatenate((np.zeros(n), s, np.full(n, 4.0), 4.0 - s))
    theta = np.repeat([0.0, math.pi / 2, math.pi, -math.pi / 2], n)
    return np.column_stack((x, y, theta))


def test_a_rigidly_moved_copy_has_no_error_after_alignment() -> None:
    ref = square()
    t = np.array([3.0, -1.0, 0.7])
    est = transform(ref, t)
    assert align_rigid(est, ref) == pytest.approx([*(-t[:2] @ [[math.cos(0.7), -math.sin(0.7)],
        [math.sin(0.7), math.cos(0.7)]]), -0.7], abs=1e-9)  # fmt: skip
    assert ate(est, ref).rmse == pytest.approx(0.0, abs=1e-9)
    assert ate(est, ref, align=False).rmse > 1.0
    assert rpe(est, ref, 1.0).rmse == pytest.approx(0.0, abs=1e-9)


def test_a_constant_offset_of_one_pose_is_seen_by_both() -> None:
    ref = square()
    est = ref.copy()
    est[10, 1] += 0.3
    a = ate(est, ref, align=False)
    assert a.max == pytest.approx(0.3) and a.rmse == pytest.approx(0.3 / math.sqrt(len(ref)))


def test_rpe_of_a_scale_error_is_the_scale_times_the_segment() -> None:
    ref = square()
    est = ref.copy()
    est[:, :2] *= 1.1  # every motion 10 % too long
    pairs = path_pairs(ref, 1.0)
    assert pairs and all(j > i for i, j in pairs)
    steps = np.hypot(*np.diff(ref[:, :2], axis=0).T)
    lengths = [steps[i:j].sum() for i, j in pairs]
    assert min(lengths) >= 1.0 - 1e-9
    r = rpe(est, ref, 1.0)
    assert r.count == len(pairs)
    assert r.rmse == pytest.approx(0.1 * math.sqrt(np.mean(np.square(lengths))), rel=1e-6)


def test_shapes_must_match_and_short_paths_give_no_pairs() -> None:
    with pytest.raises(ValueError, match="differ in shape"):
        ate(np.zeros((3, 3)), np.zeros((4, 3)))
    short = np.zeros((5, 3))
    r = rpe(short, short, 10.0)
    assert r.count == 0 and math.isnan(r.rmse)
