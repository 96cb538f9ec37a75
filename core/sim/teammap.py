"""The team map service: each team's robots' SLAM maps merged during the run.

Centralised, as in the paper. Each team's frame is the SLAM frame (start pose) of its
first robot, the *anchor*, which is in the team map from the start (transform identity).
Every other robot ``r`` gets ``T_team_r`` (its SLAM frame placed in the team frame) from
the pair merge of its map into the team map (:mod:`collabslam.sim.teammerge`, the one
adapter to the merge core):

- **attempts**: every ``team_map.interval`` seconds each robot not yet merged (and with at
  least ``min_known_m2`` of known map) is merged into the team map. A rendezvous (Algorithm
  1: it saw a merged teammate or was seen by one) triggers an attempt at once (at most one
  per ``RENDEZVOUS_GAP_S``), with the pair's detections as candidates (mutual detections
  give whole transforms, one-way detections anchor points; equation 4 and Fig. 2 of the
  paper), carried into the team frame through the teammate's transform. The candidates
  are refined and scored against the maps like every Hough candidate: a detection never
  forces an answer, so a noisy one loses to the maps.
- **adoption**: a transform is adopted only when the merge core calls it confident.
- **re-checks with hysteresis**: every ``recheck_every`` intervals each merged robot
  (not the anchor) is merged again, into the team map built *without* it (so it cannot
  agree with itself), with its transform as a candidate, and its current transform is
  scored on the same maps. A confident answer within ``SAME_M`` / ``SAME_DEG`` of the
  current transform that moved it and scores at least as well replaces it (``refit``);
  a confident answer elsewhere replaces it only when it scores ``REPLACE_MARGIN`` (25 %)
  better (a clearly better one); when the merge is not confident and the current
  transform's omega has fallen below ``DROP_OMEGA`` in ``DROP_AFTER`` re-checks in a row,
  the robot is dropped from the team map and explores alone until it is merged again. So
  one bad adoption cannot poison the team map for ever, and the map does not jump between
  two estimates of similar support.

Every change (adopted, replaced, refined, dropped; and a declined rendezvous attempt) is
a ``merge`` record of the log: ``{t, team, robot, pair, old, new, omega, source, reason}``
with ``source`` one of ``hough`` / ``rendezvous`` / ``refit``.

The team map itself is the fusion of its merged members' current maps, rebuilt at most
every ``REFRESH_S`` seconds (on demand) and whenever a transform changes; derived products
(the costmap) are built once per map version for every teammate (:class:`VersionCache`).

Communication (optional): with ``comm_range`` a robot exchanges maps only while it is
within that distance (and, with ``line_of_sight``, in clear view through the true map) of
a teammate linked to the anchor, directly or through others. A merged robot out of range
plans alone on its own map; the team map keeps the last map it sent.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from collabslam.geometry import Pose2D, apply, compose, wrap_angle
from collabslam.grid import FREE, FREE_MAX, OCCUPIED_MIN, OccupancyGrid
from collabslam.io import log as runlog
from collabslam.io.hints import Anchor, Detection, pair_hints
from collabslam.robot import SlamLike, TeamView
from collabslam.sim import teammerge
from collabslam.sim.scenario import TeamMapConfig

T = TypeVar("T")
FloatArray = NDArray[np.float64]

#: Seconds between team map rebuilds while nothing else changes it.
REFRESH_S = 1.0
#: Shortest time between two rendezvous-triggered attempts for one robot.
RENDEZVOUS_GAP_S = 2.0
#: A periodic attempt (or re-check) runs only when the robot's map or the team map grew by
#: this fraction since the last one (nothing new to find otherwise).
GROWTH = 0.05
#: A re-check of a merged robot runs only when its map or the rest of the team map grew by
#: this fraction since its last one (re-checks were three quarters of the merge calls of a
#: 4-robot run, and once a map is placed little moves it).
RECHECK_GROWTH = 0.15
#: ... doubled after every re-check that found the transform where it was (confident,
#: moved less than the re-fit minimum), up to this; back to RECHECK_GROWTH on any change.
RECHECK_GROWTH_MAX = 0.6
#: A re-check answer this close to the current transform is the same one, re-fitted.
SAME_M = 0.5
SAME_DEG = 3.0
#: A re-fit is applied only when it moves the transform by at least this much.
REFIT_MIN_M = 0.03
REFIT_MIN_DEG = 0.3
#: A different confident answer must score this much better to replace the current one.
REPLACE_MARGIN = 0.25
#: The current transform's omega below this in DROP_AFTER re-checks in a row drops it.
DROP_OMEGA = 0.85
DROP_AFTER = 2
#: Teammates' bodies are cleared from the team map within their radius plus this (m).
BODY_MARGIN_M = 0.15
#: Detections of a pair kept as rendezvous candidates (the latest).
MAX_PAIR_DETECTIONS = 40
#: Mutual detections needed before their consensus can overrule the map fit.
CONSENSUS_MIN = 3
#: A map answer further than this from the rendezvous consensus is not taken as it is.
CONSENSUS_M = 0.12
CONSENSUS_DEG = 1.5
#: The consensus replaces such a map answer only with this much support on the maps.
CONSENSUS_OMEGA_SLACK = 0.01
CONSENSUS_MIN_WALLS = 0.85
#: A map-only answer (no rendezvous consensus agrees with it) is held until a later
#: attempt, on maps grown by CONFIRM_GROWTH, gives a confident answer this close to it.
CONFIRM_M = 0.2
CONFIRM_DEG = 2.0
CONFIRM_GROWTH = 0.1
#: ... or one-way detections put the detected robot within this of where the answer does
#: (median over the pair's anchors; at least CONSENSUS_MIN of them).
ANCHOR_M = 0.15


class KeptGrid:
    """A SLAM whose :meth:`grid` is kept while the SLAM's ``map_version`` is unchanged
    (:attr:`collabslam.slam.mapper.Slam.map_version`; a SLAM without one is asked every
    time). The team map service and the coverage samples ask for every member's map many
    times between two scans a robot draws (a robot draws one about every 0.3 m of travel),
    and a SLAM map is a crop and a threshold of the whole grown log-odds grid."""

    def __init__(self, slam: SlamLike) -> None:
        self.slam = slam
        self._kept: tuple[int, OccupancyGrid] | None = None

    def update(
        self, odom: Pose2D, ranges: FloatArray, angles: FloatArray, *, max_range: float
    ) -> Pose2D:
        return self.slam.update(odom, ranges, angles, max_range=max_range)

    def grid(self) -> OccupancyGrid:
        version = getattr(self.slam, "map_version", None)
        if not isinstance(version, int):
            return self.slam.grid()
        if self._kept is not None and self._kept[0] == version:
            return self._kept[1]
        g = self.slam.grid()  # may rebuild the map, which changes the version
        self._kept = (int(getattr(self.slam, "map_version", version)), g)
        return g


class VersionCache:
    """What teammates derive from one version of the team map, built once
    (:class:`collabslam.robot.SharedCache`)."""

    def __init__(self) -> None:
        self._items: dict[Any, Any] = {}
        self.builds = 0

    def get(self, key: Any, build: Callable[[], T]) -> T:
        if key not in self._items:
            self._items[key] = build()
            self.builds += 1
        return self._items[key]

    def clear(self) -> None:
        self._items.clear()


@dataclass(frozen=True, slots=True)
class Adoption:
    """A transform the service put into use: ``transform`` is ``T_team_robot``."""

    team: str
    robot: str
    t: float
    transform: Pose2D
    source: str


@dataclass(slots=True)
class _Member:
    index: int
    name: str
    transform: Pose2D | None = None
    source: str = ""
    weak: int = 0
    pending: bool = False  # a rendezvous asks for an attempt
    pending_with: str = ""
    last_try: float = -math.inf
    tried_at: tuple[float, float] = (0.0, 0.0)  # known m2 of (own, team) at the last try
    snapshot: OccupancyGrid | None = None  # the last map it sent
    connected: bool = True
    radius: float = 0.225
    pose: Pose2D | None = None  # its latest SLAM pose (own frame)
    held: Pose2D | None = None  # a map-only answer waiting for a consistent second one
    team_xy: tuple[Any, tuple[float, float]] | None = None  # ((transform, pose), team x, y)
    held_t: float = 0.0
    #: growth its next re-check waits for (doubled after every re-check that found its
    #: transform where it was, up to RECHECK_GROWTH_MAX)
    recheck_growth: float = RECHECK_GROWTH


@dataclass(slots=True)
class ServiceStats:
    """Cost of the service: merge calls and their seconds, team map builds."""

    merge_calls: int = 0
    merge_s: float = 0.0
    merge_max_s: float = 0.0
    #: process CPU seconds of the merge calls (the wall seconds above include waiting for
    #: a core on a loaded machine)
    merge_cpu_s: float = 0.0
    builds: int = 0
    build_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        mean = self.merge_s / self.merge_calls if self.merge_calls else 0.0
        return {
            "merge_calls": self.merge_calls,
            "merge_s": round(self.merge_s, 3),
            "merge_mean_s": round(mean, 4),
            "merge_max_s": round(self.merge_max_s, 4),
            "merge_cpu_s": round(self.merge_cpu_s, 3),
            "merge_mean_cpu_s": round(self.merge_cpu_s / self.merge_calls, 4)
            if self.merge_calls
            else 0.0,
            "map_builds": self.builds,
            "map_build_s": round(self.build_s, 3),
        }


class TeamMap:
    """One team: its members (anchor first), its fused map (:meth:`grid`), its version."""

    def __init__(
        self,
        name: str,
        members: list[_Member],
        slams: Sequence[SlamLike | None],
        stats: ServiceStats,
    ) -> None:
        self.name = name
        self.members = members
        self._slams = slams
        self._stats = stats
        self.version = 0
        self.cache = VersionCache()
        self._grid: OccupancyGrid | None = None
        self._built_t = -math.inf
        self.now = 0.0
        members[0].transform = Pose2D()
        members[0].source = "anchor"

    @property
    def anchor(self) -> _Member:
        return self.members[0]

    def merged(self) -> list[_Member]:
        return [m for m in self.members if m.transform is not None]

    def member_grid(self, m: _Member) -> OccupancyGrid | None:
        if m.connected or m.snapshot is None:
            slam = self._slams[m.index]
            if slam is None:
                return None
            m.snapshot = slam.grid()
        return m.snapshot

    def changed(self) -> None:
        """A transform changed: rebuild on the next request."""
        self._grid = None

    def grid(self, *, without: _Member | None = None) -> OccupancyGrid:
        """The team map (team frame); ``without`` one member (not cached)."""
        if without is None and self._grid is not None and self.now - self._built_t < REFRESH_S:
            return self._grid
        start = time.perf_counter()
        grids, transforms = self._placed(without)
        if len(grids) == 1:
            grid = grids[0]
        else:
            grid = teammerge.fuse(grids, transforms)
            if without is None:
                grid = self._clear_bodies(grid)
        self._stats.builds += 1
        self._stats.build_s += time.perf_counter() - start
        if without is None:
            self._grid, self._built_t = grid, self.now
            self.version += 1
            self.cache.clear()
        return grid

    def estimate(self) -> OccupancyGrid:
        """The team's best estimate of the world (what the run saves as the team map and
        scores against the truth): the fusion of the merged members' current maps like
        :meth:`grid`, but a 1:1 disagreement goes to free, not to occupied (each robot's
        walls sit a cell apart where the maps are misaligned by a few centimetres, and a
        tie to occupied keeps both bands: every wall seen by two robots got thicker), and
        the free-side cell of every one-sided wall band is free (:func:`thin_one_sided`:
        SLAM draws a wall seen from one side thicker toward the observer). Robots plan on
        :meth:`grid` (ties to occupied: a wall wrongly erased would send a robot into it)."""
        grids, transforms = self._placed()
        if len(grids) == 1:
            return thin_one_sided(grids[0])
        return thin_one_sided(self._clear_bodies(teammerge.fuse(grids, transforms, ties="free")))

    def _placed(self, without: _Member | None = None) -> tuple[list[OccupancyGrid], list[Pose2D]]:
        """The merged members' current maps (but ``without``) and their transforms into the
        team frame; ValueError when there is none."""
        grids, transforms = [], []
        for m in self.merged():
            if m is without:
                continue
            g = self.member_grid(m)
            if g is not None and m.transform is not None:
                grids.append(g)
                transforms.append(m.transform)
        if not grids:
            raise ValueError("a team map with no maps")
        return grids, transforms

    def _clear_bodies(self, grid: OccupancyGrid) -> OccupancyGrid:
        """The merged robots' bodies marked free where they stand: each robot's LIDAR sees
        its teammates as obstacles, and the fusion (a tie goes to occupied) would keep
        them as walls that box the robots in (a body in a doorway closes it)."""
        data = grid.data.copy()
        for m in self.merged():
            if m.pose is None or m.transform is None:
                continue
            p = compose(m.transform, m.pose)
            r, c = grid.world_to_cell(np.array([[p.x, p.y]], np.float64))[0]
            k = int(math.ceil((m.radius + BODY_MARGIN_M) / grid.resolution))
            r0, r1 = max(0, r - k), min(grid.height, r + k + 1)
            c0, c1 = max(0, c - k), min(grid.width, c + k + 1)
            if r0 >= r1 or c0 >= c1:
                continue
            rr, cc = np.mgrid[r0:r1, c0:c1]
            near = np.hypot(rr - r, cc - c) * grid.resolution <= m.radius + BODY_MARGIN_M
            data[rr[near], cc[near]] = FREE
        return grid.with_data(data)


def thin_one_sided(grid: OccupancyGrid) -> OccupancyGrid:
    """``grid`` with the free-side cell of every one-sided wall band made free.

    A *band* is two or more wall cells in a row along a grid axis with free space before
    them and no free space right behind them (unknown, or more wall): a wall seen from one
    side, where the beams stop. A LIDAR sees only the wall's surface; the band's thickness
    comes from pose errors that differ between the passes that drew it (a cell is a wall
    once about a third of the beams that end near it end in it: SLAM's +0.85 per hit
    against -0.4 per crossing, clamped at +3.5 / -2). So the cell nearest the free side
    is the one most likely to be free space: on the hospital's and seed_meeting's team maps
    (bench/collab_bench.py runs, docs/exploration.md, round 9) 73-83 % of those cells are
    free in the ground truth, against 59 % of the cells behind them. One cell per band
    and axis is cleared (not the whole band: the cell behind it is as often the wall), and
    a wall seen from both sides (free behind it) is kept as it is.
    """
    d = grid.data
    occ = d >= OCCUPIED_MIN
    free = (d >= 0) & (d <= FREE_MAX)
    h, w = d.shape
    o = np.pad(occ, 2)
    f = np.pad(free, 2)
    front = np.zeros_like(occ)
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        before = f[2 - dr : 2 - dr + h, 2 - dc : 2 - dc + w]
        behind = o[2 + dr : 2 + dr + h, 2 + dc : 2 + dc + w]
        beyond_free = f[2 + 2 * dr : 2 + 2 * dr + h, 2 + 2 * dc : 2 + 2 * dc + w]
        front |= occ & before & behind & ~beyond_free
    if not front.any():
        return grid
    out = d.copy()
    out[front] = FREE
    return grid.with_data(out)


def _pose_json(p: Pose2D | None) -> dict[str, float] | None:
    return (
        None
        if p is None
        else dict(zip(("x", "y", "theta"), runlog.pose_list(p.x, p.y, p.theta), strict=True))
    )


def _apart(a: Pose2D, b: Pose2D) -> tuple[float, float]:
    return math.hypot(a.x - b.x, a.y - b.y), abs(math.degrees(wrap_angle(a.theta - b.theta)))


def consensus(transforms: Sequence[Pose2D]) -> Pose2D | None:
    """The robust mean of rendezvous transforms: those within 3 median absolute deviations
    (at least 5 cm / 0.5 degree) of the median, averaged (circular mean for theta); None
    with fewer than :data:`CONSENSUS_MIN`."""
    if len(transforms) < CONSENSUS_MIN:
        return None
    arr = np.array([[t.x, t.y, t.theta] for t in transforms], np.float64)
    med = np.median(arr[:, :2], axis=0)
    th0 = math.atan2(float(np.median(np.sin(arr[:, 2]))), float(np.median(np.cos(arr[:, 2]))))
    dth = np.abs(np.angle(np.exp(1j * (arr[:, 2] - th0))))
    dxy = np.hypot(*(arr[:, :2] - med).T)
    keep = (dxy <= max(0.05, 3.0 * float(np.median(dxy)))) & (
        dth <= max(math.radians(0.5), 3.0 * float(np.median(dth)))
    )
    sel = arr[keep]
    theta = math.atan2(float(np.sin(sel[:, 2]).mean()), float(np.cos(sel[:, 2]).mean()))
    return Pose2D(float(sel[:, 0].mean()), float(sel[:, 1].mean()), theta)


def _near(a: Pose2D, b: Pose2D, m: float = CONSENSUS_M, deg: float = CONSENSUS_DEG) -> bool:
    """Within ``m`` metres and ``deg`` degrees of each other (by default: as close as
    rendezvous transforms of one consensus)."""
    dm, ddeg = _apart(a, b)
    return dm <= m and ddeg <= deg


def _anchored(t: Pose2D, anchors: Sequence[Anchor]) -> bool:
    """Do one-way detections support ``t``: at least CONSENSUS_MIN anchors, and ``t`` puts
    the median of them within ANCHOR_M of where the detector saw the robot?"""
    if len(anchors) < CONSENSUS_MIN:
        return False
    p_b = np.array([a.p_b for a in anchors], np.float64)
    p_a = np.array([a.p_a for a in anchors], np.float64)
    return float(np.median(np.hypot(*(apply(t, p_b) - p_a).T))) <= ANCHOR_M


def _known_m2(g: OccupancyGrid) -> float:
    return float(np.count_nonzero(g.data >= 0)) * g.resolution**2


class TeamMapService:
    """The service for every team of a run (see the module docstring).

    Parameters
    ----------
    config : the scenario's ``team_map`` section.
    names : robot names, in scenario order.
    teams : robot names by team.
    slams : each robot's SLAM (None: that robot has no map to share).
    blocked : for ``line_of_sight``: True where the true map blocks a signal between two
        (x, y) points (map frame); None = nothing blocks.
    """

    def __init__(
        self,
        config: TeamMapConfig,
        names: Sequence[str],
        teams: dict[str, tuple[str, ...]],
        slams: Sequence[SlamLike | None],
        *,
        blocked: Callable[[FloatArray, FloatArray], bool] | None = None,
        radii: Sequence[float] | None = None,
    ) -> None:
        self.config = config
        self.names = list(names)
        self.stats = ServiceStats()
        self._blocked = blocked
        sharing = set(config.teams) if config.teams is not None else set(teams)
        self.teams: dict[str, TeamMap] = {}
        self.team_of: dict[int, TeamMap] = {}
        self._members: dict[int, _Member] = {}
        for team, robots in teams.items():
            members = [_Member(self.names.index(r), r) for r in robots]
            for m in members:
                if radii is not None:
                    m.radius = float(radii[m.index])
            tm = TeamMap(team, members, slams, self.stats)
            self.teams[team] = tm
            for m in members:
                self._members[m.index] = m
                if config.enabled and team in sharing:
                    self.team_of[m.index] = tm
        self.adoptions: list[Adoption] = [
            Adoption(tm.name, tm.anchor.name, 0.0, Pose2D(), "anchor") for tm in self.teams.values()
        ]
        self._detections: dict[tuple[str, str], list[Detection]] = {}
        self._goals: dict[int, tuple[float, float]] = {}
        self._next_try = config.interval
        self._round = 0
        self._t = 0.0
        if self.team_of:
            teammerge.warm_up()

    # -- what robots see -------------------------------------------------------------------
    def transform(self, i: int) -> Pose2D | None:
        """``T_team_own`` of robot ``i`` when it is merged (whether or not in range)."""
        return self._members[i].transform if i in self.team_of else None

    def view(self, i: int) -> TeamView | None:
        """The team view robot ``i`` plans with, or None (not merged, not sharing, out of
        range)."""
        tm = self.team_of.get(i)
        m = self._members[i]
        if tm is None or m.transform is None or not m.connected:
            return None
        claims: tuple[tuple[float, float], ...] = ()
        mates: list[tuple[float, float]] = []
        if self.config.coordination:
            claims = tuple(
                g for k, g in self._goals.items() if k != i and self.team_of.get(k) is tm
            )
            for o in tm.members:
                if o is m or o.transform is None or o.pose is None or not o.connected:
                    continue
                mates.append(self._team_xy(o))
        return TeamView(tm.name, tm.version, tm, m.transform, tm.cache, claims, tuple(mates))

    def _team_xy(self, o: _Member) -> tuple[float, float]:
        """A merged member's position in the team frame (kept until its pose or transform
        changes: every teammate's view asks for it on every tick)."""
        key = (o.transform, o.pose)
        if o.team_xy is None or o.team_xy[0] != key:
            assert o.transform is not None and o.pose is not None
            p = compose(o.transform, o.pose)
            o.team_xy = (key, (p.x, p.y))
        return o.team_xy[1]

    def set_goals(self, goals: dict[int, tuple[float, float]]) -> None:
        """Teammates' current goals in their team frame (robot index -> goal)."""
        self._goals = dict(goals)

    def team_grids(self, *, planning: bool = False) -> dict[str, OccupancyGrid]:
        """Every sharing team's current map (team frame): its best estimate
        (:meth:`TeamMap.estimate`), or with ``planning`` the map its robots plan on."""
        out = {}
        for tm in self.teams.values():
            if any(self.team_of.get(m.index) is tm for m in tm.members):
                try:
                    out[tm.name] = tm.grid() if planning else tm.estimate()
                except ValueError:
                    continue
        return out

    # -- the service's tick -----------------------------------------------------------------
    def update(
        self,
        t: float,
        true_xy: FloatArray,
        detections: Sequence[Detection],
        slam_poses: Sequence[Pose2D | None] = (),
    ) -> list[dict[str, Any]]:
        """Called after every tick's scans: note rendezvous, run due attempts and re-checks.
        ``slam_poses`` (own frames) place the robots' bodies in the team map. Returns the
        tick's ``merge`` log records."""
        self._t = t
        for i, p in enumerate(slam_poses):
            self._members[i].pose = p
        for tm in self.teams.values():
            tm.now = t
        if not self.team_of:
            return []
        self._links(true_xy)
        events: list[dict[str, Any]] = []
        for d in detections:
            self._rendezvous(d)
        periodic = t + 1e-9 >= self._next_try
        recheck = False
        if periodic:
            self._next_try += self.config.interval
            self._round += 1
            recheck = self._round % self.config.recheck_every == 0
        for tm in self.teams.values():
            for m in tm.members[1:]:
                if self.team_of.get(m.index) is not tm or not m.connected:
                    continue
                if m.transform is None:
                    due_rv = m.pending and t - m.last_try >= RENDEZVOUS_GAP_S
                    if due_rv or periodic:
                        events += self._attempt(tm, m, rendezvous=due_rv)
                elif recheck:
                    events += self._recheck(tm, m)
        return events

    def _links(self, xy: FloatArray) -> None:
        """Which robots can reach their team's anchor (comm range, line of sight)."""
        rng = self.config.comm_range
        if rng is None and not self.config.line_of_sight:
            return
        for tm in self.teams.values():
            idx = [m.index for m in tm.members]
            linked = {idx[0]}
            todo = [idx[0]]
            while todo:
                a = todo.pop()
                for b in idx:
                    if b in linked:
                        continue
                    if rng is not None and math.dist(xy[a], xy[b]) > rng:
                        continue
                    if (
                        self.config.line_of_sight
                        and self._blocked is not None
                        and self._blocked(xy[a], xy[b])
                    ):
                        continue
                    linked.add(b)
                    todo.append(b)
            for m in tm.members:
                was = m.connected
                m.connected = m.index in linked
                if was != m.connected and m.transform is not None:
                    tm.changed()

    def _rendezvous(self, d: Detection) -> None:
        i, j = self.names.index(d.detector), self.names.index(d.target)
        tm = self.team_of.get(i)
        if tm is None or self.team_of.get(j) is not tm:
            return
        key = (min(d.detector, d.target), max(d.detector, d.target))
        dets = self._detections.setdefault(key, [])
        dets.append(d)
        del dets[:-MAX_PAIR_DETECTIONS]
        mi, mj = self._members[i], self._members[j]
        for a, b in ((mi, mj), (mj, mi)):
            if a.transform is None and b.transform is not None:
                a.pending, a.pending_with = True, b.name

    def _hints(self, tm: TeamMap, m: _Member) -> tuple[list[Pose2D], list[Anchor], str]:
        """Rendezvous candidates for ``T_team_m`` from detections with merged teammates."""
        hints: list[Pose2D] = []
        anchors: list[Anchor] = []
        partner = ""
        for other in tm.merged():
            key = (min(m.name, other.name), max(m.name, other.name))
            dets = self._detections.get(key)
            if not dets or other.transform is None:
                continue
            ph = pair_hints(dets, other.name, m.name)
            t_to = other.transform
            hints += [compose(t_to, h) for h in ph.transforms]
            for a in ph.anchors:
                ((x, y),) = apply(t_to, np.array([a.p_a], np.float64)).tolist()
                anchors.append(Anchor((float(x), float(y)), a.p_b))
            if ph.transforms or ph.anchors:
                partner = partner or other.name
        return hints, anchors, partner

    def _merge(
        self,
        team_grid: OccupancyGrid,
        g: OccupancyGrid,
        hints: Sequence[Pose2D],
        anchors: Sequence[Anchor],
        m: _Member,
    ) -> teammerge.PairAnswer | None:
        cpu0 = time.process_time()
        ans = teammerge.merge_into(
            team_grid, g, hints=hints, anchors=anchors, labels=("team map", f"{m.name}'s map")
        )
        if ans is not None:
            self.stats.merge_cpu_s += time.process_time() - cpu0
            self.stats.merge_calls += 1
            self.stats.merge_s += ans.time_s
            self.stats.merge_max_s = max(self.stats.merge_max_s, ans.time_s)
        return ans

    def _event(
        self, tm: TeamMap, m: _Member, partner: str, old: Pose2D | None, new: Pose2D | None,
        omega: float | None, source: str, reason: str,
    ) -> dict[str, Any]:  # fmt: skip
        return {
            "type": "merge",
            "t": round(self._t, 6),
            "team": tm.name,
            "robot": m.name,
            "pair": [partner or tm.anchor.name, m.name],
            "old": _pose_json(old),
            "new": _pose_json(new),
            "omega": None if omega is None else round(omega, 4),
            "source": source,
            "reason": reason,
        }

    def _set(self, tm: TeamMap, m: _Member, new: Pose2D | None, source: str) -> None:
        m.transform, m.source, m.weak = new, source, 0
        m.recheck_growth = RECHECK_GROWTH
        if new is not None:
            self.adoptions.append(Adoption(tm.name, m.name, self._t, new, source))
        tm.changed()

    def _attempt(self, tm: TeamMap, m: _Member, *, rendezvous: bool) -> list[dict[str, Any]]:
        m.last_try = self._t
        m.pending = False
        g = self.member_grid(tm, m)
        if g is None or _known_m2(g) < self.config.min_known_m2:
            m.pending = rendezvous  # try again once the map has grown
            return []
        team_grid = tm.grid()
        if _known_m2(team_grid) < self.config.min_known_m2:
            m.pending = rendezvous
            return []
        growth = GROWTH if m.held is None else CONFIRM_GROWTH
        if not rendezvous and not self._grown(m, g, team_grid, growth):
            return []
        hints, anchors, partner = self._hints(tm, m)
        ans = self._merge(team_grid, g, hints, anchors, m)
        if ans is None:
            return []
        if ans.confident:
            rv = consensus(hints)
            new, source, why = self._checked(team_grid, g, ans, rv)
            if new is None:
                return [self._event(tm, m, partner, None, None, ans.evidence.omega, source, why)]
            supported = (rv is not None and _near(new, rv)) or _anchored(new, anchors)
            if not supported and self.config.confirm:  # the maps alone: confirm it first
                held, held_t = m.held, m.held_t
                m.held, m.held_t = new, self._t
                if held is None or not _near(new, held, CONFIRM_M, CONFIRM_DEG):
                    if rendezvous:  # a rendezvous attempt does not wait for growth
                        m.tried_at = (_known_m2(g), _known_m2(team_grid))
                    what = "first" if held is None else "a different"
                    why = (
                        f"held: {what} map-only answer ({why}), adopted once a later one on "
                        f"grown maps agrees within {CONFIRM_M:g} m, {CONFIRM_DEG:g} deg"
                    )
                    return [
                        self._event(tm, m, partner, None, None, ans.evidence.omega, source, why)
                    ]
                dm, ddeg = _apart(new, held)
                why += f"; confirms the answer held at {held_t:g} s ({dm:.3f} m, {ddeg:.2f} deg)"
            m.held = None
            self._set(tm, m, new, source)
            if hints or anchors:
                why += f" with {len(hints)} rendezvous transforms, {len(anchors)} anchors"
            return [self._event(tm, m, partner, None, new, ans.evidence.omega, source, why)]
        if rendezvous:
            why = "declined: " + "; ".join(ans.reasons)
            return [self._event(tm, m, partner, None, None, ans.evidence.omega, "rendezvous", why)]
        return []

    def member_grid(self, tm: TeamMap, m: _Member) -> OccupancyGrid | None:
        return tm.member_grid(m)

    def _grown(
        self, m: _Member, own: OccupancyGrid, team: OccupancyGrid, growth: float = GROWTH
    ) -> bool:
        """Did either map grow by ``growth`` since ``m``'s last try? (Notes this try.)"""
        now = (_known_m2(own), _known_m2(team))
        before = m.tried_at
        if now[0] < before[0] * (1 + growth) and now[1] < before[1] * (1 + growth):
            return False
        m.tried_at = now
        return True

    def _checked(
        self,
        team_grid: OccupancyGrid,
        g: OccupancyGrid,
        ans: teammerge.PairAnswer,
        rendezvous: Pose2D | None,
    ) -> tuple[Pose2D | None, str, str]:
        """A confident map answer weighed against the rendezvous consensus: (transform to
        adopt or None, source, reason). The maps decide unless mutual detections agree on
        a transform the answer is far from; then the consensus is taken when the maps
        support it about as well (a corridor lets a map fit slide along it), else
        nothing is adopted."""
        why = f"confident (omega {ans.evidence.omega:.3f}, score {ans.evidence.score:.3f})"
        if rendezvous is None:
            return ans.transform, ans.origin, why
        dm, ddeg = _apart(ans.transform, rendezvous)
        if _near(ans.transform, rendezvous):
            return ans.transform, ans.origin, why
        ev = teammerge.evidence(team_grid, g, rendezvous)
        apart = f"{dm:.2f} m, {ddeg:.1f} deg from the rendezvous consensus"
        if (
            ev is not None
            and ev.omega >= ans.evidence.omega - CONSENSUS_OMEGA_SLACK
            and ev.wall_agreement >= CONSENSUS_MIN_WALLS
        ):
            return (
                rendezvous,
                "rendezvous",
                f"rendezvous consensus (omega {ev.omega:.3f}, walls {ev.wall_agreement:.2f}) "
                f"over the map fit {apart}",
            )
        omega = "-" if ev is None else f"{ev.omega:.3f}"
        return None, ans.origin, f"declined: the map fit is {apart} (omega there {omega})"

    def _recheck(self, tm: TeamMap, m: _Member) -> list[dict[str, Any]]:
        old = m.transform
        assert old is not None
        others = [o for o in tm.merged() if o is not m]
        g = self.member_grid(tm, m)
        if not others or g is None:
            return []
        rest = tm.grid(without=m)
        if not self._grown(m, g, rest, m.recheck_growth):
            return []
        ans = self._merge(rest, g, [old], [], m)
        current = teammerge.evidence(rest, g, old)
        if ans is None or current is None:
            return []
        cur_score = current.score
        rv = consensus(self._hints(tm, m)[0])
        if ans.confident and rv is not None and _near(old, rv) and not _near(ans.transform, rv):
            return []  # the rendezvous consensus holds the current transform in place
        if ans.confident:
            m.weak = 0
            dm, ddeg = _apart(ans.transform, old)
            if dm <= SAME_M and ddeg <= SAME_DEG:
                if (dm >= REFIT_MIN_M or ddeg >= REFIT_MIN_DEG) and ans.evidence.score >= cur_score:
                    self._set(tm, m, ans.transform, "refit")
                    why = (
                        f"re-fitted as the maps grew ({dm:.3f} m, {ddeg:.2f} deg; score "
                        f"{cur_score:.3f} -> {ans.evidence.score:.3f})"
                    )
                    return [
                        self._event(tm, m, "", old, ans.transform, ans.evidence.omega, "refit", why)
                    ]
                if dm < REFIT_MIN_M and ddeg < REFIT_MIN_DEG:  # found where it was: look less often
                    m.recheck_growth = min(RECHECK_GROWTH_MAX, 2.0 * m.recheck_growth)
                return []
            if ans.evidence.score >= (1.0 + REPLACE_MARGIN) * cur_score:
                self._set(tm, m, ans.transform, ans.origin)
                why = (
                    f"replaced by a clearly better transform {dm:.2f} m, {ddeg:.1f} deg away "
                    f"(score {cur_score:.3f} -> {ans.evidence.score:.3f})"
                )
                return [
                    self._event(tm, m, "", old, ans.transform, ans.evidence.omega, ans.origin, why)
                ]
            return []
        if current.omega < DROP_OMEGA:
            m.weak += 1
            if m.weak >= DROP_AFTER:
                self._set(tm, m, None, "")
                why = (
                    f"dropped: no longer supported (omega {current.omega:.3f} < {DROP_OMEGA} "
                    f"in {DROP_AFTER} re-checks; merge not confident: {'; '.join(ans.reasons)})"
                )
                return [self._event(tm, m, "", old, None, current.omega, "refit", why)]
        else:
            m.weak = 0
        return []


def segment_blocked(grid: OccupancyGrid) -> Callable[[FloatArray, FloatArray], bool]:
    """``blocked(a, b)``: an occupied cell of ``grid`` lies on the segment a-b (sampled
    every half cell); the line-of-sight test of the communication model."""
    occ = grid.occupied

    def blocked(a: FloatArray, b: FloatArray) -> bool:
        n = max(2, int(math.ceil(math.dist(a, b) / (0.5 * grid.resolution))) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        pts = (
            np.asarray(a, np.float64)[None, :2] * (1 - s) + np.asarray(b, np.float64)[None, :2] * s
        )
        cells = grid.world_to_cell(pts)
        ok = grid.in_bounds(cells)
        return bool(occ[cells[ok, 0], cells[ok, 1]].any())

    return blocked
