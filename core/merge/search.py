"""The pattern search of the merge: score tables, the compiled coarse-to-fine search on
(theta, x, y), candidate refinement and the rotation sweep.

Step 3 of docs/merge.md. A pose's score counts B's walls in A's table (1 on A's walls
falling to 0 at ``score_dist + 1`` cells, ``-refine_penalty`` on A's clear free space),
A's walls in B's table (the same the other way) and B's free cells in A's free table
(``+free_lut`` on A's free cells, ``-2 free_lut`` on its walls). The tables are int8 (1 MB
for a 1000 x 1000 map, so the lookups -- the hot loop -- stay in cache). Every start is
refined to one cell with few points; the best distinct ones to half a cell with more; the
best of all (after the evidence) to a quarter cell and then swept in rotation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from collabslam.merge import _kernels
from collabslam.merge.candidates import Start
from collabslam.merge.prepare import Prepared, subsample
from collabslam.merge.types import (
    C_FREE,
    C_OCC,
    FloatArray,
    HypothesisSource,
    Lut,
    SearchConfig,
)

Stencil = tuple[FloatArray, FloatArray, FloatArray]

#: Pattern-search moves (dtheta, dx, dy) in step units: 8 translations, 2 rotations.
STENCIL: Stencil = (
    np.array([0.0] * 8 + [-1.0, 1.0]),
    np.array([-1.0, -1.0, -1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0]),
    np.array([-1.0, 0.0, 1.0, -1.0, 1.0, -1.0, 0.0, 1.0, 0.0, 0.0]),
)
#: Translation-only moves (the rotation sweep fixes the rotation).
STENCIL_XY: Stencil = (
    np.ascontiguousarray(STENCIL[0][:8]),
    np.ascontiguousarray(STENCIL[1][:8]),
    np.ascontiguousarray(STENCIL[2][:8]),
)


# ------------------------------------------------------------------------------------------
# tables
# ------------------------------------------------------------------------------------------
def wall_lut(prep: Prepared, search: SearchConfig) -> Lut:
    """A map's table for the other map's walls, in 1/lut_scale units: 1 on its walls
    falling to 0 at score_dist + 1 cells, -refine_penalty on its clear free space, 0
    elsewhere. (Compiled.)"""
    out = np.empty(prep.shape, np.int8)
    _kernels.wall_lut(
        np.ascontiguousarray(prep.dt, np.float32),
        np.ascontiguousarray(prep.cls, np.uint8),
        search.score_dist + 1.0,
        search.clear_dist,
        float(search.lut_scale),
        -round(search.refine_penalty * search.lut_scale),
        out,
    )
    return out


def wall_lut_reference(prep: Prepared, search: SearchConfig) -> Lut:
    """Slow version of :func:`wall_lut`."""
    reach = search.score_dist + 1.0
    near = np.clip(1.0 - prep.dt.astype(np.float64) / reach, 0.0, 1.0)
    out = np.floor(near * search.lut_scale + 0.5).astype(np.int8)
    out[(prep.cls == C_FREE) & (prep.dt > search.clear_dist)] = -round(
        search.refine_penalty * search.lut_scale
    )
    return out


def free_lut(pa: Prepared, search: SearchConfig) -> Lut:
    """A's table for B's free cells (1/lut_scale units): +free_lut on A's free cells,
    -2 free_lut on A's walls (B sees through A's wall), 0 on unknown."""
    table = np.zeros(256, np.int8)  # by class: one lookup per cell, no (H, W) masks
    table[C_FREE] = round(search.free_lut * search.lut_scale)
    table[C_OCC] = -round(2.0 * search.free_lut * search.lut_scale)
    cls = np.ascontiguousarray(pa.cls, np.uint8)
    return np.asarray(cv2.LUT(cls, table.view(np.uint8))).view(np.int8)


def free_lut_reference(pa: Prepared, search: SearchConfig) -> Lut:
    """:func:`free_lut` with masks (for tests)."""
    out = np.zeros(pa.shape, np.int8)
    out[pa.cls == C_FREE] = round(search.free_lut * search.lut_scale)
    out[pa.cls == C_OCC] = -round(2.0 * search.free_lut * search.lut_scale)
    return out


def free_points(pb: Prepared, limit: int) -> FloatArray:
    """Centres (x, y) of B's free cells on a stride grid, at most about ``limit``."""
    stride = max(1, math.ceil(math.sqrt(pb.n_free / max(1, limit))))
    rows, cols = np.nonzero(pb.cls[::stride, ::stride] == C_FREE)  # the mask on the grid only
    return np.stack([cols * stride + 0.5, rows * stride + 0.5], axis=1).astype(
        np.float64, copy=False
    )


