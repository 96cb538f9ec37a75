"""Map merging: Hough-spectrum rotations, coarse-to-fine translations, evidence, n maps.

Carpin, S. (2008). "Fast and accurate map merging for multi-robot systems." Autonomous
Robots 25(3), 305-316; and the paper this project implements ("Multi-Agent Collaborative
Map Exploration"), Algorithm 2 and its acceptance index (equation 1)::

    omega(M1, M2) = agr / (agr + dis)

over the cells known in both maps (agr: both free or both occupied; dis: one free, one
occupied). Rendezvous candidates (its Fig. 2, equation 4) come from :mod:`collabslam.io.hints`.

Pipeline of :func:`merge_pair` (all in B's cells resampled to A's resolution; see
docs/merge.md for the reasons behind every step and default):

1. Rotation hypotheses: the ``hypotheses`` highest local maxima of the circular
   cross-correlation of the two Hough spectra (:mod:`collabslam.merge.hough`), each as ``psi`` and
   ``psi + pi`` (the spectrum has period pi), optionally ``psi +- epsilon``.
2. Translation candidates per rotation: a 2D FFT cross-correlation of coarse wall rasters
   (A's walls blurred, A's clear free space negative, so B walls in A's open space count
   against). Several local maxima per rotation are kept, not just the best -- on partial
   maps the right translation is often not the highest coarse peak.
3. Refinement: coarse-to-fine pattern search over (theta, x, y) on a truncated wall-distance
   score (A's distance transform looked up at B's wall cells; walls inside A's clear free
   space are penalised).
4. Evidence for the distinct survivors: omega (equation 1), the overlap, wall agreement both
   ways, contradictions (a wall of one map on the other's clear free space: one robot saw
   through where the other saw a wall), and the margin over the best *clearly different*
   hypothesis, which is what catches self-similar buildings. ``confident`` needs all of
   them. A clearly different rival that agrees better (omega x walls) with fewer
   contradictions and a large enough overlap is ranked first (never confident by itself).
5. Final fit: the winner's transform refined to sub-cell, sub-degree precision by trimmed
   Gauss-Newton on both maps' distance fields (:mod:`collabslam.merge.fit`); its evidence
   stays the search pose's, on which the confidence thresholds are calibrated.

Rotations and shifts never invent cells: warps fill with unknown (``cv2.warpAffine`` with the
unknown border value and nearest interpolation on class images).
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.io.hints import Anchor, Detection, pair_hints, robots_named
from collabslam.merge import fit as merge_fit
from collabslam.merge import hough

FloatArray = NDArray[np.float64]
U8 = NDArray[np.uint8]
#: Refinement lookup tables: int8 in units of 1 / LUT_SCALE.
Lut = NDArray[np.int8]

# Class codes of the internal uint8 class images (uint8 because OpenCV warps need it).
C_UNKNOWN = 0
C_FREE = 1
C_OCC = 2

#: Default minimum omega (eq. 1) for a confident merge; calibrated in docs/merge.md.
DEFAULT_MIN_ACCEPTANCE = 0.90
#: Default minimum overlap, in cells (of A's resolution) known in both maps.
DEFAULT_MIN_OVERLAP = 4000
#: Minimum overlap as a fraction of the smaller map's known cells: a wrong alignment of
#: self-similar maps can overlap a few thousand cells with near-perfect agreement.
DEFAULT_MIN_OVERLAP_FRACTION = 0.05
#: Minimum fraction of overlapping wall cells within MATCH_DIST of the other map's walls.
DEFAULT_MIN_WALL_AGREEMENT = 0.95
#: Largest fraction of overlapping wall cells lying in the other map's clear free space.
DEFAULT_MAX_CONTRADICTION = 0.02
#: Minimum relative score margin over the best clearly different hypothesis.
DEFAULT_MIN_MARGIN = 0.10
#: The strict tier (crisp maps): omega at least this, and a lead in omega x wall agreement
#: of at least DEFAULT_MIN_QUALITY_MARGIN over the best clearly different hypothesis (with
#: a confident-sized overlap).
STRICT_MIN_ACCEPTANCE = 0.985
DEFAULT_MIN_QUALITY_MARGIN = 0.02
#: The tolerant tier (maps with blurred walls): lower wall agreement and more contradiction
#: are accepted when the margin over every clearly different alignment is large.
TOLERANT_MIN_WALL_AGREEMENT = 0.85
TOLERANT_MAX_CONTRADICTION = 0.05
TOLERANT_MIN_MARGIN = 0.3
TOLERANT_MIN_QUALITY_MARGIN = 0.06
#: Minimum ranking score (about: a tenth of the smaller map's walls matched both ways).
DEFAULT_MIN_SCORE = 0.10

#: A wall cell "agrees" when the other map has a wall within this many cells.
MATCH_DIST = 1.5
#: Free cells farther than this (cells) from any wall of their own map are "clear" free space.
CLEAR_DIST = 2.5
#: Distance (cells) over which the refinement score falls from 1 to 0.
SCORE_DIST = 3.0
#: Scale of the int8 refinement tables (1.0 is stored as LUT_SCALE).
LUT_SCALE = 50
#: Penalty, per wall cell, for a wall landing in the other map's clear free space.
CONTRA_PENALTY = 20.0
#: The same penalty inside the refinement's lookup table (milder, so the search is not
#: pushed away from a right answer by a few noisy walls before it has converged).
REFINE_PENALTY = 2.0
#: The ranking score is multiplied by omega to this power: alignments whose free space
#: runs into the other map's walls (low omega, typically tiny overlaps that pair walls
#: back to back) must not win on a handful of matched walls.
OMEGA_POWER = 4.0
#: Hypotheses whose RMS wall displacement differs by more than this (cells) are distinct.
DISTINCT_CELLS = 8.0
#: Coarse correlation grids have about this many cells along the longer map side.
COARSE_CELLS = 100
#: Translation peaks every rotation keeps from the coarse wall correlation (and half as
#: many from the walls + free space correlation).
MIN_PEAKS_PER_ROTATION = 2
#: Translation peaks of the rotations from the TOP_ROTATIONS strongest spectrum peaks.
PEAKS_TOP_ROTATION = 12
TOP_ROTATIONS = 3
#: Coarse peaks below this fraction of the best coarse peak (any rotation) are dropped.
PRUNE_FRACTION = 0.3
#: Wall cells used by the refinement score (a stride subsample beyond this).
REFINE_POINTS = 1500
#: Wall cells used for the first, one-cell-accurate refinement of every candidate.
COARSE_REFINE_POINTS = 200
#: Weight of A's clear free space (negative) under B's walls in the coarse correlation.
COARSE_CLEAR_PENALTY = 2.0
#: Weight of free-on-free agreement (per coarse block) in the coarse correlation, relative
#: to a wall block on a wall block; B's free space on A's walls counts the same, negative.
#: Open overlaps with few walls (a warehouse floor) are found through this channel.
FREE_WEIGHT = 0.25
#: Weight of the agreeing known cells (fraction of the smaller map's known cells) in the
#: ranking score, so that an alignment with a large, consistent overlap beats a few walls
#: paired back to back.
FREE_SCORE = 0.1
#: Per free cell of B on A's free space, in the refinement score (walls count up to 1).
FREE_LUT = 0.5
#: Refine on both maps' walls (B's in A's table and A's in B's), not only B's.
SYMMETRIC_REFINE = True
#: Hypotheses (best by evidence) polished to a quarter cell at the end.
POLISH = 1
#: The POLISH best are finally swept in rotation over +-SWEEP_DEG in SWEEP_STEP_DEG steps
#: (translation re-fitted at each): at small overlaps the pattern search can stop ~1 degree
#: off, which moves a partial map's far walls by several cells.
SWEEP_DEG = 2.0
SWEEP_STEP_DEG = 0.1
#: (half-range, step) in degrees of each level of the sweep, coarse to fine.
SWEEP_LEVELS = ((SWEEP_DEG, 0.5), (0.3, SWEEP_STEP_DEG))
#: Wall (and free) points of each map re-fitting the sweep's translations and counting its
#: wall evidence, and known cells of B for its omega (lighter than the fine refinement's:
#: the sweep tries 14 rotations).
SWEEP_POINTS = 500
SWEEP_OMEGA_CELLS = 15_000
#: How many of the POLISH best get the rotation sweep.
SWEEP = 1
#: Finish the polished best with the least-squares fit of :mod:`collabslam.merge.fit`.
FIT = True
#: A clearly different hypothesis that would itself have a confident-sized overlap, fewer
#: contradictions and an omega x wall agreement this much higher than the top-scoring one
#: is ranked first instead (the score grows with the overlap, which favours the wrong
#: half-turn of a nearly symmetric building); negative disables. The lead of the overtaken
#: score then makes the result not confident. Chosen on seeds 0-1, checked on 2-4.
QUALITY_OVERTAKE = 0.01
#: At most this many rendezvous transforms and one-way anchors (an even spread of them)
#: start candidates.
MAX_HINTS = 24
MAX_ANCHORS = 16
#: Moves of the pattern search at one step size before the step is halved anyway.
PATTERN_MOVES = 6
#: Candidates refined to half a cell with REFINE_POINTS wall cells.
FINE_REFINE = 4
#: Known cells used for omega (a stride subsample beyond this; counts are rescaled).
OMEGA_CELLS = 50_000
#: Wall cells of each map used for the evidence counts (stride subsample; rescaled).
EVIDENCE_WALLS = 5000
#: Wall cells used for a Hough spectrum (stride subsample: the spectrum is normalised).
SPECTRUM_POINTS = 4000
#: Maps larger than this (cells, after cropping to the known area) are searched at a coarser
#: working resolution, so memory and time stay bounded (a 10000 x 10000 map costs ~1 GB
#: otherwise); the transform is still in metres.
WORK_MAX_CELLS = 4_000_000
#: The fused grid is refused above this many cells (int8: 1 byte/cell, plus 3 temporaries).
MAX_FUSED_CELLS = 200_000_000


class MergeMethod(str, enum.Enum):
    """How transforms are searched; the CLI's ``--method`` choices come from here."""

    HOUGH = "hough"
    FEATURES = "features"


