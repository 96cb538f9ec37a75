"""Merge pairs from real laser logs: one robot's log split into two overlapping halves.

A "corrected" CARMEN log (Intel Research Lab, ACES; ../shared/datasets) holds every scan
with the pose a SLAM run gave it: a reference trajectory. Split in two overlapping halves
(scans ``[0, stop_a)`` and ``[start_b, n)``), each half is what one robot would have
mapped. Each half's map is drawn from the real beams (ray casting with hit and crossing
counts, as an occupancy SLAM draws them) at its poses plus a seeded pose error
(:class:`Warp`: a smooth bend and stretch of the whole map, the residual distortion of a
SLAM, plus per-scan jitter), or a SLAM run's own map and trajectory are given
(:func:`log_case`); each map is expressed in its own frame (its first believed pose), as
a robot's SLAM map is.

Truth: the rigid transform that best maps each half's believed trajectory onto the
reference trajectory (2D Procrustes over the half's scan positions) places each map in
the reference frame; ``T_ab = W_a^-1 W_b``. Without pose error it is exactly the relative
pose of the halves' first scans. The per-half residual of that fit (``distortion``, metres
RMS) says how far the map is from any rigid copy of the truth.

The log is read by the project's CARMEN reader, :mod:`collabslam.io.carmen` (its
``FLASER`` records).

References: the logs' providers (D. Haehnel, Intel; P. Beeson, ACES) via the Radish
repository; Kümmerle et al., "On measuring the accuracy of SLAM algorithms", Autonomous
Robots 27(4), 2009, for the use of corrected logs as reference trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.io import carmen
from collabslam.merge.evaluation import MergeCase, known_overlap
from collabslam.merge.types import FloatArray


@dataclass(frozen=True, slots=True, eq=False)
class LaserLog:
    """The front-laser scans of a log with their reference poses.

    Attributes
    ----------
    name : the log's file stem.
    ranges : (N, B) metres (``inf``: no return, NaN: an invalid reading).
    angles : (B,) beam angles, radians CCW from the heading.
    poses : (N, 3) reference poses (x m, y m, theta rad) of the laser.
    times : (N,) seconds.
    """

    name: str
    ranges: FloatArray
    angles: FloatArray
    poses: FloatArray
    times: FloatArray

    @property
    def scans(self) -> int:
        return int(self.ranges.shape[0])


def read_log(path: str | Path) -> LaserLog:
    """A CARMEN log's front-laser (``FLASER``) scans with their poses, read by the
    project's CARMEN reader (:func:`collabslam.io.carmen.read_scans`). A scan's reference
    pose is the laser's: the base pose of the record composed with the laser's mounting
    (``robot_frontlaser_offset``). In a corrected log (Intel, ACES) the record's odometry
    *is* the corrected trajectory (its pose and odometry fields are equal). No-return
    readings are ``inf``, invalid ones NaN (the reader's rules); both mark no wall.

    Raises
    ------
    CarmenError
        The file cannot be read, a FLASER line is malformed (the message names the line),
        or the log holds no FLASER scan.
    MergeError
        The scans do not all have the same number of beams.
    """
    src = Path(path)
    scans = carmen.read_scans(src, message="FLASER")
    beams = {s.ranges.shape[0] for s in scans.scans}
    if len(beams) != 1:
        raise MergeError(f"{src}: FLASER scans with different beam counts {sorted(beams)}")
    mount = scans.laser_pose
    return LaserLog(
        src.name.split(".")[0],
        np.stack([s.ranges for s in scans.scans]).astype(np.float64),
        np.asarray(scans.scans[0].angles, dtype=np.float64),
        np.array([compose(s.odom, mount).as_array() for s in scans.scans], dtype=np.float64),
        np.array([s.stamp for s in scans.scans], dtype=np.float64),
    )


@dataclass(frozen=True, slots=True)
class Warp:
    """A mapper's pose error: a smooth, globally consistent warp of its whole map (what a
    SLAM with loop closure leaves: places revisited stay consistent, the map as a whole
    is bent and stretched a little) plus independent per-scan jitter.

    scale : standard deviation of the map's scale error (fraction).
    bend : standard deviation of each component of the gradient of the map's rotation,
        radians per metre (0.002: a map 25 m across turns by about 3 degrees end to end).
    jitter_xy, jitter_theta : per-scan pose error (metres, radians), as in
        :class:`collabslam.merge.evaluation.MapperNoise`.
    """

    scale: float = 0.0
    bend: float = 0.0
    jitter_xy: float = 0.0
    jitter_theta: float = 0.0

    def __post_init__(self) -> None:
        if min(self.scale, self.bend, self.jitter_xy, self.jitter_theta) < 0.0:
            raise ValueError(f"warp must be >= 0, got {self}")


def warped(poses: FloatArray, warp: Warp, rng: np.random.Generator) -> FloatArray:
    """(N, 3) poses as a mapper with ``warp`` believes them: about the path's centroid
    ``c``, ``p -> c + (1 + s) R(g . (p - c)) (p - c)``, the heading turned by the same
    ``g . (p - c)`` (``s`` and the gradient ``g`` drawn once), then per-scan jitter."""
    p = np.asarray(poses, dtype=np.float64)
    out = p.copy()
    if warp.scale > 0.0 or warp.bend > 0.0:
        s = rng.normal(0.0, warp.scale) if warp.scale > 0 else 0.0
        g = rng.normal(0.0, warp.bend, 2) if warp.bend > 0 else np.zeros(2)
        c = p[:, :2].mean(axis=0)
        d = p[:, :2] - c
        ang = d @ g
        co, si = np.cos(ang), np.sin(ang)
        out[:, 0] = c[0] + (1.0 + s) * (co * d[:, 0] - si * d[:, 1])
        out[:, 1] = c[1] + (1.0 + s) * (si * d[:, 0] + co * d[:, 1])
        out[:, 2] = p[:, 2] + ang
    if warp.jitter_xy > 0.0 or warp.jitter_theta > 0.0:
        out[:, :2] += rng.normal(0.0, warp.jitter_xy, (p.shape[0], 2))
        out[:, 2] += rng.normal(0.0, warp.jitter_theta, p.shape[0])
    return out


#: Log odds of a hit and of a crossing, and the thresholds of a cell's class: the
#: per-robot SLAM's defaults (:class:`collabslam.slam.mapper.SlamConfig`), so a drawn map
#: looks like one of its maps (a wall needs two hits more than crossings take away).
L_HIT, L_CROSS = 0.85, -0.4
OCCUPIED_ABOVE, FREE_BELOW = 1.0, -0.5
#: Free space of a beam with no return reaches this far (metres), as in the SLAM.
NO_RETURN_CLEAR = 4.0


def _ends(
    log: LaserLog, idx: tuple[int, int], poses: FloatArray, max_range: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """(P, B, 2) beam end points of the scans ``idx`` drawn at ``poses`` and (P, B) which
    are returns (closer than ``max_range``); no-return beams end at NO_RETURN_CLEAR."""
    r = log.ranges[idx[0] : idx[1]]
    hit = r < max_range
    reach = np.where(hit, r, min(NO_RETURN_CLEAR, max_range))
    heading = poses[:, 2:3] + log.angles[None, :]
    dirs = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    return poses[:, None, :2] + reach[..., None] * dirs, hit


def _lattice(
    points: FloatArray, res: float, jitter: FloatArray
) -> tuple[FloatArray, tuple[int, int]]:
    """Lower-left corner and (rows, cols) of a grid of ``res`` covering ``points`` with a
    2-cell margin, the corner floored to the lattice and moved down by ``jitter`` (m)."""
    lo = np.floor((points.min(axis=0) - 2 * res) / res) * res - jitter
    hi = points.max(axis=0) + 2 * res
    return lo, (int(math.ceil((hi[1] - lo[1]) / res)), int(math.ceil((hi[0] - lo[0]) / res)))


@numba.njit(cache=True)
def _count_rays(
    origins: FloatArray, ends: FloatArray, hit: NDArray[np.bool_], rows: int, cols: int
) -> tuple[NDArray[np.int32], NDArray[np.int32]]:
    """Hit and crossing counts of beams in cell coordinates ((x, y) = (col, row) + 0.5 at
    cell centres): each beam's cells from its origin to its end by exact grid traversal
    (Amanatides & Woo 1987), the end cell a hit when ``hit``; every cell counted at most
    once per scan (a crossing never after a hit of the same scan)."""
    hits = np.zeros((rows, cols), np.int32)
    cross = np.zeros((rows, cols), np.int32)
    stamp = np.full((rows, cols), -1, np.int64)
    for p in range(ends.shape[0]):
        ox, oy = origins[p, 0], origins[p, 1]
        for b in range(ends.shape[1]):
            ex, ey = ends[p, b, 0], ends[p, b, 1]
            cx, cy = int(math.floor(ox)), int(math.floor(oy))
            tx, ty = int(math.floor(ex)), int(math.floor(ey))
            dx, dy = ex - ox, ey - oy
            sx = 1 if dx > 0 else -1
            sy = 1 if dy > 0 else -1
            inv_x = abs(1.0 / dx) if dx != 0 else 1e30
            inv_y = abs(1.0 / dy) if dy != 0 else 1e30
            nx = (cx + 1 - ox) if dx > 0 else (ox - cx)
            ny = (cy + 1 - oy) if dy > 0 else (oy - cy)
            tmx, tmy = nx * inv_x, ny * inv_y
            steps = abs(tx - cx) + abs(ty - cy)
            for _ in range(steps + 1):
                last = cx == tx and cy == ty
                if 0 <= cy < rows and 0 <= cx < cols:
                    if last and hit[p, b]:
                        if stamp[cy, cx] != 2 * p + 1:
                            if stamp[cy, cx] == 2 * p:
                                cross[cy, cx] -= 1
                            hits[cy, cx] += 1
                            stamp[cy, cx] = 2 * p + 1
                    elif stamp[cy, cx] < 2 * p:
                        cross[cy, cx] += 1
                        stamp[cy, cx] = 2 * p
                if last:
                    break
                if tmx < tmy:
                    tmx += inv_x
                    cx += sx
                else:
                    tmy += inv_y
                    cy += sy
    return hits, cross


def _classes(
    poses: FloatArray,
    ends: FloatArray,
    hit: NDArray[np.bool_],
    lo: FloatArray,
    shape: tuple[int, int],
    res: float,
) -> NDArray[np.int8]:
    """Occupancy data (100 / 0 / -1) from the beams (:func:`_count_rays`): a cell's class
    from its log odds ``L_HIT hits + L_CROSS crossings``, as in an occupancy SLAM."""
    hits, cross = _count_rays(
        np.ascontiguousarray((poses[:, :2] - lo) / res),
        np.ascontiguousarray((ends - lo) / res),
        np.ascontiguousarray(hit),
        shape[0],
        shape[1],
    )
    lodds = L_HIT * hits + L_CROSS * cross
    data = np.full(shape, UNKNOWN, np.int8)
    data[lodds < FREE_BELOW] = FREE
    data[lodds > OCCUPIED_ABOVE] = OCCUPIED
    return data


def draw_scans(
    log: LaserLog,
    idx: tuple[int, int],
    poses: FloatArray,
    *,
    resolution: float,
    max_range: float,
    rng: np.random.Generator,
) -> OccupancyGrid:
    """The scans ``idx`` (a [start, stop) range) of the log drawn at ``poses`` (map frame,
    (stop - start, 3)) by ray casting with hit and crossing counts (:func:`_classes`);
    returns at ``max_range`` or beyond mark no wall and clear NO_RETURN_CLEAR. The grid is
    cropped to the drawn cells, its origin moved by a random fraction of a cell."""
    ends, hit = _ends(log, idx, poses, max_range)
    res = resolution
    lo, shape = _lattice(
        np.concatenate([poses[:, :2], ends.reshape(-1, 2)]), res, rng.uniform(0.0, res, 2)
    )
    data = _classes(poses, ends, hit, lo, shape, res)
    return OccupancyGrid(data, res, Pose2D(float(lo[0]), float(lo[1]), 0.0))


def _procrustes(src: FloatArray, dst: FloatArray) -> Pose2D:
    """The rigid transform T minimising sum |T src_i - dst_i|^2 ((N, 2) points)."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    theta = math.atan2(float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()), float((a * b).sum()))
    c, s = math.cos(theta), math.sin(theta)
    t = md - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return Pose2D(float(t[0]), float(t[1]), theta)


