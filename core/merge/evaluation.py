"""Realistic partial-map pairs for evaluating map merging, and the success metric.

A robot's map is simulated as what its LIDAR sees along a path through a real world map:
beams are cast on the world's blocked cells (occupied or unknown) with
:func:`collabslam.raycast.cast_rays_many`; every cell inside the polygon swept by one scan
(the sensor position and its beam end points) is free, and the cell just behind each end
point is occupied when the world has a wall there. The scan is rasterised in the robot's
own map frame, so a map expressed in a rotated frame is re-drawn from the beams the way a
SLAM mapper draws it, not resampled from the world raster.

Two robots' paths are consecutive stretches of one random tour through the world's free
space (geodesic legs between random goals on a coarse clearance grid, like an exploring
robot's), so their *overlap* is set by how much of the tour they share (a few shifts are
probed, then bisected). Overlap is defined as

    overlap = |known(A) ∩ known(B)| / min(|known(A)|, |known(B)|)

counted in world cells. Each map is then expressed in its own random frame (any rotation,
any offset) with its own YAML origin and random unknown padding, and the case records the
true transform ``T_ab`` (``p_A = R(theta) p_B + t``, metres) between them.

Success metric (issue 3): the RMS displacement of B's occupied cells under the found versus
the true transform, in cells; a merge succeeds when it is at most :data:`SUCCESS_CELLS`.

This is the evaluation protocol of Carpin, "Fast and accurate map merging for multi-robot
systems", Autonomous Robots 25 (2008) (partial maps from one world, known ground-truth
transform), with LIDAR-along-path maps instead of cropped rectangles.

Everything is seeded by the ``rng`` argument and deterministic.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, apply, compose, invert, wrap_angle
from collabslam.grid import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from collabslam.merge.types import Hypothesis
from collabslam.raycast import cast_rays_many

FloatArray = NDArray[np.float64]
BoolGrid = NDArray[np.bool_]

#: The public maps (../shared/maps stems) of the merge's own evaluation, the maps its
#: constants were tuned on; the widened evaluation keeps them on its tuning side.
TUNED_WORLDS = (
    "seed_meeting",
    "seed_lgfloor",
    "aws_warehouse_005",
    "stage_hospital_section",
    "stage_cave",
    "stage_autolab",
    "stage_simple_rooms",
)
#: A merge is a success when B's occupied cells move at most this far (RMS, cells).
SUCCESS_CELLS = 3.0
#: Sub-pixel bits for cv2.fillPoly: scan polygons are drawn to 1/16 of a cell.
_POLY_SHIFT = 4
#: Cells of unknown margin kept around the known area of a partial map.
_MARGIN_CELLS = 2
#: A closed free region (not reaching the grid border) is the world's inside when it has at
#: least this share of the largest region's area; smaller ones are obstacle interiors.
_INSIDE_SHARE = 0.3
#: A measured overlap within this of the target is accepted by the bisection.
OVERLAP_TOLERANCE = 0.04
#: Shifts of robot B's stretch along the tour probed before bisecting.
_SHIFT_PROBES = 9


@dataclass(frozen=True, slots=True)
class LidarConfig:
    """A planar LIDAR. Defaults are the paper's Stage Pioneer (180 degrees, 5.6 m, 500 beams).

    Parameters
    ----------
    fov : field of view, radians, centred on the heading (at most 2 pi).
    max_range : metres; beams hitting nothing closer mark free space up to this range.
    beams : number of beams, evenly spread over ``fov``.
    range_noise : standard deviation of Gaussian range noise, metres (0 = exact).
    """

    fov: float = math.pi
    max_range: float = 5.6
    beams: int = 500
    range_noise: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 < self.fov <= 2.0 * math.pi):
            raise ValueError(f"LIDAR fov must be in (0, 2 pi] rad, got {self.fov}")
        if not (self.max_range > 0.0 and math.isfinite(self.max_range)):
            raise ValueError(f"LIDAR max_range must be positive, got {self.max_range}")
        if self.beams < 2:
            raise ValueError(f"LIDAR needs at least 2 beams, got {self.beams}")
        if self.range_noise < 0.0:
            raise ValueError(f"LIDAR range_noise must be >= 0, got {self.range_noise}")

    def angles(self) -> FloatArray:
        """(beams,) beam angles in radians relative to the heading, CCW."""
        if self.fov >= 2.0 * math.pi - 1e-9:
            return np.linspace(-math.pi, math.pi, self.beams, endpoint=False)
        return np.linspace(-self.fov / 2.0, self.fov / 2.0, self.beams)


@dataclass(frozen=True, slots=True)
class MapperNoise:
    """Localisation error of the robot's mapper: each scan is drawn at its true pose plus
    independent Gaussian noise (``xy`` metres per axis, ``theta`` radians), so walls blur
    the way they do in a real SLAM map. Zero (the default) is a perfect mapper."""

    xy: float = 0.0
    theta: float = 0.0

    def __post_init__(self) -> None:
        if self.xy < 0.0 or self.theta < 0.0:
            raise ValueError(f"mapper noise must be >= 0, got xy={self.xy}, theta={self.theta}")


@dataclass(frozen=True, slots=True)
class PathConfig:
    """How random robot paths are made.

    Parameters
    ----------
    clearance : metres; paths keep at least this far from blocked cells.
    step : metres between consecutive scan poses along a path.
    plan_cell : metres; size of the coarse grid the tour is planned on.
    leg : metres; typical geodesic length of one leg between two random goals.
    length : metres of path per robot; ``None`` scales it to the world (see
        :func:`default_path_length`).
    """

    clearance: float = 0.35
    step: float = 0.25
    plan_cell: float = 0.2
    leg: float = 8.0
    length: float | None = None


@dataclass(frozen=True, slots=True, eq=False)
class MergeCase:
    """One evaluation pair: two partial maps of ``world`` and their true transform.

    Attributes
    ----------
    a, b : the two partial maps, each in its own frame.
    transform : true ``T_ab`` (metres, radians): ``p_A = R(theta) p_B + (x, y)``.
    overlap : measured |known(A) ∩ known(B)| / min(|known(A)|, |known(B)|), world cells.
    target_overlap : the overlap that was asked for.
    world : name of the world map.
    path_a, path_b : (K, 3) scan poses of each robot, in the WORLD frame.
    frame_a, frame_b : pose of each map's frame in the world frame.
    """

    a: OccupancyGrid
    b: OccupancyGrid
    transform: Pose2D
    overlap: float
    target_overlap: float
    world: str
    path_a: FloatArray = field(repr=False)
    path_b: FloatArray = field(repr=False)
    frame_a: Pose2D = Pose2D()
    frame_b: Pose2D = Pose2D()


# --------------------------------------------------------------------------------------
# Free space and paths
# --------------------------------------------------------------------------------------
def navigable(world: OccupancyGrid, clearance: float) -> BoolGrid:
    """(H, W) bool: free cells at least ``clearance`` metres from any blocked cell (or the
    grid edge), in one connected region: the largest whose free space does not reach the
    grid border (the inside of a floor plan drawn on a free background) if it has at least
    :data:`_INSIDE_SHARE` of the largest region's area, else the largest region (a cave's
    open space around closed obstacles)."""
    free = world.free.astype(np.uint8)
    edged = free.copy()
    edged[0, :] = edged[-1, :] = 0
    edged[:, 0] = edged[:, -1] = 0
    dist = cv2.distanceTransform(edged, cv2.DIST_L2, 5) * world.resolution
    ok = dist >= clearance
    n, clear_labels, stats, _ = cv2.connectedComponentsWithStats(
        ok.astype(np.uint8), connectivity=8
    )
    labels = np.asarray(clear_labels, np.int64)
    if n <= 1:
        raise MergeError(f"world map has no free space {clearance} m away from walls")
    _, region_labels = cv2.connectedComponents(free, connectivity=8)
    regions = np.asarray(region_labels, np.int64)
    border = np.zeros(regions.max() + 1, bool)
    border[np.concatenate([regions[0], regions[-1], regions[:, 0], regions[:, -1]])] = True
    border[0] = False
    # Each clearance component lies inside one free region: any of its cells names it.
    region_of = np.zeros(n, np.int64)
    region_of[labels[ok]] = regions[ok]
    areas = stats[:, cv2.CC_STAT_AREA].astype(np.int64)
    areas[0] = 0
    inside = np.where(border[region_of], 0, areas)
    largest = int(np.argmax(areas))
    best = int(np.argmax(inside))
    if inside[best] < _INSIDE_SHARE * areas[largest]:
        best = largest
    return labels == best


def _wavefront(nav: BoolGrid, start: tuple[int, int]) -> NDArray[np.int32]:
    """8-connected BFS distances (in steps) from ``start`` over ``nav``; -1 = unreachable.

    Each ring is one 3x3 dilation of the reached set (OpenCV), so the cost is one cheap
    image operation per ring instead of a Python loop per cell."""
    dist = np.full(nav.shape, -1, np.int32)
    reached = np.zeros(nav.shape, np.uint8)
    reached[start] = 1
    dist[start] = 0
    mask = nav.astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    ring = 0
    while True:
        grown = np.bitwise_and(np.asarray(cv2.dilate(reached, kernel), np.uint8), mask)
        new = (grown > 0) & (reached == 0)
        if not new.any():
            return dist
        ring += 1
        dist[new] = ring
        reached = grown


_NEIGHBOURS = np.array([(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)])


def _backtrack(dist: NDArray[np.int32], goal: tuple[int, int]) -> NDArray[np.int64]:
    """Cells from the wavefront's start to ``goal``: (L, 2) (row, col), descending ``dist``
    one step at a time (4-neighbours first, so straight runs stay straight)."""
    h, w = dist.shape
    order = [1, 3, 4, 6, 0, 2, 5, 7]
    cell = goal
    out = [cell]
    while dist[cell] > 0:
        d = dist[cell]
        for k in order:
            r, c = cell[0] + _NEIGHBOURS[k, 0], cell[1] + _NEIGHBOURS[k, 1]
            if 0 <= r < h and 0 <= c < w and dist[r, c] == d - 1:
                cell = (int(r), int(c))
                break
        out.append(cell)
    return np.array(out[::-1], dtype=np.int64)


def default_path_length(world: OccupancyGrid, nav: BoolGrid) -> float:
    """Per-robot path length in metres: the navigable area (m^2) divided by 12 m, clipped
    to [10, 50] m, so each robot sees a good part of the world but far from all of it (with
    a 5.6 m LIDAR this leaves room for 30 % overlap in every world of the bench)."""
    area = float(nav.sum()) * world.resolution**2
    return float(np.clip(area / 12.0, 10.0, 50.0))


def random_tour(
    world: OccupancyGrid, length: float, *, rng: np.random.Generator, cfg: PathConfig
) -> FloatArray:
    """A random collision-free tour of at least ``length`` metres through the world's free
    space: geodesic legs between random goals, smoothed, sampled every ``cfg.step``.

    Returns
    -------
    (K, 3) poses (x m, y m, heading rad) in the world frame, heading along the path.
    """
    nav = navigable(world, cfg.clearance)
    stride = max(1, int(round(cfg.plan_cell / world.resolution)))
    # Coarse planning grid: a coarse cell is navigable when its centre fine cell is.
    off = stride // 2
    coarse = nav[off::stride, off::stride]
    cells = np.argwhere(coarse)
    if cells.shape[0] < 2:
        raise MergeError("world map has too little navigable space for a robot path")
    cur = tuple(int(v) for v in cells[rng.integers(cells.shape[0])])
    coarse_cell = stride * world.resolution
    leg_steps = cfg.leg / coarse_cell
    route: list[NDArray[np.int64]] = [np.array([cur], dtype=np.int64)]
    total = 0.0
    for _ in range(200):
        if total >= length:
            break
        dist = _wavefront(coarse, (cur[0], cur[1]))
        reach = np.argwhere(dist > 0)
        if reach.shape[0] == 0:
            break
        d = dist[reach[:, 0], reach[:, 1]].astype(np.float64)
        # Prefer goals about one leg away; fall back to anything reachable.
        pick = np.flatnonzero((d >= 0.5 * leg_steps) & (d <= 1.5 * leg_steps))
        if pick.size == 0:
            pick = np.arange(reach.shape[0])
        goal = tuple(int(v) for v in reach[pick[rng.integers(pick.size)]])
        seg = _backtrack(dist, (goal[0], goal[1]))
        route.append(seg[1:])
        total += float(np.linalg.norm(np.diff(seg, axis=0), axis=1).sum()) * coarse_cell
        cur = goal
    rc = np.concatenate(route).astype(np.float64) * stride + off
    pts = world.cell_to_world(rc)
    return _resample_path(pts, cfg.step, world, nav)


def _resample_path(pts: FloatArray, step: float, world: OccupancyGrid, nav: BoolGrid) -> FloatArray:
    """Smooth a polyline (moving average over about 1 m), sample it every ``step`` metres
    and add headings; samples that smoothing pushed off navigable cells keep the raw
    polyline's position."""
    if pts.shape[0] < 2:
        return np.column_stack([pts, np.zeros(pts.shape[0])])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = np.concatenate([[True], seg > 1e-9])
    pts, s = pts[keep], s[keep]
    samples = np.arange(0.0, s[-1] + 1e-9, step)
    raw = np.column_stack([np.interp(samples, s, pts[:, 0]), np.interp(samples, s, pts[:, 1])])
    half = max(1, int(round(0.5 / step)))
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    padded = np.pad(raw, ((half, half), (0, 0)), mode="edge")
    smooth = np.column_stack(
        [np.convolve(padded[:, 0], kernel, "valid"), np.convolve(padded[:, 1], kernel, "valid")]
    )
    cells = world.world_to_cell(smooth)
    inside = world.in_bounds(cells)
    ok = np.zeros(smooth.shape[0], bool)
    ok[inside] = nav[cells[inside, 0], cells[inside, 1]]
    smooth[~ok] = raw[~ok]
    d = np.gradient(smooth, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([smooth, heading])


# --------------------------------------------------------------------------------------
# Partial maps
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class _Scans:
    """Beams of a path in the world frame: sensor positions, end points, wall hits."""

    origins: FloatArray  # (P, 2) sensor positions, metres
    ends: FloatArray  # (P, B, 2) beam end points (hit or max range), metres
    walls: FloatArray  # (M, 2) points just behind hits on world-occupied cells, metres
    wall_pose: NDArray[np.int64]  # (M,) index of the pose each wall point was seen from


def _scan(
    world: OccupancyGrid,
    path: FloatArray,
    lidar: LidarConfig,
    rng: np.random.Generator,
    noise: MapperNoise | None = None,
) -> _Scans:
    """Cast the path's beams; with ``noise``, draw each scan where the mapper believes it
    was taken (walls are still classified from the true beams)."""
    poses = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    angles = lidar.angles()
    blocked = world.occupied | world.unknown
    ranges = cast_rays_many(
        blocked,
        world.resolution,
        world.origin,
        poses,
        angles,
        lidar.max_range,
        outside_blocked=True,
    )
    hit = np.isfinite(ranges)
    reach = np.where(hit, ranges, lidar.max_range)
    heading = poses[:, 2:3] + angles[None, :]
    dirs = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    # Half a cell past the beam's end lies inside the cell that stopped it.
    behind = poses[:, None, :2] + (reach[..., None] + 0.5 * world.resolution) * dirs
    cells = world.world_to_cell(behind[hit])
    inside = world.in_bounds(cells)
    wall = np.zeros(cells.shape[0], bool)
    wall[inside] = world.occupied[cells[inside, 0], cells[inside, 1]]
    if lidar.range_noise > 0.0:
        reach = np.maximum(reach + rng.normal(0.0, lidar.range_noise, reach.shape), 0.0)
    ends = poses[:, None, :2] + reach[..., None] * dirs
    behind = ends + 0.5 * world.resolution * dirs
    starts = poses[:, :2].copy()
    if noise is not None and (noise.xy > 0.0 or noise.theta > 0.0):
        # Each scan is rotated about its true position and shifted: the mapper's error.
        d = rng.normal(0.0, noise.xy, (poses.shape[0], 2))
        dth = rng.normal(0.0, noise.theta, poses.shape[0])
        c, s = np.cos(dth)[:, None], np.sin(dth)[:, None]
        for pts in (ends, behind):
            rel = pts - starts[:, None, :]
            pts[..., 0] = starts[:, None, 0] + c * rel[..., 0] - s * rel[..., 1] + d[:, None, 0]
            pts[..., 1] = starts[:, None, 1] + s * rel[..., 0] + c * rel[..., 1] + d[:, None, 1]
        starts = starts + d
    pose_of = np.nonzero(hit)[0]
    return _Scans(starts, ends, behind[hit][wall], pose_of[wall])


def _rasterise(
    scans: _Scans, frame: Pose2D, resolution: float, origin: Pose2D, shape: tuple[int, int]
) -> NDArray[np.int8]:
    """Draw scans (world frame) into a grid whose map frame has pose ``frame`` in the world
    and whose lower-left corner is ``origin`` (yaw 0) in that map frame."""
    to_map = invert(frame)
    data = np.full(shape, UNKNOWN, np.int8)
    free = np.zeros(shape, np.uint8)
    scale = (1 << _POLY_SHIFT) / resolution
    n_pose, n_beam = scans.ends.shape[0], scans.ends.shape[1]
    ends = apply(to_map, scans.ends.reshape(-1, 2)).reshape(n_pose, n_beam, 2)
    starts = apply(to_map, scans.origins)
    offset = np.array([origin.x, origin.y])
    # Pixel (col, row) = (x, y) / res - 0.5 in cv2's pixel-centre convention.
    poly_ends = np.rint((ends - offset) * scale - (1 << (_POLY_SHIFT - 1))).astype(np.int32)
    poly_starts = np.rint((starts - offset) * scale - (1 << (_POLY_SHIFT - 1))).astype(np.int32)
    for p in range(n_pose):
        poly = np.concatenate([poly_starts[p : p + 1], poly_ends[p]])
        cv2.fillPoly(free, [poly], 1, lineType=cv2.LINE_8, shift=_POLY_SHIFT)
    data[free > 0] = FREE
    if scans.walls.shape[0]:
        w = apply(to_map, scans.walls) - offset
        rc = np.floor(w[:, ::-1] / resolution).astype(np.int64)
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < shape[1])
        data[rc[ok, 0], rc[ok, 1]] = OCCUPIED
    return data


