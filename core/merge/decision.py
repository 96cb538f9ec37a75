"""Ranking of the evaluated hypotheses, their margins, and the confidence decision.

Steps 4 (ranking) and 5 (confidence) of docs/merge.md. Hypotheses whose overlap could be
confident rank first, by score (a tiny overlap can outscore the truth of a wall-poor pair
and could never be confident); a clearly different rival that agrees clearly better
(omega x walls) with fewer contradictions overtakes the first. The margins compare the
first with the best *clearly different* hypothesis, which is what catches self-similar
buildings whose wrong answers score almost as well. The decision is in tiers, strict for
crisp maps and tolerant (with clear leads) for blurred ones; the reasons say which evidence
failed. A third, distortion-tolerant tier (for real SLAM maps bent as a whole) reads
the wide wall evidence of :mod:`collabslam.merge.distortion`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from collabslam.geometry import Pose2D
from collabslam.merge.evidence import quality, wall_rms
from collabslam.merge.types import Distorted, FloatArray, Hypothesis, SearchConfig, Thresholds


@dataclass(frozen=True, slots=True)
class Scored:
    """An evaluated hypothesis with its cell-frame transform (B cells into A cells), which
    the margins and the final fit work on."""

    hypothesis: Hypothesis
    cell: Pose2D


@dataclass(frozen=True, slots=True)
class Ranking:
    """The hypotheses best first, with the first's leads over clearly different ones."""

    ranked: tuple[Scored, ...]
    #: relative score lead, [0, 1] (:func:`score_margin`)
    margin: float
    #: omega x walls lead (:func:`quality_margin`)
    quality_margin: float

    @property
    def best(self) -> Scored:
        return self.ranked[0]


def eligible(h: Hypothesis, thr: Thresholds) -> bool:
    """Whether ``h``'s overlap is large enough for it ever to be confident."""
    return h.overlap >= thr.min_overlap and h.overlap_fraction >= thr.min_overlap_fraction


def rank_order(hyps: Sequence[Hypothesis], thr: Thresholds) -> list[int]:
    """Indices of ``hyps`` best first: those whose overlap could be confident, by score,
    then the others by score."""
    return sorted(range(len(hyps)), key=lambda i: (not eligible(hyps[i], thr), -hyps[i].score))


def distinct(a: Scored, b: Scored, pts: FloatArray, search: SearchConfig) -> bool:
    """Whether two hypotheses are clearly different: the RMS displacement of ``pts``
    between them exceeds ``search.distinct_cells``."""
    return wall_rms(pts, a.cell, b.cell) > search.distinct_cells


def overtake_by_quality(
    ranked: Sequence[Scored], pts: FloatArray, thr: Thresholds, search: SearchConfig
) -> list[Scored]:
    """``ranked`` with the clearly different hypothesis (RMS displacement of ``pts`` >
    ``search.distinct_cells``) of highest omega x wall agreement moved to the front, if
    that beats the first's by more than ``search.quality_overtake``, with fewer
    contradictions and an overlap that could be confident."""
    out = list(ranked)
    if not out:
        return out
    first = out[0].hypothesis
    pick, best_q = -1, quality(first) + search.quality_overtake
    for k in range(1, len(out)):
        h = out[k].hypothesis
        q = quality(h)
        if (
            q > best_q
            and h.contradiction < first.contradiction
            and eligible(h, thr)
            and distinct(out[0], out[k], pts, search)
        ):
            pick, best_q = k, q
    if pick > 0:
        out.insert(0, out.pop(pick))
    return out


def score_margin(ranked: Sequence[Scored], pts: FloatArray, search: SearchConfig) -> float:
    """Relative score lead of the first hypothesis over the best-scoring clearly different
    one, in [0, 1]; 1 when there is none."""
    if not ranked:
        return 0.0
    best = ranked[0].hypothesis.score
    if best <= 0:
        return 0.0
    rivals = [s.hypothesis.score for s in ranked[1:] if distinct(ranked[0], s, pts, search)]
    return min(1.0, max(0.0, (best - max(rivals)) / best)) if rivals else 1.0


def quality_margin(
    ranked: Sequence[Scored], pts: FloatArray, thr: Thresholds, search: SearchConfig
) -> float:
    """Omega x wall agreement of the best hypothesis minus the best of any clearly
    different one whose overlap would itself be large enough to be confident; the best's
    own when there is none. A self-similar building's wrong answer can win on score by a
    wide relative margin and still be no better in agreement than the truth; a tiny
    overlap, on the other hand, agrees perfectly anywhere and is no rival."""
    if not ranked:
        return 0.0
    others = [
        quality(s.hypothesis)
        for s in ranked[1:]
        if eligible(s.hypothesis, thr) and distinct(ranked[0], s, pts, search)
    ]
    return quality(ranked[0].hypothesis) - max(others, default=0.0)


def rank(
    scored: Sequence[Scored], pts: FloatArray, thr: Thresholds, search: SearchConfig
) -> Ranking:
    """Order (:func:`rank_order`, then :func:`overtake_by_quality`) and margins; ``pts``
    are B's wall cells over which "clearly different" is measured."""
    order = rank_order([s.hypothesis for s in scored], thr)
    ranked = overtake_by_quality([scored[i] for i in order], pts, thr, search)
    return Ranking(
        tuple(ranked),
        score_margin(ranked, pts, search),
        quality_margin(ranked, pts, thr, search),
    )