def placement(believed: FloatArray, reference: FloatArray) -> tuple[Pose2D, float]:
    """Where a map drawn at ``believed`` poses (its own frame) lies in the reference
    frame: the Procrustes fit of the believed positions onto the reference ones, and the
    RMS residual of the fit (metres) -- the map's distortion."""
    w = _procrustes(believed[:, :2], reference[:, :2])
    c, s = math.cos(w.theta), math.sin(w.theta)
    x, y = believed[:, 0], believed[:, 1]
    moved = np.stack([c * x - s * y + w.x, s * x + c * y + w.y], axis=1)
    rms = float(np.sqrt(((moved - reference[:, :2]) ** 2).sum(axis=1).mean()))
    return w, rms


@dataclass(frozen=True, slots=True, eq=False)
class LogCase:
    """A pair of half-log maps: the merge case and how distorted its maps are."""

    case: MergeCase
    #: RMS residual (metres) of each half's believed trajectory against the reference
    #: after the best rigid fit
    distortion: tuple[float, float]
    #: the scan ranges of the halves, [start, stop)
    halves: tuple[tuple[int, int], tuple[int, int]]


def halves(n: int, split: float, shared: float) -> tuple[tuple[int, int], tuple[int, int]]:
    """Scan ranges [0, stop_a) and [start_b, n): the log cut at the fraction ``split``,
    both halves extended into each other by ``shared / 2`` of the log."""
    mid = split * n
    half = 0.5 * shared * n
    stop_a = int(round(min(n, mid + half)))
    start_b = int(round(max(0, mid - half)))
    if stop_a < 10 or n - start_b < 10:
        raise MergeError(f"halves of {n} scans at {split}, {shared} are too short")
    return (0, stop_a), (start_b, n)


