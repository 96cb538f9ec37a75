"""Scenario files: the YAML schema of a simulation run, loaded into frozen dataclasses.

A scenario is data. Every key is checked: an unknown key at any depth is an error that
names the key and suggests the closest known one; impossible values (a zero time step, a
negative range) are errors that name the key. Paths inside a scenario (``map``) are
relative to the scenario file's folder. The full schema, with units, is in docs/simulate.md.

Each section is read by the one configuration reader
(:func:`collabslam.io.config.read_config`) into its dataclass: :class:`ScenarioFile` (the
top level as written), :class:`~collabslam.robot.LidarConfig`, :class:`OdometryNoise`,
:class:`DetectionConfig`, :class:`PluginConfig` and :class:`~collabslam.robot.RobotSpec`
(one per robot); the controller's and SLAM's ``params`` are read by the plug-in they belong to.

>>> s = parse({"map": "office.yaml", "robots": [{"name": "a", "start": [1, 2, 0]}]},
...           base=Path("/x"))
>>> s.map_path.as_posix(), s.robots[0].start, s.lidar.beams
('/x/office.yaml', Pose2D(x=1.0, y=2.0, theta=0.0), 500)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.io.config import check_bounds, read_config
from collabslam.io.textio import load_yaml
from collabslam.robot import LidarConfig, RobotSpec

#: Bounds of a run, so a typo cannot ask for a run that never ends or cannot fit in memory:
#: the time step (s), physics substeps per tick, simulated seconds, ticks, robots, and the
#: beams of all robots' scans together.
MIN_DT = 1e-4
MAX_DT = 10.0
MAX_SUBSTEPS = 1000
MAX_DURATION_S = 1e7
MAX_TICKS = 10_000_000
MAX_ROBOTS = 1000
MAX_TEAM_BEAMS = 2_000_000


def check_size(scenario: Scenario) -> None:
    """Refuse a run beyond the bounds above (ticks = duration / dt; beams of all robots).

    Raises
    ------
    ScenarioError
        naming the key to change.
    """
    source = scenario.source
    if scenario.ticks > MAX_TICKS:
        raise ScenarioError(
            f"{scenario.duration:g} s at dt = {scenario.dt:g} s is {scenario.ticks:.3g} ticks; "
            f"at most {MAX_TICKS:.0e} are supported",
            path=source,
            key="duration",
        )
    if len(scenario.robots) > MAX_ROBOTS:
        raise ScenarioError(
            f"{len(scenario.robots)} robots; at most {MAX_ROBOTS} are supported",
            path=source,
            key="robots",
        )
    beams = scenario.lidar.beams * len(scenario.robots)
    if beams > MAX_TEAM_BEAMS:
        raise ScenarioError(
            f"{scenario.lidar.beams} beams x {len(scenario.robots)} robots = {beams} beams per "
            f"scan; at most {MAX_TEAM_BEAMS} are supported",
            path=source,
            key="lidar.beams",
        )


@dataclass(frozen=True, slots=True)
class OdometryNoise:
    """Wheel-odometry error model (per robot, seeded).

    Each tick the true motion increment (``d`` metres travelled, ``a`` radians turned) is
    measured with independent Gaussian errors whose variances grow linearly with the motion,
    so the error standard deviation after travelling ``D`` metres is ``std * sqrt(D)``:

    - ``translation_std``: metres of position error (each axis of the robot frame) per
      sqrt(metre) travelled;
    - ``rotation_std``: radians of heading error per sqrt(radian) turned;
    - ``heading_std``: radians of heading error per sqrt(metre) travelled;
    - ``scale_error``: like Stage's ``odom_error``: each robot draws a constant scale error
      uniform in ``[-scale_error, scale_error]`` for distance and another for rotation.
    """

    translation_std: float = field(default=0.02, metadata={"ge": 0.0})
    rotation_std: float = field(default=0.02, metadata={"ge": 0.0})
    heading_std: float = field(default=0.01, metadata={"ge": 0.0})
    scale_error: float = field(default=0.0, metadata={"ge": 0.0, "le": 0.5})

    def to_json(self) -> dict[str, float]:
        return {
            "translation_std": self.translation_std,
            "rotation_std": self.rotation_std,
            "heading_std": self.heading_std,
            "scale_error": self.scale_error,
        }


@dataclass(frozen=True, slots=True)
class DetectionConfig:
    """Algorithm 1 settings: noise on the measured range and bearing of a detection."""

    enabled: bool = True
    range_std: float = field(default=0.02, metadata={"ge": 0.0})  # metres
    bearing_std: float = field(default=0.01, metadata={"ge": 0.0})  # radians

    def to_json(self) -> dict[str, Any]:
        return {
            "enabled": self.enabled,
            "range_std": self.range_std,
            "bearing_std": self.bearing_std,
        }


@dataclass(frozen=True, slots=True)
class PluginConfig:
    """A pluggable part (controller, SLAM): a registry key and its own parameters.

    ``type`` is a built-in name (:mod:`collabslam.sim.plugins`) or ``"module:factory"``;
    ``params`` is read by the plug-in itself (with the same reader, so its messages name
    ``controller.params.<key>``).
    """

    type: str
    enabled: bool = True
    params: Mapping[str, Any] = field(default_factory=dict)
    #: seconds between intermediate outputs (SLAM maps); 0 = end only
    every: float = field(default=0.0, metadata={"ge": 0.0})

    def to_json(self) -> dict[str, Any]:
        return {
            "type": self.type,
            "enabled": self.enabled,
            "params": dict(self.params),
            "every": self.every,
        }


@dataclass(frozen=True, slots=True)
class TeamConfig:
    """One team in battle mode (``game.teams.<name>``).

    controller : this team's controller section (``{type, params}``, as the scenario's
        ``controller``); None = the scenario's controller.
    share_reports : enemy reports are broadcast to the whole team; False = each robot
        knows only what it saw itself.
    """

    controller: PluginConfig | None = None
    share_reports: bool = True

    def to_json(self) -> dict[str, Any]:
        return {
            "controller": None if self.controller is None else self.controller.to_json(),
            "share_reports": self.share_reports,
        }


@dataclass(frozen=True, slots=True)
class GameConfig:
    """Battle mode (the ``game`` section; absent = no game, the run is what it always was).
    Rules and units in docs/battle.md; :mod:`collabslam.sim.game` plays them.

    Attributes
    ----------
    teams : the teams that play, each a :class:`TeamConfig` mapping (``{}`` for the
        defaults); None = every team of the scenario's robots. At least two, each with
        robots; robots of other teams are bystanders (never shoot or are shot).
    health : starting health of every robot; 0 or less eliminates it.
    damage : health a hit takes away.
    cooldown : seconds between two shots of one robot (the paper's code: 5 s).
    range : metres, the farthest shot.
    fov_deg : the gun's field of view, degrees centred on the heading (within the LIDAR's).
    hit_near, hit_far : hit probability at distance 0 and at ``range`` (linear between).
    report_ttl : seconds an enemy report stays valid.
    """

    teams: Mapping[str, Any] | None = None
    health: float = field(default=100.0, metadata={"gt": 0.0})
    damage: float = field(default=25.0, metadata={"gt": 0.0})
    cooldown: float = field(default=5.0, metadata={"ge": 0.0})
    range: float = field(default=5.0, metadata={"gt": 0.0})
    fov_deg: float = field(default=60.0, metadata={"gt": 0.0, "le": 360.0})
    hit_near: float = field(default=0.9, metadata={"ge": 0.0, "le": 1.0})
    hit_far: float = field(default=0.3, metadata={"ge": 0.0, "le": 1.0})
    report_ttl: float = field(default=10.0, metadata={"gt": 0.0})

    def __post_init__(self) -> None:
        check_bounds(self, what="game")

    def team(self, name: str) -> TeamConfig:
        """The settings of a playing team (after :func:`parse`, ``teams`` holds them)."""
        found = (self.teams or {}).get(name)
        return found if isinstance(found, TeamConfig) else TeamConfig()

    def to_json(self) -> dict[str, Any]:
        return {
            "teams": None
            if self.teams is None
            else {k: self.team(k).to_json() for k in self.teams},
            "health": self.health,
            "damage": self.damage,
            "cooldown": self.cooldown,
            "range": self.range,
            "fov_deg": self.fov_deg,
            "hit_near": self.hit_near,
            "hit_far": self.hit_far,
            "report_ttl": self.report_ttl,
        }


@dataclass(frozen=True, slots=True)
class TeamMapConfig:
    """Collaborative exploration (the ``team_map`` section; absent = every robot alone, as
    before). The team map service (:mod:`collabslam.sim.teammap`) merges the SLAM maps of
    each team's robots during the run (robots of different teams are never merged).

    Attributes
    ----------
    enabled : share maps within each team; False keeps every robot on its own map (the
        run still reports each team's union coverage, for comparisons).
    interval : seconds between merge attempts of robots not yet merged (a rendezvous
        detection triggers one at once) and between team map re-checks.
    coordination : teammates' goals are passed to each robot's frontier choice.
    teams : the teams that share maps (default: every team); each must have robots.
    comm_range : metres within which a robot must be of a teammate already in the team
        map to exchange maps (chains through teammates); None = unlimited (the paper).
    line_of_sight : communication also needs a clear line through the true map.
    recheck_every : adopted transforms are re-checked every this many intervals.
    min_known_m2 : a map is offered to the merge only when it has this much known area.
    mask_robots : the beams that end at a robot Algorithm 1 detects are dropped from the
        scan SLAM sees (:mod:`collabslam.sim.bodymask`); needs detection on.
    confirm : a confident answer of the maps alone (no rendezvous detections agree with
        it) is adopted only once a later attempt, on grown maps, gives a confident answer
        close to it; False adopts it at once.
    """

    enabled: bool = True
    interval: float = field(default=5.0, metadata={"gt": 0.0})
    coordination: bool = True
    teams: tuple[str, ...] | None = None
    comm_range: float | None = field(default=None, metadata={"ge": 0.0})
    line_of_sight: bool = False
    recheck_every: int = field(default=3, metadata={"ge": 1})
    min_known_m2: float = field(default=6.0, metadata={"ge": 0.0})
    mask_robots: bool = True
    confirm: bool = True

    def to_json(self) -> dict[str, Any]:
        return {
            "enabled": self.enabled,
            "interval": self.interval,
            "coordination": self.coordination,
            "teams": None if self.teams is None else list(self.teams),
            "comm_range": self.comm_range,
            "line_of_sight": self.line_of_sight,
            "recheck_every": self.recheck_every,
            "min_known_m2": self.min_known_m2,
            "mask_robots": self.mask_robots,
            "confirm": self.confirm,
        }


@dataclass(frozen=True, slots=True)
class Floorplan:
    """A bare bitmap placed like Stage's floorplan model (no map_server YAML): the image is
    stretched over ``size`` metres and centred at ``pose`` (yaw in radians). Cells must be
    square (size ratio = pixel ratio within 1%)."""

    size_x: float
    size_y: float
    pose: Pose2D = field(default_factory=Pose2D)

    def to_json(self) -> dict[str, Any]:
        return {"size": [self.size_x, self.size_y], "pose": self.pose.to_json()}


@dataclass(frozen=True, slots=True)
class Scenario:
    """A whole simulation run. Times in seconds; ``map_path`` absolute or cwd-relative."""

    map_path: Path
    robots: tuple[RobotSpec, ...]
    unknown_is_free: bool = False
    duration: float = 120.0
    dt: float = 0.1
    physics_substeps: int = 2
    seed: int = 0
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    controller: PluginConfig = field(default_factory=lambda: PluginConfig("wander"))
    slam: PluginConfig = field(default_factory=lambda: PluginConfig("default", enabled=False))
    scans_every: int = 1
    source: Path | None = None
    #: Set for Stage worlds: ``map_path`` is then a bitmap, not a map_server YAML.
    floorplan: Floorplan | None = None
    #: Battle mode; None (section absent) = no game.
    game: GameConfig | None = None

    def controller_for(self, team: str) -> PluginConfig:
        """The controller section of a robot of ``team`` (its game team's, if it has one)."""
        if self.game is not None:
            own = self.game.team(team).controller
            if own is not None and team in (self.game.teams or {}):
                return own
        return self.controller

    def game_teams(self) -> tuple[str, ...]:
        """The playing teams in order of first appearance among the robots (none without a
        game)."""
        if self.game is None:
            return ()
        teams = tuple(dict.fromkeys(r.team for r in self.robots))
        if self.game.teams is None:
            return teams
        return tuple(t for t in teams if t in self.game.teams)

    #: Collaborative exploration; None (section absent) = every robot alone.
    team_map: TeamMapConfig | None = None

    def teams(self) -> dict[str, tuple[str, ...]]:
        """Robot names by team, teams in order of first appearance."""
        out: dict[str, list[str]] = {}
        for r in self.robots:
            out.setdefault(r.team, []).append(r.name)
        return {k: tuple(v) for k, v in out.items()}

    @property
    def ticks(self) -> int:
        """Number of simulation steps in ``duration``."""
        return int(round(self.duration / self.dt))

    def with_overrides(
        self,
        *,
        duration: float | None = None,
        seed: int | None = None,
        scans_every: int | None = None,
        unknown_is_free: bool | None = None,
    ) -> Scenario:
        """The same scenario with command-line overrides applied (and checked)."""
        out = self
        if duration is not None:
            if not (math.isfinite(duration) and duration >= self.dt):
                raise ScenarioError(
                    f"must be at least one time step ({self.dt:g} s), got {duration:g}",
                    key="duration",
                )
            out = replace(out, duration=float(duration))
            check_size(out)
        if seed is not None:
            if not 0 <= seed < 2**63:
                raise ScenarioError(f"must be 0 to 2**63 - 1, got {seed}", key="seed")
            out = replace(out, seed=int(seed))
        if scans_every is not None:
            if scans_every < 1:
                raise ScenarioError(f"must be >= 1, got {scans_every}", key="scans_every")
            out = replace(out, scans_every=int(scans_every))
        if unknown_is_free is not None:
            out = replace(out, unknown_is_free=unknown_is_free)
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "source": None if self.source is None else str(self.source),
            "map": str(self.map_path),
            "floorplan": None if self.floorplan is None else self.floorplan.to_json(),
            "unknown_is_free": self.unknown_is_free,
            "duration": self.duration,
            "dt": self.dt,
            "physics_substeps": self.physics_substeps,
            "seed": self.seed,
            "robots": [r.to_json() for r in self.robots],
            "lidar": self.lidar.to_json(),
            "odometry": self.odometry.to_json(),
            "detection": self.detection.to_json(),
            "controller": self.controller.to_json(),
            "slam": self.slam.to_json(),
            "scans_every": self.scans_every,
            # only when given, so a scenario without the section logs what it always did
            **({} if self.game is None else {"game": self.game.to_json()}),
            **({} if self.team_map is None else {"team_map": self.team_map.to_json()}),
        }


@dataclass(frozen=True, slots=True)
class ScenarioFile:
    """The top level of a scenario YAML as written (its schema; :func:`parse` turns it into
    a :class:`Scenario`). ``robots`` holds one mapping per robot, each read as a
    :class:`~collabslam.robot.RobotSpec` (its ``name`` defaults to ``robot_<index>``);
    ``detectors`` names the robots that run Algorithm 1 (default: all)."""

    map: str
    robots: tuple[Mapping[str, Any], ...] = ()
    detectors: tuple[str, ...] | None = None
    unknown_is_free: bool = False
    duration: float = field(default=120.0, metadata={"gt": 0.0, "le": MAX_DURATION_S})  # s
    dt: float = field(default=0.1, metadata={"ge": MIN_DT, "le": MAX_DT})  # s
    physics_substeps: int = field(default=2, metadata={"ge": 1, "le": MAX_SUBSTEPS})
    seed: int = field(default=0, metadata={"ge": 0})
    lidar: LidarConfig = field(default_factory=LidarConfig)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)
    detection: DetectionConfig = field(default_factory=DetectionConfig)
    controller: PluginConfig = field(default_factory=lambda: PluginConfig("wander"))
    slam: PluginConfig = field(default_factory=lambda: PluginConfig("default", enabled=False))
    scans_every: int = field(default=1, metadata={"ge": 1})
    game: GameConfig | None = None
    team_map: TeamMapConfig | None = None


