"""Sensors: a planar LIDAR that sees walls and other robots, and drifting wheel odometry.

LIDAR (``sensor_msgs/LaserScan`` semantics, REP 117): beam ``k`` points at
``angle_min + k * angle_increment`` radians from the robot's heading; its range is the
distance from the sensor (``mount_x`` metres ahead of the robot centre) to the first wall
or robot, plus Gaussian noise, clipped to ``[0, max_range]``; a beam that hits nothing
within ``max_range`` is ``inf``. Walls are traced through the blocked cells with
:func:`collabslam.raycast.cast_rays_many` (exact to the cell boundary); other robots are
discs, intersected analytically, so a robot is seen at its true surface.

Odometry: the model of :class:`collabslam.scenario.OdometryNoise`; each robot integrates
noisy measurements of its true motion increments, starting at the identity (every robot's
odometry frame is its own start pose, DESIGN.md).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, compose, relative
from collabslam.raycast import cast_rays_many
from collabslam.scenario import LidarConfig, OdometryNoise
from collabslam.world import MapInfo

FloatArray = NDArray[np.float64]


def sensor_poses(poses: FloatArray, mount_x: float) -> FloatArray:
    """(P, 3) sensor poses for (P, 3) robot poses with the sensor ``mount_x`` m ahead."""
    out = np.array(poses, dtype=np.float64).reshape(-1, 3)
    if mount_x:
        out[:, 0] += mount_x * np.cos(out[:, 2])
        out[:, 1] += mount_x * np.sin(out[:, 2])
    return out


@numba.njit(cache=True, nogil=True)
def _disc_kernel(
    origins: FloatArray,
    angle_min: float,
    increment: float,
    centres: FloatArray,
    radii: FloatArray,
    exclude_self: bool,
    out: FloatArray,
) -> None:
    """For each sensor and disc, only the beams inside the disc's angular extent are
    intersected (a handful), so the cost is O(P * D + hits), not O(P * D * B)."""
    n_pose, n_beam = out.shape
    for p in range(n_pose):
        ox, oy, theta = origins[p, 0], origins[p, 1], origins[p, 2]
        for j in range(centres.shape[0]):
            if exclude_self and j == p:
                continue
            cx = centres[j, 0] - ox
            cy = centres[j, 1] - oy
            d2 = cx * cx + cy * cy
            r = radii[j]
            r2 = r * r
            if d2 <= r2:  # sensor inside the disc: every beam is stopped at once
                for b in range(n_beam):
                    out[p, b] = 0.0
                continue
            half_width = math.asin(r / math.sqrt(d2))
            bearing = math.atan2(cy, cx) - theta
            bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
            for shift in (-2.0 * math.pi, 0.0, 2.0 * math.pi):
                lo = (bearing + shift - half_width - angle_min) / increment
                hi = (bearing + shift + half_width - angle_min) / increment
                k0 = max(int(math.ceil(lo)), 0)
                k1 = min(int(math.floor(hi)), n_beam - 1)
                for k in range(k0, k1 + 1):
                    a = theta + angle_min + k * increment
                    along = math.cos(a) * cx + math.sin(a) * cy
                    perp2 = d2 - along * along
                    if along < 0.0 or perp2 > r2:
                        continue
                    t = along - math.sqrt(r2 - perp2)
                    if t < out[p, k]:
                        out[p, k] = t


def disc_ranges(
    origins: FloatArray,
    angles: FloatArray,
    centres: FloatArray,
    radii: FloatArray,
    *,
    exclude_self: bool = True,
) -> FloatArray:
    """Exact distances along beams to the first disc they hit.

    Parameters
    ----------
    origins : (P, 3) sensor poses (x m, y m, theta rad).
    angles : (B,) evenly spaced increasing beam angles relative to each pose's theta, rad.
    centres : (D, 2) disc centres (the robots), metres; disc ``p`` belongs to sensor ``p``.
    radii : (D,) disc radii, metres.
    exclude_self : ignore disc ``p`` for sensor ``p`` (a robot does not see itself).

    Returns
    -------
    (P, B) float64 ranges in metres, ``inf`` where no disc is hit. A sensor inside another
    disc sees it at range 0 on every beam.
    """
    origins = np.ascontiguousarray(origins, dtype=np.float64).reshape(-1, 3)
    angles = np.asarray(angles, dtype=np.float64).ravel()
    out = np.full((origins.shape[0], angles.shape[0]), np.inf)
    if centres.shape[0] == 0 or angles.shape[0] == 0:
        return out
    increment = float(angles[1] - angles[0]) if angles.shape[0] > 1 else 1.0
    _disc_kernel(
        origins,
        float(angles[0]),
        increment,
        np.ascontiguousarray(centres, dtype=np.float64).reshape(-1, 2),
        np.ascontiguousarray(radii, dtype=np.float64).ravel(),
        exclude_self,
        out,
    )
    return out


def disc_ranges_reference(
    origin: Pose2D, angle: float, centre: tuple[float, float], radius: float
) -> float:
    """Slow, obvious ray-disc intersection for one beam (tests compare against it)."""
    ux, uy = math.cos(origin.theta + angle), math.sin(origin.theta + angle)
    fx, fy = origin.x - centre[0], origin.y - centre[1]
    # |f + t u|^2 = r^2  ->  t^2 + 2 (f.u) t + |f|^2 - r^2 = 0
    b = fx * ux + fy * uy
    c = fx * fx + fy * fy - radius * radius
    if c <= 0.0:
        return 0.0
    disc = b * b - c
    if disc < 0.0:
        return math.inf
    t = -b - math.sqrt(disc)
    return t if t >= 0.0 else math.inf


class Lidar:
    """Scans for all robots at once: walls via ray casting, robots as discs, then noise."""

    def __init__(self, config: LidarConfig, info: MapInfo) -> None:
        self.config = config
        self.info = info
        self.angles = config.angles()
        self._blocked = np.ascontiguousarray(info.blocked)

    def true_ranges(self, poses: FloatArray, radii: FloatArray) -> FloatArray:
        """(P, B) noise-free ranges (metres, ``inf`` = no return) from (P, 3) robot poses."""
        cfg = self.config
        origins = sensor_poses(poses, cfg.mount_x)
        grid = self.info.grid
        walls = cast_rays_many(
            self._blocked,
            grid.resolution,
            grid.origin,
            origins,
            self.angles,
            cfg.max_range,
            outside_blocked=True,
        )
        if poses.shape[0] > 1:
            robots = disc_ranges(origins, self.angles, poses[:, :2], radii)
            np.minimum(walls, robots, out=walls)
        walls[walls > cfg.max_range] = np.inf
        return walls

    def measure(self, true: FloatArray, rng: np.random.Generator) -> FloatArray:
        """Add range noise to finite returns and clip them to [0, max_range]."""
        cfg = self.config
        if cfg.range_std <= 0.0:
            return true.copy()
        noisy = rng.standard_normal(true.shape)
        noisy *= cfg.range_std
        noisy += true  # inf stays inf
        # Clip finite returns into [0, max_range]; no-return beams (inf) stay inf.
        np.clip(noisy, 0.0, cfg.max_range, out=noisy, where=noisy < np.inf)
        return noisy


class Odometry:
    """One robot's wheel odometry: integrates noisy motion increments from its start pose.

    Parameters
    ----------
    noise : the error model.
    rng : this robot's own generator (draws the constant scale errors at construction).
    """

    __slots__ = ("noise", "rng", "pose", "scale_d", "scale_a", "distance", "turned")

    def __init__(self, noise: OdometryNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self.pose = Pose2D()
        e = noise.scale_error
        self.scale_d = 1.0 + (float(rng.uniform(-e, e)) if e > 0 else 0.0)
        self.scale_a = 1.0 + (float(rng.uniform(-e, e)) if e > 0 else 0.0)
        self.distance = 0.0
        self.turned = 0.0

    def update(self, before: Pose2D, after: Pose2D) -> Pose2D:
        """Measure the true motion ``before -> after`` (map frame) and return the odometry
        pose (robot's start frame)."""
        step = relative(before, after)
        d = math.hypot(step.x, step.y)
        a = abs(step.theta)
        self.distance += d
        self.turned += a
        n = self.noise
        sd = n.translation_std * math.sqrt(d)
        sa = math.sqrt(n.rotation_std**2 * a + n.heading_std**2 * d)
        ex, ey, ea = self.rng.normal(0.0, 1.0, 3) if (sd > 0 or sa > 0) else (0.0, 0.0, 0.0)
        measured = Pose2D(
            step.x * self.scale_d + sd * ex,
            step.y * self.scale_d + sd * ey,
            step.theta * self.scale_a + sa * ea,
        )
        self.pose = compose(self.pose, measured)
        return self.pose