@dataclass(frozen=True, slots=True, eq=False)
class Tables:
    """The three score tables of a pair (built once per merge)."""

    walls_a: Lut  # A's table for B's walls
    walls_b: Lut  # B's table for A's walls
    free_a: Lut  # A's table for B's free cells

    @staticmethod
    def of(pa: Prepared, pb: Prepared, search: SearchConfig) -> Tables:
        return Tables(wall_lut(pa, search), wall_lut(pb, search), free_lut(pa, search))


def _col(pts: FloatArray, k: int) -> FloatArray:
    return np.ascontiguousarray(pts[:, k])


@dataclass(frozen=True, slots=True, eq=False)
class Scorer:
    """The tables with point samples of both maps: the score of a pose counts B's walls
    in A's table, A's walls in B's table and B's free cells in A's free table (one map's
    walls in the other's clear free space are penalised in either direction)."""

    tables: Tables
    xs: FloatArray  # B's wall points
    ys: FloatArray
    cx: float  # B's rotation centre
    cy: float
    xa: FloatArray  # A's wall points
    ya: FloatArray
    xf: FloatArray  # B's free points
    yf: FloatArray
    moves: int  # pattern moves per step size

    @staticmethod
    def of(tables: Tables, pa: Prepared, pb: Prepared, points: int, search: SearchConfig) -> Scorer:
        """About ``points`` of each set: B's walls, A's walls, B's free cells."""
        wb = subsample(pb.walls, points)
        wa = subsample(pa.walls, points)
        fb = free_points(pb, points)
        return Scorer(
            tables,
            _col(wb, 0),
            _col(wb, 1),
            float(pb.centre[0]),
            float(pb.centre[1]),
            _col(wa, 0),
            _col(wa, 1),
            _col(fb, 0),
            _col(fb, 1),
            search.pattern_moves,
        )

    def score(self, thetas: FloatArray, txs: FloatArray, tys: FloatArray) -> FloatArray:
        """Scores of the centre-form poses (theta, tx, ty) (arrays of P)."""
        t = self.tables
        c = (self.cx, self.cy, thetas, txs, tys)
        fwd = _score_poses(t.walls_a, self.xs, self.ys, *c, False)
        inv = _score_poses(t.walls_b, self.xa, self.ya, *c, True)
        free = _score_poses(t.free_a, self.xf, self.yf, *c, False)
        return np.asarray(fwd + inv + free, dtype=np.float64)


# ------------------------------------------------------------------------------------------
# kernels (compiled: core/merge/_kernels.c) with slow references
# ------------------------------------------------------------------------------------------
def _score_poses(
    lut: Lut,
    xs: FloatArray,
    ys: FloatArray,
    cx: float,
    cy: float,
    thetas: FloatArray,
    txs: FloatArray,
    tys: FloatArray,
    inverse: bool,
) -> FloatArray:
    """Sum of ``lut`` at the points (xs, ys) moved by each pose of ``p_a = R(theta)(p_b - c)
    + t``: forward, B's points into A's table; ``inverse``, A's points into B's table by
    ``p_b = R(theta)^T (p_a - t) + c``. Both are ``q = R(phi)(p - u) + v``. (Compiled:
    core/merge/_kernels.c.)"""
    out = np.empty(thetas.shape[0])
    _kernels.score_poses(
        lut,
        xs,
        ys,
        cx,
        cy,
        np.ascontiguousarray(thetas, np.float64),
        np.ascontiguousarray(txs, np.float64),
        np.ascontiguousarray(tys, np.float64),
        inverse,
        out,
    )
    return out


def score_poses(
    lut: Lut, pts: FloatArray, centre: FloatArray, poses: FloatArray, *, inverse: bool = False
) -> FloatArray:
    """Sum of ``lut`` at ``R(theta)(p - centre) + t`` for every pose (``inverse``: at
    ``R(theta)^T (p - t) + centre``). pts (K, 2) cells (x, y); poses (P, 3) rows (theta,
    tx, ty) in cells. Returns (P,). (Compiled.)"""
    return np.asarray(
        _score_poses(
            lut,
            _col(pts, 0),
            _col(pts, 1),
            float(centre[0]),
            float(centre[1]),
            _col(poses, 0),
            _col(poses, 1),
            _col(poses, 2),
            inverse,
        ),
        dtype=np.float64,
    )


