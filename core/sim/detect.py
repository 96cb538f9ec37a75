"""Robot detection from LIDAR scans: Algorithm 1 of the paper.

Reference: "Multi-Agent Collaborative Map Exploration", Algorithm 1 (robot detection):
for each robot ``d`` that scans and each other robot ``r``, take the distance ``D`` and the
bearing ``theta`` (relative to ``d``'s heading) from ``d``'s sensor to ``r``'s centre;
``r`` is detected when ``D <= range_max``, ``|theta| <= fov / 2`` and the scan beam nearest
``theta`` is not stopped before reaching ``r``'s body. The beam meets ``r``'s surface at
about ``D - radius``, not at the centre, so the test is
``range[beam] >= D - radius - tolerance`` (a beam with no return, ``inf``, is not stopped);
``tolerance`` absorbs the range noise and the cell discretisation of the walls.

Only the beam at ``theta`` is consulted: a robot whose centre beam is blocked is not
detected even if part of its body is visible, and one whose centre beam is clear is
detected even if the rest of it is hidden. Cost: ``O(N_d * N_r)`` per scan step, vectorised
over targets. Angles on the field-of-view and range edges count as inside (with
:data:`EDGE_EPS` slack for rounding).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from numpy.typing import NDArray

from collabslam.errors import LogFormatError, ScenarioError
from collabslam.geometry import Pose2D
from collabslam.io import log as runlog
from collabslam.io.hints import Detection

FloatArray = NDArray[np.float64]

#: Slack (metres and radians) on the range and field-of-view edges, for float rounding.
EDGE_EPS = 1e-9


@dataclass(frozen=True, slots=True)
class DetectorConfig:
    """Sensor settings Algorithm 1 uses.

    fov : field of view, radians (centred on the heading).
    max_range : metres.
    tolerance : metres a beam may fall short of the target's surface and still count.
    range_std, bearing_std : noise (metres, radians) on the reported range and bearing.
    """

    fov: float
    max_range: float
    tolerance: float = 0.05
    range_std: float = 0.02
    bearing_std: float = 0.01


@numba.njit(cache=True, nogil=True)
def _pairs_kernel(
    sensors: FloatArray,
    scans: FloatArray,
    angle0: float,
    increment: float,
    full_circle: bool,
    centres: FloatArray,
    radii: FloatArray,
    detectors: NDArray[np.bool_],
    fov: float,
    max_range: float,
    tolerance: float,
    seen: NDArray[np.bool_],
    distance: FloatArray,
    bearing: FloatArray,
) -> None:
    n_beam = scans.shape[1]
    for i in range(sensors.shape[0]):
        if not detectors[i]:
            continue
        for j in range(centres.shape[0]):
            if j == i:
                continue
            dx = centres[j, 0] - sensors[i, 0]
            dy = centres[j, 1] - sensors[i, 1]
            d = math.sqrt(dx * dx + dy * dy)
            b = (math.atan2(dy, dx) - sensors[i, 2] + math.pi) % (2.0 * math.pi) - math.pi
            distance[i, j] = d
            bearing[i, j] = b
            if d > max_range + EDGE_EPS or abs(b) > fov / 2.0 + EDGE_EPS:
                continue
            k = int(np.rint((b - angle0) / increment))
            if full_circle:
                k %= n_beam
            if k < 0 or k >= n_beam:
                continue
            seen[i, j] = scans[i, k] >= d - radii[j] - tolerance


def visible(
    sensors: FloatArray,
    scans: FloatArray,
    angles: FloatArray,
    centres: FloatArray,
    radii: FloatArray,
    detectors: NDArray[np.bool_],
    config: DetectorConfig,
) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """Algorithm 1's test for every (detector, target) pair.

    Parameters
    ----------
    sensors : (R, 3) sensor poses (x m, y m, theta rad), map frame.
    scans : (R, B) each robot's scan, metres (``inf`` = no return).
    angles : (B,) beam angles relative to the heading, radians, evenly spaced increasing.
    centres : (R, 2) robot centres, metres, map frame. radii : (R,) metres.
    detectors : (R,) bool, which robots look for others.

    Returns
    -------
    seen : (R, R) bool, ``seen[i, j]``: detector ``i`` detects ``j`` (False on the diagonal
    and for non-detectors). distance : (R, R) metres. bearing : (R, R) radians in
    [-pi, pi), of ``j`` from ``i``'s sensor and heading (filled for detector rows).
    """
    n = centres.shape[0]
    seen = np.zeros((n, n), dtype=np.bool_)
    distance = np.zeros((n, n))
    bearing = np.zeros((n, n))
    beams = angles.shape[0]
    if beams == 0 or n < 2:
        return seen, distance, bearing
    inc = float(angles[1] - angles[0]) if beams > 1 else 1.0
    full = beams > 1 and beams * inc >= 2.0 * math.pi - 1e-9
    _pairs_kernel(
        np.ascontiguousarray(sensors, dtype=np.float64),
        np.ascontiguousarray(scans, dtype=np.float64),
        float(angles[0]),
        inc,
        full,
        np.ascontiguousarray(centres, dtype=np.float64),
        np.ascontiguousarray(radii, dtype=np.float64),
        np.ascontiguousarray(detectors, dtype=np.bool_),
        float(config.fov),
        float(config.max_range),
        float(config.tolerance),
        seen,
        distance,
        bearing,
    )
    return seen, distance, bearing


def visible_reference(
    sensor: Pose2D,
    ranges: list[float],
    angles: list[float],
    centre: tuple[float, float],
    radius: float,
    config: DetectorConfig,
) -> bool:
    """Slow, obvious Algorithm 1 for one pair (tests compare :func:`visible` with it)."""
    d = math.dist((sensor.x, sensor.y), centre)
    theta = math.atan2(centre[1] - sensor.y, centre[0] - sensor.x) - sensor.theta
    theta = (theta + math.pi) % (2.0 * math.pi) - math.pi
    if d > config.max_range + EDGE_EPS or abs(theta) > config.fov / 2.0 + EDGE_EPS:
        return False
    best, best_gap = None, math.inf
    for i, a in enumerate(angles):
        gap = abs((a - theta + math.pi) % (2.0 * math.pi) - math.pi)
        if gap < best_gap - 1e-12:
            best, best_gap = i, gap
    step = abs(angles[1] - angles[0]) if len(angles) > 1 else math.inf
    if best is None or best_gap > step / 2.0 + 1e-9:
        return False
    return ranges[best] >= d - radius - config.tolerance


def detect_step(
    t: float,
    names: list[str],
    sensors: FloatArray,
    scans: FloatArray,
    angles: FloatArray,
    centres: FloatArray,
    radii: FloatArray,
    detectors: list[bool],
    own_poses: list[Pose2D],
    config: DetectorConfig,
    rng: np.random.Generator,
) -> list[Detection]:
    """Every detection at one scan step (all detector/target pairs at once).

    Parameters
    ----------
    names : the R robots. sensors : (R, 3) sensor poses. scans : (R, B) ranges, metres.
    angles : (B,). centres : (R, 2) true centres. radii : (R,).
    detectors : which robots run Algorithm 1. own_poses : each robot's pose estimate in its
    own frame (reported as ``detector_pose`` and ``target_pose``).
    rng : draws the range and bearing noise, in detector-then-target order.
    """
    seen_grid, distance, bearing = visible(
        sensors, scans, angles, centres, radii, np.asarray(detectors, dtype=bool), config
    )
    ii, jj = np.nonzero(seen_grid)  # row-major: detector order, then target order
    if ii.size == 0:
        return []
    noise = rng.normal(0.0, 1.0, (ii.size, 2))
    out: list[Detection] = []
    for m in range(ii.size):
        i, j = int(ii[m]), int(jj[m])
        out.append(
            Detection(
                t=t,
                detector=names[i],
                target=names[j],
                range=max(float(distance[i, j] + config.range_std * noise[m, 0]), 0.0),
                bearing=float(
                    (bearing[i, j] + config.bearing_std * noise[m, 1] + math.pi) % (2.0 * math.pi)
                    - math.pi
                ),
                detector_pose=own_poses[i],
                target_pose=own_poses[j],
            )
        )
    return out


@dataclass(frozen=True, slots=True)
class LogDetectionResult:
    """Offline detections and the settings they were computed with."""

    detections: tuple[Detection, ...]
    config: DetectorConfig
    detectors: tuple[str, ...]
    scan_steps: int
    #: The log ends with a summary line (the run finished or was stopped cleanly).
    finished: bool = True
    #: What the caller should tell the user (an unfinished or interrupted log).
    warnings: tuple[str, ...] = ()

    def summary(self) -> str:
        """One line: how many detections, in how many scan steps, per detector/target pair."""
        pairs: dict[str, int] = {}
        for d in self.detections:
            key = f"{d.detector} -> {d.target}"
            pairs[key] = pairs.get(key, 0) + 1
        detail = ", ".join(f"{k}: {v}" for k, v in sorted(pairs.items())) or "none"
        return f"{len(self.detections)} detections in {self.scan_steps} scan steps ({detail})"


def detect_log(
    path: str | Path,
    *,
    fov_deg: float | None = None,
    max_range: float | None = None,
    detectors: list[str] | None = None,
    rng: np.random.Generator,
) -> LogDetectionResult:
    """Re-run Algorithm 1 on a log's logged scans and true poses with other settings.

    Occlusion comes from the logged scans, so the field of view and range can only shrink:
    ``fov_deg`` above the logged LIDAR's, or ``max_range`` above its range, is an error
    (nothing in the log says what lay beyond). ``detectors`` defaults to the robots the
    scenario marked as detectors. The tolerance and noise are the logged run's.

    Raises
    ------
    LogFormatError
        For a malformed log (with the line number). ScenarioError for impossible settings.
    """
    header = runlog.read_log_header(path)
    lidar = header.lidar
    names = [r.name for r in header.robots]
    radii = np.array([r.radius for r in header.robots])
    beams, angle_min, increment = lidar.beams, lidar.angle_min, lidar.angle_increment
    logged_range, logged_fov, range_std = lidar.max_range, lidar.fov_deg, lidar.range_std
    mount_x = lidar.mount_x
    resolution = header.map.resolution
    noise = header.detection
    default_detectors = [r.name for r in header.robots if r.detector]
    end = runlog.log_end(path)
    fov = logged_fov if fov_deg is None else fov_deg
    rng_max = logged_range if max_range is None else max_range
    if not 0 < fov <= logged_fov + 1e-9:
        raise ScenarioError(
            f"must be in (0, {logged_fov:g}] degrees (the logged LIDAR's field of view), "
            f"got {fov:g}",
            key="fov_deg",
        )
    if not 0 < rng_max <= logged_range + 1e-9:
        raise ScenarioError(
            f"must be in (0, {logged_range:g}] m (the logged LIDAR's range), got {rng_max:g}",
            key="max_range",
        )
    chosen = default_detectors if detectors is None else detectors
    for name in chosen:
        if name not in names:
            raise ScenarioError(
                f"no robot named {name!r} in the log (robots: {', '.join(names)})",
                key="detectors",
            )
    config = DetectorConfig(
        fov=math.radians(fov),
        max_range=rng_max,
        tolerance=max(3.0 * range_std, resolution),
        range_std=noise.range_std,
        bearing_std=noise.bearing_std,
    )
    angles = angle_min + increment * np.arange(beams, dtype=np.float64)
    mask = [n in chosen for n in names]
    found: list[Detection] = []
    steps = 0
    for step in runlog.scan_steps(path):
        if any(n not in step.true for n in names) or any(
            mask[i] and n not in step.scans for i, n in enumerate(names)
        ):
            continue
        steps += 1
        true = np.array([step.true[n] for n in names])
        scans = np.full((len(names), beams), np.inf)
        for i, n in enumerate(names):
            if n in step.scans:
                if step.scans[n].shape[0] != beams:
                    raise LogFormatError(
                        f"scan of {n} at t={step.t:g} has "
                        f"{step.scans[n].shape[0]} beams, header says {beams}",
                        path=path,
                    )
                scans[i] = step.scans[n]
        sensors = true.copy()
        sensors[:, 0] += mount_x * np.cos(true[:, 2])
        sensors[:, 1] += mount_x * np.sin(true[:, 2])
        own = [Pose2D(*step.own[n]) for n in names]
        found += detect_step(
            step.t, names, sensors, scans, angles, true[:, :2], radii, mask, own, config, rng
        )
    if steps == 0:
        raise LogFormatError(
            "no tick has the detectors' scans logged (a run logs every K-th scan with the "
            "scenario's scans_every: K)",
            path=path,
        )
    warnings: list[str] = []
    if end is None:
        warnings.append(
            "unfinished log (no summary line: the run was killed, crashed or is still "
            f"running); detections cover its {steps} complete scan steps"
        )
    elif end.get("interrupted") is True:
        warnings.append(f"the run was interrupted at t = {end.get('t')} s")
    return LogDetectionResult(
        tuple(found), config, tuple(chosen), steps, finished=end is not None,
        warnings=tuple(warnings),
    )  # fmt: skip
