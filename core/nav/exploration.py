"""Algorithm 3 of the paper: alternate local exploration and frontier navigation.

Reference: "Multi-Agent Collaborative Map Exploration" (uob-ir-g10), Algorithm 3: explore
locally for N seconds, then run a navigation cycle: ``P = find_unexplored(G)`` on the map
``G``, an A* path to ``P``, and the waypoint controller along it; repeat.

This controller implements the controller protocol of :mod:`collabslam.robot`,
``command(obs) -> (v, omega)``, with
``obs.slam.grid()`` as ``G`` and ``obs.slam_pose`` as the robot's pose (both in the robot's
own SLAM frame). Without SLAM it can only explore locally.

The cycle, as a small state machine (:class:`Phase`):

- ``LOCAL`` for ``local_s`` seconds: :class:`~collabslam.nav.explorer.LocalExplorer`.
- ``NAVIGATE``: build the costmap, pick the best frontier (:func:`frontier.find_unexplored`
  with the blacklist), plan with A* (shortcut), follow the waypoints; replan every
  ``replan_s`` seconds as the map grows. Ends when the goal is reached (the goal is then
  blacklisted: the robot has looked from there, so a frontier that survives it cannot be
  cleared from there), after ``nav_timeout_s``, or when the watchdog fires: in
  ``watchdog_s`` the robot neither moved ``watchdog_progress_m`` nor shortened its remaining
  path by as much (stuck; a frontier that recedes as the map grows is not "stuck"), or an
  obstacle closer than ``obstacle_stop_m`` blocks the way ``max_blocked`` times. A goal that
  fails is blacklisted and the robot goes back to ``LOCAL`` (whose recovery backs it out).
- ``DONE`` after ``done_after`` navigation cycles in a row found no reachable frontier: the
  robot stops; the map is explored as far as this robot can tell.

Every parameter is in :class:`ExplorationConfig`; :func:`config_from_params` fills it from
a scenario's ``controller.params`` with the configuration reader (nested sections for the
components; unknown keys are errors with a suggestion, bad values name the key).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D
from collabslam.io.config import check_bounds, read_config
from collabslam.nav import astar, costmap, frontier
from collabslam.nav.controller import ControllerConfig, FollowStatus, WaypointFollower
from collabslam.nav.explorer import ExplorerConfig, LocalExplorer, free_ahead
from collabslam.robot import ControllerContext, Observation


class Phase(str, enum.Enum):
    LOCAL = "local"
    NAVIGATE = "navigate"
    DONE = "done"


@dataclass(frozen=True, slots=True)
class ExplorationConfig:
    """Algorithm 3's parameters (seconds, metres); nested sections for each component.

    Attributes
    ----------
    local_s : N, seconds of local exploration between navigation cycles.
    first_local_s : local exploration at the start (the map is empty before it).
    replan_s : replanning period while navigating.
    nav_timeout_s : longest navigation cycle.
    watchdog_s, watchdog_progress_m : the stuck test (see module docstring).
    obstacle_stop_m : free distance ahead (swept corridor) that stops navigation to replan.
    max_blocked : stops in one cycle before the goal is given up.
    max_goal_tries : frontiers tried per cycle when planning fails.
    keep_goal_m : on a replan the current goal is kept while it still looks at a frontier
        (:func:`frontier.still_useful`); otherwise a new goal this close to the old one is
        preferred (even if another now scores higher), so the robot does not dither.
    blacklist_s : seconds a failed or reached goal stays blacklisted.
    done_after : empty cycles in a row before the robot stops for good.
    smooth : shortcut the A* path before following it.
    costmap, frontier, controller, explorer : component settings.
    """

    local_s: float = field(default=2.0, metadata={"gt": 0.0})
    first_local_s: float = field(default=3.0, metadata={"ge": 0.0})
    replan_s: float = field(default=4.0, metadata={"gt": 0.0})
    nav_timeout_s: float = field(default=90.0, metadata={"gt": 0.0})
    watchdog_s: float = field(default=8.0, metadata={"gt": 0.0})
    watchdog_progress_m: float = field(default=0.2, metadata={"ge": 0.0})
    obstacle_stop_m: float = field(default=0.35, metadata={"ge": 0.0})
    max_blocked: int = field(default=3, metadata={"ge": 0})
    max_goal_tries: int = field(default=3, metadata={"ge": 0})
    keep_goal_m: float = field(default=1.0, metadata={"ge": 0.0})
    blacklist_s: float = field(default=180.0, metadata={"ge": 0.0})
    done_after: int = field(default=3, metadata={"ge": 0})
    smooth: bool = True
    costmap: costmap.CostmapConfig = field(
        default_factory=lambda: costmap.CostmapConfig(robot_radius_m=0.25)
    )
    frontier: frontier.FrontierConfig = field(default_factory=frontier.FrontierConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)

    def __post_init__(self) -> None:
        check_bounds(self, what="exploration")


def config_from_params(
    params: Mapping[str, Any],
    *,
    source: Path | None = None,
    where: str = "controller.params",
    base: ExplorationConfig | None = None,
) -> ExplorationConfig:
    """:class:`ExplorationConfig` from a scenario's ``controller.params`` mapping; keys left
    out keep the value of ``base`` (default: :class:`ExplorationConfig`'s defaults).

    >>> cfg = config_from_params({"local_s": 5, "costmap": {"unknown": "allow"}})
    >>> cfg.local_s, cfg.costmap.unknown.value, cfg.costmap.robot_radius_m
    (5.0, 'allow', 0.25)
    """
    return read_config(ExplorationConfig, params, where=where, source=source, base=base)


@dataclass(frozen=True, slots=True)
class CycleEvent:
    """One thing Algorithm 3 did (kept in :attr:`Algorithm3.events` for logs and benches)."""

    t: float
    what: str  # "goal", "arrived", "stuck", "timeout", "blocked", "no_frontier", "no_path", "done"
    goal: tuple[float, float] | None = None
    detail: str = ""


class Algorithm3:
    """The exploring controller (see module docstring)."""

    def __init__(
        self, config: ExplorationConfig | None = None, *, rng: np.random.Generator
    ) -> None:
        self.config = config or ExplorationConfig()
        self.local = LocalExplorer(self.config.explorer, rng=rng)
        self.follower = WaypointFollower(self.config.controller)
        self.blacklist = frontier.Blacklist()
        self.phase = Phase.LOCAL
        self.events: list[CycleEvent] = []
        self._phase_t = 0.0
        self._local_for = self.config.first_local_s
        self._goal: tuple[float, float] | None = None
        self._planned_t = 0.0
        self._best_remaining = math.inf
        self._progress_t = 0.0
        self._anchor = (0.0, 0.0)
        self._blocked = 0
        self._empty_cycles = 0

    @property
    def goal(self) -> tuple[float, float] | None:
        return self._goal

    def _log(self, t: float, what: str, detail: str = "") -> None:
        self.events.append(CycleEvent(t, what, self._goal, detail))

    def _to_local(self, t: float, seconds: float) -> None:
        self.phase = Phase.LOCAL
        self._phase_t = t
        self._local_for = seconds
        self._goal = None
        self.local.reset(t)

    def _fail_goal(self, t: float, what: str) -> None:
        if self._goal is not None:
            self.blacklist.add(self._goal, t)
        self._log(t, what)
        self._to_local(t, self.config.local_s)

    def _plan(self, obs: Observation, pose: Pose2D) -> bool:
        """Choose a frontier and a path to it; False when there is none."""
        assert obs.slam is not None
        cfg = self.config
        grid = obs.slam.grid()
        cm = costmap.build(grid, cfg.costmap)
        self.blacklist.expire(obs.t, cfg.blacklist_s)
        if self._goal is not None and frontier.still_useful(
            grid, cm, self._goal, config=cfg.frontier
        ):
            try:  # keep the goal while it still looks at a frontier (no dithering)
                result = astar.plan(
                    cm,
                    (pose.x, pose.y),
                    self._goal,
                    smooth=cfg.smooth,
                    max_snap_m=cfg.frontier.max_snap_m,
                )
            except CollabslamError:
                pass
            else:
                self._follow(result, obs.t)
                return True
        try:
            found = frontier.find_unexplored(
                grid, pose, config=cfg.frontier, costmap=cm, blacklist=self.blacklist
            )
        except CollabslamError as exc:  # the robot's own cell is not in the map yet
            self._log(obs.t, "no_path", str(exc))
            return False
        if not found:
            self._empty_cycles += 1
            self._log(obs.t, "no_frontier")
            return False
        candidates = list(found[: cfg.max_goal_tries])
        if self._goal is not None:  # hysteresis: keep chasing the same frontier while it lasts
            same = min(found, key=lambda f: math.dist(f.goal, self._goal or f.goal))
            if math.dist(same.goal, self._goal) <= cfg.keep_goal_m:
                candidates = [same, *[c for c in candidates if c is not same]]
        for candidate in candidates:
            try:
                result = astar.plan(
                    cm,
                    (pose.x, pose.y),
                    candidate.goal,
                    smooth=cfg.smooth,
                    max_snap_m=cfg.frontier.max_snap_m,
                )
            except CollabslamError as exc:
                self.blacklist.add(candidate.goal, obs.t)
                self._log(obs.t, "no_path", str(exc))
                continue
            self._empty_cycles = 0
            new_goal = self._goal is None or math.dist(self._goal, candidate.goal) > cfg.keep_goal_m
            self._goal = candidate.goal
            self._follow(result, obs.t)
            if new_goal:
                self._best_remaining = math.inf
                self._progress_t = obs.t
                self._anchor = (pose.x, pose.y)
                self._log(
                    obs.t,
                    "goal",
                    f"{candidate.size_m:.2f} m frontier, {result.length_m:.2f} m away",
                )
            return True
        return False

    def _follow(self, result: astar.PlanResult, t: float) -> None:
        self.follower.set_path(result.path[1:] if len(result.path) > 1 else result.path)
        self._planned_t = t

    def command(self, obs: Observation) -> tuple[float, float]:
        """(v m/s, omega rad/s) for this observation (controller protocol)."""
        cfg = self.config
        t = obs.t
        if self.phase is Phase.DONE:
            return 0.0, 0.0
        if self.phase is Phase.LOCAL:
            if obs.slam is None or obs.slam_pose is None or t - self._phase_t < self._local_for:
                return self.local.command(obs)
            self.phase = Phase.NAVIGATE
            self._phase_t = t
            self._blocked = 0
            self._goal = None
            if not self._plan(obs, obs.slam_pose):
                if self._empty_cycles >= cfg.done_after:
                    self.phase = Phase.DONE
                    self._log(t, "done")
                    return 0.0, 0.0
                self._to_local(t, cfg.local_s)
                return self.local.command(obs)
        assert obs.slam_pose is not None
        pose = obs.slam_pose
        if t - self._phase_t > cfg.nav_timeout_s:
            self._fail_goal(t, "timeout")
            return self.local.command(obs)
        if t - self._planned_t >= cfg.replan_s and not self._plan(obs, pose):
            self._to_local(t, cfg.local_s)
            return self.local.command(obs)
        remaining = self.follower.remaining_m(pose)
        moved = math.hypot(pose.x - self._anchor[0], pose.y - self._anchor[1])
        if (
            remaining < self._best_remaining - cfg.watchdog_progress_m
            or moved >= cfg.watchdog_progress_m
        ):
            self._best_remaining = remaining
            self._progress_t = t
            self._anchor = (pose.x, pose.y)
        elif t - self._progress_t > cfg.watchdog_s:
            self._fail_goal(t, "stuck")
            return self.local.command(obs)
        cmd = self.follower.step(pose)
        if cmd.status is FollowStatus.ARRIVED:
            self._fail_goal(t, "arrived")  # looked from there: never choose it again
            return self.local.command(obs)
        if cmd.v > 0.0 and math.isfinite(obs.scan_t):
            # the body's own width: door jambs passing beside the robot do not count
            ahead = free_ahead(obs.ranges, obs.angles, obs.max_range, cfg.explorer.radius)
            wx, wy = self.follower.path[min(cmd.waypoint, len(self.follower.path) - 1)]
            # only an obstacle between the robot and its waypoint stops it
            if ahead < cfg.obstacle_stop_m and ahead < math.hypot(wx - pose.x, wy - pose.y):
                self._blocked += 1
                if self._blocked >= cfg.max_blocked:
                    self._fail_goal(t, "blocked")
                    return self.local.command(obs)
                self._log(t, "replan", f"obstacle {ahead:.2f} m ahead")
                self._planned_t = -math.inf  # replan on the next tick with the new scan
                return 0.0, 0.0
        return cmd.v, cmd.omega


def from_context(ctx: ControllerContext) -> Algorithm3:
    """The factory behind ``controller.type: explore``: parameters from the scenario's
    ``controller.params``; the local explorer's corridor uses the robot's own radius unless
    ``explorer.radius`` is given."""
    defaults = ExplorationConfig()
    base = replace(defaults, explorer=replace(defaults.explorer, radius=ctx.spec.radius))
    cfg = config_from_params(ctx.params, source=ctx.source, base=base)
    return Algorithm3(cfg, rng=ctx.rng)