class HypothesisSource(str, enum.Enum):
    """Where a hypothesis came from."""

    HOUGH = "hough"
    HINT = "hint"
    ANCHOR = "anchor"
    FEATURES = "features"


@dataclass(frozen=True, slots=True)
class Hypothesis:
    """One candidate ``T_ab`` (b's map frame into a's, metres/radians) with its evidence."""

    transform: Pose2D
    #: Omega of equation 1 over the overlap (0 when there is no overlap).
    acceptance: float
    #: Ranking score: omega^OMEGA_POWER (matched - CONTRA_PENALTY contradicting wall cells)
    #: / (2 min walls); 1 = every wall of the smaller map matched both ways, omega 1.
    score: float = 0.0
    #: Cells (of A's resolution) known in both maps.
    overlap: int = 0
    #: Fraction of overlapping wall cells (both ways) within MATCH_DIST of a wall.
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
class Thresholds:
    """What ``confident`` requires of the best hypothesis."""

    min_acceptance: float = DEFAULT_MIN_ACCEPTANCE
    min_overlap: int = DEFAULT_MIN_OVERLAP
    min_overlap_fraction: float = DEFAULT_MIN_OVERLAP_FRACTION
    min_wall_agreement: float = DEFAULT_MIN_WALL_AGREEMENT
    max_contradiction: float = DEFAULT_MAX_CONTRADICTION
    min_margin: float = DEFAULT_MIN_MARGIN
    min_score: float = DEFAULT_MIN_SCORE
    strict_min_acceptance: float = STRICT_MIN_ACCEPTANCE
    min_quality_margin: float = DEFAULT_MIN_QUALITY_MARGIN
    tolerant_min_wall_agreement: float = TOLERANT_MIN_WALL_AGREEMENT
    tolerant_max_contradiction: float = TOLERANT_MAX_CONTRADICTION
    tolerant_min_margin: float = TOLERANT_MIN_MARGIN
    tolerant_min_quality_margin: float = TOLERANT_MIN_QUALITY_MARGIN

    def reasons(
        self, best: Hypothesis, margin: float, quality_margin: float = 1.0
    ) -> tuple[str, ...]:
        """Why ``best`` is not confident (empty when it is).

        Overlap (absolute and relative), omega >= ``min_acceptance`` and score are always
        required. Then one of two tiers must pass: the strict one, for crisp maps (omega >=
        ``strict_min_acceptance``, ``min_wall_agreement``, ``max_contradiction``,
        ``min_margin``, ``min_quality_margin``), or the tolerant one for maps with blurred
        walls (SLAM or noisy mappers: right answers reach 3-6 % contradiction), which asks
        for clear leads over every other alignment instead (``tolerant_*``). Calibrated in
        docs/merge.md."""
        out = []
        if best.overlap < self.min_overlap:
            out.append(f"overlap {best.overlap} < {self.min_overlap} cells")
        if best.overlap_fraction < self.min_overlap_fraction:
            out.append(
                f"overlap {100 * best.overlap_fraction:.1f} % < "
                f"{100 * self.min_overlap_fraction:.1f} % of the smaller map"
            )
        if best.acceptance < self.min_acceptance:
            out.append(f"acceptance {best.acceptance:.3f} < {self.min_acceptance:.3f}")
        if best.score < self.min_score:
            out.append(f"score {best.score:.3f} < {self.min_score:.3f}")
        strict = self._tier(
            best,
            margin,
            quality_margin,
            self.strict_min_acceptance,
            self.min_wall_agreement,
            self.max_contradiction,
            self.min_margin,
            self.min_quality_margin,
        )
        tolerant = self._tier(
            best,
            margin,
            quality_margin,
            self.min_acceptance,
            self.tolerant_min_wall_agreement,
            self.tolerant_max_contradiction,
            self.tolerant_min_margin,
            self.tolerant_min_quality_margin,
        )
        if strict and tolerant:
            out.extend(strict)
            out.append("tolerant tier: " + ", ".join(tolerant))
        return tuple(out)

    @staticmethod
    def _tier(
        best: Hypothesis,
        margin: float,
        quality_margin: float,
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
        if quality_margin < min_quality_margin:
            out.append(
                f"omega x walls lead {quality_margin:.3f} < {min_quality_margin:.3f} over a "
                "different alignment"
            )
        return out


@dataclass(frozen=True, slots=True)
class PairResult:
    """The best ``T_ab`` for two maps, its evidence and the hypotheses behind it."""

    transform: Pose2D
    acceptance: float
    confident: bool
    #: Evaluated hypotheses, best (by score) first; ``hypotheses[0]`` is the answer.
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
            "hypotheses": [h.to_json() for h in self.hypotheses],
            "time_s": self.time_s,
        }


# ------------------------------------------------------------------------------------------
# preparation: classes, resampling, walls, distance transforms
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Prepared:
    """A map cropped to its known area at the working resolution, with lookup tables."""

    cls: U8  # (H, W) C_UNKNOWN / C_FREE / C_OCC, nav layout
    origin: Pose2D  # map-frame pose of the lower-left corner of cell (0, 0)
    res: float  # metres per cell
    walls: FloatArray  # (K, 2) wall cell centres (x, y) = (col + 0.5, row + 0.5)
    dt: NDArray[np.float32]  # (H, W) distance (cells) to the nearest wall
    centre: FloatArray = field(default_factory=lambda: np.zeros(2))
    # a stride sample of the walls (at most EVIDENCE_WALLS) for the evidence counts
    wx: FloatArray = field(default_factory=lambda: np.zeros(0))
    wy: FloatArray = field(default_factory=lambda: np.zeros(0))
    wcls: U8 = field(default_factory=lambda: np.zeros(0, np.uint8))
    #: walls per sampled wall
    wweight: float = 1.0
    #: number of known cells
    n_known: int = 0

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cls.shape[0]), int(self.cls.shape[1]))


def classes(grid: OccupancyGrid) -> U8:
    """(H, W) uint8 class image of a grid: 0 unknown, 1 free, 2 occupied."""
    out = np.zeros(grid.shape, np.uint8)
    out[grid.free] = C_FREE
    out[grid.occupied] = C_OCC
    return out


def _shrink_safe(cls: U8, factor: float) -> U8:
    """Dilate walls before nearest-neighbour downsampling by ``factor`` (< 1) so that thin
    walls survive: a wall covering any part of a coarse cell makes that cell a wall."""
    k = math.ceil(1.0 / factor)
    if k <= 1:
        return cls
    import cv2

    occ = cv2.dilate((cls == C_OCC).astype(np.uint8), np.ones((k, k), np.uint8), anchor=(0, 0))
    out = cls.copy()
    out[occ > 0] = C_OCC
    return out


def resample_classes(cls: U8, scale: float) -> U8:
    """Resample a class image by ``scale`` (new cells per old cell), keeping the lower-left
    corner fixed; nearest neighbour, walls kept when shrinking."""
    h, w = cls.shape
    nh, nw = max(1, math.ceil(h * scale)), max(1, math.ceil(w * scale))
    src = _shrink_safe(cls, scale) if scale < 1 else cls
    # dst pixel centre (c' + 0.5) / scale = src centre (c + 0.5): c = c'/scale + (0.5/scale - 0.5)
    off = 0.5 / scale - 0.5
    m = np.array([[1.0 / scale, 0.0, off], [0.0, 1.0 / scale, off]])
    return warp_classes(src, m, (nh, nw))


def warp_classes(cls: U8, m: FloatArray, shape: tuple[int, int]) -> U8:
    """Warp a class image by the 2x3 inverse map ``m`` (output pixel -> source pixel) into
    ``shape`` (rows, cols): nearest neighbour, and every output pixel that maps outside the
    source is unknown -- a warp never invents free or occupied cells."""
    import cv2

    return np.asarray(
        cv2.warpAffine(
            cls,
            m,
            (shape[1], shape[0]),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=C_UNKNOWN,
        ),
        dtype=np.uint8,
    )


def prepare(grid: OccupancyGrid, res: float, *, label: str = "map") -> Prepared:
    """Crop ``grid`` to its known cells (plus a margin), resample to ``res`` metres/cell and
    build the wall list and distance transform.

    Raises
    ------
    MergeError
        When the map has no known cells or no occupied cells (nothing to align on).
    """
    import cv2

    bbox = grid.known_bbox()
    if bbox is None:
        raise MergeError(f"{label}: every cell is unknown; there is nothing to merge")
    r0, c0, r1, c1 = bbox
    pad = 2
    r0, c0 = max(0, r0 - pad), max(0, c0 - pad)
    r1, c1 = min(grid.height - 1, r1 + pad), min(grid.width - 1, c1 + pad)
    cls = classes(grid.with_data(grid.data[r0 : r1 + 1, c0 : c1 + 1]))
    if not (cls == C_OCC).any():
        raise MergeError(f"{label}: the map has no occupied cells (walls) to align on")
    origin = compose(grid.origin, Pose2D(c0 * grid.resolution, r0 * grid.resolution, 0.0))
    scale = grid.resolution / res
    if abs(scale - 1.0) > 1e-9:
        cls = resample_classes(cls, scale)
    cls = np.ascontiguousarray(cls)
    # cv2.findNonZero: the same row-major (x, y) list as np.nonzero, 10x faster on 1000^2
    found = cv2.findNonZero((cls == C_OCC).view(np.uint8))
    walls = found.reshape(-1, 2).astype(np.float64) + 0.5
    dt = cv2.distanceTransform((cls != C_OCC).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_3)
    sample = _subsample(walls, EVIDENCE_WALLS)
    return Prepared(
        cls,
        origin,
        res,
        walls,
        dt,
        walls.mean(axis=0),
        np.ascontiguousarray(sample[:, 0]),
        np.ascontiguousarray(sample[:, 1]),
        np.full(sample.shape[0], C_OCC, np.uint8),
        walls.shape[0] / sample.shape[0],
        int(np.count_nonzero(cls)),
    )


