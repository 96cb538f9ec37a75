"""Battle mode: the tank game the paper lays the foundation for (scenario section ``game``).

Two or more teams play (:class:`~collabslam.sim.scenario.GameConfig`). The loop drives one
:class:`Game` through four calls and knows nothing else of the rules:

- :meth:`Game.active`: an eliminated robot's controller is no longer asked; it is sent
  ``(0, 0)`` (it brakes to a stop and stays in the world, an obstacle to bodies and beams);
- :meth:`Game.view`: what the robot's controller sees of the game
  (:class:`~collabslam.robot.GameView` in ``Observation.game``);
- :meth:`Game.step` after every tick: enemy reports from the tick's Algorithm 1 detections,
  then shots, hits and eliminations on scan ticks; it returns the tick's log records;
- :attr:`Game.over` / :meth:`Game.result`: the game ends when at most one team has robots
  left (the loop stops there) or at the scenario's ``duration`` (a draw).

**Enemy reports.** A detection of an enemy by a robot still in play becomes a report: the
target's position from the detector's own pose estimate (SLAM, else odometry) and the
measured range and bearing, in the detector's own frame, and in the *team frame* when the
detector has one: the frame of its team's map (its first robot's start frame), reached
through the transform the team map service adopted for the detector (``T_team_own``; only
for a team with a ``team_map`` service). Robots do not know each other's starts, so the
team frame is the only frame teammates share. The rule for a receiver: its own reports it
always uses (own frame); a teammate's report it uses only when the report was put in the
team frame *and* the receiver is merged itself (it gets it back through the inverse of its
own adopted transform); otherwise it cannot place it. So a team without a team map, or a
robot not yet merged, knows only what it saw itself. With ``share_reports`` off nobody gets
a teammate's report. The freshest placeable report of each enemy is shown while younger
than ``report_ttl`` seconds; reports of eliminated robots are dropped (an elimination is
seen by everyone). Teammates' positions (:class:`~collabslam.robot.Teammate`) follow the
same rule: shared in the team frame, seen by merged teammates.

**Shots** happen on scan ticks. A robot in play whose cooldown has run out fires when an
enemy in play is in its gun's view: within ``range`` of the sensor and ``fov_deg`` of the
heading, and in line of sight, the test of Algorithm 1 (the scan beam toward the enemy is
not stopped before the enemy's body: walls and other robots block a shot). It fires at the
enemy its controller names (:class:`~collabslam.robot.Aiming`) if that one is in view,
otherwise at the nearest. The hit is drawn with probability ``hit_near`` at distance 0
falling linearly to ``hit_far`` at ``range`` from the game's own random stream (seeded by
the scenario seed, independent of the simulator's streams, so adding a game changes no
other draw). All shots of a tick are decided on the state at its start, then applied; a hit
takes ``damage`` health and a robot at 0 or less is eliminated.

Log records (types the log reader accepts for this mode; fields in docs/battle.md):
``shot`` ``{t, shooter, target, range, p_hit, hit}``, ``hit`` ``{t, shooter, target,
damage, health}``, ``health`` ``{t, robot, team, health, eliminated}`` (every robot at
t = 0, then at every change).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, apply, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.io.hints import Detection
from collabslam.robot import Aiming, EnemyReport, GameView, MapSource, Teammate
from collabslam.sim.detect import DetectorConfig, visible
from collabslam.sim.scenario import GameConfig, Scenario
from collabslam.sim.sensors import sensor_poses

FloatArray = NDArray[np.float64]

#: Second word of the game's seed sequence ``[seed, GAME_STREAM]``: a stream of its own.
GAME_STREAM = 16


def hit_probability(distance: float, config: GameConfig) -> float:
    """Chance that a shot over ``distance`` metres hits (linear from ``hit_near`` at 0 to
    ``hit_far`` at ``range``; 0 beyond).

    >>> cfg = GameConfig(range=4.0, hit_near=0.9, hit_far=0.5)
    >>> [hit_probability(d, cfg) for d in (0.0, 2.0, 4.0, 4.5)]
    [0.9, 0.7, 0.5, 0.0]
    """
    if distance > config.range:
        return 0.0
    f = max(distance, 0.0) / config.range
    return config.hit_near + (config.hit_far - config.hit_near) * f


def _place(frame: Pose2D, x: float, y: float) -> tuple[float, float]:
    """``frame`` applied to the point (x, y) (scalar: the game moves single points)."""
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    return float(frame.x + c * x - s * y), float(frame.y + s * x + c * y)


def report_point(detection: Detection, mount_x: float = 0.0) -> tuple[float, float]:
    """The detected robot's (x, y) in the detector's own frame: the detection's range and
    bearing are from the sensor, ``mount_x`` ahead of the detector's pose."""
    p = compose(detection.detector_pose, Pose2D(mount_x, 0.0, 0.0))
    a = p.theta + detection.bearing
    return p.x + detection.range * math.cos(a), p.y + detection.range * math.sin(a)


