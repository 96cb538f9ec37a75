"""Records of map merging: hypotheses, pair and n-map results, the search configuration and
the confidence thresholds.

Every step of :func:`collabslam.merge.pair.merge_pair` reads its knobs from one
:class:`SearchConfig`; what ``confident`` requires is one :class:`Thresholds`. Both are
plain frozen records: ``dataclasses.replace(SearchConfig(), hypotheses=20)`` is how a
caller changes one knob. docs/merge.md gives the reason behind every default.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.merge.methods import MergeMethod

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]
U8 = NDArray[np.uint8]
#: Refinement lookup tables: int8 in units of 1 / SearchConfig.lut_scale.
Lut = NDArray[np.int8]

# Class codes of the internal uint8 class images (uint8 because OpenCV warps need it).
C_UNKNOWN = 0
C_FREE = 1
C_OCC = 2


class HypothesisSource(str, enum.Enum):
    """Where a hypothesis came from."""

    HOUGH = "hough"
    #: a rendezvous transform (mutual detection) converged to it
    HINT = "hint"
    #: a one-way detection (a point known in both frames) with a rotation peak
    ANCHOR = "anchor"
    FEATURES = "features"


@dataclass(frozen=True, slots=True)
class SearchConfig:
    """Every knob of the Hough search, grouped by the step that reads it.

    ``hypotheses``, ``epsilon_deg`` and ``theta_res_deg`` are the user's options (the
    paper's N, epsilon and spectrum bin); the rest were tuned on the evaluation
    (docs/merge.md). Distances are in cells of the working resolution.

    Raises
    ------
    MergeError
        On construction, when a user option is out of range.
    """

    # -- 1. rotations ----------------------------------------------------------------------
    #: Rotation peaks N taken from the spectrum correlation (each tried as psi and psi + pi).
    hypotheses: int = 15
    #: If > 0, also try psi +- epsilon for each peak (3N rotations, times two), degrees.
    epsilon_deg: float = 0.0
    #: Bin width of the Hough spectra, degrees.
    theta_res_deg: float = 1.0
    #: Wall cells used for a Hough spectrum (a stride sample: the spectrum is normalised).
    spectrum_points: int = 4000
    #: Maps whose known area exceeds this many cells are searched at a coarser working
    #: resolution, so memory and time stay bounded; the transform is still in metres.
    work_max_cells: int = 4_000_000

    # -- 2. coarse translations ------------------------------------------------------------
    #: Coarse correlation grids have about this many blocks along the longer map side.
    coarse_cells: int = 100
    #: Weight of A's clear free space (negative) under B's walls in the coarse correlation.
    coarse_clear_penalty: float = 2.0
    #: Weight of free-on-free agreement per coarse block, relative to a wall block on a wall
    #: block; B's free space on A's walls counts the same, negative. Open overlaps with few
    #: walls (a warehouse floor) are found through this channel.
    free_weight: float = 0.25
    #: Rotations from this many strongest spectrum peaks get peaks_top_rotation translation
    #: peaks (and half as many from the free-space channel); the others get
    #: min_peaks_per_rotation wall peaks.
    top_rotations: int = 3
    peaks_top_rotation: int = 12
    min_peaks_per_rotation: int = 2
    #: Coarse peaks below this fraction of the best of their channel are dropped.
    prune_fraction: float = 0.3
    #: At most this many rendezvous transforms and one-way anchors (an even spread of them)
    #: start candidates.
    max_hints: int = 24
    max_anchors: int = 16
    #: First pattern-search step of hint and anchor candidates, cells, and of a hint's
    #: rotation, degrees (an anchor's rotation comes from a spectrum peak).
    prior_step_cells: float = 4.0
    hint_dtheta_deg: float = 2.0
    #: When the best hypothesis scores below Thresholds.min_score (nothing credible was
    #: found), the translations are searched again with this many peaks per strong
    #: rotation (the top_rotations; 0: no second search), pruned only below
    #: retry_prune of their channel's best; the candidates are chosen by their evidence
    #: (retry_pool of them sampled, see pair._preselect) and retry_candidates more kept.
    retry_peaks: int = 48
    retry_prune: float = 0.1
    retry_candidates: int = 30
    #: Distinct candidates of the second search whose evidence is sampled to choose them.
    retry_pool: int = 100
    #: The second search also tries the rotations of the top_rotations spectrum peaks
    #: turned by +- retry_epsilon_deg (0: not): a peak can be a degree or two off the
    #: truth, which moves B's far walls by several cells and the truth's coarse peak with
    #: them. Their candidates are chosen apart (the retry_turned best by evidence) and
    #: join the others, so they never take the place of a rival (docs/merge.md, round 8).
    retry_epsilon_deg: float = 1.0
    retry_turned: int = 10

    # -- 3. refinement ---------------------------------------------------------------------
    #: Distance (cells) over which the refinement score falls from 1 to 0.
    score_dist: float = 3.0
    #: Scale of the int8 refinement tables (1.0 is stored as lut_scale).
    lut_scale: int = 50
    #: Penalty per wall cell in the other map's clear free space inside the refinement's
    #: table (milder than contra_penalty, so the search is not pushed away from a right
    #: answer by a few noisy walls before it has converged).
    refine_penalty: float = 2.0
    #: Per free cell of B on A's free space, in the refinement score (walls count up to 1).
    free_lut: float = 0.5
    #: Moves of the pattern search at one step size before the step is halved anyway.
    pattern_moves: int = 6
    #: Points per set (walls of each map, free cells of B) of the one-cell refinement that
    #: every candidate gets, and of the half-cell one of the best fine_refine.
    coarse_refine_points: int = 200
    refine_points: int = 1500
    fine_refine: int = 4
    #: Refined candidates closer than this (RMS wall displacement, cells) are the same one.
    same_cells: float = 2.0
    #: Candidates given evidence: hypotheses + (hints used) + this many.
    extra_candidates: int = 4

    # -- 5. polish: rotation sweep of the best ---------------------------------------------
    #: (half-range, step) in degrees of each level of the sweep, coarse to fine: at small
    #: overlaps the pattern search can stop ~1 degree off, which moves a partial map's far
    #: walls by several cells.
    sweep_levels: tuple[tuple[float, float], ...] = ((2.0, 0.5), (0.3, 0.1))
    #: Wall (and free) points of each map re-fitting the sweep's translations and counting
    #: its wall evidence, and known cells of B for its omega (lighter than the full
    #: evidence: the sweep tries 14 rotations).
    sweep_points: int = 500
    sweep_omega_cells: int = 15_000

    # -- 4. evidence and ranking -----------------------------------------------------------
    #: A wall cell "agrees" when the other map has a wall within this many cells.
    match_dist: float = 1.5
    #: Free cells farther than this (cells) from any wall of their own map are "clear".
    clear_dist: float = 2.5
    #: Penalty, per wall cell, for a wall landing in the other map's clear free space.
    contra_penalty: float = 20.0
    #: The ranking score is multiplied by omega to this power: alignments whose free space
    #: runs into the other map's walls (typically tiny overlaps that pair walls back to
    #: back) must not win on a handful of matched walls.
    omega_power: float = 4.0
    #: Weight of the agreeing known cells (fraction of the smaller map's known cells) in
    #: the ranking score, so a large consistent overlap beats a few walls back to back.
    free_score: float = 0.1
    #: The distortion-tolerant counterparts of match_dist and clear_dist, metres, for the
    #: confidence decision's third tier (:mod:`collabslam.merge.distortion`): a wall agrees
    #: *widely* within wide_match_m of the other map's walls and contradicts *deeply* on its
    #: free cells farther than deep_clear_m from them. A real SLAM map's distortion
    #: (0.05-0.2 m) moves walls past match_dist and clear_dist, not past these.
    wide_match_m: float = 0.25
    deep_clear_m: float = 0.6
    #: Known cells of B used for omega (a stride sample beyond this; counts are rescaled).
    omega_cells: int = 50_000
    #: Wall cells of each map used for the evidence counts (stride sample; rescaled).
    evidence_walls: int = 5000
    #: Hypotheses whose RMS wall displacement differs by more than this (cells) are
    #: clearly different (rivals for the margins).
    distinct_cells: float = 8.0
    #: B's wall cells over which that displacement is measured.
    margin_points: int = 200
    #: A clearly different hypothesis with a confident-sized overlap, fewer contradictions
    #: and an omega x wall agreement this much higher than the top-scoring one's is ranked
    #: first (the score grows with the overlap, which favours the wrong half-turn of a
    #: nearly symmetric building); the overtaken score lead makes it not confident.
    quality_overtake: float = 0.01
    #: Before a confident answer stands with an omega x walls lead below
    #: rival_polish_lead, its clearly different rivals with a confident-sized overlap
    #: and an omega x wall agreement within rival_polish_band of its own (at most
    #: rival_polish_count of them, best first) are polished and swept like the answer
    #: was, and the ranking and the decision are made again: only the answer is polished
    #: otherwise, and in a self-similar building the truth, left a few cells off, can
    #: look worse than a polished wrong answer (docs/merge.md, step 5). 0: off.
    rival_polish_lead: float = 0.2
    rival_polish_band: float = 0.15
    rival_polish_count: int = 3

    # -- execution -------------------------------------------------------------------------
    #: Threads for the independent steps of a merge (the two maps' preparation;
    #: :mod:`collabslam.merge.threads`). Execution only: the results are the same for any
    #: value. The command line uses two.
    threads: int = 1

    def __post_init__(self) -> None:
        if self.threads < 1:
            raise MergeError(f"threads must be >= 1, got {self.threads}")
        if self.hypotheses < 1:
            raise MergeError(f"hypotheses must be >= 1, got {self.hypotheses}")
        if not (0.0 <= self.epsilon_deg < 90.0):
            raise MergeError(f"epsilon must be in [0, 90) degrees, got {self.epsilon_deg}")
        if not (0.05 <= self.theta_res_deg <= 10.0):
            raise MergeError(
                f"theta resolution must be in [0.05, 10] degrees, got {self.theta_res_deg}"
            )


@dataclass(frozen=True, slots=True)
class Thresholds:
    """What ``confident`` requires of the best hypothesis (the rule is
    :func:`collabslam.merge.decision.confidence_reasons`; calibrated in docs/merge.md).

    Always: overlap >= ``min_overlap`` cells (of A's resolution) and >= ``min_overlap_fraction``
    of the smaller map, omega >= ``min_acceptance`` and score >= ``min_score``. Then one of
    two tiers: strict (crisp maps) or tolerant (blurred walls, clear leads instead).
    """

    min_acceptance: float = 0.90
    min_overlap: int = 4000
    #: a wrong alignment of self-similar maps can overlap a few thousand cells with
    #: near-perfect agreement
    min_overlap_fraction: float = 0.05
    #: about a tenth of the smaller map's walls matched both ways
    min_score: float = 0.10
    # strict tier
    strict_min_acceptance: float = 0.985
    min_wall_agreement: float = 0.95
    max_contradiction: float = 0.02
    min_margin: float = 0.10
    min_quality_margin: float = 0.02
    # tolerant tier
    tolerant_min_wall_agreement: float = 0.85
    tolerant_max_contradiction: float = 0.05
    tolerant_min_margin: float = 0.3
    tolerant_min_quality_margin: float = 0.06
    # distortion-tolerant tier (wide agreement, deep contradictions, their score's lead);
    # searched on the tuning part of bench/merge_wide.py (docs/merge.md)
    distorted_min_wall_agreement: float = 0.93
    distorted_max_contradiction: float = 0.02
    distorted_min_margin: float = 0.5
    distorted_min_quality_margin: float = 0.2


@dataclass(frozen=True, slots=True)
class Hypothesis:
    """One candidate ``T_ab`` (b's map frame into a's, metres/radians) with its evidence."""

    transform: Pose2D
    #: Omega of equation 1 over the overlap (0 when there is no overlap).
    acceptance: float
    #: Ranking score: omega^omega_power ((matched - contra_penalty contradicting wall cells)
    #: / (2 min walls) + free_score agreeing cells / min known cells); 1 = every wall of the
    #: smaller map matched both ways, omega 1.
    score: float = 0.0
    #: Cells (of A's resolution) known in both maps.
    overlap: int = 0
    #: Fraction of overlapping wall cells (both ways) within match_dist of a wall.
    wall_agreement: float = 0.0
    #: Fraction of overlapping wall cells (both ways) on the other map's clear free space.
    contradiction: float = 0.0
    source: HypothesisSource = HypothesisSource.HOUGH
    #: The overlap as a fraction of the smaller map's known cells.
    overlap_fraction: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            **self.transform.to_json(),
            "acceptance": self.acceptance,
            "score": self.score,
            "overlap": self.overlap,
            "wall_agreement": self.wall_agreement,
            "contradiction": self.contradiction,
            "source": self.source.value,
            "overlap_fraction": self.overlap_fraction,
        }


@dataclass(frozen=True, slots=True)
class Distorted:
    """The answer's distortion-tolerant evidence (:mod:`collabslam.merge.distortion`)."""

    #: Fraction of overlapping wall cells (both ways) within wide_match_m of a wall.
    wall_agreement: float
    #: Fraction of overlapping wall cells (both ways) on the other map's free space farther
    #: than deep_clear_m from its walls.
    contradiction: float
    #: The ranking score with those counts (:func:`wide_score`).
    score: float
    #: (score - best clearly different hypothesis's) / score, in [0, 1]; 1 when none.
    margin: float

    def to_json(self) -> dict[str, float]:
        return {
            "wall_agreement": self.wall_agreement,
            "contradiction": self.contradiction,
            "score": self.score,
            "margin": self.margin,
        }


@dataclass(frozen=True, slots=True)
class PairResult:
    """The best ``T_ab`` for two maps, its evidence and the hypotheses behind it."""

    transform: Pose2D
    acceptance: float
    confident: bool
    #: Evaluated hypotheses, best first; ``hypotheses[0]`` is the answer.
    hypotheses: tuple[Hypothesis, ...]
    #: The algorithm's own time, seconds (no file I/O).
    time_s: float
    score: float = 0.0
    overlap: int = 0
    wall_agreement: float = 0.0
    contradiction: float = 0.0
    #: (score - best clearly different score) / score; 1 when nothing else scored.
    margin: float = 1.0
    #: omega x wall agreement of the answer minus that of the best clearly different one.
    quality_margin: float = 1.0
    overlap_fraction: float = 0.0
    #: Why not confident (empty when confident).
    reasons: tuple[str, ...] = ()
    method: MergeMethod = MergeMethod.HOUGH
    #: The distortion-tolerant evidence, when the decision needed it (the strict and
    #: tolerant tiers declined an answer whose overlap and omega could be confident).
    distorted: Distorted | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "transform": self.transform.to_json(),
            "acceptance": self.acceptance,
            "confident": self.confident,
            "score": self.score,
            "overlap": self.overlap,
            "wall_agreement": self.wall_agreement,
            "contradiction": self.contradiction,
            "margin": self.margin,
            "quality_margin": self.quality_margin,
            "overlap_fraction": self.overlap_fraction,
            "reasons": list(self.reasons),
            "method": self.method.value,
            "distorted": None if self.distorted is None else self.distorted.to_json(),
            "hypotheses": [h.to_json() for h in self.hypotheses],
            "time_s": self.time_s,
        }


