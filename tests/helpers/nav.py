"""A tiny kinematic world for navigation tests: true-pose unicycle, grid ray casting, and a
perfect-pose "SLAM" map built from the scans. Independent of the simulator on purpose (it
drives controllers through the robot interface, collabslam.robot, as the simulator does),
so the navigation tests check navigation only."""

from __future__ import annotations

import math

import numpy as np

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.raycast import cast_rays
from collabslam.robot import Controller, MapSource, Observation

ANGLES = np.linspace(-math.pi / 2, math.pi / 2, 181)
MAX_RANGE = 5.6


def Obs(
    t: float,
    ranges: np.ndarray,
    angles: np.ndarray,
    scan_t: float,
    max_range: float,
    odom: Pose2D,
    slam_pose: Pose2D | None = None,
    slam: MapSource | None = None,
) -> Observation:
    """An :class:`~collabslam.robot.Observation` of robot "r" (positional, for brevity)."""
    return Observation(t, "r", ranges, angles, scan_t, max_range, odom, slam_pose, slam)


class PerfectSlam:
    """Marks cells along each beam free and the hit cell occupied (true poses)."""

    def __init__(self, truth: OccupancyGrid) -> None:
        self.truth = truth
        self.data = np.full(truth.shape, -1, np.int8)

    def integrate(self, pose: Pose2D, ranges: np.ndarray) -> None:
        res = self.truth.resolution
        reach = np.where(np.isfinite(ranges), ranges, 3.0)
        steps = np.arange(0.0, 1.0, 0.5 * res / MAX_RANGE)
        a = pose.theta + ANGLES
        d = reach[:, None] * steps[None, :]
        pts = np.stack([pose.x + d * np.cos(a)[:, None], pose.y + d * np.sin(a)[:, None]], -1)
        cells = self.truth.world_to_cell(pts.reshape(-1, 2))
        ok = self.truth.in_bounds(cells)
        self.data[cells[ok, 0], cells[ok, 1]] = 0
        hit = np.isfinite(ranges)
        end = np.stack(
            [
                pose.x + (ranges[hit] + 0.5 * res) * np.cos(a[hit]),
                pose.y + (ranges[hit] + 0.5 * res) * np.sin(a[hit]),
            ],
            -1,
        )
        cells = self.truth.world_to_cell(end)
        ok = self.truth.in_bounds(cells)
        self.data[cells[ok, 0], cells[ok, 1]] = 100

    def grid(self) -> OccupancyGrid:
        return self.truth.with_data(self.data.copy())


def fits(truth: OccupancyGrid, blocked_dist: np.ndarray, pose: Pose2D, radius: float) -> bool:
    cell = truth.world_to_cell(np.array([[pose.x, pose.y]]))[0]
    if not truth.in_bounds(cell[None])[0]:
        return False
    return bool(blocked_dist[cell[0], cell[1]] > radius)


def run(
    truth: OccupancyGrid,
    ctrl: Controller,
    start: Pose2D,
    seconds: float,
    *,
    dt: float = 0.1,
    radius: float = 0.225,
    slam: bool = False,
) -> tuple[np.ndarray, PerfectSlam | None]:
    """Drive ``ctrl`` for ``seconds``; returns the (T, 3) true poses and the map (if any).
    A move that would overlap a wall is not made (the robot stays, as if blocked)."""
    import cv2

    blocked = ~truth.free
    dist = cv2.distanceTransform((~blocked).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    dist = dist * truth.resolution
    mapper = PerfectSlam(truth) if slam else None
    pose = start
    track = []
    for k in range(int(round(seconds / dt))):
        t = k * dt
        ranges = cast_rays(blocked, truth.resolution, truth.origin, pose, ANGLES, MAX_RANGE)
        if mapper is not None:
            mapper.integrate(pose, ranges)
        obs = Obs(t, ranges, ANGLES, t, MAX_RANGE, pose, pose if slam else None, mapper)
        v, w = ctrl.command(obs)
        v = float(np.clip(v, -0.5, 0.5))
        w = float(np.clip(w, -1.5, 1.5))
        th = pose.theta + w * dt
        nxt = Pose2D(
            pose.x + v * dt * math.cos(th),
            pose.y + v * dt * math.sin(th),
            math.atan2(math.sin(th), math.cos(th)),
        )
        pose = nxt if fits(truth, dist, nxt, radius) else Pose2D(pose.x, pose.y, th)
        track.append(pose.as_array())
    return np.array(track), mapper


def longest_stay(track: np.ndarray, dt: float, radius: float = 0.3) -> float:
    """Longest time (s) the robot stays within ``radius`` of where a stay began."""
    worst, j, n = 0, 0, len(track)
    for i in range(n):
        j = max(j, i)
        while j + 1 < n and math.hypot(*(track[j + 1, :2] - track[i, :2])) <= radius:
            j += 1
        worst = max(worst, j - i)
    return worst * dt


def rooms_world() -> OccupancyGrid:
    """8 x 6 m: a corridor, two rooms off it through doors, and a dead-end cubby."""
    data = np.zeros((120, 160), np.int8)
    data[:2, :] = data[-2:, :] = data[:, :2] = data[:, -2:] = 100
    data[60:62, :] = 100  # wall between corridor (bottom) and rooms (top)
    data[60:62, 30:48] = 0  # door 1 (0.9 m)
    data[60:62, 110:128] = 0  # door 2
    data[62:, 80:82] = 100  # wall between the two rooms
    data[20:22, 100:158] = 100  # a dead-end cubby along the corridor's right end
    data[2:20, 100:102] = 100
    return OccupancyGrid(data, 0.05, Pose2D())