def make_log_pair(
    log: LaserLog,
    *,
    split: float,
    shared: float,
    warp: Warp,
    rng: np.random.Generator,
    resolution: float = 0.05,
    max_range: float = 20.0,
) -> LogCase:
    """Two half-log maps drawn at warped reference poses, in their own frames, and the
    true ``T_ab``.

    Parameters
    ----------
    log : the reference log.
    split, shared : where the log is cut and how much (fraction of its scans) both halves
        share (:func:`halves`).
    warp : each half's pose error (drawn independently per half).
    rng : the warps, and the maps' sub-cell origin offsets.
    resolution : metres per cell.
    max_range : returns at or beyond this (metres) mark no wall.
    """
    ha, hb = halves(log.scans, split, shared)
    grids, believed = [], []
    for h in (ha, hb):
        bel = warped(log.poses[h[0] : h[1]], warp, rng)
        # The map's frame is its first believed pose (a robot's SLAM frame).
        first = invert(Pose2D(*bel[0]))
        local = np.array([compose(first, Pose2D(*p)).as_array() for p in bel])
        grids.append(draw_scans(log, h, local, resolution=resolution, max_range=max_range, rng=rng))
        believed.append(local)
    return log_case(log, (ha, hb), (grids[0], grids[1]), (believed[0], believed[1]))


