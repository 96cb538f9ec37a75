"""SLAM over a recorded scan log (a ROS bag or a CARMEN log): the loop ``collabslam slam``
and the benchmarks share, and seeded odometry drift for testing on corrected logs.

The odometry drift model (``--odom-noise a,b``): between consecutive scans the odometry
increment (dx, dy in the previous pose's frame, dtheta) becomes
``dx + N(0, a d)``, ``dy + N(0, a d)``, ``dtheta + N(0, b |dtheta| + b a d)`` with
``d = hypot(dx, dy)``: ``a`` is the relative translation error (0.05 = 5 % of the
distance, per axis), ``b`` the relative rotation error, plus a heading error of ``b a``
radians per metre driven (so a robot driving straight also drifts in heading). The
errors are independent per increment and drawn from the injected generator, so a seed
gives one drifted log.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, compose, relative
from collabslam.io.scans import ScanLog
from collabslam.slam.mapper import Slam, SlamConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class OdometryDrift:
    """Relative odometry errors: ``translation`` (m per m, per axis) and ``rotation``
    (rad per rad; also ``rotation * translation`` rad per m). See the module docstring."""

    translation: float
    rotation: float

    def __post_init__(self) -> None:
        for name, value in (("translation", self.translation), ("rotation", self.rotation)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"odometry drift {name} must be a number >= 0, got {value}")

    def apply(self, poses: list[Pose2D], rng: np.random.Generator) -> list[Pose2D]:
        """The drifted odometry of a sequence of odometry poses (same frame, same start)."""
        if not poses:
            return []
        out = [poses[0]]
        for a, b in zip(poses[:-1], poses[1:], strict=True):
            step = relative(a, b)
            d = math.hypot(step.x, step.y)
            s_xy = self.translation * d
            s_t = self.rotation * abs(step.theta) + self.rotation * self.translation * d
            noisy = Pose2D(
                step.x + float(rng.normal(0.0, s_xy)) if s_xy > 0 else step.x,
                step.y + float(rng.normal(0.0, s_xy)) if s_xy > 0 else step.y,
                step.theta + float(rng.normal(0.0, s_t)) if s_t > 0 else step.theta,
            )
            out.append(compose(out[-1], noisy))
        return out


@dataclass(frozen=True, slots=True)
class LogRun:
    """The result of :func:`run_log`.

    slam : the SLAM object after the last scan (map: ``slam.grid()``).
    stamps : (N,) scan stamps, seconds. trajectory : (N, 3) SLAM poses of every scan
    (optimised), SLAM frame. odometry : (N, 3) the odometry fed to SLAM (drifted if asked),
    relative to the first scan. seconds : wall time of the updates. cpu_seconds : CPU time
    of this process over the updates (the better guide on a shared machine). update_s :
    (N,) wall time of each update. max_range : the usable range the scans were cut at.
    """

    slam: Slam
    stamps: FloatArray
    trajectory: FloatArray
    odometry: FloatArray
    seconds: float
    cpu_seconds: float
    update_s: FloatArray
    max_range: float


def run_log(
    log: ScanLog,
    config: SlamConfig,
    *,
    max_range: float | None = None,
    drift: OdometryDrift | None = None,
    rng: np.random.Generator | None = None,
    progress: Callable[[int], None] | None = None,
) -> LogRun:
    """Run one robot's SLAM over every scan of ``log``.

    Parameters
    ----------
    log : scans with odometry (:func:`collabslam.io.scans.read_scans`).
    config : SLAM settings; its ``laser_pose`` is replaced by the log's.
    max_range : usable range, metres: longer readings count as no return (default: the
        log's ``range_max``; never above it).
    drift : seeded odometry errors added before SLAM (needs ``rng``).
    progress : called with the number of scans done after each update.
    """
    from dataclasses import replace

    if drift is not None and rng is None:
        raise ValueError("odometry drift needs a random generator")
    usable = log.range_max if max_range is None else min(max_range, log.range_max)
    if not (math.isfinite(usable) and usable > 0):
        raise ValueError(f"max_range must be a positive number, got {max_range}")
    odoms = [s.odom for s in log.scans]
    if drift is not None and rng is not None:
        odoms = drift.apply(odoms, rng)
    slam = Slam(replace(config, laser_pose=log.laser_pose))
    times = np.zeros(len(log.scans))
    start = time.perf_counter()
    cpu_start = time.process_time()
    for n, (scan, odom) in enumerate(zip(log.scans, odoms, strict=True)):
        t0 = time.perf_counter()
        slam.update(odom, scan.ranges, scan.angles, max_range=usable)
        times[n] = time.perf_counter() - t0
        if progress is not None:
            progress(n + 1)
    seconds = time.perf_counter() - start
    cpu_seconds = time.process_time() - cpu_start
    return LogRun(
        slam=slam,
        stamps=np.array([s.stamp for s in log.scans]),
        trajectory=slam.trajectory,
        odometry=slam.odometry_trajectory,
        seconds=seconds,
        cpu_seconds=cpu_seconds,
        update_s=times,
        max_range=usable,
    )
