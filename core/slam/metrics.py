"""Trajectory error measures: absolute trajectory error (ATE) and relative pose error (RPE).

References
----------
- J. Sturm, N. Engelhard, F. Endres, W. Burgard, D. Cremers, "A Benchmark for the
  Evaluation of RGB-D SLAM Systems", IROS 2012: ATE after a rigid least-squares alignment
  (Horn / Umeyama), RPE of relative motions over a fixed interval.
- M. Grupp, "evo: Python package for the evaluation of odometry and SLAM" (2017): the
  definitions implemented here follow ``evo_ape --align`` (translation part, SE(2)
  Umeyama alignment without scale) and ``evo_rpe --delta D --delta_unit m`` (pairs of
  poses D metres apart along the *reference* path, ids chosen greedily from the start,
  error ``(Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``, translation part).

Poses are (N, 3) arrays (x m, y m, theta rad), associated by index (one pose per scan).

Map measures (docs/slam.md, "Round 8b: ACES walls"):

- :func:`wall_agreement`: the fraction of a map's wall cells within one cell of the walls
  of a reference map (the map drawn at the reference poses), after a rigid placement.
- :func:`returns_on_walls`: the fraction of the scans' returns, placed at the given poses,
  that fall within one cell of the walls of the map drawn from those poses: how
  self-consistent a trajectory and its map are, with no reference at all. A single
  return cannot make a wall (the mapper needs two), so the measure is not trivially 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from collabslam.grid import OccupancyGrid

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class ErrorStats:
    """RMSE, mean and max of a set of errors (metres), and how many there were."""

    rmse: float
    mean: float
    max: float
    count: int

    def to_json(self) -> dict[str, float | int]:
        return {"rmse": self.rmse, "mean": self.mean, "max": self.max, "count": self.count}


def _stats(err: FloatArray) -> ErrorStats:
    if err.size == 0:
        return ErrorStats(math.nan, math.nan, math.nan, 0)
    return ErrorStats(
        float(np.sqrt(np.mean(err**2))), float(err.mean()), float(err.max()), int(err.size)
    )


def align_rigid(estimate: FloatArray, reference: FloatArray) -> FloatArray:
    """(3,) rigid transform (x, y, theta) that best maps ``estimate``'s positions onto
    ``reference``'s in least squares (Umeyama 1991 without scale, in 2D)."""
    p = estimate[:, :2]
    q = reference[:, :2]
    mp, mq = p.mean(axis=0), q.mean(axis=0)
    cov = (q - mq).T @ (p - mp)
    u, _s, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(u @ vt))
    rot = u @ np.diag([1.0, d]) @ vt
    t = mq - rot @ mp
    return np.array([t[0], t[1], math.atan2(rot[1, 0], rot[0, 0])])


def transform(poses: FloatArray, t: FloatArray) -> FloatArray:
    """Poses mapped by the rigid transform ``t`` = (x, y, theta)."""
    c, s = math.cos(t[2]), math.sin(t[2])
    out = np.empty_like(poses)
    out[:, 0] = c * poses[:, 0] - s * poses[:, 1] + t[0]
    out[:, 1] = s * poses[:, 0] + c * poses[:, 1] + t[1]
    out[:, 2] = poses[:, 2] + t[2]
    return out


def ate(estimate: FloatArray, reference: FloatArray, *, align: bool = True) -> ErrorStats:
    """Absolute trajectory error of the positions (after rigid alignment if ``align``)."""
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if est.shape != ref.shape:
        raise ValueError(f"trajectories differ in shape: {est.shape} vs {ref.shape}")
    if align:
        est = transform(est, align_rigid(est, ref))
    return _stats(np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1]))