@dataclass(frozen=True, slots=True)
class Elimination:
    """A robot out of the game: at ``t`` by the hit of ``by``."""

    robot: str
    team: str
    t: float
    by: str

    def to_json(self) -> dict[str, Any]:
        return {"robot": self.robot, "team": self.team, "t": round(self.t, 6), "by": self.by}


@dataclass(frozen=True, slots=True)
class RobotScore:
    """One robot's game: health left, shots fired and hits landed, damage dealt and taken."""

    team: str
    health: float
    shots: int
    hits: int
    damage_dealt: float
    damage_taken: float

    def to_json(self) -> dict[str, Any]:
        return {
            "team": self.team,
            "health": round(self.health, 6),
            "shots": self.shots,
            "hits": self.hits,
            "damage_dealt": round(self.damage_dealt, 6),
            "damage_taken": round(self.damage_taken, 6),
        }


@dataclass(frozen=True, slots=True)
class GameResult:
    """How the game went (``metrics.json``'s ``game``). ``winner`` is None on a draw (time
    limit with two or more teams left, or the last robots out in the same tick).
    ``coverage`` is, per team, the fraction of the map's free cells that some teammate's
    SLAM map knows (None without SLAM)."""

    winner: str | None
    t_end: float
    shots: int
    hits: int
    eliminated: tuple[Elimination, ...]
    robots: dict[str, RobotScore]
    teams: dict[str, int]  # robots left per team
    coverage: dict[str, float] | None

    def to_json(self) -> dict[str, Any]:
        return {
            "winner": self.winner,
            "t_end": round(self.t_end, 6),
            "shots": self.shots,
            "hits": self.hits,
            "eliminated": [e.to_json() for e in self.eliminated],
            "robots": {n: r.to_json() for n, r in self.robots.items()},
            "teams_left": dict(self.teams),
            "coverage": None
            if self.coverage is None
            else {k: round(v, 4) for k, v in self.coverage.items()},
        }

    def summary(self) -> str:
        """One line for ``simulate``'s summary."""
        who = "draw" if self.winner is None else f"team {self.winner} wins"
        out = ", ".join(e.robot for e in self.eliminated) or "nobody"
        return (
            f"  game: {who} at {self.t_end:g} s; {self.shots} shots, {self.hits} hits; "
            f"eliminated: {out}"
        )


@dataclass(frozen=True, slots=True)
class _Report:
    target: str
    own: tuple[float, float]  # the reporter's own frame
    team: tuple[float, float] | None  # the team frame (None: the reporter was not merged)
    t: float
    reporter: int