def _game(
    config: GameConfig, robots: tuple[RobotSpec, ...], lidar: LidarConfig, source: Path | None
) -> GameConfig:
    """Check the game section against the robots; read each team's settings."""
    teams = list(dict.fromkeys(r.team for r in robots))
    if config.teams is None:
        playing = teams
        settings: dict[str, TeamConfig] | None = None
    else:
        playing, settings = [], {}
        for name, raw in config.teams.items():
            name = str(name)
            if name not in teams:
                raise ScenarioError(
                    f"game.teams: team {name!r} has no robots (teams: {', '.join(teams)})",
                    path=source,
                )
            where = f"game.teams.{name}"
            item = read_config(_TeamFile, {} if raw is None else raw, where=where, source=source)
            controller = (
                None
                if item.controller is None
                else read_config(
                    PluginConfig, item.controller, where=f"{where}.controller", source=source
                )
            )
            settings[name] = TeamConfig(controller=controller, share_reports=item.share_reports)
            playing.append(name)
    if len(playing) < 2:
        found = ", ".join(playing) or "none"
        raise ScenarioError(
            f"game.teams: a game needs at least two teams with robots, found {len(playing)} "
            f"({found}); give robots different 'team' values",
            path=source,
        )
    if config.hit_far > config.hit_near:
        raise ScenarioError(
            f"game.hit_far: {config.hit_far:g} is above hit_near ({config.hit_near:g}); the hit "
            "probability falls with distance",
            path=source,
        )
    if config.fov_deg > lidar.fov_deg + 1e-9:
        raise ScenarioError(
            f"game.fov_deg: {config.fov_deg:g} degrees is wider than the LIDAR's field of view "
            f"({lidar.fov_deg:g}); line of sight is read from the scan",
            path=source,
        )
    return replace(config, teams=settings)


