"""Preparation of a map for the merge search: class image, crop, resampling, walls, distance
transform; the working resolution of a pair.

Internally a map is a uint8 class image (:data:`~collabslam.merge.types.C_UNKNOWN`,
``C_FREE``, ``C_OCC``; uint8 because OpenCV warps need it) in nav layout (row 0 = lowest
y), cropped to its known cells and resampled to the working resolution. Warps and
resampling never invent cells: nearest neighbour on class images, unknown outside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, compose
from collabslam.grid import OccupancyGrid
from collabslam.io.mapio import MAX_CELLS
from collabslam.merge.types import C_FREE, C_OCC, C_UNKNOWN, F32, U8, FloatArray

#: Unknown cells kept around a map's known area when it is cropped.
CROP_PAD = 2


@dataclass(frozen=True, slots=True, eq=False)
class Prepared:
    """A map cropped to its known area at the working resolution, with its walls and
    distance transform.

    Cell points are ``(x, y) = (col + 0.5, row + 0.5)``, in cells of ``res``.
    """

    cls: U8  # (H, W) C_UNKNOWN / C_FREE / C_OCC, nav layout
    origin: Pose2D  # map-frame pose of the lower-left corner of cell (0, 0)
    res: float  # metres per cell
    walls: FloatArray  # (K, 2) wall cell centres (x, y)
    dt: F32  # (H, W) distance (cells) to the nearest wall
    centre: FloatArray  # (2,) mean of the walls: B's rotation centre in the search
    # a stride sample of the walls (at most SearchConfig.evidence_walls) for the evidence
    wx: FloatArray  # (S,)
    wy: FloatArray  # (S,)
    wcls: U8  # (S,) all C_OCC
    #: walls per sampled wall
    wweight: float
    #: number of known cells
    n_known: int
    #: number of free cells
    n_free: int

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cls.shape[0]), int(self.cls.shape[1]))


#: Largest ratio between a map's cell size and the merge resolution (a coarser or finer map
#: is resampled; beyond this the resampled image or the wall-dilation kernel is absurd).
MAX_RESOLUTION_RATIO = 64.0


def classes(grid: OccupancyGrid) -> U8:
    """(H, W) uint8 class image of a grid: 0 unknown, 1 free, 2 occupied."""
    # one table lookup per cell (the int8 values read as uint8), not two masks
    return np.asarray(cv2.LUT(np.ascontiguousarray(grid.data).view(np.uint8), _CLASS_LUT))


def _class_lut() -> U8:
    """The class of every int8 cell value, indexed by the value read as uint8."""
    values = np.arange(256, dtype=np.uint8).view(np.int8)
    grid = OccupancyGrid(values.reshape(1, 256), 1.0)
    lut = np.zeros(256, np.uint8)
    lut[grid.free[0]] = C_FREE
    lut[grid.occupied[0]] = C_OCC
    return lut


_CLASS_LUT = _class_lut()


def shrink_safe(cls: U8, factor: float) -> U8:
    """Dilate walls before nearest-neighbour downsampling by ``factor`` (< 1) so that thin
    walls survive: a wall covering any part of a coarse cell makes that cell a wall."""
    k = math.ceil(1.0 / factor)
    if k <= 1:
        return cls
    occ = cv2.dilate((cls == C_OCC).astype(np.uint8), np.ones((k, k), np.uint8), anchor=(0, 0))
    out = cls.copy()
    out[occ > 0] = C_OCC
    return out


def warp_classes(cls: U8, m: FloatArray, shape: tuple[int, int]) -> U8:
    """Warp a class image by the 2x3 inverse map ``m`` (output pixel -> source pixel) into
    ``shape`` (rows, cols): nearest neighbour, and every output pixel that maps outside the
    source is unknown -- a warp never invents free or occupied cells."""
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


def resample_classes(cls: U8, scale: float) -> U8:
    """Resample a class image by ``scale`` (new cells per old cell), keeping the lower-left
    corner fixed; nearest neighbour, walls kept when shrinking."""
    h, w = cls.shape
    nh, nw = max(1, math.ceil(h * scale)), max(1, math.ceil(w * scale))
    src = shrink_safe(cls, scale) if scale < 1 else cls
    # dst pixel centre (c' + 0.5) / scale = src centre (c + 0.5): c = c'/scale + (0.5/scale - 0.5)
    off = 0.5 / scale - 0.5
    m = np.array([[1.0 / scale, 0.0, off], [0.0, 1.0 / scale, off]])
    return warp_classes(src, m, (nh, nw))


def subsample(pts: FloatArray, limit: int) -> FloatArray:
    """Every k-th row of ``pts`` so that at most about ``limit`` remain (all when fewer)."""
    if pts.shape[0] <= limit:
        return pts
    step = math.ceil(pts.shape[0] / limit)
    return pts[::step]


def prepare(
    grid: OccupancyGrid, res: float, *, label: str = "map", evidence_walls: int = 5000
) -> Prepared:
    """Crop ``grid`` to its known cells (plus CROP_PAD), resample to ``res`` metres/cell and
    build the wall list, the distance transform and the evidence's wall sample (at most
    ``evidence_walls``).

    Raises
    ------
    MergeError
        When the map has no known cells or no occupied cells (nothing to align on).
    """
    bbox = grid.known_bbox()
    if bbox is None:
        raise MergeError(f"{label}: every cell is unknown; there is nothing to merge")
    r0, c0, r1, c1 = bbox
    r0, c0 = max(0, r0 - CROP_PAD), max(0, c0 - CROP_PAD)
    r1, c1 = min(grid.height - 1, r1 + CROP_PAD), min(grid.width - 1, c1 + CROP_PAD)
    cls = classes(grid.with_data(grid.data[r0 : r1 + 1, c0 : c1 + 1]))
    occ = cls == C_OCC
    if not occ.any():
        raise MergeError(f"{label}: the map has no occupied cells (walls) to align on")
    origin = compose(grid.origin, Pose2D(c0 * grid.resolution, r0 * grid.resolution, 0.0))
    scale = grid.resolution / res
    if not 1.0 / MAX_RESOLUTION_RATIO <= scale <= MAX_RESOLUTION_RATIO:
        raise MergeError(
            f"{label}: its cells ({grid.resolution:g} m) would be resampled to {res:g} m, "
            f"a factor of {max(scale, 1.0 / scale):.3g}; maps whose resolutions differ more "
            f"than {MAX_RESOLUTION_RATIO:g}-fold are not merged"
        )
    cells = math.ceil(cls.shape[0] * scale) * math.ceil(cls.shape[1] * scale)
    if cells > MAX_CELLS:
        raise MergeError(
            f"{label}: resampled to {res:g} m it would have {cells:.3g} cells; at most "
            f"{MAX_CELLS:.3g} are supported"
        )
    if abs(scale - 1.0) > 1e-9:
        cls = np.ascontiguousarray(resample_classes(cls, scale))
        occ = cls == C_OCC
    # cv2.findNonZero: the same row-major (x, y) list as np.nonzero, 10x faster on 1000^2
    found = cv2.findNonZero(occ.view(np.uint8))
    walls = found.reshape(-1, 2).astype(np.float64) + 0.5
    # the distance of every cell that is not a wall (nonzero) to the nearest wall (zero);
    # the wall mask is inverted in place (one 1-byte image per map, not three)
    free_of_walls = np.logical_not(occ, out=occ).view(np.uint8)
    dt = np.asarray(
        cv2.distanceTransform(free_of_walls, cv2.DIST_L2, cv2.DIST_MASK_3), dtype=np.float32
    )
    sample = subsample(walls, evidence_walls)
    return Prepared(
        cls=cls,
        origin=origin,
        res=res,
        walls=walls,
        dt=dt,
        centre=walls.mean(axis=0),
        wx=np.ascontiguousarray(sample[:, 0]),
        wy=np.ascontiguousarray(sample[:, 1]),
        wcls=np.full(sample.shape[0], C_OCC, np.uint8),
        wweight=walls.shape[0] / sample.shape[0],
        n_known=int(np.count_nonzero(cls)),
        n_free=int(np.count_nonzero(cls == C_FREE)),
    )


def working_resolution(a: OccupancyGrid, b: OccupancyGrid, *, max_cells: int) -> float:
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
