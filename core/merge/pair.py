"""Map merging of two maps: Hough-spectrum rotations, coarse-to-fine translations, evidence.

Carpin, S. (2008). "Fast and accurate map merging for multi-robot systems." Autonomous
Robots 25(3), 305-316; and the paper this project implements ("Multi-Agent Collaborative
Map Exploration"), Algorithm 2, its acceptance index (equation 1) and its rendezvous
step (Fig. 2, equation 4).

:func:`merge_pair` runs the steps of docs/merge.md, each a function of its own module (all
in B's cells resampled to A's resolution):

1. rotations: local maxima of the two Hough spectra's correlation (:mod:`.candidates`,
   :mod:`.hough`);
2. translations: a coarse 2D correlation per rotation, plus rendezvous starts
   (:mod:`.candidates`);
3. refinement: a compiled pattern search on (theta, x, y) (:mod:`.search`);
4. evidence: omega, overlap, wall agreement, contradictions, score (:mod:`.evidence`);
5. the best polished and swept in rotation (:mod:`.search`), ranking, margins and the
   confidence decision (:mod:`.decision`; its distortion-tolerant tier reads
   :mod:`.distortion`);
6. the winner's least-squares fit (:mod:`.fit`); its evidence stays the search pose's, on
   which the confidence thresholds are calibrated.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.io.hints import Anchor
from collabslam.merge import hough
from collabslam.merge.candidates import (
    CoarseTargets,
    Rotation,
    coarse_peaks,
    coarse_targets,
    rotation_hypotheses,
    spread,
    starts,
)
from collabslam.merge.decision import (
    Ranking,
    Scored,
    base_reasons,
    confidence_reasons,
    distinct,
    eligible,
    rank,
    rank_order,
)
from collabslam.merge.distortion import distorted
from collabslam.merge.evidence import OmegaSample, evaluate, light, omega_sample, quality
from collabslam.merge.fit import FitSide, fit, fit_answer
from collabslam.merge.frames import cell_transform, centre_form
from collabslam.merge.prepare import Prepared, prepare, subsample, working_resolution
from collabslam.merge.search import (
    Candidate,
    Scorer,
    Tables,
    distinct_candidates,
    polish,
    refine,
    refine_finer,
    refine_starts,
)
from collabslam.merge.threads import both
from collabslam.merge.types import Distorted, FloatArray, PairResult, SearchConfig, Thresholds


def merge_pair(
    a: OccupancyGrid,
    b: OccupancyGrid,
    *,
    search: SearchConfig = SearchConfig(),
    thresholds: Thresholds = Thresholds(),
    hints: Sequence[Pose2D] = (),
    anchors: Sequence[Anchor] = (),
    labels: tuple[str, str] = ("map A", "map B"),
) -> PairResult:
    """Find ``T_ab``, the transform of map b's frame into map a's (metres, radians).

    Parameters
    ----------
    a, b : OccupancyGrid
        Any origins and resolutions; b is resampled to a's resolution.
    search : SearchConfig
        Every knob of the search (N = ``search.hypotheses`` rotation peaks, epsilon, the
        spectrum bin, ...).
    thresholds : Thresholds
        What ``confident`` requires; the only source of the confidence thresholds.
    hints : sequence of Pose2D
        Candidate ``T_ab`` transforms (rendezvous), refined and scored with the rest.
    anchors : sequence of Anchor
        Points known in both frames (one-way rendezvous): one candidate per rotation peak.
    labels : names of the two maps in error messages (e.g. file paths).

    Raises
    ------
    MergeError
        A map with no known or no occupied cells.
    """
    load_kernels()
    start = time.perf_counter()
    res = working_resolution(a, b, max_cells=search.work_max_cells)
    pa, pb = both(
        lambda: prepare(a, res, label=labels[0], evidence_walls=search.evidence_walls),
        lambda: prepare(b, res, label=labels[1], evidence_walls=search.evidence_walls),
        search.threads,
    )
    area = (res / a.resolution) ** 2  # A's cells per working cell
    dtheta = math.radians(search.theta_res_deg) / 2.0
    # 1-2. rotations and translation candidates; rendezvous starts (an even spread)
    rotations = rotation_hypotheses(pa, pb, search)
    coarse = coarse_targets(pa, pb, search)
    hints = spread(hints, search.max_hints)
    anchors = spread(anchors, search.max_anchors)
    peaks = coarse_peaks(coarse, rotations, search)
    begin = starts(peaks, rotations, hints, anchors, pa, pb, coarse.f, search)
    # 3. refinement, coarse to fine
    tables = Tables.of(pa, pb, search)
    fine = Scorer.of(tables, pa, pb, search.refine_points, search)
    coarse_scorer = Scorer.of(tables, pa, pb, search.coarse_refine_points, search)
    refined = refine_starts(begin, coarse_scorer)
    limit = search.hypotheses + len(hints) + search.extra_candidates
    sample = omega_sample(pb, search.omega_cells)
    margin_pts = subsample(pb.walls, search.margin_points)
    polisher = _Polisher.of(pa, pb, fine, tables, sample, dtheta / 2.0, search, area)

    def polished(cands: Sequence[Candidate], scored: list[Scored]) -> list[Scored]:
        if not scored:
            raise MergeError(f"{labels[0]}, {labels[1]}: no candidate alignment was found")
        # 5. the best polished and swept in rotation
        out = list(scored)
        i = rank_order([s.hypothesis for s in out], thresholds)[0]
        out[i] = polisher.better(cands[i], out[i])
        return out

    def decide(ranking: Ranking) -> tuple[tuple[str, ...], Distorted | None]:
        best = ranking.best.hypothesis
        reasons = confidence_reasons(best, ranking.margin, ranking.quality_margin, thresholds)
        if reasons and not base_reasons(best, thresholds):
            # declined by the strict and tolerant tiers: the distortion-tolerant one
            wide = distorted(pa, pb, ranking, margin_pts, search)
            m, qm = ranking.margin, ranking.quality_margin
            return confidence_reasons(best, m, qm, thresholds, wide), wide
        return reasons, None

    def recheck(ranking: Ranking) -> Ranking:
        # a confident answer with a narrow lead: its close rivals polished like it was
        rivals = _close_rivals(ranking, margin_pts, thresholds, search)
        if not rivals:
            return ranking
        out = list(ranking.ranked)
        for k in rivals:
            out[k] = polisher.better(_candidate(out[k], pb), out[k])
        return rank(out, margin_pts, thresholds, search)

    def conclude(scored: list[Scored]) -> tuple[Ranking, tuple[str, ...], Distorted | None]:
        ranking = rank(scored, margin_pts, thresholds, search)
        reasons, wide = decide(ranking)
        if not reasons:
            ranking = recheck(ranking)
            reasons, wide = decide(ranking)
        return ranking, reasons, wide

    cands = distinct_candidates(refined, pb, limit, search)
    cands = refine_finer(cands, fine, search.fine_refine, dtheta / 2.0)
    # 4. evidence
    scored = polished(cands, [_scored(pa, pb, c, sample, search, area) for c in cands])
    ranking, reasons, wide = conclude(scored)
    if reasons and ranking.best.hypothesis.score < thresholds.min_score and search.retry_peaks:
        # nothing credible and not confident: the right translation is often a weaker
        # coarse peak (a cluttered or self-similar map whose strongest peaks lay all of B
        # over A), so search again with many more peaks per rotation, less pruned
        more_peaks = replace(
            search,
            peaks_top_rotation=search.retry_peaks,
            prune_fraction=search.retry_prune,
        )
        seen = {(p.theta, p.channel, *p.t) for p in peaks}
        more = [
            p
            for p in coarse_peaks(coarse, rotations, more_peaks)
            if (p.theta, p.channel, *p.t) not in seen
        ]
        extra = starts(more, rotations, (), (), pa, pb, coarse.f, search)
        # new candidates (from every start of both passes) join the first pass's (never
        # replace them: a rival found first stays a rival), chosen by their evidence
        pool = [*refined, *refine_starts(extra, coarse_scorer)]
        new = _preselect(pool, cands, pa, pb, search)
        turned = _turned(coarse, rotations, [*cands, *new], coarse_scorer, pa, pb, search)
        # both kinds in the order of their evidence (the first few get the finer search)
        new = sorted([*new, *turned], key=lambda c: -c.fine)
        new = refine_finer(new, fine, search.fine_refine, dtheta / 2.0)
        more_scored = [_scored(pa, pb, c, sample, search, area) for c in new]
        cands = [*cands, *new]
        scored = polished(cands, [*scored, *more_scored])
        ranking, reasons, wide = conclude(scored)
    best = ranking.best.hypothesis
    # 6. the winner's transform fitted (sub-cell, sub-degree); the evidence stays
    fitted = fit_answer(pa, pb, ranking.best.cell)
    if fitted is not None:
        best = replace(best, transform=fitted)
    return PairResult(
        transform=best.transform,
        acceptance=best.acceptance,
        confident=not reasons,
        hypotheses=(best, *(s.hypothesis for s in ranking.ranked[1:])),
        time_s=time.perf_counter() - start,
        score=best.score,
        overlap=best.overlap,
        wall_agreement=best.wall_agreement,
        contradiction=best.contradiction,
        margin=ranking.margin,
        quality_margin=ranking.quality_margin,
        overlap_fraction=best.overlap_fraction,
        reasons=reasons,
        distorted=wide,
    )


def _turned(
    coarse: CoarseTargets,
    rotations: Sequence[Rotation],
    kept: Sequence[Candidate],
    scorer: Scorer,
    pa: Prepared,
    pb: Prepared,
    search: SearchConfig,
) -> list[Candidate]:
    """The second search's candidates at the strongest rotations turned by
    +- ``search.retry_epsilon_deg``: their coarse peaks (as many and as little pruned as
    the second search's), the one-cell pattern search, and the ``search.retry_turned``
    best by evidence of those not the same as a ``kept`` one (:func:`_preselect`)."""
    eps = math.radians(search.retry_epsilon_deg)
    turned = [
        Rotation(r.theta + sign * eps, r.rank)
        for r in rotations
        if r.rank < search.top_rotations
        for sign in (-1.0, 1.0)
    ]
    if eps <= 0 or search.retry_turned <= 0 or not turned:
        return []
    wide = replace(search, peaks_top_rotation=search.retry_peaks, prune_fraction=search.retry_prune)
    peaks = coarse_peaks(coarse, turned, wide)
    refined = refine_starts(starts(peaks, turned, (), (), pa, pb, coarse.f, search), scorer)
    return _preselect(refined, kept, pa, pb, replace(search, retry_candidates=search.retry_turned))


def _preselect(
    cands: Sequence[Candidate],
    kept: Sequence[Candidate],
    pa: Prepared,
    pb: Prepared,
    search: SearchConfig,
) -> list[Candidate]:
    """The second search's new candidates chosen by the evidence, not by the refinement
    score: up to ``search.retry_pool`` distinct ones that are not the same as a ``kept``
    one (RMS wall displacement <= ``same_cells``) get the ranking score on a light
    evidence sample (the sweep's: ``sweep_points`` walls, ``sweep_omega_cells`` known
    cells), and the ``search.retry_candidates`` best go on, in that order. In clutter
    (round pillars) or a self-similar plan many wrong placements match as many walls as
    the truth in the refinement's score, which charges a wall in clear free space only
    ``refine_penalty``; the evidence's score tells them apart (it charges
    ``contra_penalty`` and weighs omega)."""
    r2 = float(((pb.walls - pb.centre) ** 2).sum(axis=1).mean())
    kt = np.array([c.t for c in kept]).reshape(-1, 2)
    kth = np.array([c.theta for c in kept])

    def new(c: Candidate) -> bool:
        d2 = ((kt - c.t) ** 2).sum(axis=1) + 2.0 * (1.0 - np.cos(kth - c.theta)) * r2
        return not bool((d2 <= search.same_cells**2).any())

    pool = [c for c in distinct_candidates(cands, pb, search.retry_pool, search) if new(c)]
    la, lb = light(pa, search.sweep_points), light(pb, search.sweep_points)
    sample = omega_sample(pb, search.sweep_omega_cells)
    values = [
        evaluate(
            la, lb, cell_transform(c.theta, c.t, pb.centre), sample=sample, search=search
        ).score
        for c in pool
    ]
    order = sorted(range(len(pool)), key=lambda k: -values[k])[: search.retry_candidates]
    return [replace(pool[k], fine=values[k], coarse=values[k]) for k in order]


def _scored(
    pa: Prepared,
    pb: Prepared,
    cand: Candidate,
    sample: OmegaSample,
    search: SearchConfig,
    area: float,
) -> Scored:
    """A candidate with its evidence (step 4)."""
    m = cell_transform(cand.theta, cand.t, pb.centre)
    h = evaluate(pa, pb, m, sample=sample, search=search, area=area, source=cand.source)
    return Scored(h, m)


@dataclass(frozen=True, slots=True, eq=False)
class _Polisher:
    """The polish of a candidate to a quarter cell and its sweep in rotation
    (:func:`collabslam.merge.search.polish`) for one pair: the sweep maximises omega x
    wall agreement on a lighter evidence sample (``search.sweep_points``,
    ``sweep_omega_cells``), built once per merge for every candidate polished (the
    best of each search, a narrow lead's close rivals); the result is evaluated in full."""

    pa: Prepared
    pb: Prepared
    fine: Scorer
    sweep: Scorer
    light_a: Prepared
    light_b: Prepared
    sweep_sample: OmegaSample
    sample: OmegaSample
    dtheta: float
    search: SearchConfig
    area: float

    @staticmethod
    def of(
        pa: Prepared,
        pb: Prepared,
        fine: Scorer,
        tables: Tables,
        sample: OmegaSample,
        dtheta: float,
        search: SearchConfig,
        area: float,
    ) -> _Polisher:
        return _Polisher(
            pa,
            pb,
            fine,
            Scorer.of(tables, pa, pb, search.sweep_points, search),
            light(pa, search.sweep_points),
            light(pb, search.sweep_points),
            omega_sample(pb, search.sweep_omega_cells),
            sample,
            dtheta,
            search,
            area,
        )

    def better(self, cand: Candidate, current: Scored) -> Scored:
        """``cand`` polished and swept, if that raises omega x wall agreement above
        ``current``'s (``cand``'s evaluation so far); else ``current``."""
        search = self.search

        def sweep_quality(theta: float, t: FloatArray) -> float:
            m = cell_transform(theta, t, self.pb.centre)
            return quality(
                evaluate(self.light_a, self.light_b, m, sample=self.sweep_sample, search=search)
            )

        theta, t = polish(
            cand, self.fine, self.sweep, sweep_quality, self.dtheta, search.sweep_levels
        )
        polished = _scored(
            self.pa, self.pb, replace(cand, theta=theta, t=t), self.sample, search, self.area
        )
        return polished if quality(polished.hypothesis) > quality(current.hypothesis) else current


def _candidate(s: Scored, pb: Prepared) -> Candidate:
    """An evaluated hypothesis back in the search's centre form."""
    theta, t = centre_form(s.cell, pb.centre)
    return Candidate(s.hypothesis.score, theta, t, s.hypothesis.source, s.hypothesis.score)


def _close_rivals(
    ranking: Ranking, pts: FloatArray, thresholds: Thresholds, search: SearchConfig
) -> list[int]:
    """Indices (in ``ranking.ranked``) of the rivals a confident answer's lead is checked
    against by polishing them (``search.rival_polish_*``): clearly different, with a
    confident-sized overlap and an omega x wall agreement within the band of the
    answer's, best first; none when the lead is wide."""
    if ranking.quality_margin >= search.rival_polish_lead:
        return []
    first = ranking.best
    floor = quality(first.hypothesis) - search.rival_polish_band
    close = [
        k
        for k, s in enumerate(ranking.ranked[1:], start=1)
        if quality(s.hypothesis) >= floor
        and eligible(s.hypothesis, thresholds)
        and distinct(first, s, pts, search)
    ]
    close.sort(key=lambda k: -quality(ranking.ranked[k].hypothesis))
    return close[: search.rival_polish_count]


_KERNELS_LOADED = False


def load_kernels() -> None:
    """Run every kernel of the search once on a tiny input, so that start-up is not part of
    ``time_s``. Every kernel of the merge (search, spectrum, fit, evidence counts) is
    compiled at install (core/merge/_kernels.c), so this costs microseconds; it is kept so
    that a kernel that needs a warm-up again has one place to get it."""
    global _KERNELS_LOADED
    if _KERNELS_LOADED:
        return
    search = SearchConfig()
    grid = OccupancyGrid(np.array([[OCCUPIED, FREE], [FREE, UNKNOWN]], np.int8), 1.0)
    prep = prepare(grid, 1.0)
    scorer = Scorer.of(Tables.of(prep, prep, search), prep, prep, 10, search)
    refine(scorer, 0.0, np.zeros(2), step=1.0, dtheta=0.1)
    evaluate(prep, prep, Pose2D(), sample=omega_sample(prep, 10), search=search)
    side = FitSide.of(prep.dt, prep.cls, prep.walls)
    fit(side, side, prep.centre, 0.0, prep.centre)
    hough.hough_spectrum(prep.walls, hough.spectrum_angles(0.5))
    _KERNELS_LOADED = True
