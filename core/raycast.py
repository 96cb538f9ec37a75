"""Ray casting on an occupancy grid: the LIDAR kernel behind simulation, SLAM and evaluation.

Each beam is traced with the grid traversal of Amanatides & Woo (1987), "A Fast Voxel
Traversal Algorithm for Ray Tracing": the exact sequence of cells a ray crosses, so a
one-cell wall is never skipped and a range is exact to the cell boundary where the beam
enters the first blocked cell. All beams of all poses run in one numba-compiled loop
(a DDA has data-dependent length per beam, which numpy cannot vectorise without wasting
most of the work); :func:`cast_rays_reference` is the slow, obvious version the tests
compare against.

Grids are in nav layout (row 0 = lowest y, see :mod:`collabslam.grid`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D

FloatArray = NDArray[np.float64]
BoolGrid = NDArray[np.bool_]

#: Direction components smaller than this are treated as axis-parallel (no crossings).
_PARALLEL = 1e-12


@numba.njit(cache=True, nogil=True, inline="always")
def traversal_start(pos: float, cell: int, d: float) -> tuple[int, float, float]:
    """For one axis of the traversal: (step, distance to the first cell boundary, distance
    between boundaries), in cells along the beam; an axis-parallel beam never crosses."""
    if d > _PARALLEL:
        return 1, (cell + 1 - pos) / d, 1.0 / d
    if d < -_PARALLEL:
        return -1, (pos - cell) / -d, -1.0 / d
    return 0, np.inf, np.inf


@numba.njit(cache=True, nogil=True)
def _cast_kernel(
    blocked: NDArray[np.bool_],
    start_rc: NDArray[np.float64],
    dirs: NDArray[np.float64],
    max_cells: float,
    outside_blocked: bool,
    out: NDArray[np.float64],
) -> None:
    """Trace beams. start_rc: (P, 2) continuous (row, col); dirs: (P, B, 2) unit (drow, dcol);
    out: (P, B) distances in cells (inf = no hit within max_cells)."""
    h, w = blocked.shape
    n_pose, n_beam = dirs.shape[0], dirs.shape[1]
    for p in range(n_pose):
        r0 = start_rc[p, 0]
        c0 = start_rc[p, 1]
        for b in range(n_beam):
            dr = dirs[p, b, 0]
            dc = dirs[p, b, 1]
            row = int(math.floor(r0))
            col = int(math.floor(c0))
            if row < 0 or row >= h or col < 0 or col >= w:
                out[p, b] = 0.0 if outside_blocked else np.inf
                continue
            if blocked[row, col]:
                out[p, b] = 0.0
                continue
            step_r, t_max_r, t_delta_r = traversal_start(r0, row, dr)
            step_c, t_max_c, t_delta_c = traversal_start(c0, col, dc)
            result = np.inf
            while True:
                if t_max_r < t_max_c:
                    t = t_max_r
                    row += step_r
                    t_max_r += t_delta_r
                else:
                    t = t_max_c
                    col += step_c
                    t_max_c += t_delta_c
                if t > max_cells:
                    break
                if row < 0 or row >= h or col < 0 or col >= w:
                    if outside_blocked:
                        result = t
                    break
                if blocked[row, col]:
                    result = t
                    break
            out[p, b] = result


def _grid_frame(
    origin: Pose2D, resolution: float, poses: FloatArray, angles: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Start points as continuous (row, col) and beam unit directions as (drow, dcol)."""
    c, s = math.cos(origin.theta), math.sin(origin.theta)
    dx = poses[:, 0] - origin.x
    dy = poses[:, 1] - origin.y
    start = np.empty((poses.shape[0], 2))
    start[:, 1] = (c * dx + s * dy) / resolution
    start[:, 0] = (-s * dx + c * dy) / resolution
    heading = poses[:, 2:3] - origin.theta + angles[None, :]
    dirs = np.empty((poses.shape[0], angles.shape[0], 2))
    dirs[:, :, 0] = np.sin(heading)
    dirs[:, :, 1] = np.cos(heading)
    return start, dirs


def cast_rays_many(
    blocked: BoolGrid,
    resolution: float,
    origin: Pose2D,
    poses: FloatArray,
    angles: FloatArray,
    max_range: float,
    *,
    outside_blocked: bool = False,
) -> FloatArray:
    """Ranges of beams from several sensor poses.

    Parameters
    ----------
    blocked : (H, W) bool, nav layout; True where a beam stops.
    resolution : metres per cell.
    origin : map-frame pose of the grid's lower-left corner.
    poses : (P, 3) sensor poses (x m, y m, theta rad) in the map frame.
    angles : (B,) beam angles in radians, relative to each pose's theta (CCW).
    max_range : metres; beams that hit nothing closer return ``inf``.
    outside_blocked : if True, leaving the grid counts as a hit at the grid edge.

    Returns
    -------
    (P, B) float64 ranges in metres (``inf``: no hit within ``max_range``). A pose inside a
    blocked cell gives 0 for every beam.
    """
    grid = np.ascontiguousarray(blocked, dtype=np.bool_)
    poses_arr = np.ascontiguousarray(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    angle_arr = np.ascontiguousarray(np.asarray(angles, dtype=np.float64).ravel())
    start, dirs = _grid_frame(origin, resolution, poses_arr, angle_arr)
    out = np.empty((poses_arr.shape[0], angle_arr.shape[0]))
    _cast_kernel(grid, start, dirs, max_range / resolution, outside_blocked, out)
    out *= resolution
    return out


def cast_rays(
    blocked: BoolGrid,
    resolution: float,
    origin: Pose2D,
    pose: Pose2D,
    angles: FloatArray,
    max_range: float,
    *,
    outside_blocked: bool = False,
) -> FloatArray:
    """Ranges of the beams of one sensor at ``pose``: (B,) float64 metres, ``inf`` = no hit.

    See :func:`cast_rays_many` for the parameters.
    """
    return cast_rays_many(
        blocked,
        resolution,
        origin,
        np.array([[pose.x, pose.y, pose.theta]]),
        angles,
        max_range,
        outside_blocked=outside_blocked,
    )[0]


def cast_rays_reference(
    blocked: BoolGrid,
    resolution: float,
    origin: Pose2D,
    pose: Pose2D,
    angles: FloatArray,
    max_range: float,
    *,
    step_cells: float = 0.01,
    outside_blocked: bool = False,
) -> FloatArray:
    """Slow reference: march each beam in steps of ``step_cells`` and stop in the first
    blocked cell. Accurate to ``step_cells`` (cells); for tests only."""
    start, dirs = _grid_frame(
        origin,
        resolution,
        np.array([[pose.x, pose.y, pose.theta]]),
        np.asarray(angles, dtype=np.float64),
    )
    h, w = blocked.shape
    max_cells = max_range / resolution
    t = np.arange(0.0, max_cells + step_cells, step_cells)
    out = np.full(dirs.shape[1], np.inf)
    for b in range(dirs.shape[1]):
        rows = np.floor(start[0, 0] + t * dirs[0, b, 0]).astype(int)
        cols = np.floor(start[0, 1] + t * dirs[0, b, 1]).astype(int)
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        hit = np.zeros_like(inside)
        hit[inside] = blocked[rows[inside], cols[inside]]
        if outside_blocked:
            hit |= ~inside
        else:
            first_out = np.flatnonzero(~inside)
            if first_out.size:
                hit[first_out[0] :] = False
        idx = np.flatnonzero(hit)
        if idx.size:
            out[b] = t[idx[0]] * resolution
    return out
