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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
