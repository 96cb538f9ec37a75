"""Sensors: a planar LIDAR that sees walls and other robots, and drifting wheel odometry.

LIDAR (``sensor_msgs/LaserScan`` semantics, REP 117): beam ``k`` points at
``angle_min + k * angle_increment`` radians from the robot's heading; its range is the
distance from the sensor (``mount_x`` metres ahead of the robot centre) to the first wall
or robot, plus Gaussian noise, clipped to ``[0, max_range]``; a beam that hits nothing
within ``max_range`` is ``inf``. Walls are traced through the blocked cells exactly to the
cell boundary: :func:`cast_walls` is :func:`collabslam.raycast.cast_rays_many` (the
Amanatides-Woo traversal) with sphere-tracing jumps through open space by a precomputed
free radius (Hart 1996, "Sphere tracing"), about 2.5x faster on seed_meeting; the tests
check both give the same ranges. Other robots are discs, intersected analytically, so a
robot is seen at its true surface.

Odometry: the model of :class:`collabslam.sim.scenario.OdometryNoise`; each robot integrates
noisy measurements of its true motion increments, starting at the identity (every robot's
odometry frame is its own start pose, docs/architecture.md).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, compose, relative
from collabslam.grid import euclidean_distance
from collabslam.raycast import traversal_start
from collabslam.robot import LidarConfig
from collabslam.sim.scenario import OdometryNoise
from collabslam.sim.world import MapInfo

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


#: Sphere-tracing steps are taken only where the free radius is at least this many cells;
#: closer to walls the exact cell-by-cell traversal runs.
_MARCH_MIN_CELLS = 2.0


def free_radius(blocked: NDArray[np.bool_]) -> NDArray[np.float32]:
    """(H, W) float32: for each passable cell, a radius in cells such that the disc of that
    radius around ANY point of the cell holds no blocked cell (and stays inside the grid).

    The exact centre-to-centre distance to the nearest blocked cell (the grid's outside
    counting as blocked), minus sqrt(2): half a diagonal for the point within its cell, half
    for the nearest point of the blocked cell. 0 on blocked cells.
    """
    passable = np.pad((~blocked).astype(np.uint8), 1, constant_values=0)
    dist = euclidean_distance(passable)[1:-1, 1:-1]
    return np.maximum(dist - np.float32(math.sqrt(2.0)) - np.float32(1e-4), 0.0).astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _march_kernel(
    blocked: NDArray[np.bool_],
    radius: NDArray[np.float32],
    x0: float,
    y0: float,
    cos_o: float,
    sin_o: float,
    res: float,
    poses: FloatArray,
    angles: FloatArray,
    max_cells: float,
    out: FloatArray,
) -> None:
    """Wall ranges (metres) with outside-the-grid blocked: long jumps through open space by
    the free radius (sphere tracing: the jumped segment holds no blocked cell), then the
    exact Amanatides-Woo traversal near walls, so the first blocked cell entered, and the
    distance to its boundary, are those of a plain traversal."""
    h, w = blocked.shape
    yaw = math.atan2(sin_o, cos_o)
    for p in range(poses.shape[0]):
        dx = poses[p, 0] - x0
        dy = poses[p, 1] - y0
        c0 = (cos_o * dx + sin_o * dy) / res
        r0 = (-sin_o * dx + cos_o * dy) / res
        for b in range(angles.shape[0]):
            heading = poses[p, 2] - yaw + angles[b]
            dr = math.sin(heading)
            dc = math.cos(heading)
            row = int(math.floor(r0))
            col = int(math.floor(c0))
            if row < 0 or row >= h or col < 0 or col >= w or blocked[row, col]:
                out[p, b] = 0.0
                continue
            t = 0.0
            result = np.inf
            while True:
                # Jump while the free radius allows it.
                jump = radius[row, col]
                while jump >= _MARCH_MIN_CELLS:
                    t += jump
                    if t > max_cells:
                        break
                    row = int(math.floor(r0 + t * dr))
                    col = int(math.floor(c0 + t * dc))
                    jump = radius[row, col]
                if t > max_cells:
                    break
                # Exact traversal from the point at t until a hit or open space again.
                pr = r0 + t * dr
                pc = c0 + t * dc
                step_r, t_max_r, t_delta_r = traversal_start(pr, row, dr)
                step_c, t_max_c, t_delta_c = traversal_start(pc, col, dc)
                t_max_r += t
                t_max_c += t
                reopen = False
                while True:
                    if t_max_r < t_max_c:
                        t_cross = t_max_r
                        row += step_r
                        t_max_r += t_delta_r
                    else:
                        t_cross = t_max_c
                        col += step_c
                        t_max_c += t_delta_c
                    if t_cross > max_cells:
                        t = t_cross
                        break
                    if row < 0 or row >= h or col < 0 or col >= w or blocked[row, col]:
                        result = t_cross
                        break
                    if radius[row, col] >= _MARCH_MIN_CELLS:
                        t = t_cross
                        reopen = True
                        break
                if not reopen:
                    break
            out[p, b] = result * res


def cast_walls(
    blocked: NDArray[np.bool_],
    radius: NDArray[np.float32],
    resolution: float,
    origin: Pose2D,
    poses: FloatArray,
    angles: FloatArray,
    max_range: float,
) -> FloatArray:
    """Wall ranges like :func:`collabslam.raycast.cast_rays_many` with
    ``outside_blocked=True`` (the tests check they agree), faster in open space.

    Parameters
    ----------
    blocked : (H, W) bool, nav layout. radius : :func:`free_radius` of ``blocked``.
    poses : (P, 3) sensor poses, map frame. angles : (B,) radians from each heading.

    Returns
    -------
    (P, B) float64 metres; ``inf`` where nothing is hit within ``max_range``.
    """
    poses = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
    out = np.empty((poses.shape[0], angles.shape[0]))
    _march_kernel(
        blocked,
        radius,
        origin.x,
        origin.y,
        math.cos(origin.theta),
        math.sin(origin.theta),
        resolution,
        poses,
        np.ascontiguousarray(angles, dtype=np.float64),
        max_range / resolution,
        out,
    )
    return out


class Lidar:
    """Scans for all robots at once: walls via ray casting, robots as discs, then noise."""

    def __init__(self, config: LidarConfig, info: MapInfo) -> None:
        self.config = config
        self.info = info
        self.angles = config.angles()
        self._blocked = np.ascontiguousarray(info.blocked)
        self._radius = free_radius(self._blocked)

    def true_ranges(self, poses: FloatArray, radii: FloatArray) -> FloatArray:
        """(P, B) noise-free ranges (metres, ``inf`` = no return) from (P, 3) robot poses."""
        cfg = self.config
        origins = sensor_poses(poses, cfg.mount_x)
        grid = self.info.grid
        walls = cast_walls(
            self._blocked,
            self._radius,
            grid.resolution,
            grid.origin,
            origins,
            self.angles,
            cfg.max_range,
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

    __slots__ = (
        "noise",
        "rng",
        "pose",
        "scale_d",
        "scale_a",
        "distance",
        "turned",
        "_normals",
        "_next",
    )

    #: Standard normals are drawn in blocks of this many ticks (3 each): one generator call
    #: per block instead of per tick; the sequence is the same for a given seed.
    _BLOCK = 256

    def __init__(self, noise: OdometryNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self.pose = Pose2D()
        e = noise.scale_error
        self.scale_d = 1.0 + (float(rng.uniform(-e, e)) if e > 0 else 0.0)
        self.scale_a = 1.0 + (float(rng.uniform(-e, e)) if e > 0 else 0.0)
        self.distance = 0.0
        self.turned = 0.0
        self._normals: list[float] = []
        self._next = 0

    def _three_normals(self) -> tuple[float, float, float]:
        if self._next >= len(self._normals):
            self._normals = self.rng.standard_normal(3 * self._BLOCK).tolist()
            self._next = 0
        k = self._next
        self._next += 3
        return self._normals[k], self._normals[k + 1], self._normals[k + 2]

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
        ex, ey, ea = self._three_normals() if (sd > 0 or sa > 0) else (0.0, 0.0, 0.0)
        measured = Pose2D(
            step.x * self.scale_d + sd * ex,
            step.y * self.scale_d + sd * ey,
            step.theta * self.scale_a + sa * ea,
        )
        self.pose = compose(self.pose, measured)
        return self.pose
