"""Tests of collabslam.merge.decision: ranking rules, margins and the confidence tiers."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.merge import decision as md
from collabslam.merge.types import Distorted, Hypothesis, SearchConfig, Thresholds

CFG = SearchConfig()
THR = Thresholds()
#: B's wall points (cells) over which "clearly different" is measured
PTS = np.array([[x, y] for x in range(0, 100, 10) for y in range(0, 100, 10)], float)


def evidence(**kw: float) -> Hypothesis:
    base: dict[str, float] = dict(
        acceptance=0.995,
        score=0.3,
        overlap=20_000,
        wall_agreement=0.98,
        contradiction=0.005,
        overlap_fraction=0.4,
    )
    base.update(kw)
    return Hypothesis(transform=Pose2D(), **base)  # type: ignore[arg-type]


def test_confidence_tiers_trade_blur_for_leads() -> None:
    assert md.confidence_reasons(evidence(), 0.5, 0.1, THR) == ()
    # blurred walls (a SLAM map): only with clear leads over every other alignment
    blurred = evidence(acceptance=0.97, wall_agreement=0.87, contradiction=0.035)
    assert md.confidence_reasons(blurred, 1.0, 0.3, THR) == ()
    assert md.confidence_reasons(blurred, 1.0, 0.03, THR)  # a rival agrees almost as well
    assert md.confidence_reasons(blurred, 0.2, 0.3, THR)  # a rival scores almost as well
    assert md.confidence_reasons(evidence(contradiction=0.08), 1.0, 0.5, THR)  # either tier
    # crisp evidence needs only a small lead, but some
    assert md.confidence_reasons(evidence(), 0.5, 0.03, THR) == ()
    assert md.confidence_reasons(evidence(), 0.5, 0.0, THR)


def test_overlap_floor_is_relative_to_the_smaller_map_too() -> None:
    reasons = md.confidence_reasons(evidence(overlap=4100, overlap_fraction=0.03), 1.0, 0.5, THR)
    assert len(reasons) == 1 and "of the smaller map" in reasons[0]
    assert md.confidence_reasons(evidence(overlap=4100, overlap_fraction=0.3), 1.0, 0.5, THR) == ()


def test_thresholds_are_the_only_source_of_the_floors() -> None:
    h = evidence(overlap=6000, acceptance=0.995)
    assert md.confidence_reasons(h, 1.0, 0.5, THR) == ()
    strict = Thresholds(min_acceptance=0.999, min_overlap=8000)
    reasons = md.confidence_reasons(h, 1.0, 0.5, strict)
    assert any("< 8000 cells" in r for r in reasons)
    assert any("< 0.999" in r for r in reasons)


def test_a_clearly_better_agreeing_rival_overtakes_and_is_not_confident() -> None:
    # the wrong half-turn of a symmetric building: higher score (more overlap), but lower
    # omega x walls and more contradictions than the truth ranked second
    half_turn = Pose2D(100.0, 100.0, math.pi)
    wrong = md.Scored(
        evidence(score=0.45, wall_agreement=0.95, contradiction=0.03, overlap=24_000), Pose2D()
    )
    truth = md.Scored(
        evidence(score=0.18, wall_agreement=0.996, contradiction=0.0, overlap=8_000), half_turn
    )
    ranking = md.rank([wrong, truth], PTS, THR, CFG)
    assert ranking.best is truth
    assert ranking.margin == 0.0
    assert md.confidence_reasons(ranking.best.hypothesis, ranking.margin, 0.05, THR)
    # a rival whose overlap could not be confident, or that contradicts as much, does not
    for h in (
        replace(truth.hypothesis, overlap=3_000),
        replace(truth.hypothesis, contradiction=0.03),
        replace(truth.hypothesis, wall_agreement=0.955),  # lead below quality_overtake
    ):
        assert md.rank([wrong, md.Scored(h, half_turn)], PTS, THR, CFG).best is wrong
    # nor does the same alignment (not clearly different)
    same = md.Scored(truth.hypothesis, Pose2D(0.5, 0.0, 0.0))
    assert md.rank([wrong, same], PTS, THR, CFG).best is wrong


def test_a_tiny_overlap_never_outranks_one_that_could_be_confident() -> None:
    tiny = evidence(score=0.08, overlap=150, overlap_fraction=0.004, acceptance=0.83)
    plausible = evidence(score=0.06, overlap=12_000, overlap_fraction=0.3)
    also = evidence(score=0.05, overlap=9_000, overlap_fraction=0.25)
    cells = [Pose2D(0.0, 0.0, 0.0), Pose2D(30.0, 0.0, 0.0), Pose2D(60.0, 0.0, 0.0)]
    scored = [md.Scored(h, c) for h, c in zip([tiny, also, plausible], cells, strict=True)]
    ranking = md.rank(scored, PTS, THR, CFG)
    assert [s.hypothesis for s in ranking.ranked] == [plausible, also, tiny]
    assert [s.cell for s in ranking.ranked] == [cells[2], cells[1], cells[0]]
    # among ineligible ones, and among eligible ones, the score decides
    assert md.rank_order([tiny, replace(tiny, score=0.2)], THR) == [1, 0]


def test_margins_compare_only_clearly_different_rivals() -> None:
    best = md.Scored(evidence(score=0.5), Pose2D())
    near = md.Scored(evidence(score=0.49), Pose2D(1.0, 0.0, 0.0))  # the same alignment
    far = md.Scored(evidence(score=0.25, wall_agreement=0.9), Pose2D(40.0, 0.0, 0.0))
    ranking = md.rank([best, near, far], PTS, THR, CFG)
    assert ranking.margin == 0.5
    assert ranking.quality_margin == pytest.approx(0.995 * (0.98 - 0.9))
    assert md.rank([best], PTS, THR, CFG).margin == 1.0


def test_distortion_tolerant_tier_accepts_a_bent_map_with_clear_leads() -> None:
    # a real SLAM pair: its walls miss by more than match_dist, the score goes negative
    bent = evidence(acceptance=0.975, score=-1.1, wall_agreement=0.78, contradiction=0.15)
    clear = Distorted(wall_agreement=0.96, contradiction=0.004, score=0.45, margin=0.9)
    reasons = md.confidence_reasons(bent, 0.0, 0.5, THR)
    assert reasons and "score -1.100" in reasons[0]
    assert md.confidence_reasons(bent, 0.0, 0.5, THR, clear) == ()
    # each requirement of the tier is needed
    for worse, qmargin, what in (
        (replace(clear, margin=0.1), 0.5, "wide margin"),
        (replace(clear, contradiction=0.05), 0.5, "deep contradiction"),
        (replace(clear, wall_agreement=0.8), 0.5, "wide wall agreement"),
        (replace(clear, score=0.05), 0.5, "wide score"),
        (clear, 0.03, "omega x walls lead"),  # a self-similar near-tie
    ):
        reasons = md.confidence_reasons(bent, 0.0, qmargin, THR, worse)
        assert reasons and reasons[-1].startswith("distortion-tolerant tier: ")
        assert what in reasons[-1]
    # the overlap and omega floors hold for every tier
    assert md.confidence_reasons(replace(bent, acceptance=0.85), 0.0, 0.5, THR, clear)
    assert md.confidence_reasons(replace(bent, overlap=100), 0.0, 0.5, THR, clear)
