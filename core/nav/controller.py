"""Waypoint controller for a differential-drive robot (the paper's section IV.B).

Reference: "Multi-Agent Collaborative Map Exploration" (uob-ir-g10), IV.B: the robot turns
toward the next waypoint until its heading error is below ``delta_theta`` (0.15 rad), then
drives until it is within ``delta_xy`` (0.03 m) of it, with angular and linear speed
decreasing as the respective error shrinks.

Details this module adds (documented in docs/navigation.md):

- While driving, the heading keeps being corrected proportionally; if the error grows past
  ``realign_rad`` the robot stops and turns in place again.
- Intermediate waypoints only need to be passed within ``pass_radius_m``; the paper's
  ``delta_xy`` applies to the last one, so a long path is not crawled cell by cell.
- Overshoot: when the robot, still outside the tolerance, has gone past the waypoint (its
  projection onto the leg from where it started driving lies beyond the waypoint), it
  counts an overshoot, stops and turns back instead of driving on.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D, wrap_angle
from collabslam.io.config import check_bounds

FloatArray = NDArray[np.float64]


class FollowStatus(str, enum.Enum):
    """What :meth:`WaypointFollower.step` is doing."""

    IDLE = "idle"
    TURNING = "turning"
    DRIVING = "driving"
    ARRIVED = "arrived"


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Waypoint controller settings (metres, radians, seconds).

    Attributes
    ----------
    delta_theta : heading error below which the robot starts driving (paper: 0.15).
    delta_xy : distance to the last waypoint that counts as arrived (paper: 0.03).
    pass_radius_m : distance at which an intermediate waypoint counts as passed.
    realign_rad : heading error while driving that makes the robot stop and turn again.
    max_speed : linear speed cap, m/s.
    max_omega : angular speed cap, rad/s.
    k_v : linear gain, 1/s: ``v = min(max_speed, k_v * distance_to_go)`` (along the
        remaining waypoints), times ``cos(error)``.
    k_omega : angular gain, 1/s: ``omega = clip(k_omega * error)``.
    min_speed : floor of the linear speed while driving, so the last centimetres finish.
    """

    delta_theta: float = field(default=0.15, metadata={"gt": 0.0})
    delta_xy: float = field(default=0.03, metadata={"gt": 0.0})
    pass_radius_m: float = field(default=0.15, metadata={"gt": 0.0})
    realign_rad: float = field(default=0.6, metadata={"gt": 0.0})
    max_speed: float = field(default=0.4, metadata={"gt": 0.0})
    max_omega: float = field(default=1.0, metadata={"gt": 0.0})
    k_v: float = field(default=1.0, metadata={"gt": 0.0})
    k_omega: float = field(default=2.0, metadata={"gt": 0.0})
    min_speed: float = field(default=0.02, metadata={"gt": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="controller")
        if self.realign_rad < self.delta_theta:
            raise CollabslamError(
                f"controller realign_rad ({self.realign_rad}) must be at "
                f"least delta_theta ({self.delta_theta})"
            )


@dataclass(frozen=True, slots=True)
class FollowCommand:
    """One control step: velocities and status."""

    v: float
    omega: float
    status: FollowStatus
    waypoint: int


class WaypointFollower:
    """Follow a list of waypoints with the paper's turn-then-drive law.

    >>> f = WaypointFollower()
    >>> f.set_path(np.array([[1.0, 0.0]]))
    >>> cmd = f.step(Pose2D(0.0, 0.0, math.pi / 2))
    >>> cmd.status.value, cmd.v, round(cmd.omega, 3)
    ('turning', 0.0, -1.0)
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = config or ControllerConfig()
        self._path = np.zeros((0, 2))
        self._after: list[float] = []
        self._index = 0
        self._driving = False
        self._leg_start = (0.0, 0.0)
        self.overshoots = 0

    @property
    def path(self) -> FloatArray:
        return self._path

    @property
    def index(self) -> int:
        """Index of the waypoint being approached."""
        return self._index

    @property
    def done(self) -> bool:
        return self._index >= len(self._path)

    def set_path(self, points: FloatArray) -> None:
        """Replace the waypoints: (N, 2) map-frame metres, in order."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self._path = pts
        # the length of the path from each waypoint to the end, once per path (summed in
        # order from the end: the same figure whatever the memory layout, which numpy's
        # vectorised sums are not)
        legs = np.hypot(*np.diff(pts, axis=0).T).tolist() if len(pts) > 1 else []
        after = [0.0] * len(pts)
        for k in range(len(legs) - 1, -1, -1):
            after[k] = after[k + 1] + legs[k]
        self._after = after
        self._index = 0
        self._driving = False
        self.overshoots = 0

    def remaining_m(self, pose: Pose2D) -> float:
        """Distance to go along the remaining waypoints."""
        if self.done:
            return 0.0
        tx, ty = self._path[self._index]
        return float(np.hypot(tx - pose.x, ty - pose.y)) + self._after[self._index]

    def step(self, pose: Pose2D) -> FollowCommand:
        """The command for the robot at ``pose`` (same frame as the waypoints)."""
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
            return FollowCommand(0.0, 0.0, FollowStatus.ARRIVED, self._index)
        tx, ty = self._path[self._index]
        dist = math.hypot(tx - pose.x, ty - pose.y)
        error = wrap_angle(math.atan2(ty - pose.y, tx - pose.x) - pose.theta)
        omega = float(np.clip(cfg.k_omega * error, -cfg.max_omega, cfg.max_omega))
        if self._driving and self._overshot(pose):
            self.overshoots += 1
            self._driving = False
        if self._driving and abs(error) > cfg.realign_rad:
            self._driving = False
        if not self._driving:
            if abs(error) < cfg.delta_theta:
                self._driving = True
                self._leg_start = (pose.x, pose.y)
            else:
                return FollowCommand(0.0, omega, FollowStatus.TURNING, self._index)
        to_go = self.remaining_m(pose)
        v = max(cfg.min_speed, min(cfg.max_speed, cfg.k_v * to_go)) * max(0.0, math.cos(error))
        return FollowCommand(v, omega, FollowStatus.DRIVING, self._index)

    def _advance(self, pose: Pose2D) -> None:
        self._index += 1
        self._leg_start = (pose.x, pose.y)

    def _progress(self, pose: Pose2D) -> float:
        """Projection of the pose onto the current leg, as a fraction of the leg (1 = at
        the waypoint)."""
        sx, sy = self._leg_start
        tx, ty = self._path[self._index]
        lx, ly = tx - sx, ty - sy
        norm = lx * lx + ly * ly
        if norm < 1e-12:
            return 1.0
        return ((pose.x - sx) * lx + (pose.y - sy) * ly) / norm

    def _passed(self, pose: Pose2D, dist: float) -> bool:
        """An intermediate waypoint is passed when the robot is beyond it along the leg and
        near it."""
        return self._progress(pose) >= 1.0 and dist <= 2.0 * self.config.pass_radius_m

    def _overshot(self, pose: Pose2D) -> bool:
        # still outside the tolerance (else it would have arrived) yet beyond the waypoint
        return self._progress(pose) > 1.0