def make_partial_map(
    world: OccupancyGrid,
    path: FloatArray,
    *,
    lidar: LidarConfig = LidarConfig(),
    frame: Pose2D = Pose2D(),
    resolution: float | None = None,
    pad_cells: int = 0,
    noise: MapperNoise | None = None,
    rng: np.random.Generator,
) -> OccupancyGrid:
    """What a robot's LIDAR sees along ``path``, as a map in the frame ``frame``.

    Parameters
    ----------
    world : the true map; occupied and unknown cells stop beams, and only hits on occupied
        cells become walls (a beam stopped by unknown space marks no wall).
    path : (K, 3) sensor poses (x m, y m, theta rad) in the WORLD frame.
    lidar : the sensor.
    frame : pose, in the world frame, of the map frame the result is expressed in (the
        robot's SLAM frame).
    resolution : metres per cell of the result (default: the world's).
    pad_cells : unknown cells added around the known area beyond the 2-cell margin.
    noise : the mapper's per-scan pose error (default: none).
    rng : noise and the fraction of a cell the origin is shifted by.

    Returns
    -------
    OccupancyGrid cropped to the known area (plus margins), origin yaw 0, in ``frame``.
    """
    res = world.resolution if resolution is None else float(resolution)
    scans = _scan(world, path, lidar, rng, noise)
    to_map = invert(frame)
    pts = apply(to_map, np.concatenate([scans.origins, scans.ends.reshape(-1, 2)]))
    lo = pts.min(axis=0) - (_MARGIN_CELLS + pad_cells) * res
    hi = pts.max(axis=0) + (_MARGIN_CELLS + pad_cells) * res
    # A YAML origin on no particular lattice: floor to a cell, then a fraction of a cell.
    lo = np.floor(lo / res) * res - rng.uniform(0.0, res, 2)
    shape = (int(math.ceil((hi[1] - lo[1]) / res)), int(math.ceil((hi[0] - lo[0]) / res)))
    origin = Pose2D(float(lo[0]), float(lo[1]), 0.0)
    data = _rasterise(scans, frame, res, origin, shape)
    return OccupancyGrid(data, res, origin)