def working_resolution(
    a: OccupancyGrid, b: OccupancyGrid, *, max_cells: int = WORK_MAX_CELLS
) -> float:
    """A's resolution, or a coarser one when a map's known area exceeds ``max_cells``."""
    res = a.resolution
    worst = 0.0
    for g in (a, b):
        bbox = g.known_bbox()
        if bbox is None:
            continue
        h = (bbox[2] - bbox[0] + 1) * g.resolution / res
        w = (bbox[3] - bbox[1] + 1) * g.resolution / res
        worst = max(worst, h * w)
    k = math.ceil(math.sqrt(worst / max_cells)) if worst > max_cells else 1
    return res * k


# ------------------------------------------------------------------------------------------
# kernels (numba) with slow references
# ------------------------------------------------------------------------------------------
@numba.njit(cache=True)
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
    ``p_b = R(theta)^T (p_a - t) + c``. Both are ``q = R(phi)(p - u) + v``."""
    h, w = lut.shape
    out = np.zeros(thetas.shape[0])
    for p in range(thetas.shape[0]):
        c = math.cos(thetas[p])
        s = math.sin(thetas[p])
        if inverse:
            s, ux, uy, vx, vy = -s, txs[p], tys[p], cx, cy
        else:
            ux, uy, vx, vy = cx, cy, txs[p], tys[p]
        acc = 0.0
        for i in range(xs.shape[0]):
            dx = xs[i] - ux
            dy = ys[i] - uy
            col = int(math.floor(c * dx - s * dy + vx))
            row = int(math.floor(s * dx + c * dy + vy))
            if 0 <= row < h and 0 <= col < w:
                acc += lut[row, col]
        out[p] = acc
    return out


def score_poses_reference(
    lut: Lut, pts: FloatArray, centre: FloatArray, poses: FloatArray, *, inverse: bool = False
) -> FloatArray:
    """Slow version of the refinement score: sum of ``lut`` at ``R(theta)(p - centre) + t``
    (``inverse``: at ``R(theta)^T (p - t) + centre``).

    pts (K, 2) cells (x, y); poses (P, 3) rows (theta, tx, ty) in cells. Returns (P,)."""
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


@numba.njit(cache=True)
def _cross_counts(
    cls_a: U8,
    dt_a: NDArray[np.float32],
    xs: FloatArray,
    ys: FloatArray,
    cls_pts: U8,
    c: float,
    s: float,
    tx: float,
    ty: float,
    match: float,
    clear: float,
) -> NDArray[np.int64]:
    # [overlap, agr, dis, walls_in_overlap, walls_matched, walls_contradicting]
    h, w = cls_a.shape
    out = np.zeros(6, dtype=np.int64)
    for i in range(xs.shape[0]):
        col = int(math.floor(c * xs[i] - s * ys[i] + tx))
        row = int(math.floor(s * xs[i] + c * ys[i] + ty))
        if row < 0 or row >= h or col < 0 or col >= w:
            continue
        ca = cls_a[row, col]
        if ca == 0:
            continue
        cb = cls_pts[i]
        out[0] += 1
        if ca == cb:
            out[1] += 1
        else:
            out[2] += 1
        if cb == 2:
            out[3] += 1
            d = dt_a[row, col]
            if d <= match:
                out[4] += 1
            elif ca == 1 and d > clear:
                out[5] += 1
    return out


def cross_counts_reference(
    cls_a: U8,
    dt_a: NDArray[np.float32],
    pts: FloatArray,
    cls_pts: U8,
    m: Pose2D,
    match: float = MATCH_DIST,
    clear: float = CLEAR_DIST,
) -> NDArray[np.int64]:
    """Slow version of the evidence counts of points (cells, (x, y)) of one map, with
    classes ``cls_pts``, mapped by ``m`` (cells) into map A: [overlap, agr, dis,
    walls_in_overlap, walls_matched, walls_contradicting]."""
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


def apply_cells(m: Pose2D, pts: FloatArray) -> FloatArray:
    """Apply a cell-frame transform to (K, 2) (x, y) cell points."""
    c, s = math.cos(m.theta), math.sin(m.theta)
    return np.stack(
        [c * pts[:, 0] - s * pts[:, 1] + m.x, s * pts[:, 0] + c * pts[:, 1] + m.y], axis=1
    )


# ------------------------------------------------------------------------------------------
# frames: cell-frame (theta, t about B's wall centre) <-> world T_ab
# ------------------------------------------------------------------------------------------
def _cell_transform(theta: float, t: FloatArray, centre: FloatArray) -> Pose2D:
    """``p_a = R(theta)(p_b - centre) + t`` as a plain cell-frame transform."""
    c, s = math.cos(theta), math.sin(theta)
    return Pose2D(
        float(t[0] - (c * centre[0] - s * centre[1])),
        float(t[1] - (s * centre[0] + c * centre[1])),
        float(theta),
    )


def cells_to_world(m: Pose2D, pa: Prepared, pb: Prepared) -> Pose2D:
    """World ``T_ab`` from a cell-frame transform (both maps at ``pa.res``)."""
    g = Pose2D(m.x * pa.res, m.y * pa.res, m.theta)
    return compose(compose(pa.origin, g), invert(pb.origin))


def world_to_cells(t_ab: Pose2D, pa: Prepared, pb: Prepared) -> Pose2D:
    """Inverse of :func:`cells_to_world`."""
    g = compose(compose(invert(pa.origin), t_ab), pb.origin)
    return Pose2D(g.x / pa.res, g.y / pa.res, g.theta)


def _point_to_cells(p: tuple[float, float], prep: Prepared) -> tuple[float, float]:
    """Continuous cell coordinates (x, y) of a map-frame point in a prepared map."""
    q = compose(invert(prep.origin), Pose2D(p[0], p[1], 0.0))
    return (q.x / prep.res, q.y / prep.res)


def _centre_form(m: Pose2D, centre: FloatArray) -> tuple[float, FloatArray]:
    """(theta, t) with ``p_a = R(theta)(p_b - centre) + t`` for a cell-frame transform."""
    c, s = math.cos(m.theta), math.sin(m.theta)
    t = np.array([m.x + c * centre[0] - s * centre[1], m.y + s * centre[0] + c * centre[1]])
    return m.theta, t


# ------------------------------------------------------------------------------------------
# the search
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Lut:
    """Refinement tables of both maps and subsampled wall points of both: the score of a
    pose counts B's walls in A's table and A's walls in B's table (one map's walls in the
    other's clear free space are penalised in either direction)."""

    lut: Lut  # A's table
    xs: FloatArray  # B's wall points
    ys: FloatArray
    cx: float
    cy: float
    lut_b: Lut
    xa: FloatArray  # A's wall points
    ya: FloatArray
    lut_f: Lut  # A's table for B's free cells
    xf: FloatArray  # B's free points
    yf: FloatArray

    @staticmethod
    def of(
        lut: Lut,
        pts: FloatArray,
        centre: FloatArray,
        lut_b: Lut | None = None,
        pts_a: FloatArray | None = None,
        lut_f: Lut | None = None,
        pts_f: FloatArray | None = None,
    ) -> _Lut:
        if lut_b is None or pts_a is None:
            lut_b, pts_a = np.zeros((1, 1), np.int8), np.zeros((0, 2))
        if lut_f is None or pts_f is None:
            lut_f, pts_f = np.zeros((1, 1), np.int8), np.zeros((0, 2))
        col = np.ascontiguousarray
        return _Lut(
            lut,
            col(pts[:, 0]),
            col(pts[:, 1]),
            float(centre[0]),
            float(centre[1]),
            lut_b,
            col(pts_a[:, 0]),
            col(pts_a[:, 1]),
            lut_f,
            col(pts_f[:, 0]),
            col(pts_f[:, 1]),
        )

    def score(self, thetas: FloatArray, txs: FloatArray, tys: FloatArray) -> FloatArray:
        c = (self.cx, self.cy, thetas, txs, tys)
        fwd = _score_poses(self.lut, self.xs, self.ys, *c, False)
        inv = _score_poses(self.lut_b, self.xa, self.ya, *c, True)
        free = _score_poses(self.lut_f, self.xf, self.yf, *c, False)
        return fwd + inv + free


def _free_lut(pa: Prepared) -> Lut:
    """A's table for B's free cells (1/LUT_SCALE units): +FREE_LUT on A's free cells,
    -2 FREE_LUT on A's walls (B sees through A's wall), 0 on unknown."""
    out = np.zeros(pa.shape, np.int8)
    out[pa.cls == C_FREE] = round(FREE_LUT * LUT_SCALE)
    out[pa.cls == C_OCC] = -round(2.0 * FREE_LUT * LUT_SCALE)
    return out


def _free_points(pb: Prepared, limit: int) -> FloatArray:
    """Centres (x, y) of B's free cells on a stride grid, at most about ``limit``."""
    free = pb.cls == C_FREE
    stride = max(1, math.ceil(math.sqrt(np.count_nonzero(free) / max(1, limit))))
    rows, cols = np.nonzero(free[::stride, ::stride])
    return np.stack([cols * stride + 0.5, rows * stride + 0.5], axis=1).astype(np.float64)


def _refine_lut(pa: Prepared) -> Lut:
    """A's table for B's walls, in 1/LUT_SCALE units: 1 on A's walls falling to 0 at
    SCORE_DIST + 1 cells, -REFINE_PENALTY on A's clear free space, 0 elsewhere. int8 so that
    a 1000 x 1000 table (1 MB) stays in cache: the lookups are the search's hot loop."""
    return _lut_kernel(
        pa.dt,
        pa.cls,
        SCORE_DIST + 1.0,
        CLEAR_DIST,
        float(LUT_SCALE),
        -round(REFINE_PENALTY * LUT_SCALE),
    )


def refine_lut_reference(pa: Prepared) -> Lut:
    """Slow version of :func:`_refine_lut`."""
    near = np.clip(1.0 - pa.dt.astype(np.float64) / (SCORE_DIST + 1.0), 0.0, 1.0)
    out = np.floor(near * LUT_SCALE + 0.5).astype(np.int8)
    out[(pa.cls == C_FREE) & (pa.dt > CLEAR_DIST)] = -round(REFINE_PENALTY * LUT_SCALE)
    return out


@numba.njit(cache=True)
def _lut_kernel(
    dt: NDArray[np.float32], cls: U8, reach: float, clear: float, scale: float, penalty: int
) -> Lut:
    h, w = dt.shape
    out = np.zeros((h, w), np.int8)
    for r in range(h):
        for c in range(w):
            d = np.float64(dt[r, c])
            if cls[r, c] == 1 and d > clear:
                out[r, c] = penalty
            elif d < reach:
                out[r, c] = int(math.floor((1.0 - d / reach) * scale + 0.5))
    return out


def _subsample(pts: FloatArray, limit: int) -> FloatArray:
    if pts.shape[0] <= limit:
        return pts
    step = math.ceil(pts.shape[0] / limit)
    return pts[::step]


def _blocks(cls: U8, f: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """(wall, free fraction) per f x f block: wall 1 where any cell is occupied."""
    h, w = cls.shape
    hc, wc = math.ceil(h / f), math.ceil(w / f)
    padded = np.zeros((hc * f, wc * f), np.uint8)
    padded[:h, :w] = cls
    import cv2

    # INTER_AREA with an integer factor is the block mean (and much faster than numpy's)
    size = (wc, hc)
    occ = cv2.resize((padded == C_OCC).astype(np.float32), size, interpolation=cv2.INTER_AREA)
    free = cv2.resize((padded == C_FREE).astype(np.float32), size, interpolation=cv2.INTER_AREA)
    wall = (occ > 0).astype(np.float32)
    return wall, np.asarray(free, dtype=np.float32)


def _coarse_a(pa: Prepared, f: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Coarse correlation targets of A: for B's walls, A's walls (blurred by one coarse
    cell) positive and A's clear free space negative; for B's free space, A's free space
    positive (weighted by FREE_WEIGHT) and A's walls negative. Unknown is zero in both."""
    import cv2

    wall, free_frac = _blocks(pa.cls, f)
    grown = cv2.dilate(wall, np.ones((3, 3), np.uint8))
    clear = (free_frac >= 0.5) & (grown == 0)
    for_walls: NDArray[np.float32] = (
        0.5 * wall + 0.5 * grown - COARSE_CLEAR_PENALTY * clear
    ).astype(np.float32)
    for_free: NDArray[np.float32] = (FREE_WEIGHT * (free_frac - wall)).astype(np.float32)
    return for_walls, for_free


def _free_blocks(pb: Prepared, f: int) -> tuple[FloatArray, NDArray[np.float32]]:
    """Centres (cells, (x, y)) and free fractions of B's blocks that have free cells."""
    _, free = _blocks(pb.cls, f)
    rows, cols = np.nonzero(free > 0)
    pts = np.stack([(cols + 0.5) * f, (rows + 0.5) * f], axis=1).astype(np.float64)
    return pts, np.ascontiguousarray(free[rows, cols])


def _translation_peaks(
    ca_fft: NDArray[np.float32],
    cf_fft: NDArray[np.float32],
    free_pts: FloatArray,
    free_w: NDArray[np.float32],
    shape: tuple[int, int],
    hc_a: int,
    wc_a: int,
    pts: FloatArray,
    centre: FloatArray,
    theta: float,
    f: int,
    umin: int,
    size_b: int,
    count: int,
) -> list[tuple[int, float, FloatArray]]:
    """Top ``count`` local maxima of the coarse correlation for rotation ``theta``: a list
    of (channel, value, t) with t the fine translation (cells) of ``R(theta)(p - centre) + t``
    and channel 0 for the wall correlation, 1 for walls + free space."""
    import cv2

    c, s = math.cos(theta), math.sin(theta)
    d = pts - centre
    qx = np.floor((c * d[:, 0] - s * d[:, 1]) / f).astype(np.int64) - umin
    qy = np.floor((s * d[:, 0] + c * d[:, 1]) / f).astype(np.int64) - umin
    raster = np.zeros(shape, np.float32)
    raster[qy, qx] = 1.0
    fb = cv2.dft(raster, flags=cv2.DFT_COMPLEX_OUTPUT)
    spec = cv2.mulSpectrums(ca_fft, fb, 0, conjB=True)
    if free_pts.shape[0]:
        d = free_pts - centre
        fx = np.floor((c * d[:, 0] - s * d[:, 1]) / f).astype(np.int64) - umin
        fy = np.floor((s * d[:, 0] + c * d[:, 1]) / f).astype(np.int64) - umin
        ok = (fx >= 0) & (fx < shape[1]) & (fy >= 0) & (fy < shape[0])
        free_raster = np.zeros(shape, np.float32)
        np.add.at(free_raster, (fy[ok], fx[ok]), free_w[ok])
        ff = cv2.dft(free_raster, flags=cv2.DFT_COMPLEX_OUTPUT)
        spec_free = spec + cv2.mulSpectrums(cf_fft, ff, 0, conjB=True)
    else:
        spec_free = None
    # Only shifts that make B's raster touch A's coarse grid are meaningful.
    n_r, n_c = shape
    valid = np.zeros(shape, bool)
    valid[:hc_a, :wc_a] = True
    valid[n_r - size_b + 1 :, :wc_a] = True
    valid[:hc_a, n_c - size_b + 1 :] = True
    valid[n_r - size_b + 1 :, n_c - size_b + 1 :] = True
    # Peaks of the wall correlation, and (half as many) of walls + free space: a wall-poor
    # overlap shows up only in the second, a free-space-rich wrong one only in the second too.
    out = []
    for channel, (sp, n) in enumerate(((spec, count), (spec_free, (count + 1) // 2))):
        if sp is None:
            continue
        corr = cv2.idft(sp, flags=cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE)
        peak = (corr >= cv2.dilate(corr, np.ones((3, 3), np.uint8))) & valid & (corr > 0)
        idx = np.flatnonzero(peak)
        vals = corr.ravel()[idx]
        for k in idx[np.argsort(-vals)[:n]]:
            sr, sc = divmod(int(k), n_c)
            sr = sr if sr < hc_a else sr - n_r
            sc = sc if sc < wc_a else sc - n_c
            t = np.array([(sc - umin) * f, (sr - umin) * f], dtype=np.float64)
            out.append((channel, float(corr.flat[k]), t))
    return out


#: Pattern-search moves (dtheta, dx, dy) in step units: 8 translations, 2 rotations.
_STENCIL = (
    np.array([0.0] * 8 + [-1.0, 1.0]),
    np.array([-1.0, -1.0, -1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0]),
    np.array([-1.0, 0.0, 1.0, -1.0, 1.0, -1.0, 0.0, 1.0, 0.0, 0.0]),
)


def refine_reference(
    lut: _Lut, theta: float, t: FloatArray, *, step: float, dtheta: float, min_step: float = 0.5
) -> tuple[float, float, FloatArray]:
    """Pattern search on (theta, tx, ty) over :data:`_STENCIL` (the 8 translation neighbours
    and the 2 rotation neighbours), halving the steps when no neighbour improves (at most
    PATTERN_MOVES moves per step). Returns (score, theta, t).
    Slow version of :func:`_refine`."""
    gt, gx, gy = _STENCIL
    best = float(lut.score(np.array([theta]), np.array([t[0]]), np.array([t[1]]))[0])
    tx, ty = float(t[0]), float(t[1])
    while step >= min_step:
        for _ in range(PATTERN_MOVES):
            scores = lut.score(theta + gt * dtheta, tx + gx * step, ty + gy * step)
            k = int(np.argmax(scores))
            if scores[k] <= best + 1e-9:
                break
            best = float(scores[k])
            theta, tx, ty = theta + gt[k] * dtheta, tx + gx[k] * step, ty + gy[k] * step
        step /= 2.0
        dtheta /= 2.0
    return best, theta, np.array([tx, ty])


@numba.njit(cache=True)
def _rotate(
    xs: FloatArray,
    ys: FloatArray,
    cx: float,
    cy: float,
    theta: float,
    rx: FloatArray,
    ry: FloatArray,
) -> None:
    """``R(theta)(p - c)`` of every point into (rx, ry)."""
    c = math.cos(theta)
    s = math.sin(theta)
    for i in range(xs.shape[0]):
        dx = xs[i] - cx
        dy = ys[i] - cy
        rx[i] = c * dx - s * dy
        ry[i] = s * dx + c * dy


@numba.njit(cache=True)
def _score_shifted(lut: Lut, rx: FloatArray, ry: FloatArray, tx: float, ty: float) -> float:
    """Sum of ``lut`` at the rotated points shifted by t (see :func:`_rotate`)."""
    h, w = lut.shape
    acc = 0.0
    for i in range(rx.shape[0]):
        col = int(math.floor(rx[i] + tx))
        row = int(math.floor(ry[i] + ty))
        if 0 <= row < h and 0 <= col < w:
            acc += lut[row, col]
    return acc


@numba.njit(cache=True)
def _pattern_kernel(
    lut: Lut,
    xs: FloatArray,
    ys: FloatArray,
    cx: float,
    cy: float,
    lut_b: Lut,
    xa: FloatArray,
    ya: FloatArray,
    lut_f: Lut,
    xf: FloatArray,
    yf: FloatArray,
    theta: float,
    tx: float,
    ty: float,
    step: float,
    dtheta: float,
    min_step: float,
    moves: int,
    gt: FloatArray,
    gx: FloatArray,
    gy: FloatArray,
) -> tuple[float, float, float, float]:
    one = np.empty(1)
    one[0] = theta
    onex = np.empty(1)
    onex[0] = tx
    oney = np.empty(1)
    oney[0] = ty
    best = (
        _score_poses(lut, xs, ys, cx, cy, one, onex, oney, False)[0]
        + _score_poses(lut_b, xa, ya, cx, cy, one, onex, oney, True)[0]
        + _score_poses(lut_f, xf, yf, cx, cy, one, onex, oney, False)[0]
    )
    # B's points rotated by the current theta, shared by the translation-only moves (the
    # same arithmetic as _score_poses, so the scores are bit-identical)
    rot_theta = np.nan
    rxs, rys = np.empty(xs.shape[0]), np.empty(xs.shape[0])
    rxf, ryf = np.empty(xf.shape[0]), np.empty(xf.shape[0])
    while step >= min_step:
        for _ in range(moves):
            pt, px, py = theta + gt * dtheta, tx + gx * step, ty + gy * step
            if theta != rot_theta:
                _rotate(xs, ys, cx, cy, theta, rxs, rys)
                _rotate(xf, yf, cx, cy, theta, rxf, ryf)
                rot_theta = theta
            scores = _score_poses(lut_b, xa, ya, cx, cy, pt, px, py, True)
            for k in range(pt.shape[0]):
                if pt[k] == theta:
                    scores[k] += _score_shifted(lut, rxs, rys, px[k], py[k])
                    scores[k] += _score_shifted(lut_f, rxf, ryf, px[k], py[k])
                else:
                    one[0], onex[0], oney[0] = pt[k], px[k], py[k]
                    scores[k] += _score_poses(lut, xs, ys, cx, cy, one, onex, oney, False)[0]
                    scores[k] += _score_poses(lut_f, xf, yf, cx, cy, one, onex, oney, False)[0]
            k = int(np.argmax(scores))
            if scores[k] <= best + 1e-9:
                break
            best = scores[k]
            theta, tx, ty = theta + gt[k] * dtheta, tx + gx[k] * step, ty + gy[k] * step
        step /= 2.0
        dtheta /= 2.0
    return best, theta, tx, ty


def _refine(
    lut: _Lut,
    theta: float,
    t: FloatArray,
    *,
    step: float,
    dtheta: float,
    min_step: float = 0.5,
    stencil: tuple[FloatArray, FloatArray, FloatArray] = _STENCIL,
) -> tuple[float, float, FloatArray]:
    """Fast :func:`refine_reference` (the same search, compiled) over ``stencil``."""
    best, th, tx, ty = _pattern_kernel(
        lut.lut,
        lut.xs,
        lut.ys,
        lut.cx,
        lut.cy,
        lut.lut_b,
        lut.xa,
        lut.ya,
        lut.lut_f,
        lut.xf,
        lut.yf,
        float(theta),
        float(t[0]),
        float(t[1]),
        float(step),
        float(dtheta),
        float(min_step),
        PATTERN_MOVES,
        *stencil,
    )
    return float(best), float(th), np.array([tx, ty])


#: Translation-only pattern-search moves (the rotation sweep fixes the rotation).
_STENCIL_XY = (
    np.ascontiguousarray(_STENCIL[0][:8]),
    np.ascontiguousarray(_STENCIL[1][:8]),
    np.ascontiguousarray(_STENCIL[2][:8]),
)


def _refit_translation(lut: _Lut, theta: float, t: FloatArray) -> FloatArray:
    """The best translation at a fixed rotation: pattern search from ``t``, half a cell
    down to a quarter."""
    return _refine(lut, theta, t, step=0.5, dtheta=0.0, min_step=0.25, stencil=_STENCIL_XY)[2]


def _rotation_sweep(
    lut: _Lut, theta: float, t: FloatArray, quality: Callable[[float, FloatArray], float]
) -> tuple[float, FloatArray]:
    """The rotation within ``theta +- SWEEP_DEG`` (SWEEP_STEP_DEG resolution) that maximises
    ``quality(theta, t)``, the translation re-fitted at every rotation tried; coarse to
    fine over SWEEP_LEVELS (half-degree steps over the whole range, then 0.1-degree steps
    within 0.3 degrees of the best so far). Returns the best (theta, t), ``(theta, t)``
    itself when nothing beats it."""
    best = (quality(theta, t), theta, t)
    centre_th, centre_t = theta, t
    for span, step in SWEEP_LEVELS:
        n = round(span / step)
        for k in range(-n, n + 1):
            if k == 0:
                continue
            th = centre_th + math.radians(k * step)
            tt = _refit_translation(lut, th, centre_t)
            q = quality(th, tt)
            if q > best[0]:
                best = (q, th, tt)
        centre_th, centre_t = best[1], best[2]
    return best[1], best[2]


@dataclass(frozen=True, slots=True)
class _Candidate:
    fine: float
    theta: float
    t: FloatArray
    source: HypothesisSource
    coarse: float = math.inf


def evaluate(
    pa: Prepared,
    pb: Prepared,
    m: Pose2D,
    *,
    omega_pts: tuple[FloatArray, U8, int] | None = None,
    source: HypothesisSource = HypothesisSource.HOUGH,
) -> Hypothesis:
    """Evidence for the cell-frame transform ``m`` (B cells into A cells)."""
    if omega_pts is None:
        omega_pts = _omega_points(pb)
    pts, cls_pts, weight = omega_pts
    c, s = math.cos(m.theta), math.sin(m.theta)
    om = _cross_counts(
        pa.cls,
        pa.dt,
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        cls_pts,
        c,
        s,
        m.x,
        m.y,
        MATCH_DIST,
        CLEAR_DIST,
    )
    wb = (
        _cross_counts(
            pa.cls, pa.dt, pb.wx, pb.wy, pb.wcls, c, s, m.x, m.y, MATCH_DIST, CLEAR_DIST
        ).astype(np.float64)
        * pb.wweight
    )
    inv = invert(m)
    ci, si = math.cos(inv.theta), math.sin(inv.theta)
    wa = (
        _cross_counts(
            pb.cls, pb.dt, pa.wx, pa.wy, pa.wcls, ci, si, inv.x, inv.y, MATCH_DIST, CLEAR_DIST
        ).astype(np.float64)
        * pa.wweight
    )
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
            omega**OMEGA_POWER
            * (
                (matched - CONTRA_PENALTY * contra) / smaller
                + FREE_SCORE * agr * weight / max(1, min(pa.n_known, pb.n_known))
            )
        ),
        overlap=int(om[0]) * weight,
        overlap_fraction=float(om[0]) * weight / max(1, min(pa.n_known, pb.n_known)),
        wall_agreement=matched / walls_overlap if walls_overlap else 0.0,
        contradiction=contra / walls_overlap if walls_overlap else 0.0,
        source=source,
    )


def _light(prep: Prepared) -> Prepared:
    """``prep`` with at most SWEEP_POINTS wall cells sampled for the evidence counts."""
    n = prep.wx.shape[0]
    step = max(1, math.ceil(n / SWEEP_POINTS))
    return replace(
        prep,
        wx=np.ascontiguousarray(prep.wx[::step]),
        wy=np.ascontiguousarray(prep.wy[::step]),
        wcls=np.ascontiguousarray(prep.wcls[::step]),
        wweight=prep.wweight * n / max(1, prep.wx[::step].shape[0]),
    )


def sweep_quality(h: Hypothesis) -> float:
    """What the final rotation sweep maximises: omega times wall agreement (both near 1 at
    the right alignment; the ranking score also grows with the overlap size, which a
    rotation error near the truth hardly changes)."""
    return h.acceptance * h.wall_agreement


def _omega_points(pb: Prepared, limit: int = OMEGA_CELLS) -> tuple[FloatArray, U8, int]:
    """Known cells of B (centres, classes) on a stride grid of at most ``limit``, and the
    number of cells each stands for."""
    known = pb.cls != C_UNKNOWN
    n = int(np.count_nonzero(known))
    stride = max(1, math.ceil(math.sqrt(n / limit)))
    sub = pb.cls[::stride, ::stride]
    rows, cols = np.nonzero(sub != C_UNKNOWN)
    pts = np.stack([cols * stride + 0.5, rows * stride + 0.5], axis=1).astype(np.float64)
    return pts, np.ascontiguousarray(sub[rows, cols]), stride * stride


def _centre_rms(c1: _Candidate, c2: _Candidate, r2: float) -> float:
    """RMS displacement (cells) between two centre-form poses of a point set whose mean
    squared distance from the centre is ``r2``: the centre moves by ``t1 - t2`` and every
    point by ``(R1 - R2) q`` on top, which averages to zero across the set."""
    dt2 = float(((c1.t - c2.t) ** 2).sum())
    return math.sqrt(dt2 + 2.0 * (1.0 - math.cos(c1.theta - c2.theta)) * r2)


def _wall_rms(pts: FloatArray, m1: Pose2D, m2: Pose2D) -> float:
    d = apply_cells(m1, pts) - apply_cells(m2, pts)
    return float(np.sqrt((d**2).sum(axis=1).mean()))


def rms_displacement(b: OccupancyGrid, t1: Pose2D, t2: Pose2D) -> float:
    """RMS distance (metres) between B's occupied cell centres mapped by ``t1`` and ``t2``
    (the success metric of the evaluation, in metres; divide by a resolution for cells)."""
    rows, cols = np.nonzero(b.occupied)
    if rows.size == 0:
        return 0.0
    pts = b.cell_to_world(np.stack([rows, cols], axis=1))
    d = apply(t1, pts) - apply(t2, pts)
    return float(np.sqrt((d**2).sum(axis=1).mean()))


def _eligible(h: Hypothesis, thr: Thresholds) -> bool:
    """Whether ``h``'s overlap is large enough for it ever to be confident."""
    return h.overlap >= thr.min_overlap and h.overlap_fraction >= thr.min_overlap_fraction


def _rank_order(hyps: Sequence[Hypothesis], thr: Thresholds) -> list[int]:
    """Indices of ``hyps`` best first: those whose overlap could be confident, by score,
    then the others by score. A tiny overlap (a few walls laid on a few walls) can outscore
    the truth of a wall-poor pair -- an open warehouse floor -- and could never be
    confident; ranking it first only hid the plausible answer."""
    return sorted(range(len(hyps)), key=lambda i: (not _eligible(hyps[i], thr), -hyps[i].score))


def _rank(
    hyps: list[Hypothesis], cells: list[Pose2D], thr: Thresholds
) -> tuple[list[Hypothesis], list[Pose2D]]:
    """Distinct hypotheses (and their cell transforms) in :func:`_rank_order`."""
    order = _rank_order(hyps, thr)
    return [hyps[i] for i in order], [cells[i] for i in order]


def _overtake_by_quality(
    ranked: list[Hypothesis], cells: list[Pose2D], pts: FloatArray, thr: Thresholds
) -> None:
    """Move to the front, in place, the clearly different hypothesis (RMS wall displacement
    > DISTINCT_CELLS) with the highest omega x wall agreement, if that beats the first's by
    more than QUALITY_OVERTAKE, with fewer contradictions and an overlap that could be
    confident."""
    if QUALITY_OVERTAKE < 0 or not ranked:
        return
    first = ranked[0]
    pick, best_q = -1, sweep_quality(first) + QUALITY_OVERTAKE
    for k in range(1, len(ranked)):
        h = ranked[k]
        q = sweep_quality(h)
        if (
            q > best_q
            and h.contradiction < first.contradiction
            and _eligible(h, thr)
            and _wall_rms(pts, cells[0], cells[k]) > DISTINCT_CELLS
        ):
            pick, best_q = k, q
    if pick > 0:
        ranked.insert(0, ranked.pop(pick))
        cells.insert(0, cells.pop(pick))


def score_margin(ranked: Sequence[Hypothesis], cells: Sequence[Pose2D], pts: FloatArray) -> float:
    """Relative score lead of the first hypothesis over the best-scoring clearly different
    one (RMS wall displacement > DISTINCT_CELLS), in [0, 1]; 1 when there is none."""
    if not ranked:
        return 0.0
    best = ranked[0].score
    if best <= 0:
        return 0.0
    rivals = [
        h.score
        for h, mc in zip(ranked[1:], cells[1:], strict=True)
        if _wall_rms(pts, cells[0], mc) > DISTINCT_CELLS
    ]
    return min(1.0, max(0.0, (best - max(rivals)) / best)) if rivals else 1.0


def quality_margin(
    ranked: Sequence[Hypothesis], cells: Sequence[Pose2D], pts: FloatArray, thr: Thresholds
) -> float:
    """``sweep_quality`` (omega x wall agreement) of the best hypothesis minus the best
    quality of any clearly different one (RMS wall displacement > DISTINCT_CELLS) whose
    overlap would itself be large enough to be confident; the best's own quality when there
    is none. A self-similar building's wrong answer can win on score by a wide relative
    margin and still be no better in agreement than the truth; a tiny overlap, on the other
    hand, agrees perfectly anywhere and is no rival.
    """
    if not ranked:
        return 0.0
    others = [
        sweep_quality(h)
        for h, mc in zip(ranked[1:], cells[1:], strict=True)
        if _eligible(h, thr) and _wall_rms(pts, cells[0], mc) > DISTINCT_CELLS
    ]
    return sweep_quality(ranked[0]) - max(others, default=0.0)


_KERNELS_LOADED = False


def _load_kernels() -> None:
    """Run every compiled kernel once on a tiny input, so that loading them from numba's
    disk cache (about a second per process; compiling them, the first time after an
    install, takes longer) is start-up, not part of ``time_s``."""
    global _KERNELS_LOADED
    if _KERNELS_LOADED:
        return
    walls = np.array([[0.5, 0.5]])
    grid = OccupancyGrid(np.array([[OCCUPIED, FREE], [FREE, UNKNOWN]], np.int8), 1.0)
    prep = prepare(grid, 1.0)
    lut = _Lut.of(
        _refine_lut(prep), walls, prep.centre, _refine_lut(prep), walls, _free_lut(prep), walls
    )
    _refine(lut, 0.0, np.zeros(2), step=1.0, dtheta=0.1)
    evaluate(prep, prep, Pose2D())
    side = merge_fit.FitSide.of(prep.dt, prep.cls, prep.walls)
    merge_fit.fit(side, side, prep.centre, 0.0, prep.centre)
    hough.hough_spectrum(walls, hough.spectrum_angles(0.5))
    _KERNELS_LOADED = True


def merge_pair(
    a: OccupancyGrid,
    b: OccupancyGrid,
    *,
    hypotheses: int = 15,
    epsilon_deg: float = 0.0,
    theta_res_deg: float = 1.0,
    min_acceptance: float = DEFAULT_MIN_ACCEPTANCE,
    min_overlap: int = DEFAULT_MIN_OVERLAP,
    hints: Sequence[Pose2D] = (),
    anchors: Sequence[Anchor] = (),
    method: MergeMethod = MergeMethod.HOUGH,
    thresholds: Thresholds | None = None,
    labels: tuple[str, str] = ("map A", "map B"),
) -> PairResult:
    """Find ``T_ab``, the transform of map b's frame into map a's (metres, radians).

    Parameters
    ----------
    a, b : OccupancyGrid
        Any origins and resolutions; b is resampled to a's resolution.
    hypotheses : int
        Rotation peaks N taken from the spectrum correlation (each tried as psi and psi+pi).
    epsilon_deg : float
        If > 0, also try psi +- epsilon for each peak (3N rotations, times two).
    theta_res_deg : float
        Bin width of the Hough spectra, degrees.
    min_acceptance, min_overlap : float, int
        Confidence thresholds on omega and on the overlap (cells of a's resolution); the
        other thresholds come from ``thresholds`` (defaults: module constants).
    hints : sequence of Pose2D
        Candidate ``T_ab`` transforms (rendezvous), refined and scored with the rest.
    anchors : sequence of Anchor
        Points known in both frames (one-way rendezvous): one candidate per rotation peak.
    method : MergeMethod
        ``FEATURES`` dispatches to :func:`collabslam.merge.features.merge_pair_features`.

    Raises
    ------
    MergeError
        A map with no known or no occupied cells, or bad parameters.
    """
    thr = replace(
        thresholds or Thresholds(), min_acceptance=min_acceptance, min_overlap=min_overlap
    )
    if method is MergeMethod.FEATURES:
        try:
            from collabslam.merge import features as merge_features
        except ImportError:
            raise MergeError("the features method is not available in this build") from None
        return merge_features.merge_pair_features(
            a, b, min_acceptance=min_acceptance, min_overlap=min_overlap
        )
    if hypotheses < 1:
        raise MergeError(f"hypotheses must be >= 1, got {hypotheses}")
    if not (0.0 <= epsilon_deg < 90.0):
        raise MergeError(f"epsilon must be in [0, 90) degrees, got {epsilon_deg}")
    if not (0.05 <= theta_res_deg <= 10.0):
        raise MergeError(f"theta resolution must be in [0.05, 10] degrees, got {theta_res_deg}")
    _load_kernels()
    start = time.perf_counter()
    res = working_resolution(a, b)
    pa = prepare(a, res, label=labels[0])
    pb = prepare(b, res, label=labels[1])
    weight = (res / a.resolution) ** 2

    # 1. rotations from the Hough spectra
    angles = hough.spectrum_angles(math.radians(theta_res_deg))
    cc = hough.spectrum_correlation(
        hough.hough_spectrum(_subsample(pa.walls, SPECTRUM_POINTS), angles),
        hough.hough_spectrum(_subsample(pb.walls, SPECTRUM_POINTS), angles),
    )
    psis = hough.rotation_peaks(cc, angles, hypotheses)
    eps = math.radians(epsilon_deg)
    rots: list[float] = []
    rot_rank: list[int] = []  # rank of the spectrum peak each rotation comes from
    for rank, psi in enumerate(psis):
        for base in (psi, psi + math.pi):
            new = [base] if eps == 0 else [base - eps, base, base + eps]
            rots.extend(new)
            rot_rank.extend([rank] * len(new))

    # 2. coarse translation peaks per rotation
    import cv2

    longest = max(*pa.shape, *pb.shape)
    f = max(1, math.ceil(longest / COARSE_CELLS))
    ca, cf = _coarse_a(pa, f)
    hc_a, wc_a = ca.shape
    pts_b = _subsample(pb.walls, REFINE_POINTS)
    centre = pb.centre
    free_pts, free_w = (
        _free_blocks(pb, f) if FREE_WEIGHT > 0 else (np.zeros((0, 2)), np.zeros(0, np.float32))
    )
    reach = np.concatenate([pb.walls, free_pts]) - centre
    rb = float(np.sqrt((reach**2).sum(axis=1)).max())
    umin = -math.ceil(rb / f) - 1
    size_b = 2 * (-umin) + 1
    shape = (cv2.getOptimalDFTSize(hc_a + size_b), cv2.getOptimalDFTSize(wc_a + size_b))
    ca_big = np.zeros(shape, np.float32)
    ca_big[:hc_a, :wc_a] = ca
    ca_fft = np.asarray(cv2.dft(ca_big, flags=cv2.DFT_COMPLEX_OUTPUT), dtype=np.float32)
    ca_big[:hc_a, :wc_a] = cf
    cf_fft = np.asarray(cv2.dft(ca_big, flags=cv2.DFT_COMPLEX_OUTPUT), dtype=np.float32)
    # The refinement budget is shared by the rotations: few rotations (a rectilinear
    # building) get many translation peaks each, because that is where such maps are hard.
    # Translation peaks per rotation: the strongest spectrum peaks get many (the rotation is
    # rarely the weak part; the translation is), the rest a few.
    coarse: list[tuple[float, int, float, FloatArray]] = []
    for theta, rank in zip(rots, rot_rank, strict=True):
        top_rot = rank < TOP_ROTATIONS
        count = PEAKS_TOP_ROTATION if top_rot else MIN_PEAKS_PER_ROTATION
        # the free-space channel only for the strongest rotations (it costs two FFTs)
        peaks = _translation_peaks(
            ca_fft,
            cf_fft,
            free_pts if top_rot else free_pts[:0],
            free_w,
            shape,
            hc_a,
            wc_a,
            pts_b,
            centre,
            theta,
            f,
            umin,
            size_b,
            count,
        )
        coarse.extend((value, channel, theta, t) for channel, value, t in peaks)
    # Peaks far below the best one of their channel (any rotation) are not worth refining.
    top = [max((c[0] for c in coarse if c[1] == ch), default=0.0) for ch in (0, 1)]
    chosen = [c for c in coarse if c[0] >= PRUNE_FRACTION * top[c[1]]]

    # 3. refinement, coarse to fine: every candidate with few wall points down to one-cell
    # steps, then the distinct best with more points down to half a cell.
    table = _refine_lut(pa)
    table_b = _refine_lut(pb) if SYMMETRIC_REFINE else None
    few_a = _subsample(pa.walls, COARSE_REFINE_POINTS) if SYMMETRIC_REFINE else None
    many_a = _subsample(pa.walls, REFINE_POINTS) if SYMMETRIC_REFINE else None
    table_f = _free_lut(pa) if FREE_LUT > 0 else None
    lut_few = _Lut.of(
        table,
        _subsample(pb.walls, COARSE_REFINE_POINTS),
        centre,
        table_b,
        few_a,
        table_f,
        _free_points(pb, COARSE_REFINE_POINTS),
    )
    lut_many = _Lut.of(
        table, pts_b, centre, table_b, many_a, table_f, _free_points(pb, REFINE_POINTS)
    )
    r2 = float(((pb.walls - centre) ** 2).sum(axis=1).mean())
    dtheta = math.radians(theta_res_deg) / 2.0
    starts: list[tuple[float, FloatArray, HypothesisSource, float, float, float]] = [
        (theta, t, HypothesisSource.HOUGH, max(1.0, f / 2.0), dtheta, value)
        for value, _, theta, t in chosen
    ]
    # A long rendezvous gives hundreds of detections; a spread sample of them is as good a
    # start and keeps the refinement's cost bounded (each anchor starts one candidate per
    # rotation).
    hints = list(hints)[:: max(1, math.ceil(len(hints) / MAX_HINTS))]
    anchors = list(anchors)[:: max(1, math.ceil(len(anchors) / MAX_ANCHORS))]
    for hint in hints:
        th, tt = _centre_form(world_to_cells(hint, pa, pb), centre)
        starts.append((th, tt, HypothesisSource.HINT, 4.0, math.radians(2.0), math.inf))
    for anchor in anchors:
        qa = _point_to_cells(anchor.p_a, pa)
        qb = _point_to_cells(anchor.p_b, pb)
        for theta in rots:
            co, si = math.cos(theta), math.sin(theta)
            dx, dy = qb[0] - centre[0], qb[1] - centre[1]
            t = np.array([qa[0] - (co * dx - si * dy), qa[1] - (si * dx + co * dy)])
            starts.append((theta, t, HypothesisSource.ANCHOR, 4.0, dtheta, math.inf))
    cands: list[_Candidate] = []
    for theta, t, source, step, dth, value in starts:
        fine, th, tt = _refine(lut_few, theta, t, step=step, dtheta=dth, min_step=1.0)
        cands.append(_Candidate(fine, th, tt, source, value))
    # Evidence is computed for the best by refined wall score and, alternately, the best by
    # coarse correlation (which sees free space too): the wall score alone misses overlaps
    # that are mostly open floor.
    by_fine = sorted(cands, key=lambda c: -c.fine)
    by_coarse = sorted(cands, key=lambda c: -c.coarse)
    cands = [c for pair_ in zip(by_fine, by_coarse, strict=True) for c in pair_]
    distinct: list[_Candidate] = []
    limit = hypotheses + len(hints) + 4
    kept_t = np.zeros((len(cands), 2))
    kept_th = np.zeros(len(cands))
    for cand in cands:
        n = len(distinct)
        d2 = ((kept_t[:n] - cand.t) ** 2).sum(axis=1)
        d2 += 2.0 * (1.0 - np.cos(kept_th[:n] - cand.theta)) * r2  # see _centre_rms
        hits = np.flatnonzero(d2 <= 4.0)
        if hits.size == 0:
            if n < limit:
                distinct.append(cand)
                kept_t[n], kept_th[n] = cand.t, cand.theta
        elif cand.source is not HypothesisSource.HOUGH:
            # a rendezvous candidate converged to this alignment: say so
            distinct[hits[0]] = replace(distinct[hits[0]], source=cand.source)
    for k in range(min(FINE_REFINE, len(distinct))):
        d = distinct[k]
        fine, th, tt = _refine(lut_many, d.theta, d.t, step=1.0, dtheta=dtheta / 2.0)
        distinct[k] = _Candidate(fine, th, tt, d.source, d.coarse)

    # 4. evidence for the distinct candidates
    omega_pts = _omega_points(pb)
    hyps: list[Hypothesis] = []
    cells: list[Pose2D] = []
    for cand in distinct:
        m = _cell_transform(cand.theta, cand.t, centre)
        h = evaluate(pa, pb, m, omega_pts=omega_pts, source=cand.source)
        hyps.append(replace(h, overlap=int(round(h.overlap * weight))))
        cells.append(m)
    # The sweep's lighter tables and omega sample (the result is evaluated in full).
    lut_sweep = _Lut.of(
        table,
        _subsample(pb.walls, SWEEP_POINTS),
        centre,
        table_b,
        _subsample(pa.walls, SWEEP_POINTS) if SYMMETRIC_REFINE else None,
        table_f,
        _free_points(pb, SWEEP_POINTS),
    )
    sweep_pts = _omega_points(pb, SWEEP_OMEGA_CELLS)
    light_a, light_b = _light(pa), _light(pb)

    def quality(theta: float, t: FloatArray) -> float:
        m = _cell_transform(theta, t, centre)
        return sweep_quality(evaluate(light_a, light_b, m, omega_pts=sweep_pts))

    # 5. polish the best (in ranking order) to a quarter cell (the fine refinement above went
    # by the coarser scores, which need not pick the same candidates)
    for k, i in enumerate(_rank_order(hyps, thr)[:POLISH]):
        d = distinct[i]
        _, th, tt = _refine(lut_many, d.theta, d.t, step=1.0, dtheta=dtheta / 2.0, min_step=0.25)
        if k < SWEEP:
            th, tt = _rotation_sweep(lut_sweep, th, tt, quality)
        m = _cell_transform(th, tt, centre)
        h = evaluate(pa, pb, m, omega_pts=omega_pts, source=d.source)
        if sweep_quality(h) > sweep_quality(hyps[i]):
            hyps[i], cells[i] = replace(h, overlap=int(round(h.overlap * weight))), m
    rms_pts = _subsample(pb.walls, 200)
    ranked, ranked_cells = _rank(hyps, cells, thr)
    _overtake_by_quality(ranked, ranked_cells, rms_pts, thr)
    margin = score_margin(ranked, ranked_cells, rms_pts)
    qmargin = quality_margin(ranked, ranked_cells, rms_pts, thr)
    # 6. the winner's transform, fitted to sub-cell and sub-degree precision. Its evidence
    # (and so the confidence) stays the search pose's: the thresholds are calibrated there,
    # and contradiction counts on whole cells jump when walls move by half a cell, while the
    # fit moves the answer by at most MAX_MOVE_CELLS / MAX_TURN_DEG.
    if FIT and ranked:
        th, tt = _centre_form(ranked_cells[0], centre)
        fr = merge_fit.fit(
            merge_fit.FitSide.of(pa.dt, pa.cls, pa.walls),
            merge_fit.FitSide.of(pb.dt, pb.cls, pb.walls),
            centre,
            th,
            tt,
        )
        if fr.kept:
            fitted = cells_to_world(_cell_transform(fr.theta, fr.t, centre), pa, pb)
            ranked[0] = replace(ranked[0], transform=fitted)
    best = ranked[0]
    reasons = thr.reasons(best, margin, qmargin)
    return PairResult(
        transform=best.transform,
        acceptance=best.acceptance,
        confident=not reasons,
        hypotheses=tuple(ranked),
        time_s=time.perf_counter() - start,
        score=best.score,
        overlap=best.overlap,
        wall_agreement=best.wall_agreement,
        contradiction=best.contradiction,
        margin=margin,
        quality_margin=qmargin,
        overlap_fraction=best.overlap_fraction,
        reasons=reasons,
    )


def evaluate_transform(
    a: OccupancyGrid,
    b: OccupancyGrid,
    t_ab: Pose2D,
    *,
    source: HypothesisSource = HypothesisSource.FEATURES,
) -> Hypothesis:
    """Omega and the other evidence for a given ``T_ab`` (e.g. from another method)."""
    res = working_resolution(a, b)
    pa, pb = prepare(a, res, label="map A"), prepare(b, res, label="map B")
    h = evaluate(pa, pb, world_to_cells(t_ab, pa, pb), source=source)
    return replace(h, overlap=int(round(h.overlap * (res / a.resolution) ** 2)))


# ------------------------------------------------------------------------------------------
# n maps: pairwise search, spanning tree, fusion
# ------------------------------------------------------------------------------------------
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
    #: The fused grid (in the first map's frame and resolution); None when not confident.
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
        """DESIGN.md's merge contract; ``transform``/``acceptance``/``hypotheses`` describe
        the pair (first map, second map)."""
        first = self.edge(0, 1)
        assert first is not None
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


def _spanning_tree(n: int, edges: Sequence[PairEdge]) -> list[tuple[int, int]]:
    """Maximum spanning forest over confident edges, weighted by score (Kruskal)."""
    parent = list(range(n))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    tree = []
    for e in sorted((e for e in edges if e.result.confident), key=lambda e: -e.result.score):
        ri, rj = find(e.i), find(e.j)
        if ri != rj:
            parent[ri] = rj
            tree.append((e.i, e.j))
    return tree


def _chain(
    n: int, edges: Sequence[PairEdge], tree: Sequence[tuple[int, int]]
) -> list[Pose2D | None]:
    by = {(e.i, e.j): e.result.transform for e in edges}
    out: list[Pose2D | None] = [None] * n
    out[0] = Pose2D()
    frontier = [0]
    while frontier:
        k = frontier.pop()
        tk = out[k]
        assert tk is not None
        for i, j in tree:
            if i == k and out[j] is None:
                out[j] = compose(tk, by[(i, j)])
                frontier.append(j)
            elif j == k and out[i] is None:
                out[i] = compose(tk, invert(by[(i, j)]))
                frontier.append(i)
    return out


def _to_frame_matrix(
    out_origin: Pose2D, out_res: float, g: OccupancyGrid, t0g: Pose2D
) -> NDArray[np.float64]:
    """2x3 inverse map for cv2.warpAffine: output pixel (col, row) -> source pixel of g."""
    hmat = compose(compose(invert(g.origin), invert(t0g)), out_origin).as_matrix()
    r = hmat[:2, :2] * (out_res / g.resolution)
    off = (hmat[:2, :2] @ np.array([0.5 * out_res, 0.5 * out_res]) + hmat[:2, 2]) / g.resolution
    return np.hstack([r, (off - 0.5).reshape(2, 1)])


@dataclass(frozen=True, slots=True)
class _Frame:
    origin: Pose2D
    res: float
    shape: tuple[int, int]


def _fused_frame(grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2D | None]) -> _Frame:
    base = grids[0]
    res = base.resolution
    pts = []
    for g, t in zip(grids, transforms, strict=True):
        if t is None:
            continue
        bbox = g.known_bbox() or (0, 0, g.height - 1, g.width - 1)
        pts.append(apply(t, g.block_corners(*bbox)))
    world = np.concatenate(pts)
    cells = base.world_to_cell_float(world)  # (row, col) in the first grid's lattice
    rmin, cmin = np.floor(cells.min(axis=0)).astype(np.int64)
    rmax, cmax = np.ceil(cells.max(axis=0)).astype(np.int64)
    h, w = int(rmax - rmin), int(cmax - cmin)
    if h * w > MAX_FUSED_CELLS:
        raise MergeError(
            f"the merged grid would be {w} x {h} cells ({h * w / 1e6:.0f} MB); "
            f"refusing above {MAX_FUSED_CELLS / 1e6:.0f} M cells"
        )
    origin = compose(base.origin, Pose2D(float(cmin) * res, float(rmin) * res, 0.0))
    return _Frame(origin, res, (h, w))


def _warped_classes(g: OccupancyGrid, t: Pose2D, frame: _Frame) -> U8:
    cls = classes(g)
    scale = g.resolution / frame.res
    if scale < 1.0:
        cls = _shrink_safe(cls, scale)
    return warp_classes(cls, _to_frame_matrix(frame.origin, frame.res, g, t), frame.shape)


def fuse(grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2D | None]) -> OccupancyGrid:
    """One grid in the first map's frame and resolution from every map with a transform.

    Known beats unknown. Where maps disagree, the majority wins and a tie goes to occupied
    (a wall wrongly kept costs a detour; a wall wrongly erased sends a robot into it).
    """
    frame = _fused_frame(grids, transforms)
    occ = np.zeros(frame.shape, np.uint8)
    free = np.zeros(frame.shape, np.uint8)
    for g, t in zip(grids, transforms, strict=True):
        if t is None:
            continue
        w = _warped_classes(g, t, frame)
        occ += w == C_OCC
        free += w == C_FREE
    data = np.full(frame.shape, UNKNOWN, np.int8)
    data[free > occ] = FREE
    data[(occ > 0) & (occ >= free)] = OCCUPIED
    return OccupancyGrid(data, frame.res, frame.origin)


#: Wall colours (RGB) of the overlay, in map order.
OVERLAY_COLOURS = (
    (31, 119, 180),
    (230, 85, 13),
    (44, 160, 44),
    (148, 103, 189),
    (214, 39, 40),
    (140, 86, 75),
)


def overlay_png(grids: Sequence[OccupancyGrid], transforms: Sequence[Pose2D | None]) -> bytes:
    """PNG bytes: every placed map in the first map's frame; free space white, unknown grey.
    The first map's walls are drawn one cell wide in blue on top; the other maps' walls are
    drawn three cells wide underneath (orange, green, ...), so a right merge shows blue
    lines with orange edges and a wrong one shows lines of separate colours. Image row 0 =
    highest y, like a map image."""
    import cv2

    frame = _fused_frame(grids, transforms)
    img = np.full((*frame.shape, 3), 205, np.uint8)
    warped = [
        (k, _warped_classes(g, t, frame))
        for k, (g, t) in enumerate(zip(grids, transforms, strict=True))
        if t is not None
    ]
    for _, w in warped:
        img[w == C_FREE] = 255
    grow = np.ones((3, 3), np.uint8)
    for k, w in reversed(warped):
        wall = (w == C_OCC).astype(np.uint8)
        if k > 0:
            wall = cv2.dilate(wall, grow)
        img[wall > 0] = OVERLAY_COLOURS[k % len(OVERLAY_COLOURS)]
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img[::-1], cv2.COLOR_RGB2BGR))
    if not ok:
        raise MergeError("could not encode the overlay image")
    return bytes(buf.tobytes())


