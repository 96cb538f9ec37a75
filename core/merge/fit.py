"""Final least-squares fit of a merge: sub-cell, sub-degree alignment of two maps' walls.

The search (:mod:`collabslam.merge.search`) finds the right basin with a truncated, quantised
score (nearest-cell lookups, quarter-cell and 0.1-degree steps). At low overlap that is not
precise enough: a 1-degree error over a 30 %-overlap pair moves B's far walls by 3-5
cells. This module finishes the best hypothesis the way ICP against a distance field does
(Fitzgibbon 2003, "Robust registration of 2D and 3D point sets"): Gauss-Newton on the
squared distance of each map's wall cells to the other map's nearest wall, both ways,

    min over (theta, t)  sum_b  d_A(R (p_b - c) + t)^2  +  sum_a  d_B(R^T (p_a - t) + c)^2

with ``d_A``, ``d_B`` the maps' distance transforms (cells) sampled bilinearly, so the cost
is smooth between cell centres. Only pairs that can correspond count (robust trimming): a
point is an inlier while its distance is below a radius that shrinks stage by stage
(``FIT_RADII``) and it lands on a cell the other map knows (a wall the other robot never saw
must not pull the fit towards some other wall).

Frames: everything in cells of the working resolution, points as (x, y) = (col + 0.5,
row + 0.5) as in :class:`collabslam.merge.prepare.Prepared`; the transform is in the centre
form ``p_a = R(theta) (p_b - centre) + t`` used by the merge search
(:mod:`collabslam.merge.frames`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.merge import _kernels
from collabslam.merge.frames import cell_transform, cells_to_world, centre_form
from collabslam.merge.prepare import Prepared
from collabslam.merge.types import F32, U8, FloatArray

BoolArray = NDArray[np.bool_]

#: Inlier radius per stage (cells): wide first to pull in, then tight to be precise.
FIT_RADII = (3.0, 2.0, 1.5, 1.0)
#: Gauss-Newton iterations per stage (each stops early once the step is tiny).
FIT_ITERATIONS = 6
#: Wall points per side (a stride sample of larger sets).
FIT_POINTS = 5000
#: Fewer inliers than this over both sides and the fit stops where it is (too little
#: shared wall to say anything).
MIN_INLIERS = 30
#: A fit that moves B's centre further than this (cells) or turns more than
#: MAX_TURN_DEG is not a local correction of the search's answer; it is discarded.
MAX_MOVE_CELLS = 4.0
MAX_TURN_DEG = 3.0
#: Levenberg-Marquardt damping (relative to the diagonal), for nearly degenerate
#: geometry such as a single straight corridor wall.
DAMPING = 1e-3
#: Steps smaller than these end a stage (radians, cells).
TINY_TURN = 1e-6
TINY_MOVE = 1e-3


@dataclass(frozen=True, slots=True)
class FitSide:
    """One map as the fit sees it: its distance field and class image (for the "known"
    test of the other map's points landing on it) and its wall points."""

    dt: F32  # (H, W) distance to the nearest wall, cells
    cls: U8  # (H, W) 0 unknown, 1 free, 2 occupied
    xs: FloatArray  # (K,) wall points x (cells)
    ys: FloatArray  # (K,) wall points y (cells)

    @staticmethod
    def of(dt: F32, cls: U8, walls: FloatArray, limit: int = FIT_POINTS) -> FitSide:
        step = max(1, math.ceil(walls.shape[0] / limit))
        pts = walls[::step]
        return FitSide(
            np.ascontiguousarray(dt, dtype=np.float32),
            np.ascontiguousarray(cls),
            np.ascontiguousarray(pts[:, 0], dtype=np.float64),
            np.ascontiguousarray(pts[:, 1], dtype=np.float64),
        )


@dataclass(frozen=True, slots=True)
class FitResult:
    """The fitted transform (centre form), the inliers at the last radius and whether the
    fit was kept (False: the input transform is returned unchanged)."""

    theta: float
    t: FloatArray
    inliers: int
    rms: float  # RMS distance of the inliers at the last radius, cells
    kept: bool


def _normal_equations(
    dt: F32,
    cls: U8,
    xs: FloatArray,
    ys: FloatArray,
    theta: float,
    tx: float,
    ty: float,
    cx: float,
    cy: float,
    radius: float,
    inverse: bool,
) -> tuple[FloatArray, FloatArray, int, float]:
    """J^T J (3x3), J^T r (3), inlier count and sum of squared residuals for the points
    (xs, ys) sampled in ``dt``. Forward: B's points, ``q = R (p - c) + t``. Inverse: A's
    points, ``q = R^T (p - t) + c``. Parameters (theta, tx, ty) of the forward transform.
    (Compiled: core/merge/_kernels.c; the distance is sampled bilinearly, cell centres at
    +0.5, with the interpolant's gradient.)"""
    hh, g, n, sse = _kernels.normal_equations(
        np.ascontiguousarray(dt, np.float32),
        np.ascontiguousarray(cls, np.uint8),
        np.ascontiguousarray(xs, np.float64),
        np.ascontiguousarray(ys, np.float64),
        float(theta),
        float(tx),
        float(ty),
        float(cx),
        float(cy),
        float(radius),
        inverse,
    )
    return np.array(hh, np.float64).reshape(3, 3), np.array(g, np.float64), int(n), float(sse)


def normal_equations(
    side: FitSide, theta: float, t: FloatArray, centre: FloatArray, radius: float, inverse: bool
) -> tuple[FloatArray, FloatArray, int, float]:
    """J^T J (3x3), J^T r (3), inlier count and sum of squared residuals of the points
    ``side.xs, side.ys`` sampled in the field ``side.dt, side.cls`` (the other map's) at
    the centre-form pose (theta, t): forward (``inverse`` False) B's points in A's field,
    ``q = R (p - c) + t``; inverse A's points in B's field, ``q = R^T (p - t) + c``.
    (Compiled.)"""
    hh, g, n, sse = _normal_equations(
        side.dt,
        side.cls,
        side.xs,
        side.ys,
        float(theta),
        float(t[0]),
        float(t[1]),
        float(centre[0]),
        float(centre[1]),
        float(radius),
        inverse,
    )
    return hh, g, n, sse


def normal_equations_reference(
    side: FitSide, theta: float, t: FloatArray, centre: FloatArray, radius: float, inverse: bool
) -> tuple[FloatArray, FloatArray, int, float]:
    """Slow, vectorised version of the kernel (numerical gradient of the same bilinear
    interpolant), for tests."""
    co, si = math.cos(theta), math.sin(theta)
    if inverse:
        ax, ay = side.xs - t[0], side.ys - t[1]
        qx, qy = co * ax + si * ay + centre[0], -si * ax + co * ay + centre[1]
    else:
        px, py = side.xs - centre[0], side.ys - centre[1]
        qx, qy = co * px - si * py + t[0], si * px + co * py + t[1]
    h, w = side.cls.shape
    inside = (qx >= 0) & (qy >= 0) & (qx < w) & (qy < h)
    known = np.zeros(qx.shape, bool)
    known[inside] = side.cls[qy[inside].astype(int), qx[inside].astype(int)] != 0

    def bil(x: FloatArray, y: FloatArray) -> tuple[FloatArray, BoolArray]:
        u, v = x - 0.5, y - 0.5
        ok = (u >= 0) & (v >= 0) & (np.floor(u) < w - 1) & (np.floor(v) < h - 1)
        c0 = np.clip(np.floor(u).astype(int), 0, w - 2)
        r0 = np.clip(np.floor(v).astype(int), 0, h - 2)
        fx, fy = u - c0, v - r0
        dt = side.dt.astype(np.float64)
        val = (1 - fy) * ((1 - fx) * dt[r0, c0] + fx * dt[r0, c0 + 1]) + fy * (
            (1 - fx) * dt[r0 + 1, c0] + fx * dt[r0 + 1, c0 + 1]
        )
        return val, ok

    def residual(p: FloatArray) -> tuple[FloatArray, BoolArray]:
        c, s = math.cos(p[0]), math.sin(p[0])
        if inverse:
            bx, by = side.xs - p[1], side.ys - p[2]
            return bil(c * bx + s * by + centre[0], -s * bx + c * by + centre[1])
        return bil(c * px - s * py + p[1], s * px + c * py + p[2])

    p0 = np.array([theta, t[0], t[1]])
    d, ok = residual(p0)
    mask = ok & known & (d < radius)
    eps = (1e-7, 1e-5, 1e-5)
    jac = np.zeros((int(mask.sum()), 3))
    for a in range(3):
        dp = np.zeros(3)
        dp[a] = eps[a]
        hi, _ = residual(p0 + dp)
        lo, _ = residual(p0 - dp)
        jac[:, a] = ((hi - lo) / (2 * eps[a]))[mask]
    r = d[mask]
    return jac.T @ jac, jac.T @ r, int(mask.sum()), float((r * r).sum())


def fit(
    a: FitSide,
    b: FitSide,
    centre: FloatArray,
    theta: float,
    t: FloatArray,
    *,
    radii: tuple[float, ...] = FIT_RADII,
    iterations: int = FIT_ITERATIONS,
) -> FitResult:
    """Refine ``p_a = R(theta) (p_b - centre) + t`` by trimmed Gauss-Newton on both maps'
    distance fields (B's walls in A's field, A's walls in B's field).

    Parameters
    ----------
    a, b : :class:`FitSide` of map A and map B (cells of the same resolution).
    centre : (2,) B's rotation centre (cells).
    theta, t : the start (radians; (2,) cells), e.g. the merge search's answer.

    Returns
    -------
    :class:`FitResult`; ``kept`` is False (and the start is returned) when too few walls
    are shared or the fit wandered further than MAX_MOVE_CELLS / MAX_TURN_DEG.
    """
    th = float(theta)
    tt = np.array(t, dtype=np.float64)
    cx, cy = float(centre[0]), float(centre[1])
    n = 0
    sse = 0.0
    for radius in radii:
        for _ in range(iterations):
            h1, g1, n1, s1 = _normal_equations(
                a.dt, a.cls, b.xs, b.ys, th, tt[0], tt[1], cx, cy, radius, False
            )
            h2, g2, n2, s2 = _normal_equations(
                b.dt, b.cls, a.xs, a.ys, th, tt[0], tt[1], cx, cy, radius, True
            )
            n, sse = n1 + n2, s1 + s2
            if n < MIN_INLIERS:
                return FitResult(float(theta), np.array(t, dtype=np.float64), n, 0.0, False)
            hh = h1 + h2
            hh[np.diag_indices(3)] *= 1.0 + DAMPING
            hh[np.diag_indices(3)] += 1e-9
            step = -np.linalg.solve(hh, g1 + g2)
            th += float(step[0])
            tt += step[1:]
            if abs(step[0]) < TINY_TURN and float(np.abs(step[1:]).max()) < TINY_MOVE:
                break
    moved = float(np.hypot(*(tt - np.asarray(t, dtype=np.float64))))
    turned = abs(math.degrees(math.remainder(th - theta, 2 * math.pi)))
    if moved > MAX_MOVE_CELLS or turned > MAX_TURN_DEG:
        return FitResult(float(theta), np.array(t, dtype=np.float64), n, 0.0, False)
    return FitResult(th, tt, n, math.sqrt(sse / max(1, n)), True)


def fit_answer(pa: Prepared, pb: Prepared, cell: Pose2D) -> Pose2D | None:
    """The world ``T_ab`` of the cell-frame transform ``cell`` (B cells into A cells) after
    :func:`fit` on both maps' walls (B's rotation centre: its wall centre), or None when
    the fit was not kept."""
    centre = pb.centre
    theta, t = centre_form(cell, centre)
    fr = fit(
        FitSide.of(pa.dt, pa.cls, pa.walls), FitSide.of(pb.dt, pb.cls, pb.walls), centre, theta, t
    )
    if not fr.kept:
        return None
    return cells_to_world(cell_transform(fr.theta, fr.t, centre), pa, pb)