def path_pairs(reference: FloatArray, delta: float) -> list[tuple[int, int]]:
    """evo's ``filter_pairs_by_path`` (``all_pairs=False``): walk the reference path; every
    time ``delta`` metres have accumulated, the index is kept; pairs are consecutive kept
    indices."""
    steps = np.hypot(*np.diff(reference[:, :2], axis=0).T)
    ids: list[int] = []
    run = 0.0
    for i, d in enumerate(steps, start=1):
        run += float(d)
        if run >= delta:
            ids.append(i)
            run = 0.0
    return list(zip(ids[:-1], ids[1:], strict=True))


def _relative(a: FloatArray, b: FloatArray) -> FloatArray:
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    dx, dy = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, b[:, 2] - a[:, 2]))


def rpe(estimate: FloatArray, reference: FloatArray, delta: float) -> ErrorStats:
    """Translational relative pose error over ``delta`` metres of reference path (m)."""
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if est.shape != ref.shape:
        raise ValueError(f"trajectories differ in shape: {est.shape} vs {ref.shape}")
    pairs = path_pairs(ref, delta)
    if not pairs:
        return _stats(np.zeros(0))
    i = np.array([p[0] for p in pairs])
    j = np.array([p[1] for p in pairs])
    q = _relative(ref[i], ref[j])  # reference motion
    p = _relative(est[i], est[j])  # estimated motion
    # E = q^-1 p: translation part R(q)^T (t_p - t_q)
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    ex = c * (p[:, 0] - q[:, 0]) + s * (p[:, 1] - q[:, 1])
    ey = -s * (p[:, 0] - q[:, 0]) + c * (p[:, 1] - q[:, 1])
    return _stats(np.hypot(ex, ey))


def _near_walls(grid: OccupancyGrid) -> NDArray[np.bool_]:
    """(H, W) bool: wall cells of ``grid`` and their 8 neighbours."""
    occ = np.pad(grid.occupied, 1)
    h, w = grid.occupied.shape
    near = np.zeros((h, w), bool)
    for dr in range(3):
        for dc in range(3):
            near |= occ[dr : dr + h, dc : dc + w]
    return near


def _hits(near: NDArray[np.bool_], grid: OccupancyGrid, world: FloatArray) -> NDArray[np.bool_]:
    cells = grid.world_to_cell(world)
    inside = grid.in_bounds(cells)
    hit = np.zeros(len(cells), bool)
    hit[inside] = near[cells[inside, 0], cells[inside, 1]]
    return hit


def wall_agreement(grid: OccupancyGrid, truth: OccupancyGrid, placement: FloatArray) -> float:
    """Fraction of ``grid``'s wall cells within one cell (8-neighbourhood) of ``truth``'s
    walls, ``grid``'s frame mapped into ``truth``'s by the rigid ``placement`` (x, y,
    theta). A map without walls scores 0."""
    pts = grid.cell_to_world(np.argwhere(grid.occupied))
    if not len(pts):
        return 0.0
    world = transform(np.column_stack((pts, np.zeros(len(pts)))), np.asarray(placement))[:, :2]
    return float(_hits(_near_walls(truth), truth, world).mean())


def returns_on_walls(grid: OccupancyGrid, poses: FloatArray, returns: list[FloatArray]) -> float:
    """Fraction of all returns within one cell (8-neighbourhood) of ``grid``'s walls.

    ``poses`` (N, 3) place the scans in ``grid``'s frame; ``returns[i]`` is scan i's
    (K_i, 2) return points in the base frame (the laser mounting already applied). No
    returns at all scores 0.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if len(returns) != len(poses):
        raise ValueError(f"{len(poses)} poses but {len(returns)} scans of returns")
    near = _near_walls(grid)
    hit = 0
    total = 0
    for p, pts in zip(poses, returns, strict=True):
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        if not len(pts):
            continue
        c, s = math.cos(p[2]), math.sin(p[2])
        world = np.column_stack(
            (p[0] + c * pts[:, 0] - s * pts[:, 1], p[1] + s * pts[:, 0] + c * pts[:, 1])
        )
        hit += int(_hits(near, grid, world).sum())
        total += len(pts)
    return hit / total if total else 0.0