@dataclass(frozen=True, slots=True)
class _TeamFile:
    """``game.teams.<name>`` as written (the controller is read as a :class:`PluginConfig`)."""

    controller: Mapping[str, Any] | None = None
    share_reports: bool = True


def _check_team_map(
    config: TeamMapConfig, robots: tuple[RobotSpec, ...], source: Path | None
) -> None:
    teams = list(dict.fromkeys(r.team for r in robots))
    for name in config.teams or ():
        if name not in teams:
            raise ScenarioError(
                f"team_map.teams: team {name!r} has no robots (teams: {', '.join(teams)})",
                path=source,
            )


def _robots(doc: ScenarioFile, source: Path | None) -> tuple[RobotSpec, ...]:
    if not doc.robots:
        raise ScenarioError("robots: must be a non-empty list of robots", path=source)
    robots = tuple(
        read_config(
            RobotSpec,
            item,
            where=f"robots[{i}]",
            source=source,
            base=RobotSpec(name=f"robot_{i}"),
        )
        for i, item in enumerate(doc.robots)
    )
    names = [r.name for r in robots]
    for name in names:
        if names.count(name) > 1:
            raise ScenarioError(f"robots: robot name {name!r} is used twice", path=source)
    if doc.detectors is None:
        return robots
    for name in doc.detectors:
        if name not in names:
            raise ScenarioError(
                f"detectors: no robot named {name!r} (robots: {', '.join(names)})", path=source
            )
    return tuple(replace(r, detector=r.name in doc.detectors) for r in robots)


