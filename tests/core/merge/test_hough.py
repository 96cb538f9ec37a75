"""Tests of collabslam.merge.hough: spectra, their correlation, rotation peaks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.merge import hough


def test_spectrum_kernel_matches_reference() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 80, (300, 2))
    angles = hough.spectrum_angles(math.radians(2.0))
    np.testing.assert_allclose(
        hough.hough_spectrum(pts, angles), hough.hough_spectrum_reference(pts, angles), rtol=1e-12
    )


def test_spectrum_of_a_line_peaks_at_its_normal() -> None:
    s = np.linspace(0, 100, 400)
    normal = math.radians(120.0)
    direction = normal + math.pi / 2
    pts = np.stack([5 + s * math.cos(direction), 7 + s * math.sin(direction)], axis=1)
    angles = hough.spectrum_angles(math.radians(1.0))
    hs = hough.hough_spectrum(pts, angles)
    assert math.degrees(angles[int(np.argmax(hs))]) == pytest.approx(120.0, abs=1.0)


def test_correlation_recovers_rotation_and_peaks_are_local_maxima() -> None:
    rng = np.random.default_rng(1)
    angles = hough.spectrum_angles(math.radians(1.0))
    # three walls at different angles, rotated by 37 degrees
    pts = []
    for ang, off in ((0.3, 0.0), (1.4, 20.0), (2.2, -10.0)):
        s = rng.uniform(0, 60, 200)
        pts.append(np.stack([off + s * math.cos(ang), s * math.sin(ang)], axis=1))
    p = np.concatenate(pts)
    psi = math.radians(37.0)
    c, si = math.cos(psi), math.sin(psi)
    q = p @ np.array([[c, si], [-si, c]]) + 13.0
    cc = hough.spectrum_correlation(
        hough.hough_spectrum(q, angles), hough.hough_spectrum(p, angles)
    )
    peaks = hough.rotation_peaks(cc, angles, 5)
    assert math.degrees(peaks[0]) == pytest.approx(37.0, abs=0.6)
    bins = np.round(peaks / (math.pi / angles.size)).astype(int)
    # no two hypotheses are neighbouring bins of one peak
    assert np.all(np.abs(np.diff(np.sort(bins))) > 1)
