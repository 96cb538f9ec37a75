"""Candidate alignments of a pair: rotations from the Hough spectra, translations from a
coarse 2D correlation per rotation, and rendezvous starts.

Steps 1 and 2 of docs/merge.md. Rotations (Carpin 2008, section 3): the highest local
maxima of the circular cross-correlation of the two maps' Hough spectra, each as ``psi``
and ``psi + pi`` (the spectrum has period pi). Translations: instead of Carpin's separable
x/y spectra (which multiply into spurious x-y combinations), a 2D FFT cross-correlation of
coarse block rasters, one per rotation, with two channels: B's walls against A's walls
(blurred by a block) minus A's clear free space, and -- for the strongest rotations -- B's
free blocks against A's free blocks and A's walls (what finds overlaps that are mostly
open floor). Several local maxima per rotation are kept: on partial maps the right
translation is often not the highest coarse peak. Rotating B is done on its sparse wall
and free-block lists, never by warping B's grid.

Rendezvous candidates (the paper's Fig. 2, equation 4) come from
:mod:`collabslam.io.hints`: a mutual detection gives a full ``T_ab``, a one-way detection
an *anchor* (a point known in both frames) that gives a candidate with every rotation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.io.hints import Anchor
from collabslam.merge import hough
from collabslam.merge.frames import centre_form, point_to_cells, world_to_cells
from collabslam.merge.prepare import Prepared, subsample
from collabslam.merge.types import (
    C_FREE,
    C_OCC,
    F32,
    U8,
    FloatArray,
    HypothesisSource,
    SearchConfig,
)

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class Rotation:
    """A rotation hypothesis (radians) and the rank of the spectrum peak it comes from."""

    theta: float
    rank: int


@dataclass(frozen=True, slots=True, eq=False)
class CoarsePeak:
    """A local maximum of one rotation's coarse correlation."""

    value: float
    #: 0: the wall correlation; 1: walls + free space
    channel: int
    theta: float
    #: (2,) fine translation (cells) of the centre form ``R(theta)(p_b - c) + t``
    t: FloatArray


@dataclass(frozen=True, slots=True, eq=False)
class Start:
    """Where a pattern search starts: a centre-form pose, its source, its first steps and
    its coarse correlation value (inf for rendezvous starts)."""

    theta: float
    t: FloatArray
    source: HypothesisSource
    step: float  # cells
    dtheta: float  # radians
    coarse: float


def rotation_hypotheses(pa: Prepared, pb: Prepared, search: SearchConfig) -> list[Rotation]:
    """The ``search.hypotheses`` strongest spectrum-correlation peaks, each as psi and
    psi + pi, and psi +- epsilon when ``search.epsilon_deg`` > 0."""
    angles = hough.spectrum_angles(math.radians(search.theta_res_deg))
    cc = hough.spectrum_correlation(
        hough.hough_spectrum(subsample(pa.walls, search.spectrum_points), angles),
        hough.hough_spectrum(subsample(pb.walls, search.spectrum_points), angles),
    )
    psis = hough.rotation_peaks(cc, angles, search.hypotheses)
    eps = math.radians(search.epsilon_deg)
    out: list[Rotation] = []
    for rank, psi in enumerate(psis):
        for base in (psi, psi + math.pi):
            thetas = [base] if eps == 0 else [base - eps, base, base + eps]
            out.extend(Rotation(float(th), rank) for th in thetas)
    return out


#: Cells per strip of :func:`_block_mean` (a 256 kB float image, reused strip by strip).
_STRIP_CELLS = 1 << 16