def _tier(
    best: Hypothesis,
    margin: float,
    qmargin: float,
    acceptance: float,
    wall: float,
    contradiction: float,
    min_margin: float,
    min_quality_margin: float,
) -> list[str]:
    out = []
    if best.acceptance < acceptance:
        out.append(f"acceptance {best.acceptance:.3f} < {acceptance:.3f}")
    if best.wall_agreement < wall:
        out.append(f"wall agreement {best.wall_agreement:.2f} < {wall:.2f}")
    if best.contradiction > contradiction:
        out.append(f"contradiction {best.contradiction:.3f} > {contradiction:.3f}")
    if margin < min_margin:
        out.append(f"margin {margin:.2f} < {min_margin:.2f} over a different alignment")
    if qmargin < min_quality_margin:
        out.append(
            f"omega x walls lead {qmargin:.3f} < {min_quality_margin:.3f} over a "
            "different alignment"
        )
    return out


def base_reasons(best: Hypothesis, thr: Thresholds) -> list[str]:
    """What every tier requires and ``best`` lacks: overlap (absolute and relative) and
    omega >= ``min_acceptance``."""
    out = []
    if best.overlap < thr.min_overlap:
        out.append(f"overlap {best.overlap} < {thr.min_overlap} cells")
    if best.overlap_fraction < thr.min_overlap_fraction:
        out.append(
            f"overlap {100 * best.overlap_fraction:.1f} % < "
            f"{100 * thr.min_overlap_fraction:.1f} % of the smaller map"
        )
    if best.acceptance < thr.min_acceptance:
        out.append(f"acceptance {best.acceptance:.3f} < {thr.min_acceptance:.3f}")
    return out


def distorted_reasons(d: Distorted, qmargin: float, thr: Thresholds) -> list[str]:
    """Why the distortion-tolerant tier declines (empty when it accepts): its wide wall
    agreement, deep contradictions, wide score and wide score lead, and the omega x walls
    lead (:mod:`collabslam.merge.distortion`)."""
    out = []
    if d.score < thr.min_score:
        out.append(f"wide score {d.score:.3f} < {thr.min_score:.3f}")
    if d.wall_agreement < thr.distorted_min_wall_agreement:
        out.append(
            f"wide wall agreement {d.wall_agreement:.2f} < {thr.distorted_min_wall_agreement:.2f}"
        )
    if d.contradiction > thr.distorted_max_contradiction:
        out.append(
            f"deep contradiction {d.contradiction:.3f} > {thr.distorted_max_contradiction:.3f}"
        )
    if d.margin < thr.distorted_min_margin:
        out.append(
            f"wide margin {d.margin:.2f} < {thr.distorted_min_margin:.2f} over a different "
            "alignment"
        )
    if qmargin < thr.distorted_min_quality_margin:
        out.append(
            f"omega x walls lead {qmargin:.3f} < {thr.distorted_min_quality_margin:.3f} over a "
            "different alignment"
        )
    return out


def confidence_reasons(
    best: Hypothesis,
    margin: float,
    qmargin: float,
    thr: Thresholds,
    distorted: Distorted | None = None,
) -> tuple[str, ...]:
    """Why ``best`` is not confident (empty when it is), given its score margin and omega x
    walls lead, and (when known) its distortion-tolerant evidence.

    Overlap (absolute and relative) and omega >= ``min_acceptance`` are always required.
    Then one of three tiers must pass: the strict one, for crisp maps (score >=
    ``min_score``, omega >= ``strict_min_acceptance``, ``min_wall_agreement``,
    ``max_contradiction``, ``min_margin``, ``min_quality_margin``); the tolerant one for
    maps with blurred walls (SLAM or noisy mappers: right answers reach 3-6 %
    contradiction), which asks for the score and clear leads over every other alignment
    instead (``tolerant_*``); or, given ``distorted``, the distortion-tolerant one for
    real SLAM maps that are bent as a whole (:func:`distorted_reasons`, ``distorted_*``).
    When all fail, the reasons are the score's and strict tier's, then the tolerant
    tier's, then the distortion-tolerant tier's (when it was evaluated)."""
    base = base_reasons(best, thr)
    score = [f"score {best.score:.3f} < {thr.min_score:.3f}"] if best.score < thr.min_score else []
    strict = _tier(
        best,
        margin,
        qmargin,
        thr.strict_min_acceptance,
        thr.min_wall_agreement,
        thr.max_contradiction,
        thr.min_margin,
        thr.min_quality_margin,
    )
    tolerant = _tier(
        best,
        margin,
        qmargin,
        thr.min_acceptance,
        thr.tolerant_min_wall_agreement,
        thr.tolerant_max_contradiction,
        thr.tolerant_min_margin,
        thr.tolerant_min_quality_margin,
    )
    wide = distorted_reasons(distorted, qmargin, thr) if distorted is not None else []
    accepted = (not score and not (strict and tolerant)) or (distorted is not None and not wide)
    if not base and accepted:
        return ()
    out = base + score
    if strict and tolerant:
        out.extend(strict)
        out.append("tolerant tier: " + ", ".join(tolerant))
    if wide:
        out.append("distortion-tolerant tier: " + ", ".join(wide))
    return tuple(out)