def _known_in_world(world: OccupancyGrid, scans: _Scans) -> BoolGrid:
    data = _rasterise(scans, world.origin, world.resolution, Pose2D(), world.shape)
    return data != UNKNOWN


def known_overlap(known_a: BoolGrid, known_b: BoolGrid) -> float:
    """|A ∩ B| / min(|A|, |B|) of two boolean masks on the same grid (0 if either empty)."""
    na, nb = int(known_a.sum()), int(known_b.sum())
    if min(na, nb) == 0:
        return 0.0
    return float(np.count_nonzero(known_a & known_b)) / min(na, nb)


# --------------------------------------------------------------------------------------
# Pairs
# --------------------------------------------------------------------------------------
def random_frame(rng: np.random.Generator, *, offset: float = 20.0) -> Pose2D:
    """A random map frame: any rotation, an offset up to ``offset`` metres per axis."""
    x, y = rng.uniform(-offset, offset, 2)
    return Pose2D(float(x), float(y), float(rng.uniform(-math.pi, math.pi)))


@dataclass(frozen=True, slots=True, eq=False)
class MergeGroup:
    """``n`` robots' partial maps of one world, for evaluating n-map merges.

    Attributes
    ----------
    maps : the partial maps, each in its own frame.
    transforms : true ``T_0k`` for every map ``k`` (identity for map 0), metres/radians.
    overlaps : measured overlap of consecutive robots ``(k - 1, k)``, ``n - 1`` values.
    target_overlap : the overlap asked for between consecutive robots.
    world : name of the world map.
    paths : (K, 3) world-frame scan poses of each robot.
    frames : pose of each map's frame in the world frame.
    """

    maps: tuple[OccupancyGrid, ...]
    transforms: tuple[Pose2D, ...]
    overlaps: tuple[float, ...]
    target_overlap: float
    world: str
    paths: tuple[FloatArray, ...] = field(repr=False)
    frames: tuple[Pose2D, ...] = ()


