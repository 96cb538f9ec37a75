from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D, wrap_angle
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


class _PlainFollower(WaypointFollower):
    """The follower as it was: waypoints read from the array, the turn rate by np.clip."""

    def plain(self, pose: Pose2D) -> tuple[float, float, FollowStatus, int]:
        cfg = self.config
        while not self.done:
            tx, ty = self._path[self._index]
            dist = math.hypot(tx - pose.x, ty - pose.y)
            last = self._index == len(self._path) - 1
            tol = cfg.delta_xy if last else max(cfg.pass_radius_m, cfg.delta_xy)
            if dist <= tol or (not last and self._passed(pose, dist)):
                self._advance(pose)
                continue
            break
        if self.done:
            return (0.0, 0.0, FollowStatus.ARRIVED, self._index)
        tx, ty = self._path[self._index]
        error = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - pose.theta)
        omega = float(np.clip(cfg.k_omega * error, -cfg.max_omega, cfg.max_omega))
        if self._driving and self._progress(pose) > 1.0:
            self.overshoots += 1
            self._driving = False
        if self._driving and abs(error) > cfg.realign_rad:
            self._driving = False
        if not self._driving:
            if abs(error) < cfg.delta_theta:
                self._driving = True
                self._leg_start = (pose.x, pose.y)
            else:
                return (0.0, omega, FollowStatus.TURNING, self._index)
        to_go = float(np.hypot(tx - pose.x, ty - pose.y)) + self._after[self._index]
        v = max(cfg.min_speed, min(cfg.max_speed, cfg.k_v * to_go)) * max(0.0, math.cos(error))
        return (v, omega, FollowStatus.DRIVING, self._index)


def _plain_remaining(f: _PlainFollower, pose: Pose2D) -> float:
    if f.done:
        return 0.0
    tx, ty = f.path[f.index]
    return float(np.hypot(tx - pose.x, ty - pose.y)) + f._after[f.index]


@pytest.mark.parametrize("seed", range(10))
def test_follower_commands_equal_the_plain_array_version(seed: int) -> None:
    """Driving a unicycle along random paths: every command bit for bit the same."""
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.uniform(-0.6, 0.6, (int(rng.integers(1, 12)), 2)), axis=0)
    ours, plain = WaypointFollower(), _PlainFollower()
    ours.set_path(path)
    plain.set_path(path)
    x, y, th = 0.0, 0.0, float(rng.uniform(-math.pi, math.pi))
    for _ in range(600):
        pose = Pose2D(x, y, th)
        assert ours.remaining_m(pose) == _plain_remaining(plain, pose)
        c, p = ours.step(pose), plain.plain(pose)
        assert (c.v, c.omega, c.status, c.waypoint) == p
        x += 0.1 * c.v * math.cos(th)
        y += 0.1 * c.v * math.sin(th)
        th = math.remainder(th + 0.1 * c.omega, 2 * math.pi)
    assert ours.done, "the drive ended at the goal"