def merge_maps(
    grids: Sequence[OccupancyGrid],
    *,
    names: Sequence[str] | None = None,
    hints: Sequence[Detection] = (),
    hint_max_dt: float = 0.5,
    hypotheses: int = 15,
    epsilon_deg: float = 0.0,
    theta_res_deg: float = 1.0,
    min_acceptance: float = DEFAULT_MIN_ACCEPTANCE,
    min_overlap: int = DEFAULT_MIN_OVERLAP,
    method: MergeMethod = MergeMethod.HOUGH,
    thresholds: Thresholds | None = None,
    labels: Sequence[str] | None = None,
) -> MergeResult:
    """Merge n >= 2 maps into the first one's frame.

    Every pair is searched with :func:`merge_pair` (hints between the two robots included);
    a maximum spanning tree over the confident pairs, weighted by score, chains the
    transforms to map 0; the maps so placed are fused (:func:`fuse`). ``names`` match maps to
    robots in ``hints`` (default ``robot_0``, ``robot_1``, ...); ``labels`` name the maps in
    error messages (the CLI passes file paths).

    Detections naming robots that are not among ``names`` are skipped and reported in
    ``warnings``; a hints list in which no detection names two of the maps is an error.
    """
    n = len(grids)
    if n < 2:
        raise MergeError(f"merging needs at least two maps, got {n}")
    names = tuple(names) if names is not None else tuple(f"robot_{k}" for k in range(n))
    if len(names) != n:
        raise MergeError(f"{len(names)} names for {n} maps")
    if len(set(names)) != n:
        raise MergeError(f"map names must be distinct, got {', '.join(names)}")
    labels = tuple(labels) if labels is not None else names
    warnings: list[str] = []
    if hints:
        stray = sorted(robots_named(hints) - set(names))
        usable = [d for d in hints if d.detector in names and d.target in names]
        if not usable:
            raise MergeError(
                f"no detection in the hints names two of the maps' robots "
                f"({', '.join(names)}); it names {', '.join(sorted(robots_named(hints)))}"
            )
        if stray:
            warnings.append(
                f"hints: skipped detections of robots not among the maps: {', '.join(stray)}"
            )
        hints = usable
    _load_kernels()
    start = time.perf_counter()
    edges = []
    for i in range(n):
        for j in range(i + 1, n):
            ph = pair_hints(hints, names[i], names[j], max_dt=hint_max_dt)
            r = merge_pair(
                grids[i],
                grids[j],
                hypotheses=hypotheses,
                epsilon_deg=epsilon_deg,
                theta_res_deg=theta_res_deg,
                min_acceptance=min_acceptance,
                min_overlap=min_overlap,
                hints=ph.transforms,
                anchors=ph.anchors,
                method=method,
                thresholds=thresholds,
                labels=(labels[i], labels[j]),
            )
            edges.append(PairEdge(i, j, r))
    tree = _spanning_tree(n, edges)
    transforms = _chain(n, edges, tree)
    confident = all(t is not None for t in transforms)
    grid = fuse(grids, transforms) if confident else None
    return MergeResult(
        names,
        tuple(transforms),
        tuple(edges),
        tuple(tree),
        grid,
        confident,
        time.perf_counter() - start,
        tuple(warnings),
    )