def make_group(
    world: OccupancyGrid,
    *,
    robots: int,
    overlap: float,
    rng: np.random.Generator,
    name: str = "world",
    lidar: LidarConfig = LidarConfig(),
    paths: PathConfig = PathConfig(),
    noise: MapperNoise | None = None,
    resolutions: Sequence[float | None] = (),
    attempts: int = 4,
) -> MergeGroup:
    """``robots`` partial maps of ``world``; consecutive robots share about ``overlap``.

    One random tour of ``robots + 1`` robot-path lengths is made; robot ``k`` drives the
    ``n`` poses starting at ``k * s``. The shift ``s`` is chosen for robots 0 and 1 by
    probing :data:`_SHIFT_PROBES` shifts and bisecting inside the first bracket around the
    target, so their measured overlap (module docstring) is within
    :data:`OVERLAP_TOLERANCE` of ``overlap``; later consecutive pairs share the same stretch
    length and so about the same overlap (each is measured and recorded). If no shift reaches
    the target (a tour that revisits places), a new tour is tried, up to ``attempts`` times,
    and the closest is kept.

    Every map is expressed in its own random frame (:func:`random_frame`) with its own origin
    and 0-20 cells of random unknown padding, drawn with the mapper error ``noise`` (overlaps
    are measured on noise-free scans); ``resolutions[k]``, when given and not None, draws map
    ``k`` at that resolution instead of the world's.
    """
    if robots < 2:
        raise ValueError(f"a group needs at least 2 robots, got {robots}")
    if not 0.0 < overlap <= 1.0:
        raise ValueError(f"overlap must be in (0, 1], got {overlap}")
    nav = navigable(world, paths.clearance)
    length = paths.length if paths.length is not None else default_path_length(world, nav)
    best: tuple[float, int, FloatArray, int] | None = None  # (error, n, tour, shift)
    for _ in range(attempts):
        tour = random_tour(world, (robots + 1) * length, rng=rng, cfg=paths)
        n = max(2, min(tour.shape[0] // robots, int(round(length / paths.step))))
        measure = _ShiftOverlap(world, _scan(world, tour, lidar, rng), n)
        measured = measure.cache
        max_shift = (tour.shape[0] - n) // (robots - 1)
        # overlap(shift) is not monotone when the tour comes back to places it saw: probe
        # shifts coarsely, then bisect inside the first bracket that straddles the target.
        probes = np.unique(np.linspace(0, max_shift, _SHIFT_PROBES).astype(int))
        values = [measure(int(k)) for k in probes]
        for k in range(len(probes) - 1):
            lo, hi = int(probes[k]), int(probes[k + 1])
            if values[k] >= overlap >= values[k + 1]:
                while hi - lo > 1 and abs(measure(lo) - overlap) > OVERLAP_TOLERANCE:
                    mid = (lo + hi) // 2
                    if measure(mid) > overlap:
                        lo = mid
                    else:
                        hi = mid
                break
        shift = min(measured, key=lambda k: abs(measured[k] - overlap))
        err = abs(measured[shift] - overlap)
        if best is None or err < best[0]:
            best = (err, n, tour, shift)
        if err <= OVERLAP_TOLERANCE:
            break
    assert best is not None
    _, n, tour, shift = best
    robot_paths = tuple(tour[k * shift : k * shift + n].copy() for k in range(robots))
    known = [_known_in_world(world, _scan(world, p, lidar, rng)) for p in robot_paths]
    got = tuple(known_overlap(known[k - 1], known[k]) for k in range(1, robots))
    frames = tuple(random_frame(rng) for _ in range(robots))
    res = list(resolutions) + [None] * (robots - len(resolutions))
    maps = tuple(
        make_partial_map(
            world,
            p,
            lidar=lidar,
            frame=f,
            resolution=r,
            pad_cells=int(rng.integers(0, 21)),
            noise=noise,
            rng=rng,
        )
        for p, f, r in zip(robot_paths, frames, res, strict=True)
    )
    to_first = invert(frames[0])
    return MergeGroup(
        maps=maps,
        transforms=tuple(compose(to_first, f) for f in frames),
        overlaps=got,
        target_overlap=overlap,
        world=name,
        paths=robot_paths,
        frames=frames,
    )


def make_pair(
    world: OccupancyGrid,
    *,
    overlap: float,
    rng: np.random.Generator,
    name: str = "world",
    lidar: LidarConfig = LidarConfig(),
    paths: PathConfig = PathConfig(),
    noise: MapperNoise | None = None,
    resolution_b: float | None = None,
    attempts: int = 4,
) -> MergeCase:
    """Two robots' partial maps of ``world`` with about ``overlap`` shared known area: a
    :func:`make_group` of two (see there for how paths, frames and noise are made).
    ``resolution_b`` draws B at another resolution than the world's (robots with different
    map settings); A keeps the world's."""
    g = make_group(
        world,
        robots=2,
        overlap=overlap,
        rng=rng,
        name=name,
        lidar=lidar,
        paths=paths,
        noise=noise,
        resolutions=(None, resolution_b),
        attempts=attempts,
    )
    return MergeCase(
        a=g.maps[0],
        b=g.maps[1],
        transform=g.transforms[1],
        overlap=g.overlaps[0],
        target_overlap=overlap,
        world=name,
        path_a=g.paths[0],
        path_b=g.paths[1],
        frame_a=g.frames[0],
        frame_b=g.frames[1],
    )


def window_view(
    world: OccupancyGrid,
    window: tuple[float, float, float, float],
    frame: Pose2D,
    rng: np.random.Generator,
) -> OccupancyGrid:
    """The part of ``world`` inside the axis-aligned ``window`` (x0, y0, x1, y1, world
    metres) as a map in the frame ``frame`` (its pose in the world), at the world's
    resolution: each cell takes the world cell under its centre (nearest neighbour),
    unknown outside the window; the origin is moved by a random fraction of a cell."""
    res = world.resolution
    x0, y0, x1, y1 = window
    corners = apply(invert(frame), np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]]))
    lo = np.floor((corners.min(axis=0) - 2 * res) / res) * res - rng.uniform(0.0, res, 2)
    hi = corners.max(axis=0) + 2 * res
    h, w = int(math.ceil((hi[1] - lo[1]) / res)), int(math.ceil((hi[0] - lo[0]) / res))
    grid = OccupancyGrid(
        np.full((h, w), UNKNOWN, np.int8), res, Pose2D(float(lo[0]), float(lo[1]), 0.0)
    )
    rc = np.argwhere(np.ones((h, w), bool))
    pts = apply(frame, grid.cell_to_world(rc))
    src = world.world_to_cell(pts)
    inside = (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
    ok = world.in_bounds(src) & inside
    data = grid.data.copy()
    data[rc[ok, 0], rc[ok, 1]] = world.data[src[ok, 0], src[ok, 1]]
    return grid.with_data(data)


def make_window_pair(
    world: OccupancyGrid,
    *,
    overlap: float,
    rng: np.random.Generator,
    name: str = "world",
) -> MergeCase:
    """Two rectangular windows of ``world`` with about ``overlap`` shared known area (the
    classic protocol of cropped map pairs), each in its own random frame.

    The windows split the world's known area along a random axis: A from one end, B from
    the other, the same length, bisected until the measured overlap (known cells of the
    world in both / the smaller window's known cells) is within OVERLAP_TOLERANCE of the
    target; across the split axis each window is trimmed by up to 15 % at either side.
    """
    if not 0.0 < overlap < 1.0:
        raise ValueError(f"overlap must be in (0, 1), got {overlap}")
    bbox = world.known_bbox()
    if bbox is None:
        raise MergeError(f"{name}: the world has no known cells")
    res = world.resolution
    corners = world.block_corners(*bbox)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    axis = int(rng.integers(0, 2))
    other = 1 - axis
    span = hi[other] - lo[other]
    trims = rng.uniform(0.0, 0.15, 4) * span
    known = world.data != UNKNOWN
    rc = np.argwhere(known)
    pts = world.cell_to_world(rc)

    Window = tuple[float, float, float, float]

    def windows(length: float) -> tuple[Window, Window]:
        wa = [0.0, 0.0, 0.0, 0.0]
        wb = [0.0, 0.0, 0.0, 0.0]
        wa[axis], wa[axis + 2] = lo[axis], lo[axis] + length
        wb[axis], wb[axis + 2] = hi[axis] - length, hi[axis]
        wa[other], wa[other + 2] = lo[other] + trims[0], hi[other] - trims[1]
        wb[other], wb[other + 2] = lo[other] + trims[2], hi[other] - trims[3]
        return (wa[0], wa[1], wa[2], wa[3]), (wb[0], wb[1], wb[2], wb[3])

    def measure(length: float) -> float:
        wa, wb = windows(length)
        ina = (
            (pts[:, 0] >= wa[0])
            & (pts[:, 0] <= wa[2])
            & (pts[:, 1] >= wa[1])
            & (pts[:, 1] <= wa[3])
        )
        inb = (
            (pts[:, 0] >= wb[0])
            & (pts[:, 0] <= wb[2])
            & (pts[:, 1] >= wb[1])
            & (pts[:, 1] <= wb[3])
        )
        small = min(int(ina.sum()), int(inb.sum()))
        return float(np.count_nonzero(ina & inb)) / small if small else 0.0

    full = hi[axis] - lo[axis]
    a, b = 0.5 * full, full  # overlap grows with the length
    length = 0.5 * (a + b)
    for _ in range(30):
        length = 0.5 * (a + b)
        got = measure(length)
        if abs(got - overlap) <= OVERLAP_TOLERANCE / 2 or b - a < res:
            break
        a, b = (length, b) if got < overlap else (a, length)
    wa, wb = windows(length)
    fa, fb = random_frame(rng), random_frame(rng)
    return MergeCase(
        a=window_view(world, wa, fa, rng),
        b=window_view(world, wb, fb, rng),
        transform=compose(invert(fa), fb),
        overlap=measure(length),
        target_overlap=overlap,
        world=name,
        path_a=np.zeros((0, 3)),
        path_b=np.zeros((0, 3)),
        frame_a=fa,
        frame_b=fb,
    )


class _ShiftOverlap:
    """Overlap between robot A (poses ``0:n`` of a tour) and robot B (poses
    ``shift:shift + n``), memoised per shift."""

    def __init__(self, world: OccupancyGrid, scans: _Scans, n: int) -> None:
        self.world, self.scans, self.n = world, scans, n
        self.known_a = _known_in_world(world, _subset(scans, 0, n))
        self.cache: dict[int, float] = {0: 1.0}

    def __call__(self, shift: int) -> float:
        if shift not in self.cache:
            known_b = _known_in_world(self.world, _subset(self.scans, shift, shift + self.n))
            self.cache[shift] = known_overlap(self.known_a, known_b)
        return self.cache[shift]


def case_rng(seed: int, world: str, overlap: float, index: int) -> np.random.Generator:
    """The generator of case ``index`` of ``world`` at ``overlap``: it depends only on these
    (the world by a CRC-32 of its name), so any subset of worlds, overlaps or case counts
    reproduces the same pairs."""
    key = zlib.crc32(world.encode("utf-8"))
    return np.random.default_rng([seed, key, int(round(overlap * 1000)), index])


def iter_cases(
    worlds: Mapping[str, OccupancyGrid],
    *,
    overlaps: Sequence[float] = (0.3, 0.5, 0.7),
    cases: int = 10,
    seed: int = 0,
    lidar: LidarConfig = LidarConfig(),
    paths: PathConfig = PathConfig(),
    noise: MapperNoise | None = None,
    resolution_b: float | None = None,
) -> Iterator[MergeCase]:
    """Every (world, overlap, index) case, world by world, each seeded by :func:`case_rng`.

    Parameters
    ----------
    worlds : world maps by name (the name seeds the cases and is recorded in them).
    overlaps : target overlaps, each in (0, 1].
    cases : pairs per world per overlap.
    """
    for name, world in worlds.items():
        for overlap in overlaps:
            for i in range(cases):
                yield make_pair(
                    world,
                    overlap=overlap,
                    rng=case_rng(seed, name, overlap, i),
                    name=name,
                    lidar=lidar,
                    paths=paths,
                    noise=noise,
                    resolution_b=resolution_b,
                )


def _subset(scans: _Scans, start: int, stop: int) -> _Scans:
    """The scans of poses ``start:stop``, pose indices renumbered from 0."""
    keep = (scans.wall_pose >= start) & (scans.wall_pose < stop)
    return _Scans(
        scans.origins[start:stop],
        scans.ends[start:stop],
        scans.walls[keep],
        scans.wall_pose[keep] - start,
    )


# --------------------------------------------------------------------------------------
# Metric
# --------------------------------------------------------------------------------------
def rms_error(b: OccupancyGrid, found: Pose2D, true: Pose2D) -> float:
    """RMS displacement, in cells of ``b``, of B's occupied cells under ``found`` vs ``true``.

    Parameters
    ----------
    b : the map being transformed (its occupied cells are the points compared).
    found, true : transforms T_ab from B's map frame to A's (metres, radians).

    Returns
    -------
    float, cells; :data:`SUCCESS_CELLS` or less counts as a successful merge.
    """
    cells = np.argwhere(b.occupied)
    if cells.shape[0] == 0:
        raise MergeError("map B has no occupied cells to measure the merge error on")
    pts = b.cell_to_world(cells)
    d = apply(found, pts) - apply(true, pts)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1)))) / b.resolution


def hypothesis_records(
    b: OccupancyGrid, hypotheses: Sequence[Hypothesis], true: Pose2D, reference: Pose2D
) -> list[dict[str, object]]:
    """Each hypothesis's JSON with its error against ``true`` (``error_cells``, by
    :func:`rms_error`), its rotation error (``theta_error_deg``), ``success`` (at most
    :data:`SUCCESS_CELLS`) and its RMS distance to ``reference`` (``rms_to_first``, cells),
    for the merge benches' dumps."""
    out: list[dict[str, object]] = []
    for h in hypotheses:
        e = rms_error(b, h.transform, true)
        out.append(
            {
                **h.to_json(),
                "error_cells": e,
                "theta_error_deg": math.degrees(abs(wrap_angle(h.transform.theta - true.theta))),
                "success": e <= SUCCESS_CELLS,
                "rms_to_first": rms_error(b, h.transform, reference),
            }
        )
    return out