def score_poses_reference(
    lut: Lut, pts: FloatArray, centre: FloatArray, poses: FloatArray, *, inverse: bool = False
) -> FloatArray:
    """Slow version of :func:`score_poses`."""
    out = np.zeros(poses.shape[0])
    for n, (theta, tx, ty) in enumerate(poses):
        c, s = math.cos(theta), math.sin(theta)
        if inverse:
            d = pts - np.array([tx, ty])
            x = np.floor(c * d[:, 0] + s * d[:, 1] + centre[0]).astype(np.int64)
            y = np.floor(-s * d[:, 0] + c * d[:, 1] + centre[1]).astype(np.int64)
        else:
            d = pts - centre
            x = np.floor(c * d[:, 0] - s * d[:, 1] + tx).astype(np.int64)
            y = np.floor(s * d[:, 0] + c * d[:, 1] + ty).astype(np.int64)
        ok = (x >= 0) & (x < lut.shape[1]) & (y >= 0) & (y < lut.shape[0])
        out[n] = float(lut[y[ok], x[ok]].astype(np.float64).sum())
    return out


# ------------------------------------------------------------------------------------------
# the pattern search
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class Refined:
    """The end of a pattern search: score and centre-form pose."""

    score: float
    theta: float
    t: FloatArray  # (2,) cells


def refine(
    scorer: Scorer,
    theta: float,
    t: FloatArray,
    *,
    step: float,
    dtheta: float,
    min_step: float = 0.5,
    stencil: Stencil = STENCIL,
) -> Refined:
    """Pattern search on the centre-form pose (theta, tx, ty) over ``stencil`` (the 8
    translation neighbours and the 2 rotation neighbours), from steps ``step`` cells and
    ``dtheta`` radians, halving both when no neighbour improves (at most ``scorer.moves``
    moves per step) until the step is below ``min_step``. (Compiled: B's points rotated by
    the current theta are shared by the translation-only moves, with the same arithmetic as
    :func:`score_poses`, so the scores are bit-identical to it.)"""
    tb = scorer.tables
    best, th, tx, ty = _kernels.pattern(
        tb.walls_a,
        scorer.xs,
        scorer.ys,
        scorer.cx,
        scorer.cy,
        tb.walls_b,
        scorer.xa,
        scorer.ya,
        tb.free_a,
        scorer.xf,
        scorer.yf,
        float(theta),
        float(t[0]),
        float(t[1]),
        float(step),
        float(dtheta),
        float(min_step),
        scorer.moves,
        *stencil,
    )
    return Refined(float(best), float(th), np.array([tx, ty]))


def refine_reference(
    scorer: Scorer,
    theta: float,
    t: FloatArray,
    *,
    step: float,
    dtheta: float,
    min_step: float = 0.5,
) -> Refined:
    """Slow version of :func:`refine` over :data:`STENCIL`."""
    gt, gx, gy = STENCIL
    best = float(scorer.score(np.array([theta]), np.array([t[0]]), np.array([t[1]]))[0])
    tx, ty = float(t[0]), float(t[1])
    while step >= min_step:
        for _ in range(scorer.moves):
            scores = scorer.score(theta + gt * dtheta, tx + gx * step, ty + gy * step)
            k = int(np.argmax(scores))
            if scores[k] <= best + 1e-9:
                break
            best = float(scores[k])
            theta, tx, ty = theta + gt[k] * dtheta, tx + gx[k] * step, ty + gy[k] * step
        step /= 2.0
        dtheta /= 2.0
    return Refined(best, theta, np.array([tx, ty]))


def refit_translation(scorer: Scorer, theta: float, t: FloatArray) -> FloatArray:
    """The best translation at a fixed rotation: pattern search from ``t``, half a cell
    down to a quarter."""
    return refine(scorer, theta, t, step=0.5, dtheta=0.0, min_step=0.25, stencil=STENCIL_XY).t