def summary_table(result: MergeResult) -> Any:
    """A rich Table: one row per map (transform into the first map's frame) and per pair."""
    from rich.table import Table

    table = Table(title="merge: " + ("confident" if result.confident else "NOT confident"))
    for col in ("map", "x (m)", "y (m)", "theta (deg)", "via"):
        table.add_column(col)
    for k, (name, t) in enumerate(zip(result.names, result.transforms, strict=True)):
        via = (
            next(
                (f"{result.names[i]}-{result.names[j]}" for i, j in result.tree if k in (i, j)), "-"
            )
            if k
            else "reference"
        )
        if t is None:
            table.add_row(name, "-", "-", "-", "not joined")
        else:
            table.add_row(name, f"{t.x:.3f}", f"{t.y:.3f}", f"{math.degrees(t.theta):.2f}", via)
    pairs = Table(title="pairs (best hypothesis)")
    for col in ("pair", "omega", "overlap", "walls", "contra", "margin", "confident", "why not"):
        pairs.add_column(col)
    for e in result.pairs:
        r = e.result
        pairs.add_row(
            f"{result.names[e.i]}-{result.names[e.j]}",
            f"{r.acceptance:.3f}",
            str(r.overlap),
            f"{r.wall_agreement:.2f}",
            f"{r.contradiction:.2f}",
            f"{r.margin:.2f}",
            "yes" if r.confident else "no",
            "; ".join(r.reasons),
        )
    hyps = Table(title=f"hypotheses {result.names[0]}-{result.names[1]} (best first)")
    for col in ("#", "x (m)", "y (m)", "theta (deg)", "omega", "score", "overlap", "source"):
        hyps.add_column(col)
    first = result.edge(0, 1)
    assert first is not None
    for n, h in enumerate(first.hypotheses[:10]):
        t = h.transform
        hyps.add_row(
            str(n),
            f"{t.x:.3f}",
            f"{t.y:.3f}",
            f"{math.degrees(t.theta):.2f}",
            f"{h.acceptance:.3f}",
            f"{h.score:.3f}",
            str(h.overlap),
            h.source.value,
        )
    from rich.console import Group

    return Group(table, pairs, hyps)
