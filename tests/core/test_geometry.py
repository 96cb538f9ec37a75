from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from collabslam.geometry import Pose2D, apply, compose, invert, relative, wrap_angle

coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)
poses = st.builds(Pose2D, coord, coord, angle)


def close(a: Pose2D, b: Pose2D, tol: float = 1e-7) -> bool:
    return (
        abs(a.x - b.x) < tol and abs(a.y - b.y) < tol and abs(wrap_angle(a.theta - b.theta)) < tol
    )


@given(poses)
def test_inverse_is_two_sided(a: Pose2D) -> None:
    assert close(compose(a, invert(a)), Pose2D())
    assert close(compose(invert(a), a), Pose2D())


@given(poses, poses, poses)
def test_compose_is_associative(a: Pose2D, b: Pose2D, c: Pose2D) -> None:
    assert close(compose(compose(a, b), c), compose(a, compose(b, c)), 1e-6)


@given(poses, poses)
def test_apply_matches_compose_and_matrix(a: Pose2D, b: Pose2D) -> None:
    pts = np.array([[1.0, 2.0], [-3.0, 0.5], [0.0, 0.0]])
    np.testing.assert_allclose(apply(compose(a, b), pts), apply(a, apply(b, pts)), atol=1e-6)
    homog = np.c_[pts, np.ones(3)] @ a.as_matrix().T
    np.testing.assert_allclose(apply(a, pts), homog[:, :2], atol=1e-9)
    assert close(Pose2D.from_matrix(a.as_matrix()), a)


@given(poses, poses)
def test_relative_recovers_b(a: Pose2D, b: Pose2D) -> None:
    assert close(compose(a, relative(a, b)), b, 1e-6)


@given(poses, poses)
def test_relative_is_compose_of_invert_bit_for_bit(a: Pose2D, b: Pose2D) -> None:
    # relative() is written out for speed; it must give the very same floats as the two
    # calls (SLAM and the odometry use it on every tick: runs must not change).
    assert relative(a, b) == compose(invert(a), b)


def test_known_answer_rotation_then_translation() -> None:
    t = Pose2D(1.0, 2.0, math.pi / 2)  # p_A = R(90 deg) p_B + (1, 2)
    np.testing.assert_allclose(apply(t, np.array([[1.0, 0.0]])), [[1.0, 3.0]], atol=1e-12)


@given(angle)
def test_wrap_angle_range(theta: float) -> None:
    w = wrap_angle(theta)
    assert -math.pi <= w < math.pi
    assert math.isclose(math.cos(w), math.cos(theta), abs_tol=1e-9)
