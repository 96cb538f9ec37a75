"""Beams that hit a detected robot, dropped from the scan SLAM sees (collaborative runs).

Every LIDAR sees its teammates as obstacles. A teammate moves, so its body in a scan is a
wall that is not there a second later: it pulls the scan matching (the anchor of a team
that starts together slid ~0.14 m in its first seconds, and every transform adopted into
its frame inherited the slide) and leaves occupied cells where the team map then needs a
tie broken. A real robot knows where its teammates are only from what it detects, so the
rule uses Algorithm 1's detections, not the simulator's knowledge of which beam hit which
body: for each detection of this scan, the detector's beams whose endpoint lies within
the target's radius plus :data:`MARGIN_M` of the detected centre (range and bearing as
measured, with their noise) are set to NaN, which SLAM ignores (neither a hit nor free
space). A robot whose centre beam is blocked is not detected and is not masked (the
detector's rule); the controller still gets the whole scan (it must avoid the robot).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D
from collabslam.io.hints import Detection

FloatArray = NDArray[np.float64]

#: Beams ending within the detected robot's radius plus this (m) of its detected centre are
#: dropped: the range noise (2 cm), the bearing noise at 5.6 m (~6 cm) and a cell.
MARGIN_M = 0.12


def drop_detected(
    scans: FloatArray,
    angles: FloatArray,
    found: Sequence[Detection],
    names: Sequence[str],
    radii: FloatArray,
    *,
    margin: float = MARGIN_M,
) -> tuple[FloatArray, int]:
    """A copy of ``scans`` (R, B; metres from each laser) with the beams that end at a
    detected robot set to NaN, and the number of beams dropped. ``found``: this scan's
    detections (range and bearing from the detector's laser to the target's centre)."""
    if not found:
        return scans, 0
    out = np.array(scans, dtype=np.float64, copy=True)
    index = {n: k for k, n in enumerate(names)}
    cos_a, sin_a = np.cos(angles), np.sin(angles)
    dropped = 0
    for d in found:
        i, j = index[d.detector], index[d.target]
        r = out[i]
        cx, cy = d.range * np.cos(d.bearing), d.range * np.sin(d.bearing)
        with np.errstate(invalid="ignore"):
            near = np.hypot(r * cos_a - cx, r * sin_a - cy) <= float(radii[j]) + margin
        near &= np.isfinite(r)
        dropped += int(np.count_nonzero(near))
        r[near] = np.nan
    return out, dropped


def with_poses(
    found: Sequence[Detection], names: Sequence[str], own: Sequence[Pose2D]
) -> list[Detection]:
    """``found`` with each detector's and target's pose set from ``own`` (the poses after
    the SLAM update that used the masked scan)."""
    index = {n: k for k, n in enumerate(names)}
    return [
        dataclasses.replace(
            d, detector_pose=own[index[d.detector]], target_pose=own[index[d.target]]
        )
        for d in found
    ]
