"""The wandering driver (``controller.type: wander``): a reactive controller so runs move;
and battle mode's baseline, wander and shoot on sight (``controller.type: wander_shoot``).

Go ahead, veer to the roomier side, turn in place (one way, until clear) when something is
close in front. It does not explore (that is Algorithm 3, :mod:`collabslam.nav.exploration`);
it is the scenario default because it needs nothing but the scan.

Each scan is cut into three sectors by bearing: front (within 25 degrees of the heading),
left and right (out to 90 degrees). Closer than ``safe_distance`` in front: turn in place
toward the side whose mean range is larger, and keep that direction until the front is
clear. Otherwise drive at ``speed`` (slowing near the safe distance) and steer by the
left-right imbalance plus a random bias redrawn on about 5% of ticks (``jitter``).

The battle baseline (:class:`WanderShootController`) wanders the same way until it sees
an enemy itself (a report it made within ``sight_s``; teammates' reports are not used),
then stops and turns to face the nearest one it sees, naming it as its target (the game
fires when the enemy is in the gun's view).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from collabslam.geometry import wrap_angle
from collabslam.io.config import check_bounds, read_config
from collabslam.robot import ControllerContext, Observation


@dataclass(frozen=True, slots=True)
class WanderConfig:
    """Wander parameters (scenario ``controller.params``).

    Attributes
    ----------
    speed : forward speed when clear, m/s.
    turn_rate : turning speed, rad/s.
    safe_distance : range in front below which the robot turns in place, m.
    jitter : standard deviation of the random steering bias, rad/s.
    """

    speed: float = field(default=0.4, metadata={"ge": 0.0})
    turn_rate: float = field(default=1.0, metadata={"ge": 0.0})
    safe_distance: float = field(default=0.7, metadata={"ge": 0.0})
    jitter: float = field(default=0.2, metadata={"ge": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="wander")


class WanderController:
    """The wandering driver (module docstring); implements the controller protocol."""

    def __init__(self, config: WanderConfig | None = None, *, rng: np.random.Generator) -> None:
        self.config = config or WanderConfig()
        self.rng = rng
        self._turning = 0.0
        self._bias = 0.0
        self._sectors: tuple[slice, slice, slice] | None = None

    def command(self, obs: Observation) -> tuple[float, float]:
        """(v m/s, omega rad/s) for this observation."""
        if not math.isfinite(obs.scan_t):
            return 0.0, 0.0
        cfg = self.config
        if self._sectors is None:
            # Beams are sorted by angle, so each sector is a contiguous slice.
            a = obs.angles
            edge = math.radians(25.0)
            i0, i1 = np.searchsorted(a, [-edge, edge + 1e-12])
            j0, j1 = np.searchsorted(a, [-math.pi / 2, math.pi / 2 + 1e-12])
            self._sectors = (
                slice(int(i0), int(i1)),
                slice(int(i1), int(j1)),
                slice(int(j0), int(i0)),
            )
        front_s, left_s, right_s = self._sectors
        r = np.minimum(obs.ranges, obs.max_range)
        front = float(r[front_s].min()) if front_s.stop > front_s.start else obs.max_range
        left = float(r[left_s].sum()) / max(left_s.stop - left_s.start, 1)
        right = float(r[right_s].sum()) / max(right_s.stop - right_s.start, 1)
        safe = cfg.safe_distance
        if front < safe:
            if self._turning == 0.0:
                self._turning = 1.0 if left >= right else -1.0
            return 0.0, self._turning * cfg.turn_rate
        self._turning = 0.0
        if self.rng.random() < 0.05:
            self._bias = float(self.rng.normal(0.0, cfg.jitter))
        steer = 0.5 * (left - right) / max(obs.max_range, 1e-9) + self._bias
        slow = min(1.0, (front - safe) / max(safe, 1e-9) + 0.3)
        return cfg.speed * slow, max(-1.0, min(1.0, steer)) * cfg.turn_rate


def from_context(ctx: ControllerContext) -> WanderController:
    """The factory behind ``controller.type: wander``: parameters from the scenario."""
    cfg = read_config(WanderConfig, ctx.params, where="controller.params", source=ctx.source)
    return WanderController(cfg, rng=ctx.rng)


@dataclass(frozen=True, slots=True)
class WanderShootConfig:
    """Battle baseline parameters (scenario ``controller.params``).

    Attributes
    ----------
    sight_s : how long after its own last sighting the robot keeps facing an enemy, s.
    face_gain : rad/s per radian of bearing error when facing.
    max_omega : turning speed cap when facing, rad/s.
    wander : the wandering driver's settings.
    """

    sight_s: float = field(default=1.0, metadata={"gt": 0.0})
    face_gain: float = field(default=2.5, metadata={"gt": 0.0})
    max_omega: float = field(default=1.2, metadata={"gt": 0.0})
    wander: WanderConfig = field(default_factory=WanderConfig)

    def __post_init__(self) -> None:
        check_bounds(self, what="wander_shoot")


class WanderShootController:
    """Wander, and shoot on sight (module docstring); controller and Aiming protocols."""

    def __init__(
        self, config: WanderShootConfig | None = None, *, rng: np.random.Generator
    ) -> None:
        self.config = config or WanderShootConfig()
        self.wander = WanderController(self.config.wander, rng=rng)
        self._target: str | None = None

    @property
    def target(self) -> str | None:
        return self._target

    def command(self, obs: Observation) -> tuple[float, float]:
        """(v m/s, omega rad/s) for this observation."""
        cfg = self.config
        game = obs.game
        seen = (
            []
            if game is None
            else [e for e in game.enemies if e.reporter == obs.robot and obs.t - e.t <= cfg.sight_s]
        )
        if not seen:
            self._target = None
            return self.wander.command(obs)
        pose = obs.pose
        near = min(seen, key=lambda e: (math.hypot(e.x - pose.x, e.y - pose.y), e.target))
        self._target = near.target
        bearing = wrap_angle(math.atan2(near.y - pose.y, near.x - pose.x) - pose.theta)
        return 0.0, float(np.clip(cfg.face_gain * bearing, -cfg.max_omega, cfg.max_omega))


def shoot_from_context(ctx: ControllerContext) -> WanderShootController:
    """The factory behind ``controller.type: wander_shoot``."""
    cfg = read_config(WanderShootConfig, ctx.params, where="controller.params", source=ctx.source)
    return WanderShootController(cfg, rng=ctx.rng)
