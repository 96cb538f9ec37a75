"""Collaborative exploration inside a run: what the loop adds when a scenario has a
``team_map`` section (without it none of this runs and a run is what it always was).

:class:`TeamRun` owns the team map service (:mod:`collabslam.sim.teammap`) and the
coverage tracker (:mod:`collabslam.sim.coverage`) and gives the loop five calls: the team
view for a robot's observation, the teammates' goals after the controllers have chosen,
the service's update after the scans, the extra log fields and records of a tick, and the
outputs at the end (team maps, metrics, why exploration ended).

Log (per tick, per robot): ``team_pose`` (pose in the team frame, or null while not
merged), ``goal`` ([x, y] or null) and ``path`` ([[x, y], ...] or null), the last two only
on ticks where they changed, in the team frame whenever ``team_pose`` is known, else in
the robot's own frame; ``merge`` records from the service; the summary's ``end_reason``
(``no_frontiers``, ``all_blacklisted``, ``time_up``, ``interrupted``, or ``stopped`` by
the caller's stop hook).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, apply, compose
from collabslam.grid import OccupancyGrid
from collabslam.io import log as runlog
from collabslam.io import mapio
from collabslam.io.hints import Detection
from collabslam.robot import Controller, PlanReporter, SlamLike, TeamView
from collabslam.sim import coverage as cov
from collabslam.sim.scenario import Scenario
from collabslam.sim.teammap import KeptGrid, TeamMapService, segment_blocked

FloatArray = NDArray[np.float64]

#: Path points are logged to this many decimals (metres).
PATH_DECIMALS = 3


def team_map_name(team: str) -> str:
    return f"team_{team}"


def sharing_teams(scenario: Scenario) -> list[str]:
    """The teams whose maps are merged (none when ``team_map.enabled`` is false)."""
    tm = scenario.team_map
    if tm is None or not tm.enabled or not scenario.slam.enabled:
        return []
    teams = list(scenario.teams())
    return [t for t in teams if tm.teams is None or t in tm.teams]


def output_paths(run_dir: Path, scenario: Scenario) -> list[Path]:
    """The team maps a run writes."""
    out: list[Path] = []
    for team in sharing_teams(scenario):
        out += [run_dir / f"{team_map_name(team)}.yaml", run_dir / f"{team_map_name(team)}.pgm"]
    return out


def _goal_of(c: Controller) -> tuple[tuple[float, float] | None, FloatArray | None, bool]:
    if _reports(c):
        r = cast(PlanReporter, c)
        return r.goal, r.path, r.plans_in_team_frame
    return None, None, False


_REPORTS: dict[type, bool] = {}


def _reports(c: Controller) -> bool:
    """Is ``c`` a :class:`PlanReporter`? (A runtime protocol check is slow: once per class.)"""
    kind = type(c)
    if kind not in _REPORTS:
        _REPORTS[kind] = isinstance(c, PlanReporter)
    return _REPORTS[kind]


class TeamRun:
    """The collaborative part of one run (module docstring)."""

    def __init__(
        self,
        scenario: Scenario,
        truth: OccupancyGrid,
        starts: Sequence[Pose2D],
        slams: Sequence[SlamLike | None],
    ) -> None:
        config = scenario.team_map
        assert config is not None
        self.names = [r.name for r in scenario.robots]
        self.truth = truth
        self.starts = list(starts)
        # each SLAM's map is asked for many times between two scans it draws: kept
        self.slams: list[SlamLike | None] = [None if s is None else KeptGrid(s) for s in slams]
        slams = self.slams
        teams = scenario.teams()
        self.sharing = set(sharing_teams(scenario))
        self.anchors = {team: robots[0] for team, robots in teams.items()}
        self.service = TeamMapService(
            config,
            self.names,
            teams,
            slams,
            blocked=segment_blocked(truth) if config.line_of_sight else None,
            radii=[r.radius for r in scenario.robots],
        )
        self.coverage = cov.CoverageTracker(
            truth,
            starts,
            [r.radius for r in scenario.robots],
            {team: tuple(self.names.index(n) for n in robots) for team, robots in teams.items()},
        )
        self._events: list[dict[str, Any]] = []
        self._logged_goal: list[Any] = [object()] * len(self.names)
        self._logged_path: list[Any] = [object()] * len(self.names)
        self._path_key: list[Any] = [None] * len(self.names)
        self._goal_key: list[Any] = [None] * len(self.names)
        self._done_t: float | None = None
        #: the caller ended the run (:attr:`collabslam.sim.loop.SimHooks.stop`)
        self.stopped = False
        self._reasons: dict[str, str | None] = dict.fromkeys(self.names)
        #: drop beams at detected robots from SLAM's scans (sim.bodymask); beams dropped
        self.masks_robots = config.mask_robots
        self.masked_beams = 0

    # -- during the run ---------------------------------------------------------------------
    def view(self, i: int) -> TeamView | None:
        return self.service.view(i)

    def _in_team_frame(
        self, i: int, point: FloatArray | None, team_frame: bool
    ) -> FloatArray | None:
        """Points (N, 2) of robot i's plan, in the team frame when its transform is known."""
        if point is None:
            return None
        t = self.service.transform(i)
        if t is None or team_frame:
            return point
        return apply(t, point)

    def note_goals(self, controllers: Sequence[Controller]) -> None:
        """Teammates' goals (team frame) for coordination, after the controllers chose."""
        goals: dict[int, tuple[float, float]] = {}
        for i, c in enumerate(controllers):
            goal, _, team_frame = _goal_of(c)
            if goal is None:
                continue
            g = self._in_team_frame(i, np.array([goal], np.float64), team_frame)
            if g is not None and (team_frame or self.service.transform(i) is not None):
                goals[i] = (float(g[0, 0]), float(g[0, 1]))
        self.service.set_goals(goals)

    def update(
        self,
        t: float,
        poses: FloatArray,
        found: Sequence[Detection],
        slam_poses: Sequence[Pose2D | None],
    ) -> None:
        self._events += self.service.update(t, poses[:, :2], found, slam_poses)
        if self.coverage.due(t):
            self.coverage.sample(t, self._grids())

    def _grids(self) -> list[OccupancyGrid | None]:
        return [None if s is None else s.grid() for s in self.slams]

    def add_records(
        self,
        out: list[dict[str, Any]],
        controllers: Sequence[Controller],
        slam_poses: Sequence[Pose2D | None],
    ) -> None:
        """Add the tick's team fields to its tick record (``out[0]``) and its merge records."""
        robots = out[0]["robots"]
        for i, name in enumerate(self.names):
            rec = robots[name]
            t = self.service.transform(i)
            s = slam_poses[i]
            if t is not None and s is not None:
                p = compose(t, s)
                rec["team_pose"] = runlog.pose_list(p.x, p.y, p.theta)
            else:
                rec["team_pose"] = None
            goal, path, team_frame = _goal_of(controllers[i])
            goal_key = (goal, t, team_frame)
            if goal_key != self._goal_key[i]:  # else the same goal logged as last tick
                self._goal_key[i] = goal_key
                g = self._in_team_frame(
                    i, None if goal is None else np.array([goal], np.float64), team_frame
                )
                g_log = None if g is None else np.round(g[0], PATH_DECIMALS).tolist()
                if g_log != self._logged_goal[i]:
                    rec["goal"] = g_log
                    self._logged_goal[i] = g_log
            key = (path, t, team_frame)
            if not _same_key(key, self._path_key[i]):  # the same path in the same frame
                self._path_key[i] = key
                pth = self._in_team_frame(i, path, team_frame)
                p_log = None if pth is None else np.round(pth, PATH_DECIMALS).tolist()
                if p_log != self._logged_path[i]:
                    rec["path"] = p_log
                    self._logged_path[i] = p_log
        out += self._events
        self._events = []

    def finished(self, controllers: Sequence[Controller], t: float) -> bool:
        """True once every robot's controller has ended its exploration."""
        reasons = []
        for c in controllers:
            if not _reports(c):
                return False
            reasons.append(cast(PlanReporter, c).end_reason)
        if any(r is None for r in reasons):
            return False
        self._done_t = t
        self._reasons = dict(zip(self.names, reasons, strict=True))
        return True

    def end_reason(self, interrupted: bool) -> str:
        if interrupted:
            return "interrupted"
        if self.stopped:
            return "stopped"
        if self._done_t is None:
            return "time_up"
        reasons = set(self._reasons.values())
        return "all_blacklisted" if "all_blacklisted" in reasons else "no_frontiers"

    # -- at the end --------------------------------------------------------------------------
    def write_maps(self, run_dir: Path) -> list[Path]:
        out = []
        for team, grid in self.service.team_grids().items():
            if team in self.sharing:
                target = run_dir / f"{team_map_name(team)}.yaml"
                mapio.write(target, grid)
                out.append(target)
        return out

    def metrics(self, t_end: float, interrupted: bool) -> dict[str, Any]:
        """The metrics.json keys of collaborative exploration."""
        if any(not c.curve or c.curve[-1][0] < t_end - 1e-9 for c in self.coverage.teams.values()):
            self.coverage.sample(t_end, self._grids())
        errors = cov.adoption_errors(
            [a for a in self.service.adoptions if a.source != "anchor"],
            self.starts,
            self.names,
            self.anchors,
        )
        team_maps: dict[str, Any] = {}
        grids = self.service.team_grids()
        planning = self.service.team_grids(planning=True)
        for team in self.sharing:
            omega = wall = omega_plan = None
            if team in grids:
                anchor = self.names.index(self.anchors[team])
                omega, wall = cov.team_map_truth(self.truth, grids[team], self.starts[anchor])
                omega_plan, _ = cov.team_map_truth(self.truth, planning[team], self.starts[anchor])
            team_maps[team] = {
                "omega_truth": None if omega is None else round(omega, 4),
                "wall_agreement_truth": None if wall is None else round(wall, 4),
                "planning_omega_truth": None if omega_plan is None else round(omega_plan, 4),
                "merged": [
                    self.names[i]
                    for i in range(len(self.names))
                    if self.service.transform(i) is not None
                    and self.service.team_of[i].name == team
                ],
                "adopted": errors.get(team, []),
            }
        return {
            "coverage": self.coverage.to_json(),
            "team_maps": team_maps,
            "team_map_service": {**self.service.stats.to_json(), "masked_beams": self.masked_beams},
            "exploration": {
                "end_reason": self.end_reason(interrupted),
                "t_end": round(t_end, 3),
                "robots": self._reasons,
            },
        }


def _same_key(a: Any, b: Any) -> bool:
    """The same (path array object, transform, frame flag) as last tick's?"""
    return b is not None and a[0] is b[0] and a[1] == b[1] and a[2] == b[2]


def summary_lines(metrics: dict[str, Any]) -> list[str]:
    """What ``simulate`` prints of collaborative exploration."""
    lines = [f"  exploration ended: {metrics['exploration']['end_reason']}"]
    for team, c in metrics["coverage"].items():
        t90 = "-" if c["t90_s"] is None else f"{c['t90_s']:g} s"
        t95 = "-" if c["t95_s"] is None else f"{c['t95_s']:g} s"
        lines.append(
            f"  team {team}: coverage {100 * c['final']:.1f}% (90% at {t90}, 95% at {t95})"
        )
        tm = metrics["team_maps"].get(team)
        if tm is not None:
            om = tm["omega_truth"]
            worst = max((a["error_m"] for a in tm["adopted"]), default=None)
            lines.append(
                f"    team map: {len(tm['merged'])} robots merged, omega vs truth "
                f"{'-' if om is None else f'{om:.3f}'}, {len(tm['adopted'])} adoptions"
                + ("" if worst is None else f" (largest error {worst:.2f} m)")
            )
    return lines
