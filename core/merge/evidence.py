"""Evidence for one alignment of two prepared maps: the acceptance index and wall counts.

The acceptance index of the paper this project implements ("Multi-Agent Collaborative Map
Exploration", equation 1; Carpin 2008)::

    omega(M1, M2) = agr / (agr + dis)

over the cells known in both maps (agr: both free or both occupied; dis: one free, one
occupied; unknown in either is ignored). Omega alone is dominated by free space, so each
hypothesis also gets the overlap, the wall agreement both ways, the contradictions (a wall
of one map on the other's *clear* free space: one robot saw through where the other saw a
wall) and a ranking score built from them (docs/merge.md, step 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, invert
from collabslam.grid import OccupancyGrid
from collabslam.merge import _kernels
from collabslam.merge.frames import apply_cells, cells_to_world, world_to_cells
from collabslam.merge.prepare import Prepared, prepare, working_resolution
from collabslam.merge.types import (
    C_FREE,
    C_OCC,
    C_UNKNOWN,
    F32,
    U8,
    FloatArray,
    Hypothesis,
    HypothesisSource,
    SearchConfig,
)

Counts = NDArray[np.int64]


def _cross_counts(
    cls_a: U8,
    dt_a: F32,
    xs: FloatArray,
    ys: FloatArray,
    cls_pts: U8,
    c: float,
    s: float,
    tx: float,
    ty: float,
    match: float,
    clear: float,
) -> Counts:
    """[overlap, agr, dis, walls_in_overlap, walls_matched, walls_contradicting] of the
    points (xs, ys) mapped by (c, s, tx, ty) into A (compiled: core/merge/_kernels.c; a
    point counts in the cell floor(x), floor(y) it lands in, unknown cells of A skipped)."""
    return np.array(
        _kernels.cross_counts(cls_a, dt_a, xs, ys, cls_pts, c, s, tx, ty, match, clear),
        np.int64,
    )


def cross_counts(
    cls_a: U8,
    dt_a: F32,
    pts: FloatArray,
    cls_pts: U8,
    m: Pose2D,
    *,
    match: float,
    clear: float,
) -> Counts:
    """Evidence counts of points of one map (cells, (K, 2) (x, y), classes ``cls_pts``)
    mapped by the cell-frame transform ``m`` into map A (class image ``cls_a``, distance
    transform ``dt_a``): [overlap, agr, dis, walls_in_overlap, walls_matched,
    walls_contradicting]; a wall matches within ``match`` cells of A's walls and
    contradicts on A's free cells farther than ``clear`` from them. (Compiled.)"""
    return _cross_counts(
        cls_a,
        dt_a,
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        np.ascontiguousarray(cls_pts),
        math.cos(m.theta),
        math.sin(m.theta),
        m.x,
        m.y,
        match,
        clear,
    )


def cross_counts_reference(
    cls_a: U8,
    dt_a: F32,
    pts: FloatArray,
    cls_pts: U8,
    m: Pose2D,
    *,
    match: float,
    clear: float,
) -> Counts:
    """Slow version of :func:`cross_counts`."""
    out = np.zeros(6, dtype=np.int64)
    q = np.floor(apply_cells(m, pts)).astype(np.int64)
    for (col, row), cb in zip(q, cls_pts, strict=True):
        if not (0 <= row < cls_a.shape[0] and 0 <= col < cls_a.shape[1]):
            continue
        ca = int(cls_a[row, col])
        if ca == C_UNKNOWN:
            continue
        out[0] += 1
        out[1 if ca == cb else 2] += 1
        if cb == C_OCC:
            out[3] += 1
            d = float(dt_a[row, col])
            if d <= match:
                out[4] += 1
            elif ca == C_FREE and d > clear:
                out[5] += 1
    return out


@dataclass(frozen=True, slots=True, eq=False)
class OmegaSample:
    """Known cells of B on a stride grid: centres (cells), classes, and how many cells of
    B each stands for."""

    pts: FloatArray  # (K, 2) (x, y)
    xs: FloatArray  # (K,) contiguous copies of the columns
    ys: FloatArray
    cls: U8  # (K,)
    weight: int


def omega_sample(pb: Prepared, limit: int) -> OmegaSample:
    """:class:`OmegaSample` of at most about ``limit`` of B's known cells."""
    stride = max(1, math.ceil(math.sqrt(pb.n_known / limit)))
    sub = pb.cls[::stride, ::stride]
    rows, cols = np.nonzero(sub != C_UNKNOWN)
    pts = np.stack([cols * stride + 0.5, rows * stride + 0.5], axis=1).astype(
        np.float64, copy=False
    )
    return OmegaSample(
        pts,
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        np.ascontiguousarray(sub[rows, cols]),
        stride * stride,
    )


