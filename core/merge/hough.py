"""Hough spectra and rotation hypotheses for map merging.

Carpin, S. (2008). "Fast and accurate map merging for multi-robot systems." Autonomous
Robots 25(3), 305-316 -- section 3: the Hough spectrum ``HS(theta) = sum_rho H(rho, theta)^2``
of a map's occupied cells is invariant to translation, and rotating the map by ``psi`` shifts
it circularly by ``psi``. The circular cross-correlation of two spectra therefore peaks at
the rotations that align the maps. Because ``HS`` has period pi, every peak ``psi`` also
stands for ``psi + pi``; callers must test both.

Points are in cell units, ``(x, y) = (col, row)`` continuous coordinates of a nav-layout grid
(row 0 = lowest y), so angles here are the same as map-frame angles up to the grids' yaws.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from collabslam.merge import _kernels

FloatArray = NDArray[np.float64]


def spectrum_angles(theta_res: float) -> FloatArray:
    """Angles ``[0, pi)`` of the spectrum bins, radians; ``theta_res`` in radians.

    The bin count is rounded so that the bins tile pi exactly (period of the spectrum).
    """
    if not (math.isfinite(theta_res) and 0.0 < theta_res <= math.pi / 4):
        raise ValueError(f"theta resolution must be in (0, 45] degrees, got {theta_res} rad")
    n = max(4, int(round(math.pi / theta_res)))
    return np.arange(n, dtype=np.float64) * (math.pi / n)


def _spectrum_kernel(xs: FloatArray, ys: FloatArray, angles: FloatArray, rmax: float) -> FloatArray:
    """Unnormalised spectrum: per angle, the sum of squared counts of one-cell rho bins of
    the centred points (compiled: core/merge/_kernels.c)."""
    out = np.empty(angles.shape[0])
    _kernels.spectrum(xs, ys, angles, rmax, out)
    return out


def hough_spectrum(points: FloatArray, angles: FloatArray) -> FloatArray:
    """Hough spectrum of a point set (fast kernel).

    Parameters
    ----------
    points : (K, 2) float, cell units (x, y). Translation does not change the spectrum.
    angles : (A,) float, radians, the normal angles of the Hough lines (``spectrum_angles``).

    Returns
    -------
    (A,) float64, ``HS`` normalised to max 1 (all zeros for an empty point set). Rho bins
    are one cell wide.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros(angles.shape[0])
    centred = pts - pts.mean(axis=0)
    rmax = float(np.sqrt((centred**2).sum(axis=1)).max())
    hs = _spectrum_kernel(
        np.ascontiguousarray(centred[:, 0]),
        np.ascontiguousarray(centred[:, 1]),
        np.ascontiguousarray(angles, dtype=np.float64),
        rmax,
    )
    top = hs.max()
    return hs / top if top > 0 else hs


def hough_spectrum_reference(points: FloatArray, angles: FloatArray) -> FloatArray:
    """Slow obvious version of :func:`hough_spectrum` (full H(rho, theta) table)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return np.zeros(angles.shape[0])
    centred = pts - pts.mean(axis=0)
    rmax = float(np.sqrt((centred**2).sum(axis=1)).max())
    nrho = int(2.0 * rmax) + 3
    table = np.zeros((angles.shape[0], nrho))
    for k, a in enumerate(angles):
        rho = centred[:, 0] * math.cos(a) + centred[:, 1] * math.sin(a)
        for r in np.floor(rho + rmax + 1.0).astype(np.int64):
            table[k, r] += 1.0
    hs = (table**2).sum(axis=1)
    return hs / hs.max()


def spectrum_correlation(hs_a: FloatArray, hs_b: FloatArray) -> FloatArray:
    """Circular cross-correlation ``CC[k] = sum_i HS_a[i + k] HS_b[i]`` (by FFT).

    If map A is map B rotated by ``psi`` (``p_A = R(psi) p_B + t``), ``CC`` peaks at
    ``k = psi / bin`` (mod pi).
    """
    fa = np.fft.rfft(hs_a)
    fb = np.fft.rfft(hs_b)
    return np.fft.irfft(fa * np.conj(fb), n=hs_a.shape[0])


def rotation_peaks(cc: FloatArray, angles: FloatArray, count: int) -> FloatArray:
    """The ``count`` highest *local maxima* of a circular correlation, as angles in [0, pi).

    A bin is a local maximum when it is >= its left and > its right neighbour (circularly),
    so a flat-topped peak yields one hypothesis, not several neighbours of the same peak.
    Each angle is refined below the bin size by a parabola through the peak and its two
    neighbours. Fewer than ``count`` angles are returned if the correlation has fewer maxima.
    """
    left = np.roll(cc, 1)
    right = np.roll(cc, -1)
    idx = np.flatnonzero((cc >= left) & (cc > right))
    idx = idx[np.argsort(-cc[idx], kind="stable")][:count]
    step = math.pi / angles.shape[0]
    out = np.empty(idx.shape[0])
    for n, i in enumerate(idx):
        y0, y1, y2 = float(left[i]), float(cc[i]), float(right[i])
        denom = y0 - 2.0 * y1 + y2
        delta = 0.5 * (y0 - y2) / denom if denom < 0 else 0.0
        out[n] = ((i + max(-0.5, min(0.5, delta))) * step) % math.pi
    return out