class Game:
    """The state of one game (module docstring).

    Parameters
    ----------
    scenario : with a ``game`` section. starts : each robot's true start pose in the map
    (used only to score coverage, never to place reports). controllers : the robots'
    controllers (asked for :class:`~collabslam.robot.Aiming` targets). tolerance : the
    line-of-sight slack of Algorithm 1 (metres), the same as the detections'.
    """

    def __init__(
        self,
        scenario: Scenario,
        starts: Sequence[Pose2D],
        controllers: Sequence[object],
        *,
        tolerance: float,
    ) -> None:
        if scenario.game is None:
            raise ValueError("Game needs a scenario with a game section")
        self.config = scenario.game
        cfg = self.config
        self.names = [r.name for r in scenario.robots]
        self.teams = [r.team for r in scenario.robots]
        playing_teams = scenario.game_teams()
        self.playing = np.array([t in playing_teams for t in self.teams], dtype=bool)
        self.alive = self.playing.copy()
        self.health = np.where(self.playing, cfg.health, 0.0)
        self.radii = np.array([r.radius for r in scenario.robots], dtype=np.float64)
        self.mount_x = scenario.lidar.mount_x
        self.angles = scenario.lidar.angles()
        self.starts = list(starts)
        self._from_team = [invert(s) for s in self.starts]
        self.aims = [c if isinstance(c, Aiming) else None for c in controllers]
        self.share = {t: cfg.team(t).share_reports for t in playing_teams}
        self._groups = [
            f"team:{team}" if self.share.get(team, True) else f"robot:{name}"
            for team, name in zip(self.teams, self.names, strict=True)
        ]
        self._team_ids = np.array(
            [playing_teams.index(t) if t in playing_teams else -1 for t in self.teams]
        )
        self.gun = DetectorConfig(
            fov=math.radians(cfg.fov_deg), max_range=cfg.range, tolerance=tolerance
        )
        self.rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, GAME_STREAM]))
        self.last_shot = np.full(len(self.names), -math.inf)
        self.shots = np.zeros(len(self.names), dtype=np.int64)
        self.hits = np.zeros(len(self.names), dtype=np.int64)
        self.dealt = np.zeros(len(self.names))
        self.taken = np.zeros(len(self.names))
        self.team_hits: dict[str, dict[str, int]] = {t: {} for t in playing_teams}
        # per sharing group, per enemy, per reporter: the latest report
        self.reports: dict[str, dict[str, dict[int, _Report]]] = {}
        # T_team_own per robot (None: not merged, or its team has no team map)
        self.transforms: list[Pose2D | None] = [None] * len(self.names)
        # each robot's position in the team frame as it believes (None: no team frame)
        self.positions: list[tuple[float, float] | None] = [None] * len(self.names)
        self._mates = [
            [j for j in range(len(self.names)) if j != i and self.teams[j] == self.teams[i]]
            for i in range(len(self.names))
        ]
        self.eliminated: list[Elimination] = []
        self.t = 0.0
        self._started = False
        self.over = False
        self.winner: str | None = None

    # ---- what the loop asks --------------------------------------------------------------
    def active(self, i: int) -> bool:
        """Whether robot ``i``'s controller still drives it (False once eliminated)."""
        return bool(self.alive[i]) or not bool(self.playing[i])

    def _group(self, i: int) -> str:
        """Who shares robot ``i``'s reports: its team, or only itself."""
        return self._groups[i]

    def view(self, i: int, t: float) -> GameView | None:
        """Robot ``i``'s :class:`~collabslam.robot.GameView` at ``t`` (None for a robot not
        in the game)."""
        if not self.playing[i]:
            return None
        cfg = self.config
        enemies = self._placed(i, t)
        return GameView(
            team=self.teams[i],
            health=float(self.health[i]),
            max_health=cfg.health,
            cooldown_left=max(0.0, cfg.cooldown - (t - float(self.last_shot[i]))),
            fire_range=cfg.range,
            fire_fov=math.radians(cfg.fov_deg),
            enemies=enemies,
            team_hits=dict(self.team_hits[self.teams[i]]),
            teammates=self._teammates(i),
        )

    def _placed(self, i: int, t: float) -> tuple[EnemyReport, ...]:
        """Robot ``i``'s enemy reports in its own frame: the freshest of each enemy that it
        can place (its own, or a teammate's in the team frame while ``i`` is merged)."""
        ttl = self.config.report_ttl + 1e-9
        frame = self.transforms[i]
        to_own = None if frame is None else invert(frame)
        out: list[EnemyReport] = []
        for target, by in sorted(self.reports.get(self._group(i), {}).items()):
            best: tuple[float, float, float, str] | None = None
            for reporter, rep in by.items():
                if t - rep.t > ttl or (best is not None and rep.t <= best[2]):
                    continue
                if reporter == i:
                    x, y = rep.own
                elif rep.team is not None and to_own is not None:
                    x, y = _place(to_own, *rep.team)
                else:
                    continue  # a teammate's report this robot cannot place
                best = (x, y, rep.t, self.names[reporter])
            if best is not None:
                out.append(EnemyReport(target, *best))
        return tuple(out)

    def _teammates(self, i: int) -> tuple[Teammate, ...]:
        frame = self.transforms[i]
        if not self.share.get(self.teams[i], True) or frame is None:
            return ()
        to_own = invert(frame)
        out = []
        for j in self._mates[i]:
            where = self.positions[j]
            if self.alive[j] and where is not None:
                x, y = _place(to_own, *where)
                out.append(Teammate(self.names[j], x, y, float(self.health[j])))
        return tuple(out)

    def step(
        self,
        t: float,
        true_poses: FloatArray,
        scans: FloatArray,
        detections: Sequence[Detection],
        scanned: bool,
        own_poses: Sequence[Pose2D] | None = None,
        transforms: Sequence[Pose2D | None] | None = None,
    ) -> list[dict[str, Any]]:
        """Reports, shots and hits of the tick at ``t`` (on scan ticks); its log records.
        ``own_poses`` are the robots' pose estimates in their own frames, ``transforms``
        their adopted team transforms ``T_team_own`` (None: not merged; the argument None:
        no team map at all); together they place reports and positions in the team frame
        (shared with teammates as :class:`~collabslam.robot.Teammate`)."""
        self.t = t
        if transforms is not None:
            self.transforms = list(transforms)
        if own_poses is not None:
            for i, p in enumerate(own_poses):
                tf = self.transforms[i]
                self.positions[i] = None if tf is None else _place(tf, p.x, p.y)
        out: list[dict[str, Any]] = []
        if not self._started:
            self._started = True
            out += [self._health_record(t, int(i)) for i in np.flatnonzero(self.playing)]
        if self.over:
            return out
        self._report(detections)
        if scanned:
            out += self._shoot(t, true_poses, scans)
        left = {self.teams[i] for i in np.flatnonzero(self.alive)}
        if len(left) <= 1:
            self.over = True
            self.winner = next(iter(left)) if left else None
        return out

    # ---- the rules -----------------------------------------------------------------------
    def _report(self, detections: Sequence[Detection]) -> None:
        index = {n: i for i, n in enumerate(self.names)}
        for d in detections:
            i, j = index[d.detector], index[d.target]
            if not (self.alive[i] and self.alive[j]) or self.teams[i] == self.teams[j]:
                continue
            own = report_point(d, self.mount_x)
            tf = self.transforms[i]
            team = None if tf is None else _place(tf, *own)
            group = self.reports.setdefault(self._group(i), {})
            group.setdefault(d.target, {})[i] = _Report(d.target, own, team, d.t, i)

    def _shoot(self, t: float, poses: FloatArray, scans: FloatArray) -> list[dict[str, Any]]:
        cfg = self.config
        ready = self.alive & (t - self.last_shot >= cfg.cooldown - 1e-9)
        if not ready.any():
            return []
        # no enemy in play within range of a ready robot: no shot (skips the beam test)
        near = np.hypot(*(poses[:, None, :2] - poses[None, :, :2]).transpose(2, 0, 1))
        enemy = self._team_ids[:, None] != self._team_ids[None, :]
        slack = cfg.range + abs(self.mount_x) + 1e-6
        if not (ready[:, None] & self.alive[None, :] & enemy & (near <= slack)).any():
            return []
        seen, distance, _ = visible(
            sensor_poses(poses, self.mount_x),
            scans,
            self.angles,
            poses[:, :2],
            self.radii,
            ready,
            self.gun,
        )
        teams = np.array(self.teams)
        shots: list[tuple[int, int, float]] = []
        for shooter in np.flatnonzero(ready):
            i = int(shooter)
            candidates = np.flatnonzero(seen[i] & self.alive & (teams != teams[i]))
            if candidates.size == 0:
                continue
            aim = self.aims[i]
            wanted = None if aim is None else aim.target
            chosen = [j for j in candidates if self.names[j] == wanted]
            j = int(chosen[0]) if chosen else int(candidates[np.argmin(distance[i, candidates])])
            shots.append((i, j, float(distance[i, j])))
        out: list[dict[str, Any]] = []
        for i, j, d in shots:  # decided on the tick's starting state, applied in robot order
            p = hit_probability(d, cfg)
            hit = bool(self.rng.random() < p)
            self.last_shot[i] = t
            self.shots[i] += 1
            out.append(
                {
                    "type": "shot",
                    "t": round(t, 6),
                    "shooter": self.names[i],
                    "target": self.names[j],
                    "range": round(d, 4),
                    "p_hit": round(p, 4),
                    "hit": hit,
                }
            )
            if not hit:
                continue
            damage = min(cfg.damage, float(self.health[j])) if self.alive[j] else 0.0
            self.hits[i] += 1
            hits = self.team_hits[self.teams[i]]
            hits[self.names[j]] = hits.get(self.names[j], 0) + 1
            self.dealt[i] += damage
            self.taken[j] += damage
            self.health[j] = max(0.0, float(self.health[j]) - cfg.damage)
            out.append(
                {
                    "type": "hit",
                    "t": round(t, 6),
                    "shooter": self.names[i],
                    "target": self.names[j],
                    "damage": round(damage, 6),
                    "health": round(float(self.health[j]), 6),
                }
            )
            if self.alive[j] and self.health[j] <= 0.0:
                self.alive[j] = False
                self.eliminated.append(Elimination(self.names[j], self.teams[j], t, self.names[i]))
                for group in self.reports.values():
                    group.pop(self.names[j], None)
            out.append(self._health_record(t, j))
        return out

    def _health_record(self, t: float, i: int) -> dict[str, Any]:
        return {
            "type": "health",
            "t": round(t, 6),
            "robot": self.names[i],
            "team": self.teams[i],
            "health": round(float(self.health[i]), 6),
            "eliminated": not bool(self.alive[i]),
        }

    # ---- the outcome ---------------------------------------------------------------------
    def result(self, grid: OccupancyGrid, maps: Sequence[MapSource | None]) -> GameResult:
        """The game so far, with each team's coverage of ``grid`` (the true map) from the
        robots' SLAM ``maps`` (own frames, placed by their starts)."""
        left: dict[str, int] = {}
        for i in np.flatnonzero(self.playing):
            left[self.teams[i]] = left.get(self.teams[i], 0) + int(self.alive[i])
        robots = {
            self.names[i]: RobotScore(
                team=self.teams[i],
                health=float(self.health[i]),
                shots=int(self.shots[i]),
                hits=int(self.hits[i]),
                damage_dealt=float(self.dealt[i]),
                damage_taken=float(self.taken[i]),
            )
            for i in np.flatnonzero(self.playing)
        }
        return GameResult(
            winner=self.winner if self.over else None,
            t_end=self.t,
            shots=int(self.shots.sum()),
            hits=int(self.hits.sum()),
            eliminated=tuple(self.eliminated),
            robots=robots,
            teams=left,
            coverage=self._coverage(grid, maps, list(left)),
        )

    def _coverage(
        self, grid: OccupancyGrid, maps: Sequence[MapSource | None], teams: list[str]
    ) -> dict[str, float] | None:
        if all(m is None for m in maps):
            return None
        free = np.argwhere(grid.free)
        if len(free) == 0:
            return dict.fromkeys(teams, 0.0)
        world = grid.cell_to_world(free)
        out: dict[str, float] = {}
        for team in teams:
            known = np.zeros(len(free), dtype=bool)
            for i, source in enumerate(maps):
                if source is None or self.teams[i] != team or not self.playing[i]:
                    continue
                own = source.grid()
                cells = own.world_to_cell(apply(self._from_team[i], world))
                inside = own.in_bounds(cells)
                r, c = cells[inside, 0], cells[inside, 1]
                hit = np.zeros(len(free), dtype=bool)
                hit[inside] = own.data[r, c] != -1
                known |= hit
            out[team] = float(known.mean())
        return out