def parse(data: Any, *, base: Path, source: Path | None = None) -> Scenario:
    """Validate a scenario mapping (as loaded from YAML); relative paths are against ``base``.

    Raises
    ------
    ScenarioError
        Naming ``source`` and the key, for unknown keys and impossible values.
    """
    doc = read_config(ScenarioFile, data, source=source)
    scenario = Scenario(
        map_path=base / doc.map,
        robots=_robots(doc, source),
        unknown_is_free=doc.unknown_is_free,
        duration=doc.duration,
        dt=doc.dt,
        physics_substeps=doc.physics_substeps,
        seed=doc.seed,
        lidar=doc.lidar,
        odometry=doc.odometry,
        detection=doc.detection,
        controller=doc.controller,
        slam=doc.slam,
        scans_every=doc.scans_every,
        source=source,
        team_map=doc.team_map,
    )
    if doc.game is not None:
        scenario = replace(scenario, game=_game(doc.game, scenario.robots, doc.lidar, source))
    if doc.team_map is not None:
        _check_team_map(doc.team_map, scenario.robots, source)
        if not scenario.slam.enabled:
            raise ScenarioError(
                "team_map: collaborative exploration needs SLAM maps (slam.enabled: true)",
                path=source,
            )
    if scenario.duration < scenario.dt:
        raise ScenarioError(
            f"duration: {scenario.duration:g} s is shorter than one time step "
            f"(dt = {scenario.dt:g} s)",
            path=source,
        )
    check_size(scenario)
    return scenario


def load(path: str | Path) -> Scenario:
    """Read a scenario YAML file (paths inside it are relative to its folder)."""
    path = Path(path)
    data = load_yaml(path, error=ScenarioError, what="scenario file")
    return parse(data, base=path.parent, source=path)
