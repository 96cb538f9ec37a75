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
from collabslam.geometry import Pose2D, apply, compose, invert, relative, wrap_angle
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid, euclidean_distance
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
    theta_reach : the rotation step is one cell of arc at ``min(longest beam, theta_reach)``
        (long beams would otherwise ask for hundreds of angles; the polish refines further).

    Degeneracy (Olson 2009's covariance of the response surface)
    ---------------------------------------------------------------
    response_temperature : the match covariance weights every pose of the search window by
        ``exp((s - s_best) / T)`` (``s`` = mean table value), in units of the mean table
        value; smaller is sharper.
    match_points_ref : a match of ``n`` < this many returns has its response temperature
        raised by ``match_points_ref / n`` (its score, a mean, is weaker evidence), so a
        scan with few returns in range constrains the pose less, in the front end and in
        the loop search.
    fuse_odometry : a matched scan of fewer than ``match_points_ref`` returns gets the
        match and the odometry prediction combined by their information (odometry model
        below) as its pose; otherwise, or with False, the pose is the match's (but the
        prediction's along degenerate directions). Fusing every match cost ACES with 5 %
        drift 0.10 -> 0.15 m ATE; fusing the weak ones holds an open hall to odometry.
    fuse_points : matches of fewer returns than this are fused with the prediction (see
        ``fuse_odometry``); None means ``match_points_ref``, 0 never fuses.
    match_gate_chi2 : a match whose Mahalanobis distance from the odometry prediction,
        under the match's own covariance plus the odometry step's (its non-degenerate
        directions only), exceeds this is not believed: the pose keeps the prediction and
        the edge carries the odometry only (with loop closure on, the match is first
        tried as a snap onto older map parts, see ``snap_chi2``). None: no gate.
    joint_points : matches of fewer returns than this (default 100; 0: never) get the joint
        (x, y, theta) covariance of their whole response volume instead of the two slices
        through the best pose (Olson 2009's response surface in all three dimensions): with
        a few far walls a small rotation can be traded for a shift, the slices call both
        sharp, the volume does not, so the pose and the graph lean on odometry there.
    degenerate_sigma_xy, degenerate_sigma_theta : a direction of the match (an eigenvector
        of its x-y covariance, or the rotation) whose standard deviation exceeds this is
        *degenerate* (a corridor along its axis, a round hall in rotation): the pose keeps
        the odometry prediction's component along it and the edge carries no scan
        information in it.
    odom_sigma_xy : odometry's position standard deviation per square-root metre moved.
    odom_sigma_theta : heading standard deviation per square-root radian turned.
    odom_sigma_theta_per_m : heading standard deviation per square-root metre moved.
    odom_sigma_floor_xy, odom_sigma_floor_theta : floors of those (a standing robot).

    Pose graph and loop closure
    ---------------------------
    loop_closure : False keeps the pose graph without loop edges (never optimised).
    loop_every : metres of travel between loop-closure searches.
    loop_min_path : nodes at least this much path behind the current one are candidates.
    loop_radius : candidates lie within this distance of the current pose estimate.
    loop_min_nodes : fewer candidates than this: no search.
    loop_chains : candidates are split into chains of consecutive nodes; this many chains,
        oldest first, are tried (each against its own nodes' returns).
    loop_search_xy, loop_search_xy_max, loop_drift_xy : the search window's half-width,
        ``loop_search_xy + loop_drift_xy * (path since the last closure)``, capped (the
        pose uncertainty grows with the path driven since the map was last pinned down).
    loop_search_theta, loop_search_theta_max, loop_drift_theta : the same for rotation
        (rad, rad / m).
    loop_min_score : mean table value a loop match must reach (strong response).
    loop_max_chi2 : consistency check: after optimising with the new edge, its chi^2 and
        the rise of every other edge's chi^2 must stay below this (chi^2, 3 dof, 99.9 %).
    loop_max_total_chi2 : ... and the rise of the *total* chi^2 (the new edge's included)
        must stay below this: a wrong closure spread thinly over a long chain raises no
        single edge much, but the sum is its Mahalanobis distance under the graph.
    loop_quiet_chi2 : a loop edge whose chi^2 at the current poses is below this agrees
        with the estimate already: it is added without optimising.
    loop_max_sigma_xy, loop_max_sigma_theta : a loop match must be this well constrained
        in every direction (standard deviations of its response surface).
    loop_coarse_factor : block size of the loop search's low-resolution table.
    loop_max_points : scan points used by the loop search (evenly thinned).
    loop_reach : only returns this close to the robot are used by the loop search (keeps
        its table small with long-range sensors).
    loop_facing : the loop search matches only against old returns whose surface faces
        the current laser (normals from neighbouring returns): a wall seen from its other
        side is a parallel line a wall's thickness away and would match sharply, wrongly.
    loop_degenerate : True keeps a loop match free along one x-y direction only (a
        corridor), with no information along it (the pose keeps the estimate's component
        there); False (default) rejects it. On: more closures (Intel 96 -> 129 a run, over
        5 ms a scan) and worse shared maps (seed_meeting 0.03/0.09 -> 0.11/0.17 m).
    normal_max_gap : neighbouring returns farther apart than this are not the same
        surface (the normal is then the direction back to the laser).
    snap_chi2 : a front-end match this far (Mahalanobis, under the odometry covariance)
        from the prediction snapped onto older map parts: it is tried as a loop closure
        first (the sequential edge then carries the odometry only).
    submap_nodes : ``K``; 0 (default) matches every scan against the whole grid. ``K > 0``
        matches it against a *local submap* instead (Cartographer-style): the map drawn
        from recent nodes only, two overlapping submaps of ``2 K`` nodes, a new one started
        every ``K`` nodes, the scan matched against the older (between ``K`` and ``2 K``
        nodes), so the sequential edge is a local constraint that cannot snap onto old,
        differently drifted map parts. The loop search (the *global* constraints) then
        draws its candidates from finished submaps only, one block of ``2 K`` nodes a
        chain. The grid (:meth:`Slam.grid`, navigation) stays the global map.
    rebuild_shift, rebuild_now, rebuild_every : after an optimisation that moved a node
        more than ``rebuild_shift`` cells (rotation counted at 5 m) the grid is stale: it
        is rebuilt from the node poses at once if the current node moved more than
        ``rebuild_now`` cells, else after ``rebuild_every`` metres of travel or at the
        next :meth:`Slam.grid` / :meth:`Slam.probabilities` call, whichever is first.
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
    theta_reach: float = 5.0
    response_temperature: float = 0.02
    match_points_ref: int = 150
    fuse_odometry: bool = True
    fuse_points: int | None = None
    match_gate_chi2: float | None = None
    joint_points: int = 100
    degenerate_sigma_xy: float = 0.08
    degenerate_sigma_theta: float = 0.05
    odom_sigma_xy: float = 0.1
    odom_sigma_theta: float = 0.1
    odom_sigma_theta_per_m: float = 0.05
    odom_sigma_floor_xy: float = 0.01
    odom_sigma_floor_theta: float = 0.005
    loop_closure: bool = True
    loop_every: float = 2.0
    loop_min_path: float = 10.0
    loop_radius: float = 4.0
    loop_min_nodes: int = 3
    loop_chains: int = 2
    loop_search_xy: float = 0.5
    loop_search_xy_max: float = 2.0
    loop_drift_xy: float = 0.02
    loop_search_theta: float = 0.15
    loop_search_theta_max: float = 0.4
    loop_drift_theta: float = 0.002
    loop_min_score: float = 0.5
    loop_max_chi2: float = 16.3
    loop_max_total_chi2: float = 16.3
    loop_quiet_chi2: float = 3.0
    loop_max_sigma_xy: float = 0.04
    loop_max_sigma_theta: float = 0.02
    loop_coarse_factor: int = 8
    loop_max_points: int = 200
    loop_reach: float = 15.0
    loop_facing: bool = True
    loop_degenerate: bool = False
    normal_max_gap: float = 0.3
    snap_chi2: float = 25.0
    rebuild_shift: float = 0.5
    rebuild_now: float = 3.0
    rebuild_every: float = 5.0
    submap_nodes: int = 0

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
        if self.coarse_factor < 1 or self.loop_coarse_factor < 1:
            raise ValueError("SlamConfig.coarse_factor and loop_coarse_factor must be >= 1")
        more = {
            "theta_reach": self.theta_reach,
            "response_temperature": self.response_temperature,
            "degenerate_sigma_xy": self.degenerate_sigma_xy,
            "degenerate_sigma_theta": self.degenerate_sigma_theta,
            "odom_sigma_floor_xy": self.odom_sigma_floor_xy,
            "odom_sigma_floor_theta": self.odom_sigma_floor_theta,
            "loop_every": self.loop_every,
            "loop_chains": self.loop_chains,
            "loop_radius": self.loop_radius,
            "loop_search_xy": self.loop_search_xy,
            "loop_search_theta": self.loop_search_theta,
            "loop_max_chi2": self.loop_max_chi2,
            "snap_chi2": self.snap_chi2,
            "rebuild_every": self.rebuild_every,
        }
        for key, value in more.items():
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SlamConfig.{key} must be a positive number, got {value}")
        if self.loop_search_xy_max < self.loop_search_xy:
            raise ValueError("SlamConfig.loop_search_xy_max must be >= loop_search_xy")
        if self.loop_search_theta_max < self.loop_search_theta:
            raise ValueError("SlamConfig.loop_search_theta_max must be >= loop_search_theta")
        if self.joint_points < 0:
            raise ValueError(f"SlamConfig.joint_points must be >= 0, got {self.joint_points}")
        if self.fuse_points is not None and self.fuse_points < 0:
            raise ValueError(f"SlamConfig.fuse_points must be >= 0, got {self.fuse_points}")
        if self.match_gate_chi2 is not None and not (
            math.isfinite(self.match_gate_chi2) and self.match_gate_chi2 > 0
        ):
            raise ValueError(
                f"SlamConfig.match_gate_chi2 must be a positive number, got {self.match_gate_chi2}"
            )
        if self.submap_nodes < 0:
            raise ValueError(f"SlamConfig.submap_nodes must be >= 0, got {self.submap_nodes}")
        if self.sigma_hit / self.resolution > 7.0:
            raise ValueError("SlamConfig.sigma_hit must be at most 7 cells")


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
    #: Matches with a degenerate direction (kept the odometry along it).
    degenerate: int = 0
    #: Pose-graph nodes (fused scans).
    nodes: int = 0
    loop_attempts: int = 0
    loop_closures: int = 0
    loop_rejected: int = 0
    #: Grid rebuilds from optimised poses.
    rebuilds: int = 0
    #: Matches refused by ``match_gate_chi2`` (too far from the odometry prediction).
    gated: int = 0

    def to_json(self) -> dict[str, float | int]:
        return {
            "updates": self.updates,
            "matched": self.matched,
            "rejected": self.rejected,
            "skipped": self.skipped,
            "coasted": self.coasted,
            "mean_score": self.mean_score,
            "degenerate": self.degenerate,
            "nodes": self.nodes,
            "loop_attempts": self.loop_attempts,
            "loop_closures": self.loop_closures,
            "loop_rejected": self.loop_rejected,
            "rebuilds": self.rebuilds,
            "gated": self.gated,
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
    _integrate_cells(log_odds, mark, start_rc, end_rc, is_hit, l_free, l_occ, l_min, l_max)


@numba.njit(cache=True, nogil=True)
def _integrate_cells(
    log_odds: Float32Grid,
    mark: NDArray[np.uint8],
    start_rc: FloatArray,
    end_rc: FloatArray,
    is_hit: NDArray[np.bool_],
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64], int]:
    """:func:`_integrate_kernel` that also returns the touched cells (rows, cols, count)."""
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
    return touched_r, touched_c, count


@numba.njit(cache=True, nogil=True)
def _integrate_many(
    log_odds: Float32Grid,
    mark: NDArray[np.uint8],
    starts: FloatArray,
    ends: FloatArray,
    is_hit: NDArray[np.bool_],
    bounds: NDArray[np.int64],
    l_free: float,
    l_occ: float,
    l_min: float,
    l_max: float,
) -> None:
    """Many scans in order: scan ``s`` has the sensor at ``starts[s]`` and the beam ends
    ``ends[bounds[s]:bounds[s + 1]]`` (continuous row, col), as :func:`_integrate_kernel`."""
    for scan in range(starts.shape[0]):
        a = bounds[scan]
        b = bounds[scan + 1]
        _integrate_cells(
            log_odds, mark, starts[scan], ends[a:b], is_hit[a:b], l_free, l_occ, l_min, l_max
        )


@numba.njit(cache=True, nogil=True)
def _refresh_tables(
    log_odds: Float32Grid,
    occ: NDArray[np.uint8],
    fine: Float32Grid,
    coarse: Float32Grid,
    touched_r: NDArray[np.int64],
    touched_c: NDArray[np.int64],
    count: int,
    threshold: float,
    off_r: NDArray[np.int64],
    off_c: NDArray[np.int64],
    off_w: NDArray[np.float32],
    k: int,
    dirty: NDArray[np.uint8],
) -> None:
    """Keep the global lookup tables equal to :func:`lookup_tables` of ``log_odds >
    threshold`` after a scan changed the touched cells.

    ``fine[c] = max over walls w within the offsets of off_w(w - c)`` and ``coarse[r, c] =
    max(fine[r:r+k, c:c+k])``. A new wall only raises values around it (max in place); a
    removed wall makes its neighbourhood recomputed from the walls left. ``dirty`` is
    all-zero scratch of the grid's shape and is left all-zero.
    """
    h, w = fine.shape
    n_off = off_r.shape[0]
    n_removed = 0
    for t in range(count):
        r = touched_r[t]
        c = touched_c[t]
        if occ[r, c] == 1 and not log_odds[r, c] > threshold:
            n_removed += 1
    lost_r = np.empty(n_removed * n_off, np.int64)
    lost_c = np.empty(n_removed * n_off, np.int64)
    n_lost = 0
    for t in range(count):
        r = touched_r[t]
        c = touched_c[t]
        wall = 1 if log_odds[r, c] > threshold else 0
        if wall == occ[r, c]:
            continue
        occ[r, c] = wall
        for o in range(n_off):
            rr = r + off_r[o]
            cc = c + off_c[o]
            if not (0 <= rr < h and 0 <= cc < w):
                continue
            if wall == 1:
                v = off_w[o]
                if v > fine[rr, cc]:
                    fine[rr, cc] = v
                    for a in range(k):
                        for b in range(k):
                            ra = rr - a
                            cb = cc - b
                            if ra >= 0 and cb >= 0 and coarse[ra, cb] < v:
                                coarse[ra, cb] = v
            elif fine[rr, cc] <= off_w[o] and dirty[rr, cc] == 0:
                # only cells whose value may have come from this wall are recomputed
                dirty[rr, cc] = 1
                lost_r[n_lost] = rr
                lost_c[n_lost] = cc
                n_lost += 1
    blocks_r = np.empty(n_lost * k * k, np.int64)
    blocks_c = np.empty(n_lost * k * k, np.int64)
    n_blocks = 0
    for t in range(n_lost):
        r = lost_r[t]
        c = lost_c[t]
        best = np.float32(0.0)
        for o in range(n_off):
            rr = r - off_r[o]
            cc = c - off_c[o]
            if 0 <= rr < h and 0 <= cc < w and occ[rr, cc] == 1 and off_w[o] > best:
                best = off_w[o]
        if best < fine[r, c]:
            fine[r, c] = best
            for a in range(k):
                for b in range(k):
                    ra = r - a
                    cb = c - b
                    if ra >= 0 and cb >= 0 and dirty[ra, cb] & 2 == 0:
                        dirty[ra, cb] |= 2
                        blocks_r[n_blocks] = ra
                        blocks_c[n_blocks] = cb
                        n_blocks += 1
    for t in range(n_lost):
        dirty[lost_r[t], lost_c[t]] &= 2
    for t in range(n_blocks):
        ra = blocks_r[t]
        cb = blocks_c[t]
        dirty[ra, cb] = 0
        best = np.float32(0.0)
        for i in range(ra, min(ra + k, h)):
            for j in range(cb, min(cb + k, w)):
                if fine[i, j] > best:
                    best = fine[i, j]
        coarse[ra, cb] = best


@numba.njit(cache=True, nogil=True)
def _add_shifts(
    fine: Float32Grid,
    points: FloatArray,
    x: float,
    y: float,
    ct: float,
    st: float,
    n_xy: int,
    out: FloatArray,
) -> None:
    """Add to ``out[l + n_xy, i + n_xy]`` the table values (nearest cell) of the points
    rotated by (``ct``, ``st``), placed at (``x``, ``y``) and shifted by whole cells
    (i, l), ``|i|, |l| <= n_xy`` (cells off the table count nothing): one rotation's
    x-y slice of the response, summed over points in order."""
    h, w = fine.shape
    for p in range(points.shape[0]):
        c0 = int(math.floor(x + ct * points[p, 0] - st * points[p, 1]))
        r0 = int(math.floor(y + st * points[p, 0] + ct * points[p, 1]))
        for l in range(-n_xy, n_xy + 1):  # noqa: E741
            r = r0 + l
            if not 0 <= r < h:
                continue
            for i in range(-n_xy, n_xy + 1):
                c = c0 + i
                if 0 <= c < w:
                    out[l + n_xy, i + n_xy] += fine[r, c]


@numba.njit(cache=True, nogil=True)
def _response_kernel(
    fine: Float32Grid,
    points: FloatArray,
    pose: FloatArray,
    n_xy: int,
    n_theta: int,
    theta_step: float,
) -> tuple[FloatArray, FloatArray]:
    """The response surface around a match: mean table values (nearest cell) for whole-cell
    shifts (i, l), |i|, |l| <= n_xy, at the match's rotation ((2 n_xy + 1)^2, indexed
    [l + n_xy, i + n_xy]: row shift then column shift), and for rotations j theta_step,
    |j| <= n_theta, at its position ((2 n_theta + 1,)). Units as :func:`_match_kernel`."""
    h, w = fine.shape
    n = points.shape[0]
    side = 2 * n_xy + 1
    xy = np.zeros((side, side))
    ct = math.cos(pose[2])
    st = math.sin(pose[2])
    _add_shifts(fine, points, pose[0], pose[1], ct, st, n_xy, xy)
    rot = np.zeros(2 * n_theta + 1)
    for j in range(-n_theta, n_theta + 1):
        th = pose[2] + j * theta_step
        ct = math.cos(th)
        st = math.sin(th)
        s = 0.0
        for p in range(n):
            c = int(math.floor(pose[0] + ct * points[p, 0] - st * points[p, 1]))
            r = int(math.floor(pose[1] + st * points[p, 0] + ct * points[p, 1]))
            if 0 <= r < h and 0 <= c < w:
                s += fine[r, c]
        rot[j + n_theta] = s
    return xy / n, rot / n


@numba.njit(cache=True, nogil=True)
def _response3_kernel(
    fine: Float32Grid,
    points: FloatArray,
    pose: FloatArray,
    n_xy: int,
    n_theta: int,
    theta_step: float,
) -> FloatArray:
    """The whole (x, y, theta) response volume around a match: mean table values (nearest
    cell) for every rotation ``j theta_step``, ``|j| <= n_theta``, and whole-cell shift
    ``(i, l)``, ``|i|, |l| <= n_xy``; indexed ``[j + n_theta, l + n_xy, i + n_xy]``. Units
    as :func:`_match_kernel`. Unlike :func:`_response_kernel`'s two slices it shows how a
    rotation can be traded for a shift (a few far walls), so its covariance is joint."""
    n = points.shape[0]
    side = 2 * n_xy + 1
    out = np.zeros((2 * n_theta + 1, side, side))
    for j in range(-n_theta, n_theta + 1):
        th = pose[2] + j * theta_step
        ct = math.cos(th)
        st = math.sin(th)
        _add_shifts(fine, points, pose[0], pose[1], ct, st, n_xy, out[j + n_theta])
    return out / n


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
    # Per rotation, each point's coarse row for every row block and column for every
    # column block (-1: off the table), computed once instead of per (row, column) block.
    rows_b = np.empty((n_b, n), np.int64)
    cols_b = np.empty((n_b, n), np.int64)
    for jj in range(n_t):
        dth = (jj - n_theta) * theta_step
        prior_t = dth * dth * inv_2st2
        for bb in range(n_b):
            o = -n_xy + bb * k
            for p in range(n):
                # A block hanging over the low edge is bounded by the edge cell's block.
                r = max(cv[jj, p] + o, 0) if cv[jj, p] + o > -k else -1
                c = max(cu[jj, p] + o, 0) if cu[jj, p] + o > -k else -1
                rows_b[bb, p] = r if r < h else -1
                cols_b[bb, p] = c if c < w else -1
        for bi in range(n_b):
            i0 = -n_xy + bi * k
            i_near = 0 if i0 <= 0 <= i0 + k - 1 else min(abs(i0), abs(i0 + k - 1))
            for bl in range(n_b):
                l0 = -n_xy + bl * k
                l_near = 0 if l0 <= 0 <= l0 + k - 1 else min(abs(l0), abs(l0 + k - 1))
                s = 0.0
                for p in range(n):
                    r = rows_b[bl, p]
                    c = cols_b[bi, p]
                    if r >= 0 and c >= 0:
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
    # Per rotation, the cell (c0, r0) and weights of every point for each of the three x
    # and y shifts are computed once, not once per (x, y) candidate: the same expressions
    # in the same order, so the same values (tests/core/slam compare with the plain loop).
    c0s = np.empty((3, n), np.int64)
    r0s = np.empty((3, n), np.int64)
    fus = np.empty((3, n))
    fvs = np.empty((3, n))
    for _level in range(levels):
        best = -1.0
        bx, by, bt = x, y, t
        for dt in (-step_theta, 0.0, step_theta):
            th = t + dt
            ct = math.cos(th)
            st = math.sin(th)
            for q in range(3):
                d = (q - 1) * step_xy if q != 1 else 0.0
                xd = x + d
                yd = y + d
                for p in range(n):
                    # Cell centres sit at +0.5: shift so floor() picks the lower-left centre.
                    u = xd + ct * points[p, 0] - st * points[p, 1] - 0.5
                    v = yd + st * points[p, 0] + ct * points[p, 1] - 0.5
                    cu = int(math.floor(u))
                    rv = int(math.floor(v))
                    c0s[q, p] = cu
                    r0s[q, p] = rv
                    fus[q, p] = u - cu
                    fvs[q, p] = v - rv
            for qx in range(3):
                dx = (qx - 1) * step_xy if qx != 1 else 0.0
                for qy in range(3):
                    dy = (qy - 1) * step_xy if qy != 1 else 0.0
                    s = 0.0
                    for p in range(n):
                        c0 = c0s[qx, p]
                        r0 = r0s[qy, p]
                        if 0 <= r0 < h - 1 and 0 <= c0 < w - 1:
                            fu = fus[qx, p]
                            fv = fvs[qy, p]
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
    """A correlative match: pose, mean table value, and the (3, 3) covariance of its
    response surface (x, y in metres of the map frame, theta)."""

    pose: Pose2D
    mean: float
    covariance: FloatArray


def response_covariance(
    xy_scores: FloatArray,
    theta_scores: FloatArray,
    resolution: float,
    theta_step: float,
    temperature: float,
) -> FloatArray:
    """(3, 3) covariance of a match from its response surface (Olson 2009, section IV-B).

    Every pose of the window gets the weight ``exp((s - s_best) / temperature)``; the
    covariance is the weighted second moment about the weighted mean, for x-y over the
    translation slice and for theta over the rotation profile, plus a floor of half a
    cell (half a step) squared for the discretisation. A flat response along a corridor
    gives a variance near that of a uniform window along it; a sharp peak gives the floor.

    xy_scores : (2n+1, 2n+1) indexed [row shift, column shift]; theta_scores : (2m+1,).
    """
    n = (xy_scores.shape[0] - 1) // 2
    m = (theta_scores.shape[0] - 1) // 2
    wxy = np.exp((xy_scores - xy_scores.max()) / temperature)
    dy, dx = np.mgrid[-n : n + 1, -n : n + 1].astype(np.float64) * resolution
    total = wxy.sum()
    mx, my = (wxy * dx).sum() / total, (wxy * dy).sum() / total
    cxx = (wxy * (dx - mx) ** 2).sum() / total
    cyy = (wxy * (dy - my) ** 2).sum() / total
    cxy = (wxy * (dx - mx) * (dy - my)).sum() / total
    wt = np.exp((theta_scores - theta_scores.max()) / temperature)
    dt = np.arange(-m, m + 1, dtype=np.float64) * theta_step
    mt = (wt * dt).sum() / wt.sum()
    ctt = (wt * (dt - mt) ** 2).sum() / wt.sum()
    floor_xy = (0.5 * resolution) ** 2
    floor_t = (0.5 * theta_step) ** 2
    return np.array(
        [[cxx + floor_xy, cxy, 0.0], [cxy, cyy + floor_xy, 0.0], [0.0, 0.0, ctt + floor_t]]
    )


def joint_response_covariance(
    scores: FloatArray, resolution: float, theta_step: float, temperature: float
) -> FloatArray:
    """(3, 3) joint covariance (x, y, theta) of a match from its whole response volume
    (:func:`_response3_kernel`, indexed [theta, row shift, column shift]): every pose of
    the window weighted by ``exp((s - s_best) / temperature)``, the weighted second moment
    about the weighted mean, plus the same discretisation floors as
    :func:`response_covariance`. Its x-y and theta blocks are *marginal* variances (the
    two slices of :func:`response_covariance` give conditional ones, smaller whenever a
    rotation can be traded for a shift), and the cross terms say which combination the
    scan leaves loose."""
    m = (scores.shape[0] - 1) // 2
    n = (scores.shape[1] - 1) // 2
    wgt = np.exp((scores - scores.max()) / temperature)
    dt, dy, dx = np.mgrid[-m : m + 1, -n : n + 1, -n : n + 1].astype(np.float64)
    dt *= theta_step
    dx *= resolution
    dy *= resolution
    total = wgt.sum()
    d = np.stack([dx.ravel(), dy.ravel(), dt.ravel()])
    w = wgt.ravel() / total
    mean = d @ w
    c = d - mean[:, None]
    cov = (c * w) @ c.T
    cov[0, 0] += (0.5 * resolution) ** 2
    cov[1, 1] += (0.5 * resolution) ** 2
    cov[2, 2] += (0.5 * theta_step) ** 2
    return np.asarray(0.5 * (cov + cov.T))


def split_information(
    covariance: FloatArray, sigma_xy: float, sigma_theta: float
) -> tuple[FloatArray, FloatArray, bool]:
    """Information matrix of a match with its degenerate directions removed.

    Returns (information (3, 3), degenerate directions (3, D) as unit column vectors in
    (x, y, theta), whether any is degenerate). An x-y eigen-direction with standard
    deviation above ``sigma_xy``, or the rotation above ``sigma_theta``, carries no
    information (the rank drops to 2 in a straight corridor).
    """
    vals, vecs = np.linalg.eigh(covariance[:2, :2])
    info = np.zeros((3, 3))
    flat: list[FloatArray] = []
    for val, vec in zip(vals, vecs.T, strict=True):
        v3 = np.array([vec[0], vec[1], 0.0])
        if math.sqrt(max(val, 0.0)) > sigma_xy:
            flat.append(v3)
        else:
            info += np.outer(v3, v3) / val
    theta_flat = math.sqrt(covariance[2, 2]) > sigma_theta
    if theta_flat:
        flat.append(np.array([0.0, 0.0, 1.0]))
    else:
        info[2, 2] = 1.0 / covariance[2, 2]
    directions = np.array(flat).T.reshape(3, len(flat))
    if np.any(covariance[:2, 2] != 0.0):
        # A joint covariance (x-y and theta correlated): the information is the inverse of
        # the covariance restricted to the directions that are not degenerate.
        proj = np.eye(3) - directions @ directions.T
        vals3, vecs3 = np.linalg.eigh(proj @ covariance @ proj)
        # the D degenerate directions are the D smallest eigenvalues (zeros) of the
        # projected covariance (eigh sorts ascending): keep the other 3 - D
        v = vecs3[:, len(flat) :]
        info = np.asarray(v @ np.diag(1.0 / vals3[len(flat) :]) @ v.T)
        info = 0.5 * (info + info.T)
    return info, directions, bool(flat)


def _mahalanobis_sum(
    matched: Pose2D, prior: Pose2D, info_match: FloatArray, info_odom: FloatArray
) -> float:
    """Squared Mahalanobis distance of ``matched - prior`` under the sum of the two
    covariances, ``d' I_m (I_m + I_o)^-1 I_o d`` (defined for a singular ``I_m``: its
    degenerate directions count nothing)."""
    d = np.array(
        [matched.x - prior.x, matched.y - prior.y, wrap_angle(matched.theta - prior.theta)]
    )
    w = info_match @ np.linalg.solve(info_match + info_odom, info_odom)
    return float(d @ (0.5 * (w + w.T)) @ d)


def _rotate_information(info: FloatArray, theta: float) -> FloatArray:
    """Information of a map-frame error re-expressed in a frame rotated by ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(r.T @ info @ r, dtype=np.float64)


def _rotate_covariance(cov: FloatArray, theta: float) -> FloatArray:
    """An (x, y, theta) covariance expressed in a frame rotated by ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(r @ cov @ r.T, dtype=np.float64)


@dataclass(slots=True)
class _Node:
    """One fused scan: beam ends in the base frame (float32), which of them are returns,
    the returns' surface normals (base frame, unit, facing the laser; float32, one per
    return), the odometry pose, and the path length driven up to it."""

    ends: NDArray[np.float32]
    hit: NDArray[np.bool_]
    odom: Pose2D
    path: float
    normals: NDArray[np.float32] = field(default_factory=lambda: np.zeros((0, 2), np.float32))


class _Submap:
    """A local map of the nodes from ``first`` on (``SlamConfig.submap_nodes``): its own
    log odds and lookup tables, in the global grid's cell layout (same corner, grown
    with it), in its own *drawing frame*: the nodes' poses as they were inserted. An
    optimisation moves the nodes, not the submap: the submap's frame in the map follows
    its newest node (``last``, drawn at ``drawn_last``), so matching against it stays a
    local constraint, as Cartographer's local SLAM. Only the submap matched against keeps
    its tables current (``tables``); the newer one gets them when it becomes the matched
    one."""

    __slots__ = ("first", "tables", "last", "drawn_last", "log_odds", "occ", "fine", "coarse")

    def __init__(self, first: int, shape: tuple[int, int]) -> None:
        self.first = first
        self.tables = False
        self.last = -1
        self.drawn_last: Pose2D | None = None
        self.log_odds: Float32Grid = np.zeros(shape, np.float32)
        self.occ: NDArray[np.uint8] = np.zeros(shape, np.uint8)
        self.fine: Float32Grid = np.zeros(shape, np.float32)
        self.coarse: Float32Grid = np.zeros(shape, np.float32)


def surface_normals(points: FloatArray, sensor: FloatArray, *, max_gap: float) -> FloatArray:
    """Unit normals of a scan's returns (in beam order), each facing the sensor.

    The normal of return ``i`` is perpendicular to ``p[i+1] - p[i-1]`` (a one-sided
    difference at the ends) when its neighbours lie within ``max_gap`` of it (the same
    surface); otherwise, or when the scan has fewer than 3 returns, it is the direction
    back to the sensor. ``points`` (N, 2), ``sensor`` (2,) in the same frame; returns (N, 2).

    >>> wall = np.column_stack((np.full(5, 2.0), np.linspace(-0.2, 0.2, 5)))
    >>> surface_normals(wall, np.array([0.0, 1.0]), max_gap=0.3).round(3)[2].tolist()
    [-1.0, 0.0]
    """
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    out = np.empty_like(p)
    sx, sy = (float(v) for v in np.asarray(sensor, dtype=np.float64).ravel()[:2])
    _normals_kernel(p, sx, sy, float(max_gap), out)
    return out


@numba.njit(cache=True, nogil=True)
def _normals_kernel(p: FloatArray, sx: float, sy: float, max_gap: float, out: FloatArray) -> None:
    """:func:`surface_normals` per return, the same operations as its array form (kept in
    tests/core/slam as the reference; finite points)."""
    n = p.shape[0]
    for i in range(n):
        bx = sx - p[i, 0]
        by = sy - p[i, 1]
        d = math.hypot(bx, by)
        d = d if d > 1e-12 else 1e-12
        bx /= d
        by /= d
        out[i, 0] = bx
        out[i, 1] = by
        if n < 3:
            continue
        j_n = i + 1 if i + 1 < n else n - 1
        j_p = i - 1 if i > 0 else 0
        near_n = math.hypot(p[j_n, 0] - p[i, 0], p[j_n, 1] - p[i, 1]) <= max_gap
        near_p = math.hypot(p[i, 0] - p[j_p, 0], p[i, 1] - p[j_p, 1]) <= max_gap
        a = j_n if near_n else i
        b = j_p if near_p else i
        tx = p[a, 0] - p[b, 0]
        ty = p[a, 1] - p[b, 1]
        length = math.hypot(tx, ty)
        if not ((near_n or near_p) and length > 1e-9):
            continue
        scale = length if length > 1e-12 else 1e-12
        nx = -ty / scale
        ny = tx / scale
        if nx * bx + ny * by < 0:
            nx *= -1.0
            ny *= -1.0
        out[i, 0] = nx
        out[i, 1] = ny


def _distance_table(resolution: float, sigma_hit: float) -> tuple[int, Float32Grid]:
    """(R, table): the truncation radius in cells and ``exp(-d^2 / 2 sigma^2)`` for
    distances ``d`` in 1/_LUT_STEPS cells (256 entries, 0 beyond R cells)."""
    radius = min(int(math.ceil(4.0 * sigma_hit / resolution)), 255 // _LUT_STEPS - 1)
    steps = np.arange(256, dtype=np.float64) / _LUT_STEPS * resolution
    table = np.exp(-0.5 * (steps / sigma_hit) ** 2)
    table[np.arange(256) > radius * _LUT_STEPS] = 0.0
    return radius, table.astype(np.float32)


def table_offsets(
    resolution: float, sigma_hit: float
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float32]]:
    """Cell offsets (dr, dc) within the table's radius and their table values, the stencil
    of the incremental update (same rounding as :func:`lookup_tables`)."""
    radius, table = _distance_table(resolution, sigma_hit)
    dr, dc = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    index = np.rint(np.hypot(dr, dc).astype(np.float32) * _LUT_STEPS).astype(np.int64)
    keep = index <= radius * _LUT_STEPS
    return dr[keep].astype(np.int64), dc[keep].astype(np.int64), table[index[keep]]


def lookup_tables(
    occupied: NDArray[np.bool_],
    resolution: float,
    sigma_hit: float,
    coarse_factor: int,
    *,
    exact: bool = True,
) -> tuple[Float32Grid, Float32Grid]:
    """Olson's lookup table pair for a wall mask (nav layout).

    Returns (fine, coarse), each (H, W) float32: ``fine = exp(-d^2 / 2 sigma_hit^2)`` with
    ``d`` the (exact Euclidean) distance to the nearest occupied cell, rounded to
    1/_LUT_STEPS cell, and 0 beyond ``ceil(4 sigma_hit)`` (where it is below 3.4e-4);
    ``coarse[r, c] = max(fine[r:r+k, c:c+k])`` (k = ``coarse_factor``), an upper bound of
    every fine value in the block that starts at (r, c). Only the bounding box of the walls
    (plus the radius) is computed. ``exact=False`` uses OpenCV's 5 x 5 chamfer distance
    (faster; not equal to the incremental update's values).
    """
    radius, table = _distance_table(resolution, sigma_hit)
    fine = np.zeros(occupied.shape, np.float32)
    rows = np.flatnonzero(occupied.any(axis=1))
    if rows.size:
        cols = np.flatnonzero(occupied.any(axis=0))
        h, w = occupied.shape
        r0, r1 = max(rows[0] - radius, 0), min(rows[-1] + radius + 1, h)
        c0, c1 = max(cols[0] - radius, 0), min(cols[-1] + radius + 1, w)
        src = np.where(occupied[r0:r1, c0:c1], 0, 255).astype(np.uint8)
        dist = (
            euclidean_distance(src)
            if exact
            else cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_5)
        )
        index = cv2.convertScaleAbs(dist, alpha=_LUT_STEPS)
        fine[r0:r1, c0:c1] = cv2.LUT(index, table).reshape(r1 - r0, c1 - c0)
    return fine, coarse_table(fine, coarse_factor)


def coarse_table(fine: Float32Grid, k: int) -> Float32Grid:
    """``max(fine[r:r+k, c:c+k])`` for every cell (0 outside the grid)."""
    if k == 1:
        return fine.copy()
    coarse = cv2.dilate(
        fine,
        np.ones((k, k), np.uint8),
        anchor=(0, 0),
        borderType=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    return np.asarray(coarse, dtype=np.float32)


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
        from collabslam.slam.posegraph import PoseGraph

        self.config = config if config is not None else SlamConfig()
        cfg = self.config
        res = cfg.resolution
        side = int(math.ceil(2 * _GROW_MARGIN_M / res))
        self._log_odds: Float32Grid = np.zeros((side, side), np.float32)
        self._mark = np.zeros((side, side), np.uint8)
        #: Global lookup tables of the walls (log odds > match_occupied_above), kept current.
        self._occ = np.zeros((side, side), np.uint8)
        self._fine: Float32Grid = np.zeros((side, side), np.float32)
        self._coarse: Float32Grid = np.zeros((side, side), np.float32)
        self._offsets = table_offsets(res, cfg.sigma_hit)
        #: Map-frame (x, y) of the lower-left corner of cell (0, 0); the grid never rotates.
        self._corner = np.array([-side * res / 2, -side * res / 2])
        self._pose: Pose2D | None = None
        self._last_odom: Pose2D | None = None
        self._first_odom: Pose2D | None = None
        self._graph = PoseGraph()
        self._nodes: list[_Node] = []
        #: Per update: (node index, pose relative to that node) -> trajectory after optimising.
        self._records: list[tuple[int, Pose2D]] = []
        self._odom_poses: list[Pose2D] = []
        self._path = 0.0
        self._next_loop = cfg.loop_every
        self._pinned_path = 0.0  # path length at the last accepted closure
        self._coasted = 0
        self._matched = 0
        self._rejected = 0
        self._skipped = 0
        self._degenerate = 0
        self._score_sum = 0.0
        self._loop_attempts = 0
        self._loop_closures = 0
        self._loop_rejected = 0
        self._rebuilds = 0
        self._map_changes = 0
        self._gated = 0
        #: Why loop searches found nothing: reason -> count (see :attr:`loop_rejections`).
        self._loop_why: dict[str, int] = {}
        #: Path length at which a stale grid (poses moved by an optimisation) is redrawn.
        self._stale_until: float | None = None
        #: Active local submaps, oldest first (the front end matches against the first).
        self._submaps: list[_Submap] = []
        if cfg.submap_nodes > 0:
            # nothing in the update reads the grid then: it is drawn when first read (from
            # every node) and kept current from then on
            self._stale_until = math.inf

    # -- results ---------------------------------------------------------------------------
    @property
    def pose(self) -> Pose2D:
        """Latest SLAM pose of the base in the SLAM frame (identity before any update)."""
        return self._pose if self._pose is not None else Pose2D()

    @property
    def trajectory(self) -> FloatArray:
        """(N, 3) SLAM poses (x m, y m, theta rad) of every update, SLAM frame: each is
        its node's *current* (optimised) pose composed with the dead-reckoned offset."""
        if not self._records:
            return np.zeros((0, 3))
        nodes = self._graph.poses
        idx = np.array([i for i, _ in self._records])
        off = np.array([p.as_array() for _, p in self._records])
        base = nodes[idx]
        c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
        out = np.column_stack(
            (
                base[:, 0] + c * off[:, 0] - s * off[:, 1],
                base[:, 1] + s * off[:, 0] + c * off[:, 1],
                np.remainder(base[:, 2] + off[:, 2] + math.pi, 2 * math.pi) - math.pi,
            )
        )
        return out

    @property
    def odometry_trajectory(self) -> FloatArray:
        """(N, 3) odometry poses of every update, re-expressed relative to the first one."""
        return np.array([p.as_array() for p in self._odom_poses]).reshape(-1, 3)

    @property
    def node_poses(self) -> FloatArray:
        """(K, 3) pose-graph node poses (one per fused scan), SLAM frame; a copy."""
        return self._graph.poses.copy()

    @property
    def stats(self) -> SlamStats:
        n = self._matched
        return SlamStats(
            updates=len(self._records),
            matched=n,
            rejected=self._rejected,
            skipped=self._skipped,
            coasted=self._coasted,
            mean_score=self._score_sum / n if n else 0.0,
            degenerate=self._degenerate,
            nodes=len(self._nodes),
            loop_attempts=self._loop_attempts,
            loop_closures=self._loop_closures,
            loop_rejected=self._loop_rejected,
            rebuilds=self._rebuilds,
            gated=self._gated,
        )

    @property
    def loop_rejections(self) -> dict[str, int]:
        """Why loop-closure candidates were refused, reason -> count (a copy): ``points``
        (too few scan or table points), ``score`` (response below ``loop_min_score``),
        ``edge`` (best pose on the search window's edge), ``sigma`` (not well constrained
        in some direction), ``chi2`` (inconsistent with the graph). One search may refuse
        several chains."""
        return dict(self._loop_why)

    def _why(self, reason: str) -> None:
        self._loop_why[reason] = self._loop_why.get(reason, 0) + 1

    @property
    def map_version(self) -> int:
        """A number that changes whenever the map may have changed (a scan drawn, the grid
        rebuilt; also a rebuild that :meth:`grid` runs itself): two :meth:`grid` calls
        with the same number in between give equal maps, so a caller may keep the first."""
        return self._map_changes

    @property
    def log_odds(self) -> Float32Grid:
        """The whole (grown) log-odds grid, nav layout; a copy. See :meth:`log_odds_origin`."""
        if self._stale_until is not None:
            self._rebuild()
        return self._log_odds.copy()

    def log_odds_origin(self) -> Pose2D:
        """SLAM-frame pose of the lower-left corner of :attr:`log_odds`' cell (0, 0)."""
        if self._stale_until is not None:
            self._rebuild()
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
        if self._stale_until is not None:
            self._rebuild()
        rows, cols, origin = self._known_window()
        lo = self._log_odds[rows, cols]
        data = np.full(lo.shape, UNKNOWN, np.int8)
        data[lo > self.config.occupied_above] = OCCUPIED
        data[lo < self.config.free_below] = FREE
        return OccupancyGrid(data, self.config.resolution, origin)

    def probabilities(self) -> ProbabilityGrid:
        """Occupancy probabilities ``1 - 1 / (1 + exp(l))``, same frame as :meth:`grid`."""
        if self._stale_until is not None:
            self._rebuild()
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
        max_range : the largest range used as a return, metres (the sensor's limit, or a
            smaller usable range: longer readings count as no return).

        Returns
        -------
        Pose2D, the base pose in the SLAM frame (the first update returns the identity).
        After a loop closure the returned pose is the optimised one.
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
        self._odom_poses.append(relative(self._first_odom, odom))

        if self._nodes and (cfg.min_travel > 0 or cfg.min_turn > 0):
            key = Pose2D(*self._graph.poses[-1])
            moved = relative(key, prior)
            if math.hypot(moved.x, moved.y) < cfg.min_travel and abs(moved.theta) < cfg.min_turn:
                # Too little motion since the last fused scan: dead-reckon, keep the map.
                self._coasted += 1
                self._pose = prior
                self._records.append((len(self._nodes) - 1, moved))
                return prior

        with np.errstate(invalid="ignore"):
            hit = np.isfinite(r) & (r > 0) & (r <= max_range)
            miss = ~hit & ~np.isnan(r) & (r > max_range)
        use = hit | miss
        dist = np.where(hit, r, cfg.max_clear_range)[use]
        ang = a[use]
        ends = apply(cfg.laser_pose, np.column_stack((dist * np.cos(ang), dist * np.sin(ang))))
        is_hit = np.ascontiguousarray(hit[use])
        hit_base = ends[is_hit]

        pose = prior
        raw = prior
        info: FloatArray | None = None
        gated = False
        if not cfg.matching or not self._nodes:
            pass
        elif hit_base.shape[0] < cfg.min_match_points:
            self._skipped += 1
        else:
            if self._submaps:
                local = self._submaps[0]
                frame = self._frame(local)
                match = self._match(
                    compose(invert(frame), prior), hit_base, local.fine, local.coarse
                )
                if match is not None:
                    match = _Match(
                        compose(frame, match.pose),
                        match.mean,
                        _rotate_covariance(match.covariance, frame.theta),
                    )
            else:
                match = self._match(prior, hit_base, self._fine, self._coarse)
            if match is None:
                self._skipped += 1
            elif match.mean < cfg.min_match_score:
                self._rejected += 1
            else:
                info, flat, degenerate = split_information(
                    match.covariance, cfg.degenerate_sigma_xy, cfg.degenerate_sigma_theta
                )
                pose = match.pose
                if degenerate:
                    # Along a degenerate direction the scan says nothing: keep the prediction.
                    self._degenerate += 1
                    d = np.array([pose.x - prior.x, pose.y - prior.y,
                                  wrap_angle(pose.theta - prior.theta)])  # fmt: skip
                    d -= flat @ (flat.T @ d)
                    pose = Pose2D(prior.x + d[0], prior.y + d[1], wrap_angle(prior.theta + d[2]))
                raw = pose
                gate = cfg.match_gate_chi2
                fuse_points = cfg.match_points_ref if cfg.fuse_points is None else cfg.fuse_points
                fuse = cfg.fuse_odometry and hit_base.shape[0] < fuse_points
                # the odometry's information only where the gate or the fusion reads it
                info_odom = (
                    self._odometry_information_map(odom) if fuse or gate is not None else None
                )
                if (
                    gate is not None
                    and info_odom is not None
                    and _mahalanobis_sum(pose, prior, info, info_odom) > gate
                ):
                    # The match disagrees with the odometry by more than both claim to
                    # be uncertain: do not let it move the pose (a snap is tried later).
                    self._gated += 1
                    pose, info, gated = prior, None, True
                else:
                    if fuse and info_odom is not None:
                        pose = self._fuse(prior, pose, info, info_odom)
                    self._matched += 1
                    self._score_sum += match.mean

        if cfg.submap_nodes > 0:
            self._roll_submaps(len(self._nodes))
        self._integrate(pose, ends, is_hit)
        if self._nodes:
            prev = self._nodes[-1]
            step = relative(prev.odom, odom)
            self._path += math.hypot(step.x, step.y)
        laser = np.array([cfg.laser_pose.x, cfg.laser_pose.y])
        normals = surface_normals(hit_base, laser, max_gap=cfg.normal_max_gap).astype(np.float32)
        node = _Node(ends.astype(np.float32), is_hit, odom, self._path, normals)
        self._nodes.append(node)
        k = self._graph.add_node(pose.as_array())
        self._pose = pose
        if k > 0:
            self._link(k, prior, pose, info, raw, gated=gated)
        if self._stale_until is not None and self._path >= self._stale_until:
            self._rebuild()
        self._records.append((len(self._nodes) - 1, Pose2D()))
        return self.pose

    def _temperature(self, n_points: int) -> float:
        """Response temperature of a match of ``n_points`` returns: the score is a *mean*,
        so with fewer than ``match_points_ref`` returns the same score difference is weaker
        evidence (the log likelihood is a sum): the temperature grows as ``ref / n``."""
        cfg = self.config
        return cfg.response_temperature * max(1.0, cfg.match_points_ref / max(n_points, 1))

    # -- pose graph ------------------------------------------------------------------------
    def _odometry_information(self, step: Pose2D) -> FloatArray:
        cfg = self.config
        d = math.hypot(step.x, step.y)
        var_xy = cfg.odom_sigma_xy**2 * d + cfg.odom_sigma_floor_xy**2
        var_t = (
            cfg.odom_sigma_theta**2 * abs(step.theta)
            + cfg.odom_sigma_theta_per_m**2 * d
            + cfg.odom_sigma_floor_theta**2
        )
        return np.diag([1.0 / var_xy, 1.0 / var_xy, 1.0 / var_t])

    def _odometry_information_map(self, odom: Pose2D) -> FloatArray:
        """Information of the odometry step since the last node, in the map frame."""
        prev = self._nodes[-1]
        node_theta = float(self._graph.poses[len(self._nodes) - 1, 2])
        return _rotate_information(
            self._odometry_information(relative(prev.odom, odom)), -node_theta
        )

    def _fuse(
        self, prior: Pose2D, matched: Pose2D, info: FloatArray, info_odom: FloatArray
    ) -> Pose2D:
        """The pose of a matched scan: the match and the odometry prediction combined by
        their information (map frame), ``prior + (I_m + I_o)^-1 I_m (matched - prior)``, so
        a weak match (few returns, a flat response) moves the pose little."""
        d = np.array(
            [matched.x - prior.x, matched.y - prior.y, wrap_angle(matched.theta - prior.theta)]
        )
        f = np.linalg.solve(info + info_odom, info @ d)
        return Pose2D(prior.x + f[0], prior.y + f[1], wrap_angle(prior.theta + f[2]))

    def _link(
        self, k: int, prior: Pose2D, pose: Pose2D, info: FloatArray | None, raw: Pose2D,
        *, gated: bool = False,
    ) -> None:  # fmt: skip
        """Edges from node k-1 to node k; loop-closure searches when due. ``raw`` is the
        match before it was combined with the prediction (the snap test uses it);
        ``gated``: the match was refused by the gate (tried as a snap first)."""
        cfg = self.config
        graph = self._graph
        prev_pose = Pose2D(*graph.poses[k - 1])
        step = relative(self._nodes[k - 1].odom, self._nodes[k].odom)
        info_odom = self._odometry_information(step)
        if info is None:
            graph.add_edge(k - 1, k, step.as_array(), info_odom)
            if gated and cfg.loop_closure and self._close_loop(k, snap=True):
                return
        else:
            z = relative(prev_pose, pose).as_array()
            local = _rotate_information(info, prev_pose.theta) + info_odom
            d = np.array([raw.x - prior.x, raw.y - prior.y, wrap_angle(raw.theta - prior.theta)])
            world_odom = _rotate_information(info_odom, -prev_pose.theta)
            snapped = float(d @ world_odom @ d) > cfg.snap_chi2
            if snapped and cfg.loop_closure:
                # The match jumped onto older map parts: try it as a loop closure, with the
                # sequential edge carrying the odometry only.
                graph.add_edge(k - 1, k, step.as_array(), info_odom)
                if self._close_loop(k, snap=True):
                    return
                graph.remove_last_edge()
            graph.add_edge(k - 1, k, z, local)
        if cfg.loop_closure and cfg.matching and self._path >= self._next_loop:
            self._next_loop = self._path + cfg.loop_every
            self._close_loop(k, snap=False)

    def _close_loop(self, k: int, *, snap: bool) -> bool:
        """Search node k's scan against older nodes' returns near it; add the edge and
        optimise if the match is strong, well constrained and consistent. True if kept."""
        cfg = self.config
        graph = self._graph
        poses = graph.poses
        here = poses[k]
        path = np.array([n.path for n in self._nodes])
        old = np.flatnonzero(path <= path[k] - cfg.loop_min_path)
        if self._submaps:
            # global constraints only against finished submaps (no active submap's node)
            old = old[old < self._submaps[0].first]
        if old.size:
            near = np.hypot(poses[old, 0] - here[0], poses[old, 1] - here[1]) <= cfg.loop_radius
            old = old[near]
        if old.size < cfg.loop_min_nodes:
            return False
        self._loop_attempts += 1
        since = path[k] - self._pinned_path
        if snap:
            win_xy, win_t = cfg.search_xy, cfg.search_theta
        else:
            win_xy = min(cfg.loop_search_xy + cfg.loop_drift_xy * since, cfg.loop_search_xy_max)
            win_t = min(
                cfg.loop_search_theta + cfg.loop_drift_theta * since, cfg.loop_search_theta_max
            )
        node = self._nodes[k]
        pts = node.ends[node.hit].astype(np.float64)
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= cfg.loop_reach]
        if pts.shape[0] < cfg.min_match_points:
            self._why("points")
            return False
        if pts.shape[0] > cfg.loop_max_points:
            pts = pts[:: int(math.ceil(pts.shape[0] / cfg.loop_max_points))]
        # Candidate chains (runs of consecutive old nodes), oldest first: a place seen
        # early, before the drift the closure is to remove, anchors best.
        if cfg.submap_nodes > 0:
            # one chain per finished submap (blocks of 2 K nodes) with a node near here:
            # all its finished nodes, so the table is the whole submap, not a sliver
            block = 2 * cfg.submap_nodes
            end = self._submaps[0].first if self._submaps else k
            chains = [
                np.arange(b * block, min((b + 1) * block, end), dtype=np.int64)
                for b in np.unique(old // block)
            ]
            chains = [c for c in chains if c.size >= cfg.loop_min_nodes]
        else:
            splits = np.flatnonzero(np.diff(old) > 3) + 1
            chains = [c for c in np.split(old, splits) if c.size >= cfg.loop_min_nodes]
        for chain in chains[: cfg.loop_chains]:
            found = self._match_chain(here, chain, pts, win_xy, win_t)
            if found is not None and self._add_loop(k, chain, *found):
                return True
        self._loop_rejected += 1
        return False

    def _match_chain(
        self, here: FloatArray, old: NDArray[np.int64], pts: FloatArray, win_xy: float,
        win_t: float,
    ) -> tuple[Pose2D, FloatArray] | None:  # fmt: skip
        """Match base-frame points against the returns of nodes ``old`` around ``here``;
        (map-frame pose, information) of a strong, well-constrained match, else None."""
        cfg = self.config
        res = cfg.resolution
        poses = self._graph.poses
        reach = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
        kf = cfg.loop_coarse_factor
        half = int(math.ceil((reach + win_xy) / res)) + kf + 2
        size = 2 * half + 1
        cx0, cy0 = here[0] - half * res, here[1] - half * res
        walls = [apply(Pose2D(*poses[i]), self._nodes[i].ends[self._nodes[i].hit]) for i in old]
        world = np.vstack(walls)
        if cfg.loop_facing:
            # Only surfaces that face the current laser: a wall seen from its other side
            # (a room next to the old corridor) is the same line a wall's thickness away,
            # and matches sharply, wrongly.
            normals = np.vstack(
                [apply(Pose2D(0.0, 0.0, poses[i, 2]), self._nodes[i].normals) for i in old]
            )
            laser = compose(Pose2D(*here), cfg.laser_pose)
            sx, sy = laser.x, laser.y
            facing = normals[:, 0] * (sx - world[:, 0]) + normals[:, 1] * (sy - world[:, 1]) > 0
        else:
            facing = np.ones(world.shape[0], np.bool_)
        cols = np.floor((world[:, 0] - cx0) / res).astype(np.int64)
        rows = np.floor((world[:, 1] - cy0) / res).astype(np.int64)
        inside = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
        if np.count_nonzero(inside & facing) < cfg.min_match_points:
            self._why("points")
            return None
        # A cell is a wall of the table if most of its returns face the laser (a few noisy
        # normals on a back face must not draw that face as a whole line).
        flat = rows[inside] * size + cols[inside]
        votes = np.bincount(
            flat, weights=np.where(facing[inside], 1.0, -1.0), minlength=size * size
        )
        occupied = (votes > 0).reshape(size, size)
        fine, coarse = lookup_tables(occupied, res, cfg.sigma_hit, kf, exact=False)
        prior_cells = np.array([(here[0] - cx0) / res, (here[1] - cy0) / res, here[2]])
        pts_cells = np.ascontiguousarray(pts / res)
        theta_step = res / min(max(reach, res), cfg.theta_reach)
        n_theta = int(math.ceil(win_t / theta_step))
        n_xy = int(math.ceil(win_xy / res))
        j, i, dl, _score, _mean = _match_kernel(
            fine, coarse, pts_cells, prior_cells, n_theta, theta_step, n_xy, kf, 0.0, 0.0
        )
        start = np.array([prior_cells[0] + i, prior_cells[1] + dl, here[2] + j * theta_step])
        x, y, t, mean = _refine_kernel(
            fine, pts_cells, start, prior_cells, 0.5, 0.5 * theta_step, cfg.refine_levels,
            0.0, 0.0,
        )  # fmt: skip
        at_edge = abs(i) >= n_xy or abs(dl) >= n_xy or abs(j) >= n_theta
        if mean < cfg.loop_min_score or at_edge:
            self._why("score" if mean < cfg.loop_min_score else "edge")
            return None
        n_cov = max(int(math.ceil(cfg.search_xy / res)), 2)
        xy_s, t_s = _response_kernel(
            fine, pts_cells, np.array([x, y, t]), n_cov,
            int(math.ceil(cfg.search_theta / theta_step)), theta_step,
        )  # fmt: skip
        cov = response_covariance(xy_s, t_s, res, theta_step, self._temperature(pts.shape[0]))
        info, flat, degenerate = split_information(
            cov, cfg.loop_max_sigma_xy, cfg.loop_max_sigma_theta
        )
        matched = Pose2D(cx0 + x * res, cy0 + y * res, wrap_angle(t))
        if degenerate:
            # A corridor: the closure may still pin the pose across it and in rotation
            # (the drift that matters there); along it the estimate stays.
            if not cfg.loop_degenerate or flat.shape[1] > 1 or abs(flat[2, 0]) > 0.5:
                self._why("sigma")
                return None
            d = np.array([matched.x - here[0], matched.y - here[1],
                          wrap_angle(matched.theta - here[2])])  # fmt: skip
            d -= flat @ (flat.T @ d)
            matched = Pose2D(here[0] + d[0], here[1] + d[1], wrap_angle(here[2] + d[2]))
        return matched, info

    def _add_loop(self, k: int, old: NDArray[np.int64], matched: Pose2D, info: FloatArray) -> bool:
        """Add the loop edge from the old node nearest to ``matched``; optimise; keep it if
        the graph absorbs it consistently (see ``loop_max_chi2``)."""
        cfg = self.config
        res = cfg.resolution
        graph = self._graph
        poses = graph.poses
        path_k = self._nodes[k].path
        nearest = old[np.argmin(np.hypot(poses[old, 0] - matched.x, poses[old, 1] - matched.y))]
        anchor = Pose2D(*poses[nearest])
        z = relative(anchor, matched).as_array()
        saved = poses.copy()
        chi_before = graph.edge_chi2()
        graph.add_edge(int(nearest), k, z, _rotate_information(info, anchor.theta))
        if float(graph.edge_chi2()[-1]) <= cfg.loop_quiet_chi2:
            self._loop_closures += 1  # agrees with the estimate: nothing to optimise
            self._pinned_path = path_k
            return True
        graph.optimise(iterations=10, tolerance=1e-4)
        chi_after = graph.edge_chi2()
        rise = chi_after[:-1] - chi_before
        total = float(chi_after.sum() - chi_before.sum())
        if (
            chi_after[-1] > cfg.loop_max_chi2
            or (rise.size and rise.max() > cfg.loop_max_chi2)
            or total > cfg.loop_max_total_chi2
        ):
            graph.set_poses(saved)
            graph.remove_last_edge()
            self._why("chi2")
            return False
        self._loop_closures += 1
        self._pinned_path = path_k
        moved = graph.poses
        shift = np.hypot(moved[:, 0] - saved[:, 0], moved[:, 1] - saved[:, 1])
        turn = np.abs(np.remainder(moved[:, 2] - saved[:, 2] + math.pi, 2 * math.pi) - math.pi)
        self._pose = Pose2D(*moved[k])
        moved_cells = (shift + 5.0 * turn) / res
        if self._submaps:
            # the front end matches against submaps: the grid is only read by its users,
            # so it is redrawn when next read (mapping into a stale grid is skipped)
            if float(moved_cells.max()) > cfg.rebuild_shift:
                self._stale_until = math.inf
        elif moved_cells[k] > cfg.rebuild_now:
            self._rebuild()
        elif float(moved_cells.max()) > cfg.rebuild_shift and self._stale_until is None:
            self._stale_until = self._path + cfg.rebuild_every
        return True

    def _rebuild(self) -> None:
        """Re-draw the grid from every node's scan at its optimised pose."""
        cfg = self.config
        self._stale_until = None
        if not self._nodes:
            return
        self._rebuilds += 1
        self._map_changes += 1
        poses = self._graph.poses
        counts = np.array([n.ends.shape[0] for n in self._nodes], dtype=np.int64)
        bounds = np.concatenate(([0], np.cumsum(counts)))
        ends = np.vstack([n.ends for n in self._nodes]).astype(np.float64)
        is_hit = np.concatenate([n.hit for n in self._nodes])
        each = np.repeat(poses, counts, axis=0)
        c, s = np.cos(each[:, 2]), np.sin(each[:, 2])
        world = np.column_stack(
            (
                each[:, 0] + c * ends[:, 0] - s * ends[:, 1],
                each[:, 1] + s * ends[:, 0] + c * ends[:, 1],
            )
        )
        lp = cfg.laser_pose
        cp, sp = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        sensors = np.column_stack(
            (poses[:, 0] + cp * lp.x - sp * lp.y, poses[:, 1] + sp * lp.x + cp * lp.y)
        )
        self._grow(np.vstack((world, sensors)))
        self._log_odds[:] = 0.0
        res = cfg.resolution
        corner = self._corner
        _integrate_many(
            self._log_odds, self._mark,
            np.ascontiguousarray((sensors[:, ::-1] - corner[::-1]) / res),
            np.ascontiguousarray((world[:, ::-1] - corner[::-1]) / res),
            np.ascontiguousarray(is_hit), bounds, cfg.l_free, cfg.l_occ, cfg.l_min, cfg.l_max,
        )  # fmt: skip
        if self._submaps:
            return  # the front end matches against a submap: no global tables to redraw
        occupied = self._log_odds > self.config.match_occupied_above
        self._occ = occupied.astype(np.uint8)
        self._fine, self._coarse = lookup_tables(
            occupied, self.config.resolution, self.config.sigma_hit, self.config.coarse_factor
        )

    # -- internals -------------------------------------------------------------------------
    def _match(
        self, prior: Pose2D, points: FloatArray, fine: Float32Grid, coarse: Float32Grid
    ) -> _Match | None:
        """Correlative match of base-frame ``points`` around ``prior`` against the tables
        ``fine`` / ``coarse`` (the global grid's or a submap's, same cell layout)."""
        cfg = self.config
        res = cfg.resolution
        k = cfg.coarse_factor
        reach = float(np.max(np.hypot(points[:, 0], points[:, 1])))
        cx0, cy0 = float(self._corner[0]), float(self._corner[1])
        prior_cells = np.array([(prior.x - cx0) / res, (prior.y - cy0) / res, prior.theta])
        pts_cells = np.ascontiguousarray(points / res)
        theta_step = (
            cfg.theta_step
            if cfg.theta_step is not None
            else res / min(max(reach, res), cfg.theta_reach)
        )
        n_theta = int(math.ceil(cfg.search_theta / theta_step))
        n_xy = int(math.ceil(cfg.search_xy / res))
        inv_2sxy2 = 0.5 * (res / cfg.prior_sigma_xy) ** 2
        inv_2st2 = 0.5 / cfg.prior_sigma_theta**2
        j, i, dl, _score, best_mean = _match_kernel(
            fine, coarse, pts_cells, prior_cells, n_theta, theta_step, n_xy, k,
            inv_2sxy2, inv_2st2,
        )  # fmt: skip
        if best_mean <= 0.0:
            return None  # no wall near the scan
        start = np.array([prior_cells[0] + i, prior_cells[1] + dl, prior.theta + j * theta_step])
        x, y, t, mean = _refine_kernel(
            fine, pts_cells, start, prior_cells, 0.5, 0.5 * theta_step, cfg.refine_levels,
            inv_2sxy2, inv_2st2,
        )  # fmt: skip
        temperature = self._temperature(points.shape[0])
        if points.shape[0] < cfg.joint_points:
            vol = _response3_kernel(fine, pts_cells, np.array([x, y, t]), n_xy, n_theta, theta_step)
            cov = joint_response_covariance(vol, res, theta_step, temperature)
        else:
            xy_s, t_s = _response_kernel(
                fine, pts_cells, np.array([x, y, t]), n_xy, n_theta, theta_step
            )
            cov = response_covariance(xy_s, t_s, res, theta_step, temperature)
        return _Match(Pose2D(cx0 + x * res, cy0 + y * res, wrap_angle(t)), mean, cov)

    def _integrate(
        self, pose: Pose2D, ends: FloatArray, is_hit: NDArray[np.bool_], *, tables: bool = True
    ) -> None:
        """Trace base-frame beam ends from the laser at ``pose``; keep the tables current."""
        self._map_changes += 1
        start_rc, end_rc = self._beam_cells(pose, ends)
        if not (self._submaps and self._stale_until is not None):
            # (a stale grid with submaps on is redrawn from every node when next read; with
            # submaps the front end matches against a submap's tables, not these)
            own = (self._occ, self._fine, self._coarse) if tables and not self._submaps else None
            self._trace(self._log_odds, own, start_rc, end_rc, is_hit)
        k = len(self._nodes)  # the node this scan becomes
        for sub in self._submaps:
            drawn = compose(invert(self._frame(sub)), pose)
            d_start, d_end = self._beam_cells(drawn, ends)
            subs = (sub.occ, sub.fine, sub.coarse) if sub.tables else None
            self._trace(sub.log_odds, subs, d_start, d_end, is_hit)
            sub.last, sub.drawn_last = k, drawn

    def _beam_cells(self, pose: Pose2D, ends: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The laser's position and the beam ends of a scan at ``pose`` (base-frame
        ``ends``) in fractional (row, col) cells of the grid, grown to hold them first."""
        cfg = self.config
        sensor = compose(pose, cfg.laser_pose)
        world = apply(pose, ends)
        self._grow(np.vstack((world, [[sensor.x, sensor.y]])))
        res = cfg.resolution
        start_rc = np.array(
            [(sensor.y - self._corner[1]) / res, (sensor.x - self._corner[0]) / res]
        )
        end_rc = np.column_stack(
            ((world[:, 1] - self._corner[1]) / res, (world[:, 0] - self._corner[0]) / res)
        )
        return start_rc, end_rc

    def _trace(
        self,
        log_odds: Float32Grid,
        tables: tuple[NDArray[np.uint8], Float32Grid, Float32Grid] | None,
        start_rc: FloatArray,
        end_rc: FloatArray,
        is_hit: NDArray[np.bool_],
    ) -> None:
        """Trace the beams into ``log_odds`` (the global grid's or a submap's) and, given
        its (occupied, fine, coarse) ``tables``, re-stamp them where a wall came or went."""
        cfg = self.config
        tr, tc, count = _integrate_cells(
            log_odds, self._mark, start_rc, end_rc, np.ascontiguousarray(is_hit),
            cfg.l_free, cfg.l_occ, cfg.l_min, cfg.l_max,
        )  # fmt: skip
        if tables is None:
            return
        occ, fine, coarse = tables
        off_r, off_c, off_w = self._offsets
        _refresh_tables(
            log_odds, occ, fine, coarse, tr, tc, count,
            cfg.match_occupied_above, off_r, off_c, off_w, cfg.coarse_factor, self._mark,
        )  # fmt: skip

    def _roll_submaps(self, k: int) -> None:
        """Before node ``k`` is inserted: start a submap every ``submap_nodes`` nodes and
        finish (drop) the one that holds ``2 submap_nodes`` nodes."""
        n = self.config.submap_nodes
        if k % n == 0:
            self._submaps = [s for s in self._submaps if s.first > k - 2 * n]
            self._submaps.append(_Submap(k, self._log_odds.shape))
            self._submap_tables(self._submaps[0])

    def _submap_tables(self, sub: _Submap) -> None:
        """Give ``sub`` (now the one matched against) lookup tables of its walls."""
        if sub.tables:
            return
        cfg = self.config
        occupied = sub.log_odds > cfg.match_occupied_above
        sub.occ = occupied.astype(np.uint8)
        sub.fine, sub.coarse = lookup_tables(
            occupied, cfg.resolution, cfg.sigma_hit, cfg.coarse_factor
        )
        sub.tables = True

    def _frame(self, sub: _Submap) -> Pose2D:
        """Map-frame pose of ``sub``'s drawing frame: identity until an optimisation moved
        its newest node, then that node's move."""
        if sub.drawn_last is None:
            return Pose2D()
        return compose(Pose2D(*self._graph.poses[sub.last]), invert(sub.drawn_last))

    def _cell_of(self, x: float, y: float) -> tuple[int, int]:
        res = self.config.resolution
        return (
            int(math.floor((y - self._corner[1]) / res)),
            int(math.floor((x - self._corner[0]) / res)),
        )

    def _grow(self, points: FloatArray) -> None:
        """Enlarge the grid (by at least ``_GROW_MARGIN_M`` a side) to contain ``points``."""
        res = self.config.resolution
        h, w = self._log_odds.shape
        cols = np.floor((points[:, 0] - self._corner[0]) / res)
        rows = np.floor((points[:, 1] - self._corner[1]) / res)
        # long-range sensors grow the grid by a quarter of the scan's extent (fewer copies)
        extent = float(max(np.ptp(points[:, 0]), np.ptp(points[:, 1])))
        margin = int(math.ceil(max(_GROW_MARGIN_M, 0.25 * extent) / res))
        lo_r, hi_r = int(rows.min()), int(rows.max())
        lo_c, hi_c = int(cols.min()), int(cols.max())
        add_bottom = margin - lo_r if lo_r < 1 else 0
        add_top = hi_r - h + 1 + margin if hi_r > h - 2 else 0
        add_left = margin - lo_c if lo_c < 1 else 0
        add_right = hi_c - w + 1 + margin if hi_c > w - 2 else 0
        if not (add_bottom or add_top or add_left or add_right):
            return
        shape = (h + add_bottom + add_top, w + add_left + add_right)
        window = (slice(add_bottom, add_bottom + h), slice(add_left, add_left + w))

        def pad(old: NDArray[np.generic]) -> NDArray[np.generic]:
            grown = np.zeros(shape, old.dtype)
            grown[window] = old
            return grown

        self._log_odds = pad(self._log_odds)  # type: ignore[assignment]
        k = self.config.coarse_factor
        if self.config.submap_nodes == 0:
            self._occ = pad(self._occ)  # type: ignore[assignment]
            self._fine = pad(self._fine)  # type: ignore[assignment]
            # a block reaching over the old low edges now covers real cells: recompute
            self._coarse = coarse_table(self._fine, k)
        for sub in self._submaps:
            sub.log_odds = pad(sub.log_odds)  # type: ignore[assignment]
            if sub.tables:
                sub.occ = pad(sub.occ)  # type: ignore[assignment]
                sub.fine = pad(sub.fine)  # type: ignore[assignment]
                sub.coarse = coarse_table(sub.fine, k)
            else:  # drawn when the submap becomes the matched one
                sub.occ = np.zeros(shape, np.uint8)
                sub.fine = np.zeros(shape, np.float32)
                sub.coarse = np.zeros(shape, np.float32)
        self._mark = np.zeros(shape, np.uint8)
        self._corner = self._corner - np.array([add_left * res, add_bottom * res])
