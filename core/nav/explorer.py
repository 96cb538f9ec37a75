"""Reactive local explorer from the LIDAR alone (the paper's mapless exploration mode).

Reference: "Multi-Agent Collaborative Map Exploration" (uob-ir-g10), Algorithm 3's local
exploration: drive forward, turn away from walls, and free the robot when odometry shows it
has not moved. The behaviour follows Braitenberg-style reactive control (Braitenberg,
"Vehicles", 1984) with a committed turn direction (no dithering) and a recovery routine.

Behaviour per scan (robot frame, beam angles from the heading):

- *Forward*: the free distance ahead is the nearest return inside the robot's swept
  corridor (width ``2 * (radius + side_margin_m)``), not a bearing sector, so a corridor
  the robot fits through reads as open. Speed falls from ``speed`` to ``min_speed`` as that
  distance falls from ``slow_m`` to ``stop_m``. Steering centres the robot between the
  nearest returns on its left and right (corridors) and is pulled toward the most open
  bearing ahead (rooms).
- *Turn*: when the corridor ahead is shorter than ``stop_m``, turn in place toward the side
  with more room and keep that direction until the way ahead is longer than ``clear_m``
  (a dead-end cubby is left by one committed turn of up to 180 degrees).
- *Recover*: if odometry moved less than ``stuck_move_m`` in ``stuck_window_s`` (driving
  into something the scan misses, or wedged), or a turn lasts longer than
  ``turn_timeout_s``, back up for ``backup_s`` and turn for ``unstick_turn_s``, alternating
  the direction on each successive attempt ("then try the other way").
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from collabslam.errors import CollabslamError
from collabslam.io.config import check_bounds
from collabslam.robot import Observation

FloatArray = NDArray[np.float64]


class ExplorerMode(str, enum.Enum):
    FORWARD = "forward"
    TURN = "turn"
    BACKUP = "backup"
    UNSTICK = "unstick"


@dataclass(frozen=True, slots=True)
class ExplorerConfig:
    """Local explorer settings (metres, m/s, rad/s, seconds).

    Attributes
    ----------
    radius : robot radius used for the swept corridor.
    side_margin_m : extra half-width of the swept corridor.
    speed, min_speed : forward speed when clear / near ``stop_m``.
    turn_rate : in-place turning speed.
    stop_m : free distance ahead (from the robot centre) below which it turns in place.
    clear_m : free distance ahead that ends a turn.
    slow_m : free distance ahead below which it slows.
    steer_gain : rad/s per metre of left-right imbalance (corridor centring).
    open_gain : rad/s per radian toward the most open bearing.
    stuck_window_s, stuck_move_m : "has not moved" test on odometry.
    turn_timeout_s : longest in-place turn before recovery.
    backup_s, backup_speed : reverse phase of recovery.
    unstick_turn_s : turning phase of recovery.
    """

    radius: float = field(default=0.225, metadata={"gt": 0.0})
    side_margin_m: float = field(default=0.08, metadata={"gt": 0.0})
    speed: float = field(default=0.4, metadata={"gt": 0.0})
    min_speed: float = field(default=0.08, metadata={"gt": 0.0})
    turn_rate: float = field(default=1.0, metadata={"gt": 0.0})
    stop_m: float = field(default=0.55, metadata={"gt": 0.0})
    clear_m: float = field(default=0.9, metadata={"gt": 0.0})
    slow_m: float = field(default=1.3, metadata={"gt": 0.0})
    steer_gain: float = field(default=0.8, metadata={"gt": 0.0})
    open_gain: float = field(default=0.6, metadata={"gt": 0.0})
    stuck_window_s: float = field(default=4.0, metadata={"gt": 0.0})
    stuck_move_m: float = field(default=0.05, metadata={"gt": 0.0})
    turn_timeout_s: float = field(default=8.0, metadata={"gt": 0.0})
    backup_s: float = field(default=1.2, metadata={"gt": 0.0})
    backup_speed: float = field(default=0.15, metadata={"gt": 0.0})
    unstick_turn_s: float = field(default=1.6, metadata={"gt": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="explorer")
        if not self.stop_m < self.clear_m:
            raise CollabslamError(
                f"explorer stop_m ({self.stop_m}) must be below clear_m ({self.clear_m})"
            )


@dataclass(frozen=True, slots=True)
class ScanSummary:
    """What the explorer reads from one scan (metres, radians)."""

    ahead_m: float  # free distance inside the swept corridor
    left_m: float  # nearest return on the left (beyond the corridor, within 1 m ahead)
    right_m: float
    open_bearing: float  # bearing of the most open direction within +-60 degrees
    left_room: float  # mean capped range on the left half
    right_room: float


def summarise(
    ranges: FloatArray, angles: FloatArray, max_range: float, config: ExplorerConfig
) -> ScanSummary:
    """Reduce a scan to the few numbers the behaviour uses.

    Parameters
    ----------
    ranges : (B,) metres, ``inf`` = no return. angles : (B,) radians from the heading.
    """
    r = np.where(np.isfinite(ranges), ranges, max_range)
    r = np.minimum(r, max_range)
    cos, sin = _cos_sin(angles)
    x = r * cos
    y = r * sin
    hit = np.isfinite(ranges) & (ranges < max_range)
    half = config.radius + config.side_margin_m
    in_corridor = hit & (x > 0.0) & (np.abs(y) <= half)
    ahead = float(x[in_corridor].min()) if in_corridor.any() else max_range
    near = hit & (x > -config.radius) & (x < 1.0)
    left = near & (y > 0)
    right = near & (y < 0)
    left_m = float(y[left].min()) if left.any() else max_range
    right_m = float(-y[right].max()) if right.any() else max_range
    fwd = np.abs(angles) <= math.radians(60.0)
    if fwd.any():
        k = max(1, int(fwd.sum()) // 12)
        smooth = np.convolve(r[fwd], np.ones(k) / k, mode="same")
        open_bearing = float(angles[fwd][int(np.argmax(smooth))])
    else:
        open_bearing = 0.0
    lhalf, rhalf = angles > 0, angles < 0
    return ScanSummary(
        ahead_m=ahead,
        left_m=left_m,
        right_m=right_m,
        open_bearing=open_bearing,
        left_room=float(r[lhalf].mean()) if lhalf.any() else 0.0,
        right_room=float(r[rhalf].mean()) if rhalf.any() else 0.0,
    )


_TRIG: list[tuple[FloatArray, FloatArray, FloatArray]] = []


def _cos_sin(angles: FloatArray) -> tuple[FloatArray, FloatArray]:
    """cos and sin of a scan's beam angles, kept for the last array seen (a LIDAR's
    angles are one array for the whole run; any other array is computed afresh)."""
    if _TRIG and _TRIG[0][0] is angles and _TRIG[0][0].shape == angles.shape:
        return _TRIG[0][1], _TRIG[0][2]
    pair = (np.cos(angles), np.sin(angles))
    _TRIG[:] = [(angles, *pair)]
    return pair


def free_ahead(
    ranges: FloatArray, angles: FloatArray, max_range: float, half_width: float
) -> float:
    """Distance (m) to the nearest return ahead inside a corridor of ``half_width`` on the
    heading; ``max_range`` when it is clear."""
    hit = np.isfinite(ranges) & (ranges < max_range)
    r = np.where(hit, ranges, 0.0)
    cos, sin = _cos_sin(angles)
    x = r * cos
    y = r * sin
    inside = hit & (x > 0.0) & (np.abs(y) <= half_width)
    return float(x[inside].min()) if inside.any() else max_range


class LocalExplorer:
    """The reactive explorer; ``command(obs)`` implements the controller protocol
    (:class:`collabslam.robot.Controller`)."""

    def __init__(self, config: ExplorerConfig | None = None, *, rng: np.random.Generator) -> None:
        self.config = config or ExplorerConfig()
        self.rng = rng
        self.mode = ExplorerMode.FORWARD
        self._turn_dir = 1.0
        self._mode_t = 0.0
        self._attempt = 0
        self._last_recovery_t = 0.0
        self._history: deque[tuple[float, float, float]] = deque()
        self.recoveries = 0

    def reset(self, t: float) -> None:
        """Start afresh at time ``t`` (forget the odometry history and the mode)."""
        self.mode = ExplorerMode.FORWARD
        self._mode_t = t
        self._history.clear()

    def _set(self, mode: ExplorerMode, t: float) -> None:
        self.mode = mode
        self._mode_t = t
        if mode in (ExplorerMode.FORWARD, ExplorerMode.TURN):
            self._history.clear()

    def _stuck(self, t: float, x: float, y: float) -> bool:
        cfg = self.config
        self._history.append((t, x, y))
        while self._history and self._history[0][0] < t - cfg.stuck_window_s:
            self._history.popleft()
        t0, x0, y0 = self._history[0]
        return t - t0 >= cfg.stuck_window_s - 1e-9 and math.hypot(x - x0, y - y0) < cfg.stuck_move_m

    def command(self, obs: Observation) -> tuple[float, float]:
        """(v m/s, omega rad/s) for this observation."""
        if not math.isfinite(obs.scan_t):
            return 0.0, 0.0
        cfg = self.config
        t = obs.t
        s = summarise(obs.ranges, obs.angles, obs.max_range, cfg)
        elapsed = t - self._mode_t
        if self.mode is ExplorerMode.BACKUP:
            if elapsed < cfg.backup_s:
                return -cfg.backup_speed, 0.0
            self._set(ExplorerMode.UNSTICK, t)
            elapsed = 0.0
        if self.mode is ExplorerMode.UNSTICK:
            if elapsed < cfg.unstick_turn_s:
                return 0.0, self._turn_dir * cfg.turn_rate
            self._set(ExplorerMode.FORWARD, t)
        if self.mode is ExplorerMode.TURN:
            if s.ahead_m >= cfg.clear_m:
                self._set(ExplorerMode.FORWARD, t)
            elif elapsed > cfg.turn_timeout_s:
                return self._recover(t)
            else:
                return 0.0, self._turn_dir * cfg.turn_rate
        # FORWARD
        if s.ahead_m < cfg.stop_m:
            room = s.left_room - s.right_room
            self._turn_dir = (
                1.0
                if room > 0.05
                else -1.0
                if room < -0.05
                else (1.0 if self.rng.random() < 0.5 else -1.0)
            )
            self._set(ExplorerMode.TURN, t)
            return 0.0, self._turn_dir * cfg.turn_rate
        if self._stuck(t, obs.odom.x, obs.odom.y):
            return self._recover(t)
        if t - self._last_recovery_t > 2.0 * cfg.stuck_window_s:
            self._attempt = 0  # moving freely again: the next recovery starts afresh
        frac = (s.ahead_m - cfg.stop_m) / max(cfg.slow_m - cfg.stop_m, 1e-6)
        v = cfg.min_speed + (cfg.speed - cfg.min_speed) * min(1.0, max(0.0, frac))
        centre = min(s.left_m, 1.0) - min(s.right_m, 1.0)
        omega = cfg.steer_gain * centre + cfg.open_gain * s.open_bearing
        omega = float(np.clip(omega, -cfg.turn_rate, cfg.turn_rate))
        return v, omega

    def _recover(self, t: float) -> tuple[float, float]:
        cfg = self.config
        self.recoveries += 1
        self._attempt += 1
        self._last_recovery_t = t
        if self._attempt > 1:
            self._turn_dir = -self._turn_dir  # then try the other way
        self._set(ExplorerMode.BACKUP, t)
        self._history.clear()
        return -cfg.backup_speed, 0.0