@dataclass(frozen=True, slots=True)
class PairEdge:
    """The result of merging map ``j`` into map ``i`` (``result.transform`` is T_ij)."""

    i: int
    j: int
    result: PairResult


@dataclass(frozen=True, slots=True)
class MergeResult:
    """Transforms of every map into the first map's frame, and the fused grid."""

    names: tuple[str, ...]
    #: T_0k for every map k (identity for map 0); None for maps not joined confidently.
    transforms: tuple[Pose2D | None, ...]
    pairs: tuple[PairEdge, ...]
    #: The (i, j) pairs of the spanning tree used to chain the transforms.
    tree: tuple[tuple[int, int], ...]
    #: The fused grid (in the first map's frame and resolution); None when not confident
    #: or not asked for (``merge_maps(..., fused=False)``).
    grid: OccupancyGrid | None
    confident: bool
    time_s: float
    warnings: tuple[str, ...] = ()

    def edge(self, i: int, j: int) -> PairResult | None:
        for e in self.pairs:
            if (e.i, e.j) == (i, j):
                return e.result
        return None

    def best_guess(self) -> list[Pose2D]:
        """The chained transforms, or for maps not joined their best pair transform from map 0
        (identity if none): what an overlay of a failed merge shows."""
        out = []
        for k, t in enumerate(self.transforms):
            edge = self.edge(0, k)
            out.append(t if t is not None else (edge.transform if edge else Pose2D()))
        return out

    def to_json(self) -> dict[str, Any]:
        """The merge output contract; ``transform``/``acceptance``/``hypotheses`` describe
        the pair (first map, second map)."""
        first = self.edge(0, 1)
        if first is None:
            raise MergeError("a merge result without the pair of its first two maps")
        t1 = self.transforms[1]
        return {
            "transform": (t1 or first.transform).to_json(),
            "acceptance": first.acceptance,
            "confident": self.confident,
            "hypotheses": [h.to_json() for h in first.hypotheses],
            "names": list(self.names),
            "transforms": [
                None if t is None else {"name": n, **t.to_json()}
                for n, t in zip(self.names, self.transforms, strict=True)
            ],
            "pairs": [
                {
                    "i": e.i,
                    "j": e.j,
                    "in_tree": (e.i, e.j) in self.tree,
                    **{k: v for k, v in e.result.to_json().items() if k != "hypotheses"},
                }
                for e in self.pairs
            ],
            "warnings": list(self.warnings),
            "time_s": self.time_s,
        }
