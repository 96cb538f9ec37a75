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
- The end game: when no reachable frontier region of ``frontier.min_size_m`` is left, the
  regions down to ``last_min_size_m`` are goals too (the slivers a first pass leaves in
  corners and along walls); one the robot arrived at stays blacklisted for good, so the
  end game ends.
- ``DONE`` after ``done_after`` navigation cycles in a row found no reachable frontier: the
  robot stops; the map is explored as far as this robot can tell. :attr:`end_reason` says
  why: ``no_frontiers`` (none left) or ``all_blacklisted`` (every reachable frontier is
  near a goal that failed or was reached). On a team map only ``no_frontiers`` cycles
  count: there teammates jam passages and make goals fail, and a blacklisted frontier is
  tried again when its entry expires (``blacklist_s``).

Collaborative exploration: when the observation carries a team view
(:class:`collabslam.robot.TeamView`, given by the simulator's team map service once this
robot's map is merged), ``G`` is the team map, the robot's pose is its team-frame pose
(``T_team_own`` composed with the SLAM pose), the costmap is the one the team shares for
that map version, and with frontier coordination the candidates are re-ranked away from
teammates' goals (:mod:`collabslam.nav.coordination`). When the transform changes (first
merge, a re-fit, a dropped merge) the goal and path are carried into the new frame and
the robot replans at once. Goals that failed are remembered in the robot's own frame, so
they stay where they were whichever map it plans on.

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
from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.io.config import check_bounds, read_config
from collabslam.nav import astar, coordination, costmap, frontier
from collabslam.nav.controller import ControllerConfig, FollowStatus, WaypointFollower
from collabslam.nav.explorer import ExplorerConfig, LocalExplorer, free_ahead
from collabslam.robot import ControllerContext, FloatArray, Observation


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
    last_min_size_m : the end game: when no frontier region of ``frontier.min_size_m`` is
        left to go to, regions down to this length are tried before a cycle counts as
        empty (the slivers a first pass leaves along walls and in corners); 0 tries every
        region, a value at or above ``frontier.min_size_m`` turns the end game off.
    done_after : empty cycles in a row before the robot stops for good.
    smooth : shortcut the A* path before following it.
    costmap, frontier, controller, explorer : component settings.
    coordination : the claim penalty near teammates' goals (used only when the team map
        service passes claims).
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
    last_min_size_m: float = field(default=0.3, metadata={"ge": 0.0})
    done_after: int = field(default=3, metadata={"ge": 0})
    smooth: bool = True
    costmap: costmap.CostmapConfig = field(
        default_factory=lambda: costmap.CostmapConfig(robot_radius_m=0.25)
    )
    frontier: frontier.FrontierConfig = field(default_factory=frontier.FrontierConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    explorer: ExplorerConfig = field(default_factory=ExplorerConfig)
    coordination: coordination.CoordinationConfig = field(
        default_factory=coordination.CoordinationConfig
    )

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
    what: str  # "goal", "arrived", "stuck", "timeout", "blocked", "no_frontier", "no_path",
    # "done", "frame" (the planning frame changed)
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
        self._goal_end_game = False  # the goal is an end-game sliver
        self._planned_t = 0.0
        self._best_remaining = math.inf
        self._progress_t = 0.0
        self._anchor = (0.0, 0.0)
        self._blocked = 0
        self._empty_cycles = 0
        self._empty_reason = "no_frontiers"
        self._frame = Pose2D()  # T_plan_own: identity on the own map, T_team_own on a team map
        self._in_team = False

    @property
    def goal(self) -> tuple[float, float] | None:
        """The frontier goal being driven to (planning frame), or None."""
        return self._goal

    @property
    def path(self) -> FloatArray | None:
        """The path being followed (planning frame), or None when not navigating."""
        if self.phase is not Phase.NAVIGATE or self._goal is None:
            return None
        return self.follower.path

    @property
    def plans_in_team_frame(self) -> bool:
        """True while the goal and path are in the team map's frame."""
        return self._in_team

    @property
    def end_reason(self) -> str | None:
        """Why exploration ended (``no_frontiers`` / ``all_blacklisted``), None before."""
        return self._empty_reason if self.phase is Phase.DONE else None

    def _sync_frame(self, obs: Observation) -> None:
        """Follow the planning frame: the team frame while a team view is given."""
        team = obs.team
        new = team.transform if team is not None else Pose2D()
        in_team = team is not None
        if in_team == self._in_team and new == self._frame:
            return
        delta = compose(new, invert(self._frame))
        if self._goal is not None:
            self._goal = _moved(delta, self._goal)
        if len(self.follower.path):
            self.follower.set_path(apply(delta, self.follower.path))
        self._anchor = _moved(delta, self._anchor)
        self._frame, self._in_team = new, in_team
        self._planned_t = -math.inf  # replan on the new map at once
        self._log(obs.t, "frame", "team" if in_team else "own")

    def _plan_map(self, obs: Observation) -> tuple[OccupancyGrid, costmap.Costmap]:
        """The map to plan on and its costmap (the team's shared one on a team map)."""
        cfg = self.config
        if obs.team is not None:
            grid = obs.team.map.grid()
            cm = obs.team.cache.get(
                ("costmap", cfg.costmap), lambda: costmap.build(grid, cfg.costmap)
            )
            return grid, coordination.with_mates(cm, obs.team.mates, cfg.coordination)
        assert obs.slam is not None
        grid = obs.slam.grid()
        return grid, costmap.build(grid, cfg.costmap)

    def _shared_regions(
        self,
        obs: Observation,
        grid: OccupancyGrid,
        cm: costmap.Costmap,
        fcfg: frontier.FrontierConfig,
    ) -> frontier.Regions | None:
        """On a team map, the frontier regions of this map version, found once for the
        whole team (they do not depend on the robot; the travel costs do); None on the
        robot's own map (:func:`frontier.find_unexplored` finds them itself)."""
        if obs.team is None:
            return None
        return obs.team.cache.get(
            ("frontier_regions", fcfg, cm.config),
            lambda: frontier.regions(grid, cm, config=fcfg),
        )

    def _blacklist_here(self) -> frontier.Blacklist:
        """The blacklist (kept in the own frame) in the planning frame."""
        if self._frame == Pose2D() or not len(self.blacklist):
            return self.blacklist
        pts = apply(self._frame, np.array(self.blacklist.points, np.float64))
        return frontier.Blacklist(
            [(float(x), float(y)) for x, y in pts], list(self.blacklist.times)
        )

    def _ban(self, goal: tuple[float, float], t: float) -> None:
        """Blacklist a planning-frame goal (stored in the own frame)."""
        self.blacklist.add(_moved(invert(self._frame), goal), t)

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
            # an end-game sliver the robot has looked at from close by stays banned (a
            # sliver that survives that cannot be cleared from there), so the end game ends
            forever = what == "arrived" and self._goal_end_game
            self._ban(self._goal, math.inf if forever else t)
        self._log(t, what)
        self._to_local(t, self.config.local_s)

    def _plan(self, obs: Observation, pose: Pose2D) -> bool:
        """Choose a frontier and a path to it; False when there is none."""
        assert obs.slam is not None
        cfg = self.config
        grid, cm = self._plan_map(obs)
        self.blacklist.expire(obs.t, cfg.blacklist_s)
        blacklist = self._blacklist_here()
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
            found, end_game = self._frontiers(obs, grid, cm, pose, blacklist)
        except CollabslamError as exc:  # the robot's own cell is not in the map yet
            self._log(obs.t, "no_path", str(exc))
            return False
        if not found:
            self._empty_reason = "no_frontiers"
            if len(blacklist) and self._frontiers(obs, grid, cm, pose, None)[0]:
                self._empty_reason = "all_blacklisted"
            # in a team, goals fail when teammates block a passage: a frontier that is only
            # blacklisted is tried again once its entry expires, so it does not end the run
            if obs.team is None or self._empty_reason == "no_frontiers":
                self._empty_cycles += 1
            self._log(obs.t, "no_frontier", self._empty_reason)
            return False
        if obs.team is not None and (obs.team.claims or obs.team.mates):
            found = coordination.rerank(
                found,
                obs.team.claims,
                cfg.coordination,
                me=(pose.x, pose.y),
                mates=obs.team.mates,
            )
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
                self._ban(candidate.goal, obs.t)
                self._log(obs.t, "no_path", str(exc))
                continue
            self._empty_cycles = 0
            new_goal = self._goal is None or math.dist(self._goal, candidate.goal) > cfg.keep_goal_m
            self._goal = candidate.goal
            self._goal_end_game = end_game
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

    def _frontiers(
        self,
        obs: Observation,
        grid: OccupancyGrid,
        cm: costmap.Costmap,
        pose: Pose2D,
        blacklist: frontier.Blacklist | None,
    ) -> tuple[tuple[frontier.Frontier, ...], bool]:
        """The reachable frontiers, best first, and whether they come from the end game:
        when none of ``frontier.min_size_m`` is left, those down to ``last_min_size_m``."""
        cfg = self.config
        found: tuple[frontier.Frontier, ...] = ()
        sizes = [cfg.frontier]
        if cfg.last_min_size_m < cfg.frontier.min_size_m:
            sizes.append(replace(cfg.frontier, min_size_m=cfg.last_min_size_m))
        for k, fcfg in enumerate(sizes):
            shared = self._shared_regions(obs, grid, cm, fcfg)
            found = frontier.find_unexplored(
                grid, pose, config=fcfg, costmap=cm, blacklist=blacklist, shared=shared
            )
            if found:
                return found, k > 0
        return found, False

    def _follow(self, result: astar.PlanResult, t: float) -> None:
        self.follower.set_path(result.path[1:] if len(result.path) > 1 else result.path)
        self._planned_t = t

    def command(self, obs: Observation) -> tuple[float, float]:
        """(v m/s, omega rad/s) for this observation (controller protocol)."""
        cfg = self.config
        t = obs.t
        if self.phase is Phase.DONE:
            return 0.0, 0.0
        self._sync_frame(obs)
        if self.phase is Phase.LOCAL:
            if obs.slam is None or obs.slam_pose is None or t - self._phase_t < self._local_for:
                return self.local.command(obs)
            self.phase = Phase.NAVIGATE
            self._phase_t = t
            self._blocked = 0
            self._goal = None
            if not self._plan(obs, compose(self._frame, obs.slam_pose)):
                if self._empty_cycles >= cfg.done_after:
                    self.phase = Phase.DONE
                    self._log(t, "done")
                    return 0.0, 0.0
                self._to_local(t, cfg.local_s)
                return self.local.command(obs)
        assert obs.slam_pose is not None
        pose = compose(self._frame, obs.slam_pose)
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


def _moved(t: Pose2D, point: tuple[float, float]) -> tuple[float, float]:
    x, y = apply(t, np.array([point], np.float64))[0]
    return (float(x), float(y))


def from_context(ctx: ControllerContext) -> Algorithm3:
    """The factory behind ``controller.type: explore``: parameters from the scenario's
    ``controller.params``; the local explorer's corridor uses the robot's own radius unless
    ``explorer.radius`` is given."""
    defaults = ExplorationConfig()
    base = replace(defaults, explorer=replace(defaults.explorer, radius=ctx.spec.radius))
    cfg = config_from_params(ctx.params, source=ctx.source, base=base)
    return Algorithm3(cfg, rng=ctx.rng)
