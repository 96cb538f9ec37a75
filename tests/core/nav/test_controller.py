from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D
from collabslam.nav.controller import ControllerConfig, FollowStatus, WaypointFollower


def drive(
    follower: WaypointFollower, pose: Pose2D, dt: float = 0.05, steps: int = 2000
) -> tuple[Pose2D, list[tuple[float, float, str, float]]]:
    trace = []
    for _ in range(steps):
        cmd = follower.step(pose)
        target = follower.path[min(cmd.waypoint, len(follower.path) - 1)]
        trace.append(
            (cmd.v, cmd.omega, cmd.status.value, math.hypot(target[0] - pose.x, target[1] - pose.y))
        )
        if cmd.status is FollowStatus.ARRIVED:
            break
        th = pose.theta + cmd.omega * dt
        pose = Pose2D(pose.x + cmd.v * dt * math.cos(th), pose.y + cmd.v * dt * math.sin(th), th)
    return pose, trace


def test_turns_first_then_drives_and_arrives_within_delta_xy() -> None:
    f = WaypointFollower()
    f.set_path(np.array([[1.0, 0.0], [1.0, 1.5]]))
    end, trace = drive(f, Pose2D(0.0, 0.0, math.pi / 2))
    assert trace[-1][2] == "arrived"
    assert math.hypot(end.x - 1.0, end.y - 1.5) <= 0.03
    # it turned on the spot before it drove: no forward speed while the error was large
    first_drive = next(i for i, s in enumerate(trace) if s[2] == "driving")
    assert first_drive > 5 and all(v == 0.0 for v, *_ in trace[:first_drive])
    # angular speed shrinks as the heading error shrinks
    omegas = [abs(w) for v, w, s, _ in trace[:first_drive]]
    assert omegas[-1] < omegas[0]
    # linear speed decreases as the last waypoint gets close
    final = [(d, v) for v, _, s, d in trace if s == "driving" and d < 0.3]
    ds, vs = np.array(final).T
    assert np.all(np.diff(vs)[np.diff(ds) < 0] <= 1e-4)  # (cos of a shrinking error)
    assert vs[-1] < 0.1


def test_intermediate_waypoints_are_passed_not_stopped_at() -> None:
    f = WaypointFollower()
    f.set_path(np.array([[0.5, 0.0], [1.0, 0.0], [1.5, 0.0], [2.0, 0.05]]))
    _, trace = drive(f, Pose2D(0.0, 0.0, 0.0))
    speeds = [v for v, _, s, d in trace if s == "driving"]
    assert trace[-1][2] == "arrived"
    assert min(speeds[5 : len(speeds) // 2]) > 0.2  # no stop at 0.5 m or 1.0 m


def test_overshoot_is_detected_and_corrected() -> None:
    f = WaypointFollower()
    f.set_path(np.array([[1.0, 0.0]]))
    assert f.step(Pose2D(0.0, 0.0, 0.0)).status is FollowStatus.DRIVING
    f.step(Pose2D(1.04, 0.0, 0.0))  # just past it, distance 0.04
    cmd = f.step(Pose2D(1.10, 0.0, 0.0))  # and getting farther
    assert f.overshoots == 1
    assert cmd.status is FollowStatus.TURNING and cmd.v == 0.0
    end, trace = drive(f, Pose2D(1.10, 0.0, 0.0))
    assert trace[-1][2] == "arrived" and abs(end.x - 1.0) <= 0.03


def test_config_is_checked() -> None:
    assert ControllerConfig().delta_theta == 0.15 and ControllerConfig().delta_xy == 0.03
    with pytest.raises(CollabslamError, match="delta_xy"):
        ControllerConfig(delta_xy=0.0)
    with pytest.raises(CollabslamError, match="realign_rad"):
        ControllerConfig(realign_rad=0.1)


def test_remaining_is_the_robot_leg_plus_the_rest_of_the_path() -> None:
    rng = np.random.default_rng(2)
    for n in (1, 2, 9, 40):
        path = rng.normal(size=(n, 2)) * 3
        f = WaypointFollower()
        f.set_path(path)
        for _ in range(3):
            x, y = rng.normal(size=2)
            pose = Pose2D(float(x), float(y), 0.0)
            pts = np.vstack([[pose.x, pose.y], path[f.index :]])
            want = float(np.hypot(*np.diff(pts, axis=0).T).sum())
            assert f.remaining_m(pose) == pytest.approx(want, rel=1e-12)
            f.step(pose)