def rotation_sweep(
    scorer: Scorer,
    theta: float,
    t: FloatArray,
    quality: Callable[[float, FloatArray], float],
    levels: Sequence[tuple[float, float]],
) -> tuple[float, FloatArray]:
    """The rotation near ``theta`` that maximises ``quality(theta, t)``, the translation
    re-fitted at every rotation tried; coarse to fine over ``levels`` ((half-range, step)
    in degrees; each level is centred on the best so far). Returns the best (theta, t),
    ``(theta, t)`` itself when nothing beats it."""
    best = (quality(theta, t), theta, t)
    centre_th, centre_t = theta, t
    for span, step in levels:
        n = round(span / step)
        for k in range(-n, n + 1):
            if k == 0:
                continue
            th = centre_th + math.radians(k * step)
            tt = refit_translation(scorer, th, centre_t)
            q = quality(th, tt)
            if q > best[0]:
                best = (q, th, tt)
        centre_th, centre_t = best[1], best[2]
    return best[1], best[2]


# ------------------------------------------------------------------------------------------
# steps of merge_pair
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class Candidate:
    """A refined alignment: its refinement score, centre-form pose, source and the coarse
    correlation value it started from (inf for rendezvous starts)."""

    fine: float
    theta: float
    t: FloatArray
    source: HypothesisSource
    coarse: float


def refine_starts(starts: Sequence[Start], scorer: Scorer) -> list[Candidate]:
    """Every start refined down to one-cell steps (few points: ``scorer``)."""
    out = []
    for s in starts:
        r = refine(scorer, s.theta, s.t, step=s.step, dtheta=s.dtheta, min_step=1.0)
        out.append(Candidate(r.score, r.theta, r.t, s.source, s.coarse))
    return out


def distinct_candidates(
    cands: Sequence[Candidate], pb: Prepared, limit: int, search: SearchConfig
) -> list[Candidate]:
    """Up to ``limit`` distinct candidates, taken alternately best by refined wall score
    and best by coarse correlation (which sees free space too: the wall score alone misses
    overlaps that are mostly open floor). Two are the same when their RMS wall
    displacement is at most ``search.same_cells``; a rendezvous candidate that converged to
    a kept one marks it with its source."""
    by_fine = sorted(cands, key=lambda c: -c.fine)
    by_coarse = sorted(cands, key=lambda c: -c.coarse)
    order = [c for pair_ in zip(by_fine, by_coarse, strict=True) for c in pair_]
    centre = pb.centre
    # mean squared distance of B's walls from the centre: the RMS displacement between two
    # centre-form poses is sqrt(|t1 - t2|^2 + 2 (1 - cos(theta1 - theta2)) r2)
    r2 = float(((pb.walls - centre) ** 2).sum(axis=1).mean())
    same2 = search.same_cells**2
    distinct: list[Candidate] = []
    kept_t = np.zeros((len(order), 2))
    kept_th = np.zeros(len(order))
    for cand in order:
        n = len(distinct)
        d2 = ((kept_t[:n] - cand.t) ** 2).sum(axis=1)
        d2 += 2.0 * (1.0 - np.cos(kept_th[:n] - cand.theta)) * r2
        hits = np.flatnonzero(d2 <= same2)
        if hits.size == 0:
            if n < limit:
                distinct.append(cand)
                kept_t[n], kept_th[n] = cand.t, cand.theta
        elif cand.source is not HypothesisSource.HOUGH:
            distinct[hits[0]] = replace(distinct[hits[0]], source=cand.source)
    return distinct


def refine_finer(
    cands: Sequence[Candidate], scorer: Scorer, count: int, dtheta: float
) -> list[Candidate]:
    """The first ``count`` candidates refined to half a cell (more points: ``scorer``),
    from one-cell and ``dtheta`` steps; the rest unchanged."""
    out = list(cands)
    for k in range(min(count, len(out))):
        d = out[k]
        r = refine(scorer, d.theta, d.t, step=1.0, dtheta=dtheta)
        out[k] = Candidate(r.score, r.theta, r.t, d.source, d.coarse)
    return out


def polish(
    cand: Candidate,
    fine: Scorer,
    light: Scorer,
    quality: Callable[[float, FloatArray], float],
    dtheta: float,
    levels: Sequence[tuple[float, float]],
) -> tuple[float, FloatArray]:
    """A candidate refined to a quarter cell (``fine``), then swept in rotation over
    ``levels`` with the translation re-fitted on ``light`` (:func:`rotation_sweep`)."""
    r = refine(fine, cand.theta, cand.t, step=1.0, dtheta=dtheta, min_step=0.25)
    return rotation_sweep(light, r.theta, r.t, quality, levels)