def log_case(
    log: LaserLog,
    ranges: tuple[tuple[int, int], tuple[int, int]],
    grids: tuple[OccupancyGrid, OccupancyGrid],
    believed: tuple[FloatArray, FloatArray],
    *,
    max_range: float = 20.0,
) -> LogCase:
    """A :class:`LogCase` from two half-log maps made by any mapper: ``grids`` in their
    own frames, ``believed`` each half's poses in its map's frame (e.g. a SLAM
    trajectory), ``ranges`` the halves' scan ranges [start, stop). The truth places each
    map by :func:`placement` of its believed poses on the reference; the overlap is that
    of the halves drawn at the reference poses (returns beyond ``max_range`` unused)."""
    (a0, a1), (b0, b1) = ranges
    ref_a, ref_b = log.poses[a0:a1], log.poses[b0:b1]
    w_a, dist_a = placement(believed[0], ref_a)
    w_b, dist_b = placement(believed[1], ref_b)
    case = MergeCase(
        a=grids[0],
        b=grids[1],
        transform=compose(invert(w_a), w_b),
        overlap=_known_ref(log, ranges, max_range),
        target_overlap=float("nan"),
        world=log.name,
        path_a=ref_a,
        path_b=ref_b,
        frame_a=w_a,
        frame_b=w_b,
    )
    return LogCase(case, (dist_a, dist_b), ranges)


def _known_ref(
    log: LaserLog, ranges: tuple[tuple[int, int], tuple[int, int]], max_range: float
) -> float:
    """Known overlap (:func:`collabslam.merge.evaluation.known_overlap`) of the two
    halves drawn at the reference poses on one 0.1 m lattice."""
    res = 0.1
    drawn = [
        (log.poses[s0:s1], *_ends(log, (s0, s1), log.poses[s0:s1], max_range)) for s0, s1 in ranges
    ]
    pts = np.concatenate([np.concatenate([p[:, :2], e.reshape(-1, 2)]) for p, e, _ in drawn])
    lo, shape = _lattice(pts, res, np.zeros(2))
    known = [_classes(p, e, h, lo, shape, res) != UNKNOWN for p, e, h in drawn]
    return known_overlap(known[0], known[1])