def evaluate(
    pa: Prepared,
    pb: Prepared,
    m: Pose2D,
    *,
    sample: OmegaSample,
    search: SearchConfig,
    area: float = 1.0,
    source: HypothesisSource = HypothesisSource.HOUGH,
) -> Hypothesis:
    """Evidence for the cell-frame transform ``m`` (B cells into A cells).

    Parameters
    ----------
    pa, pb : the prepared maps (same working resolution).
    m : cell-frame transform, ``p_a = R(m.theta) p_b + (m.x, m.y)``.
    sample : B's known cells for omega and the overlap (:func:`omega_sample`).
    search : the match, clear and score constants.
    area : cells of A's own resolution per working cell (the overlap is reported in A's).
    source : recorded in the hypothesis.
    """
    c, s = math.cos(m.theta), math.sin(m.theta)
    match, clear = search.match_dist, search.clear_dist
    om = _cross_counts(
        pa.cls, pa.dt, sample.xs, sample.ys, sample.cls, c, s, m.x, m.y, match, clear
    )
    wb = (
        _cross_counts(pa.cls, pa.dt, pb.wx, pb.wy, pb.wcls, c, s, m.x, m.y, match, clear).astype(
            np.float64
        )
        * pb.wweight
    )
    inv = invert(m)
    ci, si = math.cos(inv.theta), math.sin(inv.theta)
    wa = (
        _cross_counts(
            pb.cls, pb.dt, pa.wx, pa.wy, pa.wcls, ci, si, inv.x, inv.y, match, clear
        ).astype(np.float64)
        * pa.wweight
    )
    weight = sample.weight
    agr, dis = int(om[1]), int(om[2])
    omega = agr / (agr + dis) if agr + dis > 0 else 0.0
    walls_overlap = float(wb[3] + wa[3])
    matched = float(wb[4] + wa[4])
    contra = float(wb[5] + wa[5])
    smaller = 2 * min(pa.walls.shape[0], pb.walls.shape[0])
    return Hypothesis(
        transform=cells_to_world(m, pa, pb),
        acceptance=float(omega),
        score=float(
            omega**search.omega_power
            * (
                (matched - search.contra_penalty * contra) / smaller
                + search.free_score * agr * weight / max(1, min(pa.n_known, pb.n_known))
            )
        ),
        overlap=int(round(int(om[0]) * weight * area)),
        overlap_fraction=float(om[0]) * weight / max(1, min(pa.n_known, pb.n_known)),
        wall_agreement=matched / walls_overlap if walls_overlap else 0.0,
        contradiction=contra / walls_overlap if walls_overlap else 0.0,
        source=source,
    )


def light(prep: Prepared, points: int) -> Prepared:
    """``prep`` with at most ``points`` wall cells sampled for the evidence counts."""
    n = prep.wx.shape[0]
    step = max(1, math.ceil(n / points))
    return replace(
        prep,
        wx=np.ascontiguousarray(prep.wx[::step]),
        wy=np.ascontiguousarray(prep.wy[::step]),
        wcls=np.ascontiguousarray(prep.wcls[::step]),
        wweight=prep.wweight * n / max(1, prep.wx[::step].shape[0]),
    )


def quality(h: Hypothesis) -> float:
    """Omega times wall agreement: both near 1 at the right alignment. What the rotation
    sweep maximises and the quality margin compares (the ranking score also grows with the
    overlap size, which a rotation error near the truth hardly changes)."""
    return h.acceptance * h.wall_agreement


def wall_rms(pts: FloatArray, m1: Pose2D, m2: Pose2D) -> float:
    """RMS displacement (cells) of the points ``pts`` between two cell-frame transforms."""
    d = apply_cells(m1, pts) - apply_cells(m2, pts)
    return float(np.sqrt((d**2).sum(axis=1).mean()))


def evaluate_transform(
    a: OccupancyGrid,
    b: OccupancyGrid,
    t_ab: Pose2D,
    *,
    source: HypothesisSource = HypothesisSource.FEATURES,
    search: SearchConfig = SearchConfig(),
) -> Hypothesis:
    """Omega and the other evidence for a given world ``T_ab`` (e.g. from another method)."""
    res = working_resolution(a, b, max_cells=search.work_max_cells)
    walls = search.evidence_walls
    pa = prepare(a, res, label="map A", evidence_walls=walls)
    pb = prepare(b, res, label="map B", evidence_walls=walls)
    return evaluate(
        pa,
        pb,
        world_to_cells(t_ab, pa, pb),
        sample=omega_sample(pb, search.omega_cells),
        search=search,
        area=(res / a.resolution) ** 2,
        source=source,
    )
