"""Feature-matching map merge: the baseline in the style of m-explore's ``map_merge``.

Hörner, "Map-merging for multi-robot system", Bachelor's thesis, Charles University in
Prague (2016), the ``multirobot_map_merge`` ROS package (m-explore): each occupancy grid is
read as an 8-bit image of its raw values (unknown -1 becomes 255, free 0, occupied 100),
features are detected (ORB, map_merge's original detector; SIFT optional, see
:class:`FeatureType`), matched with the best-of-2-nearest ratio test in both directions
(OpenCV's ``AffineBestOf2NearestMatcher``: ratio ``1 - match_conf`` with
``match_conf = 0.3``), and a partial affine transform (rotation,
uniform scale, translation) is fitted with RANSAC (``cv2.estimateAffinePartial2D``, 3 px
reprojection threshold). Its confidence is the Brown & Lowe (2007) inlier rule that OpenCV's
stitching matcher uses::

    confidence = inliers / (8 + 0.3 * matches)

and ``map_merge`` merges a pair only when that exceeds ``estimation_confidence`` (1.0 by
default in the ROS 1 node). That is the rule used here for ``confident``: there is no
acceptance-index threshold to tune.

The fitted similarity is projected to a rigid transform (its rotation angle; the
least-squares translation of the inliers under that rotation) and converted from pixels to
the maps' world frames, so the result is a :class:`collabslam.merge.types.PairResult` like the
Hough method's, with the acceptance index omega (Carpin 2008, eq. 1) and the other evidence
of the found transform (:func:`collabslam.merge.evidence.evaluate_transform`) reported for
comparison; ``PairResult.score`` is the feature confidence and ``time_s`` covers the feature
pipeline only (the evidence is not part of map_merge's method).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.merge.methods import MergeMethod
from collabslam.merge.types import HypothesisSource, PairResult

FloatArray = NDArray[np.float64]
#: Binary (ORB, uint8) or float (SIFT) descriptors, one row per keypoint.
Descriptors = NDArray[Any]

#: OpenCV's AffineBestOf2NearestMatcher default: a match is kept when its distance is
#: below (1 - MATCH_CONF) times the second-best one.
MATCH_CONF = 0.3
#: Fewer ratio-test matches than this and the matcher gives up (OpenCV's num_matches_thresh1).
MIN_MATCHES = 6
#: RANSAC reprojection threshold, pixels (cv2.estimateAffinePartial2D's default).
RANSAC_THRESHOLD_PX = 3.0
#: map_merge's default ``estimation_confidence`` (ROS 1 node).
DEFAULT_CONFIDENCE = 1.0


class FeatureType(str, enum.Enum):
    """Feature detectors. map_merge offers ORB (its first releases' only one), AKAZE and
    SURF; the installed opencv-python-headless 5.x has neither AKAZE nor SURF (moved out of
    the main modules), so SIFT stands in for the float-descriptor detector."""

    ORB = "orb"
    SIFT = "sift"


@dataclass(frozen=True, slots=True)
class FeatureEstimate:
    """Raw output of the feature pipeline for one pair.

    Attributes
    ----------
    transform : T_ab in world metres (identity when no estimate was possible).
    estimated : whether RANSAC returned a model.
    keypoints_a, keypoints_b : features detected in each image.
    matches : ratio-test matches (both directions, deduplicated).
    inliers : RANSAC inliers.
    confidence : inliers / (8 + 0.3 matches); 0 without a model.
    scale : the similarity's scale factor (1 for a perfect rigid fit).
    """

    transform: Pose2D
    estimated: bool
    keypoints_a: int
    keypoints_b: int
    matches: int
    inliers: int
    confidence: float
    scale: float


def grid_image(grid: OccupancyGrid) -> NDArray[np.uint8]:
    """map_merge's image of a grid: the raw int8 values reinterpreted as uint8 (unknown -1
    -> 255, free 0, occupied 100), rows in nav layout (a mirror image of the picture, the
    same for both maps, so rigid transforms stay rigid)."""
    return np.ascontiguousarray(grid.data).view(np.uint8)


def _detector(kind: FeatureType) -> tuple[cv2.Feature2D, int]:
    """The detector and the descriptor norm its matcher uses."""
    if kind is FeatureType.SIFT:
        return cv2.SIFT.create(), cv2.NORM_L2
    return cv2.ORB.create(), cv2.NORM_HAMMING


def _ratio_matches(desc_a: Descriptors, desc_b: Descriptors, norm: int) -> NDArray[np.int64]:
    """(M, 2) index pairs (i_b, i_a) passing the best-of-2 ratio test in either direction,
    as OpenCV's BestOf2NearestMatcher collects them."""
    matcher = cv2.BFMatcher(norm)
    pairs: set[tuple[int, int]] = set()
    for knn, flip in (
        (matcher.knnMatch(desc_b, desc_a, k=2), False),
        (matcher.knnMatch(desc_a, desc_b, k=2), True),
    ):
        for m in knn:
            if len(m) == 2 and m[0].distance < (1.0 - MATCH_CONF) * m[1].distance:
                q, t = m[0].queryIdx, m[0].trainIdx
                pairs.add((t, q) if flip else (q, t))
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def _pixel_to_world(grid: OccupancyGrid) -> FloatArray:
    """3x3 matrix from image pixel (col, row, 1) (pixel centres at integers, as cv2
    keypoints) to map-frame metres."""
    r = grid.resolution
    scale = np.array([[r, 0.0, 0.5 * r], [0.0, r, 0.5 * r], [0.0, 0.0, 1.0]])
    return grid.origin.as_matrix() @ scale


