"""Per-robot SLAM: log-odds occupancy mapping with correlative scan-to-map matching.

References
----------
- E. Olson, "Real-Time Correlative Scan Matching", ICRA 2009: exhaustive search of a
  pose window against a rasterised lookup table, made fast by a low-resolution table
  whose cells hold the *maximum* of the high-resolution cells they cover, so a coarse
  score is an upper bound and a best-first (branch and bound) search finds the exact
  high-resolution optimum.
- S. Thrun, W. Burgard, D. Fox, "Probabilistic Robotics", MIT Press 2005, ch. 9:
  occupancy grid mapping in log odds with an inverse sensor model.

What one :meth:`Slam.update` does
---------------------------------
1. Predict: the odometry increment since the previous update, applied to the previous
   SLAM pose (the motion prior's mean).
2. Match (if enabled and the map has walls nearby): build a likelihood lookup table of
   the map around the prediction (``exp(-d^2 / 2 sigma^2)`` of the distance ``d`` to the
   nearest occupied cell, OpenCV's distance transform), its ``k x k`` sliding maximum
   (the low-resolution table), and search ``x, y`` in whole cells and ``theta`` in steps
   of about one cell at the longest beam. The score of a pose is the mean table value over
   the scan's hit points times a Gaussian odometry prior
   ``exp(-|dxy|^2 / 2 s_xy^2 - dtheta^2 / 2 s_theta^2)`` (as in Cartographer's real-time
   correlative matcher); the best discrete pose is then polished to a quarter cell with a
   bilinearly interpolated table. A match whose mean table value is below
   ``min_match_score`` is rejected and the prediction is kept.
3. Map: every cell a beam crosses gets ``l_free`` once per scan, the cell of each hit gets
   ``l_occ`` once per scan (a hit wins over a crossing in the same scan), nothing past the
   hit changes; a beam without a return clears only up to ``max_clear_range``. Log odds are
   clamped to ``[l_min, l_max]`` so the map can still change. The grid grows in chunks
   whenever a scan reaches past its edge.

Frames: the SLAM frame is the robot's pose at its first update (the robot does not know the
world frame). Grids are in nav layout (row 0 = lowest y, :mod:`collabslam.grid`).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MapFormatError
from collabslam.geometry import Pose2D, apply, compose, relative, wrap_angle
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.io.mapio import map_files
from collabslam.io.outputs import OutputSet
from collabslam.raycast import traversal_start

FloatArray = NDArray[np.float64]
Float32Grid = NDArray[np.float32]

#: Distance quantum of the lookup table's Gaussian: 1/8 cell.
_LUT_STEPS = 8

#: Cells of unknown map added beyond a scan's reach whenever the grid grows (amortises copies).
_GROW_MARGIN_M = 4.0


@dataclass(frozen=True, slots=True)
class SlamConfig:
    """Settings of one robot's SLAM. Lengths in metres, angles in radians.

    Mapping
    -------
    resolution : cell size of the map.
    l_free, l_occ : log-odds added to a crossed cell / a hit cell (once per scan).
    l_min, l_max : clamp of the log odds.
    occupied_above, free_below : log-odds thresholds of :meth:`Slam.grid` (occupied if
        ``> occupied_above``, free if ``< free_below``, else unknown). ``1.0`` needs two
        hits (more than crossings can take away); ``-0.5`` needs two free crossings.
    max_clear_range : a beam with no return clears free space only this far.
    laser_pose : pose of the laser in the robot's base frame.

    Matching
    --------
    matching : False maps at the odometry poses (odometry-only baseline).
    search_xy : half-width of the translation window around the prediction.
    search_theta : half-width of the rotation window around the prediction.
    theta_step : rotation step; None picks ``resolution / longest beam`` (one cell of arc).
    coarse_factor : ``k``, cells per side of the low-resolution table's blocks.
    sigma_hit : standard deviation of the lookup table's Gaussian around occupied cells.
    prior_sigma_xy, prior_sigma_theta : standard deviations of the odometry prior.
    min_match_score : mean table value below which a match is rejected.
    min_match_points : fewer hit points than this skips matching.
    match_occupied_above : log odds above which a cell is a wall of the lookup table.
    refine_levels : halvings of the final bilinear polish (from half a cell and half a step).
    min_travel, min_turn : a scan is fused (matched and mapped) only once the predicted
        pose has moved this far or turned this much since the last fused scan; the others
        just dead-reckon on odometry (gmapping's linearUpdate / angularUpdate). 0 fuses all.
    """

    resolution: float = 0.05
    l_free: float = -0.4
    l_occ: float = 0.85
    l_min: float = -2.0
    l_max: float = 3.5
    occupied_above: float = 1.0
    free_below: float = -0.5
    max_clear_range: float = 4.0
    laser_pose: Pose2D = field(default_factory=Pose2D)
    matching: bool = True
    search_xy: float = 0.25
    search_theta: float = 0.15
    theta_step: float | None = None
    coarse_factor: int = 4
    sigma_hit: float = 0.05
    prior_sigma_xy: float = 0.3
    prior_sigma_theta: float = 0.3
    min_match_score: float = 0.15
    min_match_points: int = 20
    match_occupied_above: float = 0.0
    refine_levels: int = 4
    min_travel: float = 0.3
    min_turn: float = 0.15

    def __post_init__(self) -> None:
        positive = {
            "resolution": self.resolution,
            "l_occ": self.l_occ,
            "l_max": self.l_max,
            "max_clear_range": self.max_clear_range,
            "search_xy": self.search_xy,
            "search_theta": self.search_theta,
            "sigma_hit": self.sigma_hit,
            "prior_sigma_xy": self.prior_sigma_xy,
            "prior_sigma_theta": self.prior_sigma_theta,
        }
        for key, value in positive.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SlamConfig.{key} must be a positive number, got {value}")
        if not (math.isfinite(self.l_free) and self.l_free < 0):
            raise ValueError(f"SlamConfig.l_free must be negative, got {self.l_free}")
        if not (math.isfinite(self.l_min) and self.l_min < 0):
            raise ValueError(f"SlamConfig.l_min must be negative, got {self.l_min}")
        if not self.free_below < self.occupied_above:
            raise ValueError("SlamConfig.free_below must be below occupied_above")
        if self.theta_step is not None and not (
            math.isfinite(self.theta_step) and self.theta_step > 0
        ):
            raise ValueError(f"SlamConfig.theta_step must be positive, got {self.theta_step}")
        if self.coarse_factor < 1:
            raise ValueError(f"SlamConfig.coarse_factor must be >= 1, got {self.coarse_factor}")


@dataclass(frozen=True, slots=True)
class ProbabilityGrid:
    """Occupancy probabilities in nav layout, in the same frame as :meth:`Slam.grid`.

    data : (H, W) float64 in [0, 1]; 0.5 where nothing was observed.
    resolution : metres per cell; origin : pose of the lower-left cell corner.
    """

    data: FloatArray
    resolution: float
    origin: Pose2D


def write_probabilities(
    yaml_path: str | Path,
    probs: ProbabilityGrid,
    *,
    overwrite: bool = True,
    out: OutputSet | None = None,
) -> Path:
    """Write occupancy probabilities as a map_server ``mode: scale`` map; returns the image.

    The image is ``<stem>.png`` beside the YAML: grey ``round(255 * (1 - p))`` (dark is
    occupied, as map_server reads it), alpha 0 on never-observed cells (p exactly 0.5), so
    map_server's scale mode reads them as unknown and every other cell as 0..100. Both files
    are written atomically, together; with ``out`` they are only staged in that output set
    (committed with the command's other outputs).
    """
    ypath, image = map_files(yaml_path, ".png")
    grey = np.rint(255.0 * (1.0 - probs.data)).astype(np.uint8)
    alpha = np.where(probs.data == 0.5, 0, 255).astype(np.uint8)
    bgra = np.flipud(np.stack((grey, grey, grey, alpha), axis=-1))  # image row 0 is the top
    ok, png = cv2.imencode(".png", np.ascontiguousarray(bgra))
    if not ok:
        raise MapFormatError("could not encode the probability image", path=image)
    o = probs.origin
    text = (
        f"image: {image.name}\nmode: scale\nresolution: {probs.resolution:.6f}\n"
        f"origin: [{o.x:.6f}, {o.y:.6f}, {o.theta:.6f}]\nnegate: 0\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    with contextlib.ExitStack() as stack:
        if out is None:
            out = stack.enter_context(OutputSet([image, ypath], overwrite=overwrite))
            commit = True
        else:
            commit = False
        out.stage_bytes(image, png.tobytes())
        out.stage_bytes(ypath, text.encode("utf-8"))
        if commit:
            out.commit()
    return image


@dataclass(frozen=True, slots=True)
class SlamStats:
    """Counts over all updates so far."""

    updates: int
    matched: int
    rejected: int
    skipped: int
    coasted: int
    mean_score: float

    def to_json(self) -> dict[str, float | int]:
        return {
            "updates": self.updates,
            "matched": self.matched,
            "rejected": self.rejected,
            "skipped": self.skipped,
            "coasted": self.coasted,
            "mean_score": self.mean_score,
        }


# --------------------------------------------------------------------------------------
# Inverse sensor model (numba kernel and its slow reference)
# --------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _integrate_kernel(
    log_odds: Float32Grid,
    mark: NDArray[np.uint8],
    start_rc: FloatArray,
    end_rc: FloatArray,
    is_hit: NDArray[np.bool_],
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
) -> None:
    """One scan's log-odds update, each touched cell once (hit beats crossing).

    start_rc: (2,) continuous (row, col) of the sensor; end_rc: (B, 2) continuous beam ends;
    is_hit: (B,) whether each end is a return. ``mark`` is all-zero scratch of log_odds'
    shape and is left all-zero. Cells outside the grid are skipped (the caller grows it).
    """
    h, w = log_odds.shape
    n = end_rc.shape[0]
    r0 = start_rc[0]
    c0 = start_rc[1]
    row0 = int(math.floor(r0))
    col0 = int(math.floor(c0))
    # Every beam visits |d row| + |d col| + 1 cells: size the touched list once (growing it
    # inside the loop would cost a reference-count update per cell).
    bound = n
    for b in range(n):
        bound += (
            abs(int(math.floor(end_rc[b, 0])) - row0)
            + abs(int(math.floor(end_rc[b, 1])) - col0)
            + 1
        )
    touched_r = np.empty(bound, np.int64)
    touched_c = np.empty(bound, np.int64)
    count = 0
    for b in range(n):
        if is_hit[b]:
            r = int(math.floor(end_rc[b, 0]))
            c = int(math.floor(end_rc[b, 1]))
            if 0 <= r < h and 0 <= c < w and mark[r, c] == 0:
                mark[r, c] = 2
                touched_r[count] = r
                touched_c[count] = c
                count += 1
    for b in range(n):
        r1 = end_rc[b, 0]
        c1 = end_rc[b, 1]
        row_end = int(math.floor(r1))
        col_end = int(math.floor(c1))
        dr = r1 - r0
        dc = c1 - c0
        length = math.hypot(dr, dc)
        if length > 0.0:
            dr /= length
            dc /= length
        # Amanatides-Woo traversal, with exact per-axis step counts so it ends in the end cell.
        left_r = abs(row_end - row0)
        left_c = abs(col_end - col0)
        step_r = 1 if row_end > row0 else -1
        step_c = 1 if col_end > col0 else -1
        _, t_max_r, t_delta_r = traversal_start(r0, row0, dr)
        _, t_max_c, t_delta_c = traversal_start(c0, col0, dc)
        row = row0
        col = col0
        while True:
            at_end = left_r == 0 and left_c == 0
            if at_end and is_hit[b]:
                break
            if 0 <= row < h and 0 <= col < w and mark[row, col] == 0:
                mark[row, col] = 1
                touched_r[count] = row
                touched_c[count] = col
                count += 1
            if at_end:
                break
            if left_c == 0 or (left_r > 0 and t_max_r < t_max_c):
                row += step_r
                t_max_r += t_delta_r
                left_r -= 1
            else:
                col += step_c
                t_max_c += t_delta_c
                left_c -= 1
    for i in range(count):
        r = touched_r[i]
        c = touched_c[i]
        v = log_odds[r, c] + (l_occ if mark[r, c] == 2 else l_free)
        log_odds[r, c] = min(max(v, l_min), l_max)
        mark[r, c] = 0


def _segment_cells_reference(start: FloatArray, end: FloatArray) -> set[tuple[int, int]]:
    """Every (row, col) cell whose square the segment start-end meets (slab test per cell)."""
    cells: set[tuple[int, int]] = set()
    r_lo, r_hi = math.floor(min(start[0], end[0])), math.floor(max(start[0], end[0]))
    c_lo, c_hi = math.floor(min(start[1], end[1])), math.floor(max(start[1], end[1]))
    d = end - start
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            t0, t1 = 0.0, 1.0
            for axis, lo in ((0, r), (1, c)):
                if abs(d[axis]) < 1e-15:
                    if not lo <= start[axis] < lo + 1:
                        t0, t1 = 1.0, 0.0
                    continue
                a = (lo - start[axis]) / d[axis]
                b = (lo + 1 - start[axis]) / d[axis]
                t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
            if t0 < t1:
                cells.add((r, c))
    return cells


def integrate_scan_reference(
    log_odds: Float32Grid,
    start_rc: FloatArray,
    end_rc: FloatArray,
    is_hit: NDArray[np.bool_],
    config: SlamConfig,
) -> None:
    """Slow, obvious version of the inverse sensor model, for tests: sets of cells."""
    h, w = log_odds.shape
    hits = {
        (math.floor(e[0]), math.floor(e[1])) for e, hit in zip(end_rc, is_hit, strict=True) if hit
    }
    crossed: set[tuple[int, int]] = set()
    for e, hit in zip(end_rc, is_hit, strict=True):
        cells = _segment_cells_reference(np.asarray(start_rc, float), np.asarray(e, float))
        if hit:
            cells.discard((math.floor(e[0]), math.floor(e[1])))
        crossed |= cells
    for cells, delta in ((hits, config.l_occ), (crossed - hits, config.l_free)):
        for r, c in cells:
            if 0 <= r < h and 0 <= c < w:
                log_odds[r, c] = np.clip(log_odds[r, c] + delta, config.l_min, config.l_max)


# --------------------------------------------------------------------------------------
# Correlative matching kernels
# --------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True)
def _match_kernel(
    fine: Float32Grid,
    coarse: Float32Grid,
    points: FloatArray,
    prior: FloatArray,
    n_theta: int,
    theta_step: float,
    n_xy: int,
    k: int,
    inv_2sxy2: float,
    inv_2st2: float,
) -> tuple[int, int, int, float, float]:
    """Branch-and-bound correlative search on a (fine, coarse) table pair.

    points: (N, 2) base-frame hit points in *cells*; prior: (3,) predicted base pose as
    (col, row, theta) in table cells. Candidates are theta = prior + j theta_step,
    |j| <= n_theta, and whole-cell shifts (i, l) with |i|, |l| <= n_xy. ``coarse[r, c]`` is
    the maximum of ``fine[r:r+k, c:c+k]``. Returns (j, i, l, best score, its mean table
    value); score = mean table value * prior factor.
    """
    h, w = fine.shape
    n = points.shape[0]
    n_t = 2 * n_theta + 1
    cu = np.empty((n_t, n), np.int64)
    cv = np.empty((n_t, n), np.int64)
    for jj in range(n_t):
        th = prior[2] + (jj - n_theta) * theta_step
        ct = math.cos(th)
        st = math.sin(th)
        for p in range(n):
            cu[jj, p] = int(math.floor(prior[0] + ct * points[p, 0] - st * points[p, 1]))
            cv[jj, p] = int(math.floor(prior[1] + st * points[p, 0] + ct * points[p, 1]))
    n_b = (2 * n_xy) // k + 1
    n_cand = n_t * n_b * n_b
    bounds = np.empty(n_cand, np.float64)
    for jj in range(n_t):
        dth = (jj - n_theta) * theta_step
        prior_t = dth * dth * inv_2st2
        for bi in range(n_b):
            i0 = -n_xy + bi * k
            i_near = 0 if i0 <= 0 <= i0 + k - 1 else min(abs(i0), abs(i0 + k - 1))
            for bl in range(n_b):
                l0 = -n_xy + bl * k
                l_near = 0 if l0 <= 0 <= l0 + k - 1 else min(abs(l0), abs(l0 + k - 1))
                s = 0.0
                for p in range(n):
                    # A block hanging over the low edge is bounded by the edge cell's block.
                    r = max(cv[jj, p] + l0, 0) if cv[jj, p] + l0 > -k else -1
                    c = max(cu[jj, p] + i0, 0) if cu[jj, p] + i0 > -k else -1
                    if 0 <= r < h and 0 <= c < w:
                        s += coarse[r, c]
                factor = math.exp(-(i_near * i_near + l_near * l_near) * inv_2sxy2 - prior_t)
                bounds[(jj * n_b + bi) * n_b + bl] = s / n * factor
    order = np.argsort(-bounds)
    best = -1.0
    best_mean = 0.0
    best_j, best_i, best_l = 0, 0, 0
    for o in range(n_cand):
        idx = order[o]
        if bounds[idx] <= best:
            break
        jj = idx // (n_b * n_b)
        bi = (idx // n_b) % n_b
        bl = idx % n_b
        dth = (jj - n_theta) * theta_step
        prior_t = dth * dth * inv_2st2
        for i in range(-n_xy + bi * k, min(-n_xy + bi * k + k, n_xy + 1)):
            for l in range(-n_xy + bl * k, min(-n_xy + bl * k + k, n_xy + 1)):  # noqa: E741
                s = 0.0
                for p in range(n):
                    r = cv[jj, p] + l
                    c = cu[jj, p] + i
                    if 0 <= r < h and 0 <= c < w:
                        s += fine[r, c]
                mean = s / n
                score = mean * math.exp(-(i * i + l * l) * inv_2sxy2 - prior_t)
                if score > best:
                    best = score
                    best_mean = mean
                    best_j, best_i, best_l = jj - n_theta, i, l
    return best_j, best_i, best_l, best, best_mean


@numba.njit(cache=True, nogil=True)
def _refine_kernel(
    fine: Float32Grid,
    points: FloatArray,
    pose: FloatArray,
    prior: FloatArray,
    step_xy: float,
    step_theta: float,
    levels: int,
    inv_2sxy2: float,
    inv_2st2: float,
) -> tuple[float, float, float, float]:
    """Hill-climb (col, row, theta) on the bilinearly interpolated table, halving the steps
    each level over a 3 x 3 x 3 neighbourhood. Same units as :func:`_match_kernel`.
    Returns (col, row, theta, mean table value)."""
    h, w = fine.shape
    n = points.shape[0]
    x = pose[0]
    y = pose[1]
    t = pose[2]
    best_mean = 0.0
    for _level in range(levels):
        best = -1.0
        bx, by, bt = x, y, t
        for dt in (-step_theta, 0.0, step_theta):
            th = t + dt
            ct = math.cos(th)
            st = math.sin(th)
            for dx in (-step_xy, 0.0, step_xy):
                for dy in (-step_xy, 0.0, step_xy):
                    s = 0.0
                    for p in range(n):
                        # Cell centres sit at +0.5: shift so floor() picks the lower-left centre.
                        u = x + dx + ct * points[p, 0] - st * points[p, 1] - 0.5
                        v = y + dy + st * points[p, 0] + ct * points[p, 1] - 0.5
                        c0 = int(math.floor(u))
                        r0 = int(math.floor(v))
                        if 0 <= r0 < h - 1 and 0 <= c0 < w - 1:
                            fu = u - c0
                            fv = v - r0
                            s += (
                                (1 - fu) * (1 - fv) * fine[r0, c0]
                                + fu * (1 - fv) * fine[r0, c0 + 1]
                                + (1 - fu) * fv * fine[r0 + 1, c0]
                                + fu * fv * fine[r0 + 1, c0 + 1]
                            )
                    mean = s / n
                    ex = x + dx - prior[0]
                    ey = y + dy - prior[1]
                    et = th - prior[2]
                    score = mean * math.exp(-(ex * ex + ey * ey) * inv_2sxy2 - et * et * inv_2st2)
                    if score > best:
                        best = score
                        best_mean = mean
                        bx, by, bt = x + dx, y + dy, th
        x, y, t = bx, by, bt
        step_xy *= 0.5
        step_theta *= 0.5
    return x, y, t, best_mean


@dataclass(frozen=True, slots=True)
class _Match:
    pose: Pose2D
    mean: float


def lookup_tables(
    occupied: NDArray[np.bool_], resolution: float, sigma_hit: float, coarse_factor: int
) -> tuple[Float32Grid, Float32Grid]:
    """Olson's lookup table pair for a wall mask (nav layout).

    Returns (fine, coarse), each (H, W) float32: ``fine = exp(-d^2 / 2 sigma_hit^2)`` with
    ``d`` the distance in metres to the nearest occupied cell, and
    ``coarse[r, c] = max(fine[r:r+k, c:c+k])`` (k = ``coarse_factor``), an upper bound of
    every fine value in the block that starts at (r, c).
    """
    src = np.where(occupied, 0, 255).astype(np.uint8)
    dist = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_5)
    # exp() through a 256-entry table of distances in 1/_LUT_STEPS cells (saturating at
    # 255 / _LUT_STEPS cells, where the Gaussian is below 1e-13 for any sigma_hit <= 4 cells).
    index = cv2.convertScaleAbs(dist, alpha=_LUT_STEPS)
    steps = np.arange(256, dtype=np.float64) / _LUT_STEPS * resolution
    table = np.exp(-0.5 * (steps / sigma_hit) ** 2).astype(np.float32)
    fine = np.asarray(cv2.LUT(index, table), dtype=np.float32)
    k = int(coarse_factor)
    if k == 1:
        return fine, fine
    coarse = cv2.dilate(
        fine,
        np.ones((k, k), np.uint8),
        anchor=(0, 0),
        borderType=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    return fine, np.asarray(coarse, dtype=np.float32)


# --------------------------------------------------------------------------------------
# The SLAM of one robot
# --------------------------------------------------------------------------------------
class Slam:
    """One robot's SLAM in its own frame (its pose at the first update).

    >>> import numpy as np
    >>> slam = Slam(SlamConfig(matching=False))
    >>> angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    >>> slam.update(Pose2D(5.0, 1.0, 0.3), np.full(360, 2.0), angles, max_range=5.6)
    Pose2D(x=0.0, y=0.0, theta=0.0)
    >>> slam.update(Pose2D(5.0, 2.0, 0.3), np.full(360, 2.0), angles, max_range=5.6).y > 0
    True
    """

    def __init__(self, config: SlamConfig | None = None) -> None:
        self.config = config if config is not None else SlamConfig()
        res = self.config.resolution
        side = int(math.ceil(2 * _GROW_MARGIN_M / res))
        self._log_odds: Float32Grid = np.zeros((side, side), np.float32)
        self._mark = np.zeros((side, side), np.uint8)
        #: Map-frame (x, y) of the lower-left corner of cell (0, 0); the grid never rotates.
        self._corner = np.array([-side * res / 2, -side * res / 2])
        self._pose: Pose2D | None = None
        #: Pose of the last scan fused into the map (matching and mapping).
        self._key: Pose2D | None = None
        self._coasted = 0
        self._last_odom: Pose2D | None = None
        self._first_odom: Pose2D | None = None
        self._poses: list[Pose2D] = []
        self._odom_poses: list[Pose2D] = []
        self._matched = 0
        self._rejected = 0
        self._skipped = 0
        self._score_sum = 0.0

    # -- results ---------------------------------------------------------------------------
    @property
    def pose(self) -> Pose2D:
        """Latest SLAM pose of the base in the SLAM frame (identity before any update)."""
        return self._pose if self._pose is not None else Pose2D()

    @property
    def trajectory(self) -> FloatArray:
        """(N, 3) SLAM poses (x m, y m, theta rad) of every update, SLAM frame."""
        return np.array([p.as_array() for p in self._poses]).reshape(-1, 3)

    @property
    def odometry_trajectory(self) -> FloatArray:
        """(N, 3) odometry poses of every update, re-expressed relative to the first one."""
        return np.array([p.as_array() for p in self._odom_poses]).reshape(-1, 3)

    @property
    def stats(self) -> SlamStats:
        n = self._matched
        return SlamStats(
            updates=len(self._poses),
            matched=n,
            rejected=self._rejected,
            skipped=self._skipped,
            coasted=self._coasted,
            mean_score=self._score_sum / n if n else 0.0,
        )

    @property
    def log_odds(self) -> Float32Grid:
        """The whole (grown) log-odds grid, nav layout; a copy. See :meth:`log_odds_origin`."""
        return self._log_odds.copy()

    def log_odds_origin(self) -> Pose2D:
        """SLAM-frame pose of the lower-left corner of :attr:`log_odds`' cell (0, 0)."""
        return Pose2D(float(self._corner[0]), float(self._corner[1]), 0.0)

    def _known_window(self) -> tuple[slice, slice, Pose2D]:
        known = self._log_odds != 0
        rows = np.flatnonzero(known.any(axis=1))
        cols = np.flatnonzero(known.any(axis=0))
        res = self.config.resolution
        if rows.size == 0:
            return slice(0, 1), slice(0, 1), self.log_odds_origin()
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        origin = Pose2D(float(self._corner[0] + c0 * res), float(self._corner[1] + r0 * res), 0.0)
        return slice(r0, r1), slice(c0, c1), origin

    def grid(self) -> OccupancyGrid:
        """The map, thresholded (100 / 0 / -1), cropped to the observed cells, SLAM frame."""
        rows, cols, origin = self._known_window()
        lo = self._log_odds[rows, cols]
        data = np.full(lo.shape, UNKNOWN, np.int8)
        data[lo > self.config.occupied_above] = OCCUPIED
        data[lo < self.config.free_below] = FREE
        return OccupancyGrid(data, self.config.resolution, origin)

    def probabilities(self) -> ProbabilityGrid:
        """Occupancy probabilities ``1 - 1 / (1 + exp(l))``, same frame as :meth:`grid`."""
        rows, cols, origin = self._known_window()
        lo = self._log_odds[rows, cols].astype(np.float64)
        return ProbabilityGrid(1.0 - 1.0 / (1.0 + np.exp(lo)), self.config.resolution, origin)

    # -- the update ------------------------------------------------------------------------
    def update(
        self, odom: Pose2D, ranges: FloatArray, angles: FloatArray, *, max_range: float
    ) -> Pose2D:
        """Fuse one scan; return the SLAM pose of the base.

        Parameters
        ----------
        odom : the robot's odometry pose of its base at the scan (any fixed odometry frame;
            only increments between updates are used).
        ranges : (B,) metres along each beam from the laser. ``inf`` or ``> max_range``: no
            return (clears up to ``max_clear_range``); NaN or ``<= 0``: ignored.
        angles : (B,) radians of each beam in the laser frame (CCW, 0 = laser +x).
        max_range : the sensor's range limit, metres.

        Returns
        -------
        Pose2D, the base pose in the SLAM frame (the first update returns the identity).
        """
        cfg = self.config
        r = np.asarray(ranges, dtype=np.float64).ravel()
        a = np.asarray(angles, dtype=np.float64).ravel()
        if r.shape != a.shape:
            raise ValueError(f"ranges {r.shape} and angles {a.shape} differ in shape")
        if not (math.isfinite(max_range) and max_range > 0):
            raise ValueError(f"max_range must be a positive number, got {max_range}")
        if not np.all(np.isfinite(a)):
            raise ValueError("beam angles must be finite")

        if self._pose is None or self._last_odom is None or self._first_odom is None:
            self._first_odom = odom
            prior = Pose2D()
        else:
            prior = compose(self._pose, relative(self._last_odom, odom))
        self._last_odom = odom

        with np.errstate(invalid="ignore"):
            hit = np.isfinite(r) & (r > 0) & (r <= max_range)
            miss = ~hit & ~np.isnan(r) & (r > max_range)
        hit_pts = np.column_stack((r[hit] * np.cos(a[hit]), r[hit] * np.sin(a[hit])))
        hit_base = apply(cfg.laser_pose, hit_pts)

        pose = prior
        if self._key is not None and (cfg.min_travel > 0 or cfg.min_turn > 0):
            moved = relative(self._key, prior)
            if math.hypot(moved.x, moved.y) < cfg.min_travel and abs(moved.theta) < cfg.min_turn:
                # Too little motion since the last fused scan: dead-reckon, keep the map.
                self._coasted += 1
                self._pose = pose
                self._poses.append(pose)
                self._odom_poses.append(relative(self._first_odom, odom))
                return pose
        if not cfg.matching or self._pose is None:
            pass
        elif hit_base.shape[0] < cfg.min_match_points:
            self._skipped += 1
        else:
            match = self._match(prior, hit_base, max_range)
            if match is None:
                self._skipped += 1
            elif match.mean < cfg.min_match_score:
                self._rejected += 1
            else:
                pose = match.pose
                self._matched += 1
                self._score_sum += match.mean

        self._integrate(pose, r, a, hit, miss)
        self._key = pose
        self._pose = pose
        self._poses.append(pose)
        self._odom_poses.append(relative(self._first_odom, odom))
        return pose

    # -- internals -------------------------------------------------------------------------
    def _match(self, prior: Pose2D, points: FloatArray, max_range: float) -> _Match | None:
        cfg = self.config
        res = cfg.resolution
        k = cfg.coarse_factor
        reach = float(np.max(np.hypot(points[:, 0], points[:, 1])))
        half = int(math.ceil((reach + cfg.search_xy) / res)) + k + 2
        pr, pc = self._cell_of(prior.x, prior.y)
        r0, c0 = pr - half, pc - half
        size = 2 * half + 1
        occupied = np.zeros((size, size), np.bool_)
        h, w = self._log_odds.shape
        sr0, sr1 = max(r0, 0), min(r0 + size, h)
        sc0, sc1 = max(c0, 0), min(c0 + size, w)
        if sr0 >= sr1 or sc0 >= sc1:
            return None
        occupied[sr0 - r0 : sr1 - r0, sc0 - c0 : sc1 - c0] = (
            self._log_odds[sr0:sr1, sc0:sc1] > cfg.match_occupied_above
        )
        if not occupied.any():
            return None
        fine, coarse = lookup_tables(occupied, res, cfg.sigma_hit, k)
        # Table-cell frame: col, row of the crop; points in cells.
        cx0 = self._corner[0] + c0 * res
        cy0 = self._corner[1] + r0 * res
        prior_cells = np.array([(prior.x - cx0) / res, (prior.y - cy0) / res, prior.theta])
        pts_cells = np.ascontiguousarray(points / res)
        theta_step = cfg.theta_step if cfg.theta_step is not None else res / max(reach, res)
        n_theta = int(math.ceil(cfg.search_theta / theta_step))
        n_xy = int(math.ceil(cfg.search_xy / res))
        inv_2sxy2 = 0.5 * (res / cfg.prior_sigma_xy) ** 2
        inv_2st2 = 0.5 / cfg.prior_sigma_theta**2
        j, i, dl, _score, _mean = _match_kernel(
            fine, coarse, pts_cells, prior_cells, n_theta, theta_step, n_xy, k,
            inv_2sxy2, inv_2st2,
        )  # fmt: skip
        start = np.array([prior_cells[0] + i, prior_cells[1] + dl, prior.theta + j * theta_step])
        x, y, t, mean = _refine_kernel(
            fine,
            pts_cells,
            start,
            prior_cells,
            0.5,
            0.5 * theta_step,
            cfg.refine_levels,
            inv_2sxy2,
            inv_2st2,
        )
        return _Match(Pose2D(cx0 + x * res, cy0 + y * res, wrap_angle(t)), mean)

    def _cell_of(self, x: float, y: float) -> tuple[int, int]:
        res = self.config.resolution
        return (
            int(math.floor((y - self._corner[1]) / res)),
            int(math.floor((x - self._corner[0]) / res)),
        )

    def _integrate(
        self,
        pose: Pose2D,
        r: FloatArray,
        a: FloatArray,
        hit: NDArray[np.bool_],
        miss: NDArray[np.bool_],
    ) -> None:
        cfg = self.config
        use = hit | miss
        dist = np.where(hit, r, cfg.max_clear_range)[use]
        ang = a[use]
        sensor = compose(pose, cfg.laser_pose)
        ends = apply(sensor, np.column_stack((dist * np.cos(ang), dist * np.sin(ang))))
        self._grow(np.vstack((ends, [[sensor.x, sensor.y]])))
        res = cfg.resolution
        start_rc = np.array(
            [(sensor.y - self._corner[1]) / res, (sensor.x - self._corner[0]) / res]
        )
        end_rc = np.column_stack(
            ((ends[:, 1] - self._corner[1]) / res, (ends[:, 0] - self._corner[0]) / res)
        )
        _integrate_kernel(
            self._log_odds, self._mark, start_rc, end_rc, np.ascontiguousarray(hit[use]),
            cfg.l_free, cfg.l_occ, cfg.l_min, cfg.l_max,
        )  # fmt: skip

    def _grow(self, points: FloatArray) -> None:
        """Enlarge the grid (by at least ``_GROW_MARGIN_M`` a side) to contain ``points``."""
        res = self.config.resolution
        h, w = self._log_odds.shape
        cols = np.floor((points[:, 0] - self._corner[0]) / res)
        rows = np.floor((points[:, 1] - self._corner[1]) / res)
        margin = int(math.ceil(_GROW_MARGIN_M / res))
        lo_r, hi_r = int(rows.min()), int(rows.max())
        lo_c, hi_c = int(cols.min()), int(cols.max())
        add_bottom = margin - lo_r if lo_r < 1 else 0
        add_top = hi_r - h + 1 + margin if hi_r > h - 2 else 0
        add_left = margin - lo_c if lo_c < 1 else 0
        add_right = hi_c - w + 1 + margin if hi_c > w - 2 else 0
        if not (add_bottom or add_top or add_left or add_right):
            return
        grown = np.zeros((h + add_bottom + add_top, w + add_left + add_right), np.float32)
        grown[add_bottom : add_bottom + h, add_left : add_left + w] = self._log_odds
        self._log_odds = grown
        self._mark = np.zeros_like(grown, dtype=np.uint8)
        self._corner = self._corner - np.array([add_left * res, add_bottom * res])
