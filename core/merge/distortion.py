"""Distortion-tolerant evidence for the confidence decision (docs/merge.md, step 5).

A SLAM map of a real building is not a rigid copy of the building: without a pose graph
its walls sit 0.05-0.2 m off where another robot's map has them, more at the far end of a
long loop. At the right alignment of two such maps many walls then miss the other map's
walls by more than ``SearchConfig.match_dist`` (1.5 cells) and land on its free space
farther than ``clear_dist`` (2.5 cells): the wall agreement drops to 0.75-0.9, the
contradictions rise to 5-15 %, and the ranking score (which charges 20 walls per
contradicting one) goes to zero or below, so neither the strict nor the tolerant tier can
accept the answer however clear its lead.

This module counts the same wall evidence with wider distances in metres
(``SearchConfig.wide_match_m``, ``deep_clear_m``): a wall agrees *widely* within 0.25 m of
the other map's walls and contradicts *deeply* only on free space more than 0.6 m from
any of its walls -- what a distorted but right alignment does not do, and a wrong one
does. From those counts it recomputes the ranking score of the answer and of every
clearly different hypothesis, and the answer's relative lead (:class:`Distorted`), which
the third, distortion-tolerant tier of :func:`collabslam.merge.decision.confidence_reasons`
reads. Plain numpy over the evidence's wall samples (about 2 ms per hypothesis for 2 x 4000
walls on the loaded shared machine); the merge computes it only when the other tiers
decline.
"""

from __future__ import annotations

import math

import numpy as np

from collabslam.geometry import Pose2D, invert
from collabslam.merge.decision import Ranking, Scored, distinct
from collabslam.merge.prepare import Prepared
from collabslam.merge.types import (
    C_FREE,
    C_UNKNOWN,
    F32,
    U8,
    Distorted,
    FloatArray,
    SearchConfig,
)


def wall_counts(
    cls_a: U8,
    dt_a: F32,
    xs: FloatArray,
    ys: FloatArray,
    m: Pose2D,
    *,
    match: float,
    clear: float,
) -> tuple[int, int, int]:
    """Wall points ``(xs, ys)`` (cells of the other map) mapped by the cell-frame transform
    ``m`` into map A (class image ``cls_a``, distance transform ``dt_a``): how many land on
    A's known cells, how many of those lie within ``match`` cells of A's walls, and how
    many on A's free cells farther than ``clear`` from them. Cells are taken by flooring,
    as the compiled evidence counts take them."""
    c, s = math.cos(m.theta), math.sin(m.theta)
    col = np.floor(c * xs - s * ys + m.x).astype(np.int64)
    row = np.floor(s * xs + c * ys + m.y).astype(np.int64)
    h, w = cls_a.shape
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    row, col = row[inside], col[inside]
    ca = cls_a[row, col]
    known = ca != C_UNKNOWN
    d = dt_a[row, col][known]
    ca = ca[known]
    matched = d <= match
    contra = (~matched) & (ca == C_FREE) & (d > clear)
    return int(known.sum()), int(matched.sum()), int(contra.sum())


def wide_distances(search: SearchConfig, res: float) -> tuple[float, float]:
    """``wide_match_m`` and ``deep_clear_m`` in cells of ``res`` metres, never tighter than
    ``match_dist`` and ``clear_dist``."""
    return (
        max(search.match_dist, search.wide_match_m / res),
        max(search.clear_dist, search.deep_clear_m / res),
    )


def wide_evidence(
    pa: Prepared, pb: Prepared, scored: Scored, search: SearchConfig
) -> tuple[float, float, float]:
    """(wide wall agreement, deep contradiction, wide score) of one hypothesis: the wall
    counts of both maps' evidence samples both ways (:func:`wall_counts`), and the ranking
    score of :func:`collabslam.merge.evidence.evaluate` recomputed with them (its omega and
    agreeing known cells are the hypothesis's own)."""
    match, clear = wide_distances(search, pa.res)
    m = scored.cell
    ob, mb, cb = wall_counts(pa.cls, pa.dt, pb.wx, pb.wy, m, match=match, clear=clear)
    oa, ma, ca = wall_counts(pb.cls, pb.dt, pa.wx, pa.wy, invert(m), match=match, clear=clear)
    overlap = ob * pb.wweight + oa * pa.wweight
    matched = mb * pb.wweight + ma * pa.wweight
    contra = cb * pb.wweight + ca * pa.wweight
    h = scored.hypothesis
    smaller = 2 * min(pa.walls.shape[0], pb.walls.shape[0])
    omega = h.acceptance
    agreeing = omega * h.overlap_fraction  # agreeing known cells / the smaller map's known
    score = omega**search.omega_power * (
        (matched - search.contra_penalty * contra) / max(1, smaller) + search.free_score * agreeing
    )
    return (
        matched / overlap if overlap else 0.0,
        contra / overlap if overlap else 0.0,
        float(score),
    )


def distorted(
    pa: Prepared, pb: Prepared, ranking: Ranking, pts: FloatArray, search: SearchConfig
) -> Distorted:
    """:class:`Distorted` evidence of ``ranking``'s answer; its margin is over the best
    wide score of the hypotheses clearly different from it (RMS displacement of ``pts``,
    B's wall cells, > ``search.distinct_cells``)."""
    first = ranking.best
    agreement, contradiction, score = wide_evidence(pa, pb, first, search)
    rivals = [
        wide_evidence(pa, pb, s, search)[2]
        for s in ranking.ranked[1:]
        if distinct(first, s, pts, search)
    ]
    if score <= 0:
        margin = 0.0
    elif rivals:
        margin = min(1.0, max(0.0, (score - max(rivals)) / score))
    else:
        margin = 1.0
    return Distorted(agreement, contradiction, score, margin)