def _same_resolution(b: OccupancyGrid, resolution: float) -> OccupancyGrid:
    """B resampled (nearest) to ``resolution``, same origin: features are not scale-free."""
    if math.isclose(b.resolution, resolution, rel_tol=1e-9):
        return b
    f = b.resolution / resolution
    h, w = max(1, int(round(b.height * f))), max(1, int(round(b.width * f)))
    data = cv2.resize(b.data.view(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    return OccupancyGrid(data.view(np.int8), resolution, b.origin)


def estimate_features(
    a: OccupancyGrid,
    b: OccupancyGrid,
    *,
    feature: FeatureType = FeatureType.ORB,
    rng: np.random.Generator | None = None,
) -> FeatureEstimate:
    """Fit T_ab by feature matching (module docstring).

    Parameters
    ----------
    a, b : the maps; B is resampled to A's resolution first if they differ.
    feature : detector.
    rng : seeds OpenCV's RANSAC (``cv2.setRNGSeed``, OpenCV's global generator) so
        results are reproducible; default seed 0.

    Returns
    -------
    FeatureEstimate; ``estimated`` is False when there were too few matches or RANSAC found
    no model (``transform`` is then the identity).
    """
    b = _same_resolution(b, a.resolution)
    cv2.setRNGSeed(0 if rng is None else int(rng.integers(0, 2**31 - 1)))
    det, norm = _detector(feature)
    kp_a, desc_a = det.detectAndCompute(grid_image(a), None)
    kp_b, desc_b = det.detectAndCompute(grid_image(b), None)
    n_a, n_b = len(kp_a), len(kp_b)
    none = FeatureEstimate(Pose2D(), False, n_a, n_b, 0, 0, 0.0, 1.0)
    if desc_a is None or desc_b is None or n_a < 2 or n_b < 2:
        return none
    pairs = _ratio_matches(desc_a, desc_b, norm)
    n_match = int(pairs.shape[0])
    if n_match < MIN_MATCHES:
        return FeatureEstimate(Pose2D(), False, n_a, n_b, n_match, 0, 0.0, 1.0)
    pts_b = np.array([kp_b[i].pt for i in pairs[:, 0]], dtype=np.float64)
    pts_a = np.array([kp_a[j].pt for j in pairs[:, 1]], dtype=np.float64)
    model, mask = cv2.estimateAffinePartial2D(
        pts_b, pts_a, method=cv2.RANSAC, ransacReprojThreshold=RANSAC_THRESHOLD_PX
    )
    if model is None or mask is None:
        return FeatureEstimate(Pose2D(), False, n_a, n_b, n_match, 0, 0.0, 1.0)
    inl = mask.ravel().astype(bool)
    n_in = int(inl.sum())
    if n_in < 2:
        return FeatureEstimate(Pose2D(), False, n_a, n_b, n_match, n_in, 0.0, 1.0)
    theta = math.atan2(model[1, 0], model[0, 0])
    scale = math.hypot(model[0, 0], model[1, 0])
    # Project the similarity to the nearest rigid motion on the inliers.
    c, s = math.cos(theta), math.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    t = pts_a[inl].mean(axis=0) - rot @ pts_b[inl].mean(axis=0)
    px = np.array([[c, -s, t[0]], [s, c, t[1]], [0.0, 0.0, 1.0]])
    world = _pixel_to_world(a) @ px @ np.linalg.inv(_pixel_to_world(b))
    return FeatureEstimate(
        Pose2D.from_matrix(world),
        True,
        n_a,
        n_b,
        n_match,
        n_in,
        n_in / (8.0 + 0.3 * n_match),
        scale,
    )


def merge_pair_features(
    a: OccupancyGrid,
    b: OccupancyGrid,
    *,
    feature: FeatureType = FeatureType.ORB,
    min_confidence: float = DEFAULT_CONFIDENCE,
    rng: np.random.Generator | None = None,
) -> PairResult:
    """Merge two maps by feature matching, deciding ``confident`` as map_merge does.

    Parameters
    ----------
    a, b : the maps (b resampled to a's resolution if needed).
    feature : detector (:class:`FeatureType`).
    min_confidence : map_merge's ``estimation_confidence``: confident when
        inliers / (8 + 0.3 matches) exceeds it.
    rng : seeds RANSAC (default seed 0).

    Returns
    -------
    PairResult with one hypothesis (source ``features``); ``margin`` is 1 (no runner-up).
    """
    # the evidence (compiled kernels) is imported here, so that the feature pipeline alone
    # (estimate_features: OpenCV) starts as fast as map_merge's (bench/startup.py)
    from collabslam.merge.evidence import evaluate_transform

    start = time.perf_counter()
    est = estimate_features(a, b, feature=feature, rng=rng)
    elapsed = time.perf_counter() - start
    hyp = evaluate_transform(a, b, est.transform, source=HypothesisSource.FEATURES)
    reasons: tuple[str, ...] = ()
    if not est.estimated:
        reasons = (
            f"no feature model ({est.matches} matches, {est.keypoints_a} and "
            f"{est.keypoints_b} keypoints)",
        )
    elif est.confidence <= min_confidence:
        reasons = (
            f"feature confidence {est.confidence:.2f} <= {min_confidence:.2f} "
            f"({est.inliers} inliers of {est.matches} matches)",
        )
    return PairResult(
        transform=est.transform,
        acceptance=hyp.acceptance,
        confident=not reasons,
        hypotheses=(hyp,),
        time_s=elapsed,
        score=est.confidence,
        overlap=hyp.overlap,
        wall_agreement=hyp.wall_agreement,
        contradiction=hyp.contradiction,
        margin=1.0,
        reasons=reasons,
        method=MergeMethod.FEATURES,
    )