def _block_mean(cls: U8, f: int, value: int) -> F32:
    """The fraction of cells of class ``value`` (not unknown) per f x f block, blocks past
    the image's edge padded with unknown cells.

    ``cv2.resize`` with INTER_AREA and an integer factor is the block mean (and much faster
    than numpy's); it is run on strips of whole block rows, each a block's value from its
    own cells only, so the result is the same as one resize of the whole padded 0/1 image
    without a float copy of the map (4 MB at 1000 x 1000; tests/core/merge)."""
    h, w = cls.shape
    hc, wc = math.ceil(h / f), math.ceil(w / f)
    out = np.empty((hc, wc), np.float32)
    rows = max(1, _STRIP_CELLS // (f * f * wc))  # block rows per strip
    buf = np.zeros((rows * f, wc * f), np.float32)
    for r0 in range(0, hc, rows):
        r1 = min(hc, r0 + rows)
        src = cls[r0 * f : min(h, r1 * f)]
        seg = buf[: (r1 - r0) * f]
        seg[src.shape[0] :] = 0.0
        seg[: src.shape[0], w:] = 0.0
        np.equal(src, value, out=seg[: src.shape[0], :w], casting="unsafe")
        out[r0:r1] = cv2.resize(seg, (wc, r1 - r0), interpolation=cv2.INTER_AREA)
    return out


def _block_mean_reference(cls: U8, f: int, value: int) -> F32:
    """:func:`_block_mean` as one resize of the padded image (for tests)."""
    h, w = cls.shape
    hc, wc = math.ceil(h / f), math.ceil(w / f)
    padded = np.zeros((hc * f, wc * f), np.uint8)
    padded[:h, :w] = cls
    mask = (padded == value).astype(np.float32)
    return np.asarray(cv2.resize(mask, (wc, hc), interpolation=cv2.INTER_AREA), np.float32)


def _blocks(cls: U8, f: int) -> tuple[F32, F32]:
    """(wall, free fraction) per f x f block: wall 1 where any cell is occupied."""
    wall = (_block_mean(cls, f, C_OCC) > 0).astype(np.float32)
    return wall, _block_mean(cls, f, C_FREE)


@dataclass(frozen=True, slots=True, eq=False)
class CoarseTargets:
    """A's coarse correlation targets (their DFTs, zero-padded to ``shape``) and B's
    coarse point sets: everything the per-rotation correlation needs."""

    #: DFT of A's target for B's walls: walls (blurred by one block) positive, clear
    #: free space negative, unknown zero.
    walls_fft: F32
    #: DFT of A's target for B's free blocks: free fraction minus walls, times free_weight.
    free_fft: F32
    #: (padded rows, padded cols) of the correlation
    shape: tuple[int, int]
    #: A's block grid size (rows, cols)
    size_a: tuple[int, int]
    #: B's wall points (cells) and rotation centre
    walls_b: FloatArray
    centre: FloatArray
    #: centres (cells) and free fractions of B's blocks with free cells
    free_b: FloatArray
    free_w: F32
    #: cells per block; first block index of B's rotated raster; its side in blocks
    f: int
    umin: int
    size_b: int
    #: (padded rows, padded cols) bool: the circular shifts that make B's raster touch
    #: A's coarse grid (the only meaningful ones)
    valid: NDArray[np.bool_]


def coarse_targets(pa: Prepared, pb: Prepared, search: SearchConfig) -> CoarseTargets:
    """Block both maps (``f`` cells per block so the longer side is about
    ``search.coarse_cells`` blocks) and transform A's two targets once."""
    longest = max(*pa.shape, *pb.shape)
    f = max(1, math.ceil(longest / search.coarse_cells))
    wall, free_frac = _blocks(pa.cls, f)
    grown = cv2.dilate(wall, np.ones((3, 3), np.uint8))
    clear = (free_frac >= 0.5) & (grown == 0)
    for_walls = (0.5 * wall + 0.5 * grown - search.coarse_clear_penalty * clear).astype(np.float32)
    for_free = (search.free_weight * (free_frac - wall)).astype(np.float32)
    hc_a, wc_a = for_walls.shape
    centre = pb.centre
    free_b = _block_mean(pb.cls, f, C_FREE)  # B's walls are rotated as points
    rows, cols = np.nonzero(free_b > 0)
    free_pts = np.stack([(cols + 0.5) * f, (rows + 0.5) * f], axis=1).astype(np.float64)
    free_w = np.ascontiguousarray(free_b[rows, cols])
    reach = np.concatenate([pb.walls, free_pts]) - centre
    rb = float(np.sqrt((reach**2).sum(axis=1)).max())
    umin = -math.ceil(rb / f) - 1
    size_b = 2 * (-umin) + 1
    shape = (cv2.getOptimalDFTSize(hc_a + size_b), cv2.getOptimalDFTSize(wc_a + size_b))
    big = np.zeros(shape, np.float32)
    big[:hc_a, :wc_a] = for_walls
    walls_fft = np.asarray(cv2.dft(big, flags=cv2.DFT_COMPLEX_OUTPUT), dtype=np.float32)
    big[:hc_a, :wc_a] = for_free
    free_fft = np.asarray(cv2.dft(big, flags=cv2.DFT_COMPLEX_OUTPUT), dtype=np.float32)
    n_r, n_c = shape
    valid = np.zeros(shape, bool)
    valid[:hc_a, :wc_a] = True
    valid[n_r - size_b + 1 :, :wc_a] = True
    valid[:hc_a, n_c - size_b + 1 :] = True
    valid[n_r - size_b + 1 :, n_c - size_b + 1 :] = True
    return CoarseTargets(
        walls_fft=walls_fft,
        free_fft=free_fft,
        shape=shape,
        size_a=(hc_a, wc_a),
        walls_b=subsample(pb.walls, search.refine_points),
        centre=centre,
        free_b=free_pts,
        free_w=free_w,
        f=f,
        umin=umin,
        size_b=size_b,
        valid=valid,
    )


#: the 3 x 3 neighbourhood of a coarse local maximum
_PEAK_KERNEL = np.ones((3, 3), np.uint8)


def translation_peaks(
    ct: CoarseTargets, theta: float, count: int, *, free_channel: bool
) -> list[CoarsePeak]:
    """Top ``count`` local maxima of the wall correlation for rotation ``theta`` and, with
    ``free_channel``, half as many of the walls + free space correlation (a wall-poor
    overlap shows up only in the second)."""
    f, umin, shape = ct.f, ct.umin, ct.shape
    hc_a, wc_a = ct.size_a
    c, s = math.cos(theta), math.sin(theta)
    d = ct.walls_b - ct.centre
    qx = np.floor((c * d[:, 0] - s * d[:, 1]) / f).astype(np.int64) - umin
    qy = np.floor((s * d[:, 0] + c * d[:, 1]) / f).astype(np.int64) - umin
    raster = np.zeros(shape, np.float32)
    raster[qy, qx] = 1.0
    fb = cv2.dft(raster, flags=cv2.DFT_COMPLEX_OUTPUT)
    spec = cv2.mulSpectrums(ct.walls_fft, fb, 0, conjB=True)
    channels = [(spec, count)]
    if free_channel and ct.free_b.shape[0]:
        d = ct.free_b - ct.centre
        fx = np.floor((c * d[:, 0] - s * d[:, 1]) / f).astype(np.int64) - umin
        fy = np.floor((s * d[:, 0] + c * d[:, 1]) / f).astype(np.int64) - umin
        ok = (fx >= 0) & (fx < shape[1]) & (fy >= 0) & (fy < shape[0])
        free_raster = np.zeros(shape, np.float32)
        np.add.at(free_raster, (fy[ok], fx[ok]), ct.free_w[ok])
        ff = cv2.dft(free_raster, flags=cv2.DFT_COMPLEX_OUTPUT)
        channels.append((spec + cv2.mulSpectrums(ct.free_fft, ff, 0, conjB=True), (count + 1) // 2))
    n_r, n_c = shape
    out = []
    for channel, (sp, n) in enumerate(channels):
        corr = cv2.idft(sp, flags=cv2.DFT_REAL_OUTPUT | cv2.DFT_SCALE)
        peak = (corr >= cv2.dilate(corr, _PEAK_KERNEL)) & ct.valid & (corr > 0)
        idx = np.flatnonzero(peak)
        vals = corr.ravel()[idx]
        for k in idx[np.argsort(-vals)[:n]]:
            sr, sc = divmod(int(k), n_c)
            sr = sr if sr < hc_a else sr - n_r
            sc = sc if sc < wc_a else sc - n_c
            t = np.array([(sc - umin) * f, (sr - umin) * f], dtype=np.float64)
            out.append(CoarsePeak(float(corr.flat[k]), channel, theta, t))
    return out


def coarse_peaks(
    ct: CoarseTargets, rotations: Sequence[Rotation], search: SearchConfig
) -> list[CoarsePeak]:
    """Translation peaks of every rotation, the strongest spectrum peaks' rotations with
    many peaks and the free-space channel (the rotation is rarely the weak part; the
    translation is), the rest with a few; peaks below ``search.prune_fraction`` of the
    best of their channel (any rotation) are dropped."""
    peaks: list[CoarsePeak] = []
    for rot in rotations:
        top = rot.rank < search.top_rotations
        count = search.peaks_top_rotation if top else search.min_peaks_per_rotation
        peaks.extend(translation_peaks(ct, rot.theta, count, free_channel=top))
    best = [max((p.value for p in peaks if p.channel == ch), default=0.0) for ch in (0, 1)]
    return [p for p in peaks if p.value >= search.prune_fraction * best[p.channel]]


def spread(items: Sequence[T], limit: int) -> list[T]:
    """An even spread of at most about ``limit`` of ``items`` (every k-th)."""
    return list(items)[:: max(1, math.ceil(len(items) / limit))]


def starts(
    peaks: Sequence[CoarsePeak],
    rotations: Sequence[Rotation],
    hints: Sequence[Pose2D],
    anchors: Sequence[Anchor],
    pa: Prepared,
    pb: Prepared,
    f: int,
    search: SearchConfig,
) -> list[Start]:
    """Pattern-search starts: every coarse peak (steps of half a block and half a spectrum
    bin), every hint ``T_ab`` and every anchor with every rotation (``prior_step_cells``;
    a hint's rotation from ``hint_dtheta_deg``). ``hints`` and ``anchors`` are used as
    given (spread them first)."""
    centre = pb.centre
    dtheta = math.radians(search.theta_res_deg) / 2.0
    out = [
        Start(p.theta, p.t, HypothesisSource.HOUGH, max(1.0, f / 2.0), dtheta, p.value)
        for p in peaks
    ]
    step = search.prior_step_cells
    for hint in hints:
        th, tt = centre_form(world_to_cells(hint, pa, pb), centre)
        out.append(
            Start(
                th, tt, HypothesisSource.HINT, step, math.radians(search.hint_dtheta_deg), math.inf
            )
        )
    for anchor in anchors:
        qa = point_to_cells(anchor.p_a, pa)
        qb = point_to_cells(anchor.p_b, pb)
        for rot in rotations:
            co, si = math.cos(rot.theta), math.sin(rot.theta)
            dx, dy = qb[0] - centre[0], qb[1] - centre[1]
            t = np.array([qa[0] - (co * dx - si * dy), qa[1] - (si * dx + co * dy)])
            out.append(Start(rot.theta, t, HypothesisSource.ANCHOR, step, dtheta, math.inf))
    return out
