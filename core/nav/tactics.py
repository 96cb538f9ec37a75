"""Team tactics for battle mode (``controller.type: tactics``).

The controller sees only the robot interface (:mod:`collabslam.robot`): its scan, its own
pose and SLAM map, and the game's view (``Observation.game``: health, cooldown and the
team's enemy reports, each in the robot's own frame). It never fires itself: the game
fires whenever an enemy is in the gun's view; the controller brings it there and names
the enemy it wants (:attr:`TacticsController.target`, the :class:`~collabslam.robot.Aiming`
protocol), and

- **explores** with Algorithm 3 (:mod:`collabslam.nav.exploration`) while no enemy is
  reported;
- **chooses one target for the whole team** (focus fire): among the reported enemies, the
  one the team has hit most, then the most recently seen, then by name; every teammate
  applies the same rule to the same shared reports, so they pick the same enemy without
  talking;
- **approaches** it through its map: an A* path (:mod:`collabslam.nav.astar`) on a costmap
  of the team map (team frame, ``Observation.team``, once the simulator's team map service
  has merged this robot's map; the costmap is shared by the team per map version) or else
  of its own SLAM map, with unknown cells allowed at a cost (the enemy is often beyond
  what the robot or team has seen; the map is padded with unknown cells to hold it),
  replanned every ``replan_s`` or when the report moves by ``moved_m``, followed by the
  waypoint controller; with a clear beam toward the enemy within the gun's range it stops
  and **turns to face** it (the gun points along the heading); a target behind the
  LIDAR's field of view within ``engage_m`` is faced too;
- gives up a report that leads nowhere: reached within ``lost_m`` without sight, or no
  progress for ``stuck_s`` (the report is ignored until a newer one of that enemy comes);
- **shoots back first**: an enemy it sees itself, in the gun's range with a clear beam,
  is faced at once (the team's focus rule among those in sight), before any other plan;
- **aims before it steps in**: an enemy it sees beyond the gun's range, with a clear line
  to it, is faced on the spot and then approached along that line, gun on it;
- **looks for the shooter in its scan when hit** by an enemy it cannot see and remembers
  none behind it: a robot-sized return that is not on its map (:func:`scan_bodies`);
- **turns toward the shooter when hit** by an enemy it cannot see (the game tells only
  that it was hit, not from where): toward the nearest enemy it remembers (reports kept
  ``memory_s`` after they age out) outside its scan's view, the short way round, then on
  the spot for the rest of ``spin_s`` (the LIDAR covers only the front); it turns at the
  robot's full turning speed, so of two robots turning to face each other it fires first;
- **keeps the team together**: with no enemy reported, a robot that is not the team's
  leader (the first name among the teammates in play, whose positions the team shares)
  goes back to the leader when it strays farther than ``2 escort_m``, so a fight is
  two against one whenever the enemy is alone;
- **retreats while its gun cools** when its health is at or below ``retreat_health``:
  toward its teammate (on its map) when one is known and not beside it (or, option
  ``retreat_back``, backing away facing the enemy); with ``turn_back_s`` of cooldown left
  it faces the enemy again;
- **backs off while its gun cools** without a teammate beside it (``cool_back``, option);
- **estimates where each enemy faces** (:class:`EnemyTrack`: its motion, or the nearest of
  this team it can see) and **holds a standoff** just out of the gun's range with an
  enemy that faces it while a teammate (known, not beside it) can come round;
- **flanks**: a teammate's sighting is approached at a point outside the enemy's
  estimated view (:func:`flank_point`, on the team map), so the enemy's back is turned;
- **patrols** seeded random places of its map once the exploration is done and nothing
  was reported for ``patrol_s``, to hunt a last enemy down.
- **looks around** while no enemy is reported: at the start and every ``look_s`` seconds
  it turns once round on the spot (the LIDAR sees only the front half; an enemy coming
  from behind would otherwise be known only by its hit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D, compose, invert, wrap_angle
from collabslam.grid import OccupancyGrid
from collabslam.io.config import check_bounds, read_config
from collabslam.nav import astar, costmap
from collabslam.nav.controller import ControllerConfig, FollowStatus, WaypointFollower
from collabslam.nav.exploration import Algorithm3, ExplorationConfig, Phase
from collabslam.nav.explorer import free_ahead
from collabslam.robot import ControllerContext, EnemyReport, GameView, Observation


@dataclass(frozen=True, slots=True)
class TacticsConfig:
    """Tactics parameters (scenario ``controller.params``; metres, seconds, rad/s).

    Attributes
    ----------
    close_m : with the target in sight, the robot drives toward it (facing it) until it is
        this close, where a hit is likelier (0 = it stands where it first saw it); it
        closes only along a clear line, and never nearer than ``close_m``.
    close_speed : its speed while closing, m/s.
    reface_s : without a straight line to close along, it closes along a path on the map
        while its gun's cooldown has more than this left, then faces the target again.
    regroup_m : a robot going for a target it does not see waits (facing the report) while
        a teammate in play is more than this much farther from the target than itself, so
        the two arrive together and fight two against one (0 = never waits).
    regroup_s : the longest wait for one target, s.
    engage_m : distance at which the robot stops approaching (with a clear beam) and faces
        the target; keep it below the game's ``range`` (hits are likelier close up).
    replan_s : replanning period while approaching.
    moved_m : a report this far from the planned goal triggers a replan.
    lost_m : at the reported place without sight, the report is given up.
    stuck_s : seconds without 0.2 m of progress before the report is given up.
    sight_s : a report of its own younger than this is "in sight".
    spin_s : seconds it turns on the spot after a hit from an enemy it cannot see (0 = no).
    escort_m : with no enemy reported, a robot that is not its team's leader (the
        teammate with the first name) goes back to the leader once farther than twice this
        and explores again within this (0 = every robot explores on its own).
    face_gain : rad/s per radian of bearing error when facing.
    max_omega : turning speed cap when facing, rad/s (the robot's own cap is 1.5 rad/s:
        the faster of two robots turning to face each other fires first).
    memory_s : how long it remembers where an enemy was last reported (own frame) after
        the report aged out: hit by an enemy it cannot see, it turns toward the nearest
        remembered enemy outside its scan's view (the shooter is behind it: one in front
        would be seen) instead of turning blindly (0 = it always turns blindly).
    retreat_health : at or below this health the robot retreats while its gun cools down
        (more than ``turn_back_s`` left) toward a known teammate farther than ``pair_m``
        (on its map; with ``retreat_back`` and no such teammate it backs away facing the
        enemy instead); with the gun nearly ready it faces the enemy and fights (0 = never).
    keep_distance_m : how near an enemy must be for the retreat.
    turn_back_s : the retreat ends with this much cooldown left (time to face again).
    retreat_back : without a teammate to retreat to, back away facing the enemy (else it
        stands and fights).
    cool_back : a robot without a teammate beside it (none known within ``pair_m``) that
        sees an enemy in the gun's range while its gun cools (more than ``turn_back_s``
        left) backs away facing it (its shots come from farther, where it is hit less).
    max_snap_m : how far the path's goal may snap from the reported position.
    hold_s : **standoff**: an enemy in sight that stands and faces this robot (the estimate
        of :class:`EnemyTrack`), at least ``range - hold_from_m`` away, is held just out of
        the gun's range (``range`` to ``range + hold_band_m``: neither can hit) while a
        teammate in play is known and farther than ``pair_m``, up to this long in all
        per target, so the teammate can come round behind it (0 = never holds).
    hold_band_m, hold_from_m : the standoff's band beyond the gun's range, and how far
        inside the range a robot still backs out to it (closer, it fights).
    flank_m : **flanking**: a standing target seen by a teammate is approached at a point
        this far from it outside its view (0 = straight at the report).
    flank_deg : the least angle between the enemy's facing and the line from it to the
        flanking point.
    flank_retry_s : a flanking point it cannot reach: straight at the report for this
        long.
    flank_detour_m : a flanking point farther from the robot than the enemy by more than
        this is not used (straight at the report: the teammate is alone meanwhile).
    pair_m : a teammate within this distance fights beside the robot: no standoff.
    view_deg, view_m : what the tactics assume an enemy sees (its LIDAR's field of view
        and range: the same robots), for the facing estimate.
    track_s, moving_m : an enemy whose reports moved this far within ``track_s`` is moving
        (its heading is its motion); otherwise it faces the nearest of this team it can
        see.
    scan_search : hit by an enemy it cannot see and remembering none outside its scan's
        view, it looks for the shooter in its scan: the nearest robot-sized return
        (:func:`scan_bodies`) within ``range + 0.5`` m that is not on its map (no occupied
        cell within 0.15 m) nor a known teammate; it turns to face it and then creeps
        toward it at ``close_speed`` along a clear line for the rest of ``spin_s`` (the
        beam toward its centre may be blocked: closing changes the line), instead of
        turning on the spot (the shooter is then behind it).
    clear_line : with the target within ``range + 0.5`` m (in sight or reported: a
        teammate in front blocks the detection too) and a teammate standing on the line to
        it (within 0.4 m, nearer than the enemy: the game's line of sight stops at any
        robot), it
        steps aside, driving 1 rad off the target on the side away from the teammate
        (option, off: measured in docs/battle.md, round 8).
    aim_first : an enemy it sees itself (clear beam) beyond the gun's range, with a clear
        line to it (the corridor its body would sweep), is first faced on the spot at full
        turning speed, then approached straight along that line (at the waypoint
        controller's speed) with the gun on it, so it crosses into range already aiming
        (False, or no clear line: it is approached along the map's path like a report).
    aim_tol : the bearing (rad) within which it counts as faced for ``aim_first``.
    patrol_s : once the exploration is done (Algorithm 3 found nothing left) and no enemy
        was reported for this long, the robot patrols: it drives to seeded random free
        places of its map, far from it (0 = never).
    look_s : **look-around** while no enemy is reported (exploring or escorting): at the
        start and then every this many seconds it stops and turns on the spot through
        ``look_deg`` at ``max_omega`` (the LIDAR sees only its front half: the turn covers
        the rear, and a teammate seen merges the team map at once), then goes on (0 =
        never).
    look_deg : how far one look-around turns, degrees.
    costmap : the approach costmap (unknown cells allowed at a cost).
    follow : the waypoint controller of the approach.
    explore : Algorithm 3, used while no enemy is reported.
    """

    close_m: float = field(default=2.0, metadata={"ge": 0.0})
    close_speed: float = field(default=0.3, metadata={"gt": 0.0})
    reface_s: float = field(default=1.5, metadata={"ge": 0.0})
    regroup_m: float = field(default=1.5, metadata={"ge": 0.0})
    regroup_s: float = field(default=20.0, metadata={"ge": 0.0})
    engage_m: float = field(default=3.0, metadata={"gt": 0.0})
    replan_s: float = field(default=1.5, metadata={"gt": 0.0})
    moved_m: float = field(default=0.7, metadata={"gt": 0.0})
    lost_m: float = field(default=0.8, metadata={"gt": 0.0})
    stuck_s: float = field(default=8.0, metadata={"gt": 0.0})
    sight_s: float = field(default=0.5, metadata={"gt": 0.0})
    spin_s: float = field(default=3.0, metadata={"ge": 0.0})
    escort_m: float = field(default=1.5, metadata={"ge": 0.0})
    face_gain: float = field(default=4.0, metadata={"gt": 0.0})
    max_omega: float = field(default=1.5, metadata={"gt": 0.0})
    memory_s: float = field(default=30.0, metadata={"ge": 0.0})
    retreat_health: float = field(default=50.0, metadata={"ge": 0.0})
    keep_distance_m: float = field(default=5.0, metadata={"gt": 0.0})
    turn_back_s: float = field(default=2.0, metadata={"ge": 0.0})
    retreat_back: bool = False
    cool_back: bool = False
    max_snap_m: float = field(default=1.5, metadata={"gt": 0.0})
    hold_s: float = field(default=30.0, metadata={"ge": 0.0})
    hold_band_m: float = field(default=0.5, metadata={"gt": 0.0})
    hold_from_m: float = field(default=1.0, metadata={"ge": 0.0})
    flank_m: float = field(default=2.5, metadata={"ge": 0.0})
    flank_deg: float = field(default=110.0, metadata={"ge": 0.0, "le": 180.0})
    flank_retry_s: float = field(default=30.0, metadata={"ge": 0.0})
    flank_detour_m: float = field(default=2.0, metadata={"ge": 0.0})
    pair_m: float = field(default=3.0, metadata={"ge": 0.0})
    view_deg: float = field(default=180.0, metadata={"gt": 0.0, "le": 360.0})
    view_m: float = field(default=5.6, metadata={"gt": 0.0})
    track_s: float = field(default=1.5, metadata={"gt": 0.0})
    moving_m: float = field(default=0.15, metadata={"gt": 0.0})
    scan_search: bool = True
    clear_line: bool = False
    aim_first: bool = True
    aim_tol: float = field(default=0.15, metadata={"gt": 0.0})
    patrol_s: float = field(default=30.0, metadata={"ge": 0.0})
    look_s: float = field(default=20.0, metadata={"ge": 0.0})
    look_deg: float = field(default=360.0, metadata={"gt": 0.0})
    costmap: costmap.CostmapConfig = field(
        default_factory=lambda: costmap.CostmapConfig(
            robot_radius_m=0.25, unknown=costmap.UnknownPolicy.ALLOW, unknown_cost=2.0
        )
    )
    follow: ControllerConfig = field(default_factory=ControllerConfig)
    explore: ExplorationConfig = field(default_factory=ExplorationConfig)

    def __post_init__(self) -> None:
        check_bounds(self, what="tactics")


def focus_target(game: GameView, ignore: dict[str, float] | None = None) -> EnemyReport | None:
    """The team's common target among ``game.enemies``: most team hits, then the freshest
    report, then the name; reports no newer than ``ignore[target]`` are skipped.

    >>> from collabslam.robot import EnemyReport, GameView
    >>> seen = (EnemyReport("r1", 1.0, 0.0, 3.0, "b0"), EnemyReport("r2", 2.0, 0.0, 4.0, "b1"))
    >>> view = GameView("blue", 100.0, 100.0, 0.0, 5.0, 1.0, enemies=seen, team_hits={"r1": 2})
    >>> focus_target(view).target, focus_target(view, {"r1": 3.0}).target
    ('r1', 'r2')
    """
    ignore = ignore or {}
    live = [e for e in game.enemies if e.t > ignore.get(e.target, -math.inf)]
    if not live:
        return None
    return min(live, key=lambda e: (-game.team_hits.get(e.target, 0), -e.t, e.target))


def beam_clear(obs: Observation, bearing: float, distance: float, body_m: float = 0.45) -> bool:
    """Whether the scan beam nearest ``bearing`` reaches to within ``body_m`` of
    ``distance`` (nothing between the robot and a target there). False outside the scan's
    field of view."""
    a = obs.angles
    if len(a) == 0 or not math.isfinite(obs.scan_t):
        return False
    inc = float(a[1] - a[0]) if len(a) > 1 else math.inf
    full = len(a) > 1 and len(a) * inc >= 2.0 * math.pi - 1e-9
    k = int(round((wrap_angle(bearing) - float(a[0])) / inc)) if len(a) > 1 else 0
    if full:
        k %= len(a)
    if not 0 <= k < len(a) or (not full and abs(wrap_angle(bearing) - float(a[k])) > inc):
        return False
    return bool(obs.ranges[k] >= distance - body_m)


def in_scan_view(obs: Observation, bearing: float) -> bool:
    """Whether ``bearing`` lies inside the scan's field of view."""
    a = obs.angles
    if len(a) < 2:
        return False
    if len(a) * float(a[1] - a[0]) >= 2.0 * math.pi - 1e-9:
        return True
    return float(a[0]) - 1e-9 <= wrap_angle(bearing) <= float(a[-1]) + 1e-9


def _bearing(pose: Pose2D, x: float, y: float) -> float:
    """Direction of (x, y) seen from ``pose``, relative to its heading, radians."""
    return wrap_angle(math.atan2(y - pose.y, x - pose.x) - pose.theta)


def _place(frame: Pose2D, point: tuple[float, float]) -> tuple[float, float]:
    c, s = math.cos(frame.theta), math.sin(frame.theta)
    x, y = point
    return frame.x + c * x - s * y, frame.y + s * x + c * y


def covering(
    grid: OccupancyGrid, points: list[tuple[float, float]], margin: float
) -> OccupancyGrid:
    """``grid`` padded with unknown cells so that it holds every point with ``margin``
    metres around it (a reported enemy is often beyond the map this robot has made).

    >>> g = OccupancyGrid(np.zeros((2, 2), np.int8), 1.0)
    >>> big = covering(g, [(4.5, -1.5)], 1.0)
    >>> x0, y0 = float(big.origin.x), float(big.origin.y)
    >>> big.shape, x0, y0, int(big.data[3, 0]), int(big.data[0, 0])
    ((5, 6), 0.0, -3.0, 0, -1)
    """
    rc = grid.world_to_cell_float(np.asarray(points, dtype=np.float64))
    m = margin / grid.resolution
    lo = np.floor(rc.min(axis=0) - m).astype(int)
    hi = np.ceil(rc.max(axis=0) + m).astype(int)
    pad_r0, pad_c0 = max(0, -int(lo[0])), max(0, -int(lo[1]))
    pad_r1, pad_c1 = max(0, int(hi[0]) - grid.height), max(0, int(hi[1]) - grid.width)
    if not (pad_r0 or pad_c0 or pad_r1 or pad_c1):
        return grid
    data = np.pad(grid.data, ((pad_r0, pad_r1), (pad_c0, pad_c1)), constant_values=-1)
    corner = grid.cell_to_world(np.array([[-pad_r0 - 0.5, -pad_c0 - 0.5]]))[0]
    origin = Pose2D(float(corner[0]), float(corner[1]), grid.origin.theta)
    return OccupancyGrid(data, grid.resolution, origin)


def scan_bodies(
    ranges: np.ndarray,
    angles: np.ndarray,
    *,
    reach: float,
    width: tuple[float, float] = (0.15, 0.7),
    jump: float = 0.3,
) -> list[tuple[float, float]]:
    """Robot-sized returns of a scan: runs of neighbouring beams (ranges within 0.15 m of
    each other, no nearer than ``reach``) standing at least ``jump`` metres in front of
    the beams on both sides (or at the scan's edge), ``width`` metres across; each as
    (bearing, range) of its middle, nearest first. A wall seen end-on or a door jamb gives
    such a run too: the caller checks its map.

    >>> r = np.full(90, 4.0); r[40:44] = 2.0  # 4 beams, 2 degrees apart, at 2 m: 0.28 m
    >>> a = np.radians(np.arange(90) * 2.0 - 89.0)
    >>> [(round(math.degrees(b), 1), d) for b, d in scan_bodies(r, a, reach=5.0)]
    [(-6.0, 2.0)]
    >>> r[30:40] = 2.0  # 14 beams: 0.98 m across, a wall
    >>> scan_bodies(r, a, reach=5.0)
    []
    """
    r = np.asarray(ranges, dtype=np.float64)
    n = len(r)
    if n < 3:
        return []
    inc = float(angles[1] - angles[0])
    finite = np.isfinite(r)
    out: list[tuple[float, float]] = []
    i = 0
    while i < n:
        if not finite[i] or r[i] > reach:
            i += 1
            continue
        j = i
        while j + 1 < n and finite[j + 1] and abs(r[j + 1] - r[j]) < 0.15:
            j += 1
        run = r[i : j + 1]
        d = float(run.min())
        left = math.inf if i == 0 or not finite[i - 1] else float(r[i - 1])
        right = math.inf if j == n - 1 or not finite[j + 1] else float(r[j + 1])
        across = float(run.mean()) * (j - i + 1) * inc
        if (
            left - float(r[i]) >= jump
            and right - float(r[j]) >= jump
            and width[0] <= across <= width[1]
        ):
            out.append((float(angles[(i + j) // 2] + (inc / 2.0 if (j - i) % 2 else 0.0)), d))
        i = j + 1
    return sorted(out, key=lambda bd: bd[1])


def _turn(a: float, b: float) -> float:
    """Absolute angle between two directions, radians in [0, pi]."""
    return abs(wrap_angle(a - b))


class EnemyTrack:
    """What this robot can tell of one enemy from its reports: where it went over the last
    ``track_s`` seconds and so where it faces. A moving enemy faces its motion (robots
    drive forward); a standing one faces the nearest of this team's robots that it can
    see from its last facing (an enemy that stops has stopped for someone), and keeps its
    facing when it sees none of them.

    >>> tr = EnemyTrack()
    >>> for k in range(6):
    ...     tr.update(0.2 * k, 0.1 * k, 0.0, [], track_s=1.0, moving_m=0.15)
    >>> round(tr.facing, 3), tr.moving
    (0.0, True)
    >>> for k in range(12):
    ...     tr.update(1.2 + 0.2 * k, 0.5, 0.0, [(0.5, -3.0)], track_s=1.0, moving_m=0.15)
    >>> round(tr.facing, 3), tr.moving
    (-1.571, False)
    """

    def __init__(self) -> None:
        self.points: list[tuple[float, float, float]] = []
        self.facing: float | None = None
        self.moving = False
        self.view = math.pi
        self.view_m = 5.6

    def update(
        self,
        t: float,
        x: float,
        y: float,
        robots: list[tuple[float, float]],
        *,
        track_s: float,
        moving_m: float,
        reporter: tuple[float, float] | None = None,
    ) -> None:
        """A report at ``t`` of the enemy at (x, y); ``robots`` are this team's positions
        (the same frame), ``reporter`` the reporter's (it sees the enemy: the first guess
        of whom a standing enemy faces)."""
        if not self.points or t > self.points[-1][0] + 1e-9:
            self.points.append((t, x, y))
        while len(self.points) > 2 and self.points[0][0] < t - track_s:
            self.points.pop(0)
        t0, x0, y0 = self.points[0]
        self.moving = t - t0 >= 0.5 * track_s and math.hypot(x - x0, y - y0) >= moving_m
        if self.moving:
            self.facing = math.atan2(y - y0, x - x0)
            return
        if self.facing is None and reporter is not None:
            self.facing = math.atan2(reporter[1] - y, reporter[0] - x)
        seen = [
            (math.hypot(rx - x, ry - y), math.atan2(ry - y, rx - x))
            for rx, ry in robots
            if math.hypot(rx - x, ry - y) <= self.view_m
            and (
                self.facing is None
                or _turn(math.atan2(ry - y, rx - x), self.facing) <= self.view / 2.0
            )
        ]
        if seen:
            self.facing = min(seen)[1]

    def sees(self, x: float, y: float, px: float, py: float, margin: float) -> bool:
        """Whether the enemy at (x, y) may see a robot at (px, py): within its view (widened
        by ``margin`` radians each side) of the estimated facing; True without an
        estimate."""
        if self.facing is None:
            return True
        return _turn(math.atan2(py - y, px - x), self.facing) <= self.view / 2.0 + margin


def flank_point(
    grid: OccupancyGrid,
    enemy: tuple[float, float],
    facing: float,
    me: tuple[float, float],
    *,
    radii: tuple[float, ...],
    min_angle: float,
    clearance: float = 0.3,
) -> tuple[float, float] | None:
    """A place ``radii`` metres from ``enemy`` (in ``grid``'s frame), at least
    ``min_angle`` radians off the enemy's ``facing`` (outside its view), in known free
    space with ``clearance`` and a line of sight to the enemy on the map; the one nearest
    to ``me``. None when there is none.

    >>> g = OccupancyGrid(np.zeros((100, 100), np.int8), 0.1)
    >>> x, y = flank_point(g, (5.0, 5.0), 0.0, (9.0, 5.0), radii=(2.0,), min_angle=2.5)
    >>> round(x, 2), round(y, 2)
    (3.27, 6.0)
    """
    occ = grid.occupied
    free_ok = grid.free
    res = grid.resolution
    ring = int(math.ceil(clearance / res))
    best: tuple[float, tuple[float, float]] | None = None
    for r in radii:
        for k in range(24):
            a = facing + math.pi + (k - 12) * (2.0 * math.pi / 24.0)
            if _turn(a, facing) < min_angle - 1e-9:
                continue
            p = (enemy[0] + r * math.cos(a), enemy[1] + r * math.sin(a))
            cell = grid.world_to_cell(np.array([p]))
            if not bool(grid.in_bounds(cell)[0]):
                continue
            row, col = int(cell[0, 0]), int(cell[0, 1])
            if not free_ok[row, col]:
                continue
            r0, r1 = max(0, row - ring), min(grid.height, row + ring + 1)
            c0, c1 = max(0, col - ring), min(grid.width, col + ring + 1)
            if occ[r0:r1, c0:c1].any():
                continue
            n = max(2, int(r / res))
            line = np.linspace(p, enemy, n)[: -int(math.ceil(0.3 / res)) or None]
            cells = grid.world_to_cell(line)
            inside = grid.in_bounds(cells)
            if not inside.all() or occ[cells[:, 0], cells[:, 1]].any():
                continue
            score = math.dist(p, me)
            if best is None or score < best[0]:
                best = (score, p)
    return None if best is None else best[1]


class TacticsController:
    """Team tactics (module docstring); controller and :class:`~collabslam.robot.Aiming`
    protocols."""

    def __init__(self, config: TacticsConfig | None = None, *, rng: np.random.Generator) -> None:
        self.config = config or TacticsConfig()
        self.explorer = Algorithm3(self.config.explore, rng=rng)
        self.follower = WaypointFollower(self.config.follow)
        self._target: str | None = None
        self._lost: dict[str, float] = {}
        self._goal: tuple[float, float] | None = None
        self._planned_t = -math.inf
        self._progress = (0.0, 0.0, 0.0)  # t, x, y of the last progress
        self._health: float | None = None
        self._spin_until = -math.inf
        self._escorting = False
        self._failed: tuple[float, float] | None = None
        self._frame = Pose2D()  # T_plan_own of the path being followed
        self._wait: tuple[str, float, float] | None = None  # target, seconds waited, last t
        self._tracks: dict[str, EnemyTrack] = {}
        self._held: dict[str, float] = {}  # seconds of standoff per target
        self._last_t: float | None = None
        self._flank: tuple[str, tuple[float, float], tuple[float, float]] | None = None
        self._contact_t = 0.0  # last time an enemy was reported
        self._patrol: tuple[float, float] | None = None
        self._no_flank: dict[str, float] = {}  # target: until when it is not flanked
        self._rng = rng
        self._memory: dict[str, tuple[float, float, float]] = {}  # target: t, x, y
        self._turn_to: str | None = None  # the remembered enemy it turns to after a hit
        self._turn_at: tuple[float, float] | None = None  # a return in the scan (own frame)
        self._look_t = -math.inf  # when the last look-around ended
        self._look: tuple[float, float, float] | None = None  # a look-around: t0, turned, theta
        self._look_sign = 1.0
        self.mode = "explore"

    @property
    def target(self) -> str | None:
        """The enemy it wants shot (Aiming protocol)."""
        return self._target

    def _face(self, bearing: float, v: float = 0.0) -> tuple[float, float]:
        cfg = self.config
        return v, float(np.clip(cfg.face_gain * bearing, -cfg.max_omega, cfg.max_omega))

    def _in_sight(self, obs: Observation, game: GameView) -> list[EnemyReport]:
        """Enemies this robot sees itself now, with a clear beam, in the gun's range (or in
        the standoff's band beyond it)."""
        pose = obs.pose
        reach = game.fire_range + (self.config.hold_band_m + 0.1 if self.config.hold_s else 0.0)
        out = []
        for e in game.enemies:
            if e.reporter != obs.robot or obs.t - e.t > self.config.sight_s:
                continue
            d = math.hypot(e.x - pose.x, e.y - pose.y)
            bearing = _bearing(pose, e.x, e.y)
            if d <= reach and beam_clear(obs, bearing, d):
                out.append(e)
        return out

    def command(self, obs: Observation) -> tuple[float, float]:
        """(v m/s, omega rad/s) for this observation (controller protocol)."""
        cfg = self.config
        game = obs.game
        if game is None:
            self._target, self.mode = None, "explore"
            return self.explorer.command(obs)
        hit = self._health is not None and game.health < self._health
        self._health = game.health
        dt = 0.0 if self._last_t is None else max(0.0, obs.t - self._last_t)
        self._last_t = obs.t
        self._track(obs, game)
        self._remember(obs, game)
        seen = self._in_sight(obs, game)
        pose = obs.pose
        sight = [e for e in seen if math.hypot(e.x - pose.x, e.y - pose.y) <= game.fire_range]
        if seen:  # an enemy in front of the gun comes first (the team's focus among them)
            rep = focus_target(replace(game, enemies=tuple(sight or seen)))
        else:
            rep = focus_target(game, self._lost)
            if hit and cfg.spin_s > 0.0:  # shot by someone it cannot see: look around
                self._spin_until = obs.t + cfg.spin_s
                self._turn_to = self._shooter(obs)
                self._turn_at = None
                if self._turn_to is None and cfg.scan_search:
                    self._turn_at = self._scan_shooter(obs, game)
            if obs.t < self._spin_until:
                return self._spin(obs)
        if rep is None:
            self._target = None
            look = self._look_around(obs)
            if look is not None:
                return look
            return self._escort(obs, game)
        self._look = None
        self._target = rep.target
        dx, dy = rep.x - pose.x, rep.y - pose.y
        d = math.hypot(dx, dy)
        bearing = wrap_angle(math.atan2(dy, dx) - pose.theta)
        cooling = game.cooldown_left > cfg.turn_back_s
        if 0.0 < game.health <= cfg.retreat_health and d < cfg.keep_distance_m and cooling:
            cmd = self._to_teammate(obs, game)
            if cmd is not None:
                self.mode = "retreat"
                return cmd
            if cfg.retreat_back:
                self.mode = "retreat"
                # back away (the LIDAR does not see behind: the bumper is the physics')
                return self._face(bearing, -0.2 if abs(bearing) < 0.5 else 0.0)
        if cfg.cool_back and sight and cooling and not self._paired(obs, game):
            self.mode = "back"
            self._goal = None
            return self._face(bearing, -0.2 if abs(bearing) < 0.5 else 0.0)
        if seen and self._hold(obs, game, rep, d, dt):
            self.mode = "hold"
            self._goal = None
            return self._face(bearing, self._hold_speed(obs, game, d, bearing))
        if cfg.clear_line and d <= game.fire_range + 0.5:
            # (in sight or not: a teammate in front also blocks this robot's detection)
            step = self._clear_line(obs, game, rep, d, bearing)
            if step is not None:
                self.mode = "sidestep"
                self._goal = None
                return step
        if sight and d <= game.fire_range:
            v = self._closing(obs, d, bearing)
            if v == 0.0 and d > cfg.close_m > 0.0 and game.cooldown_left > cfg.reface_s:
                # no straight line to close along: go round on the map while the gun
                # cools down, and face the target again before it is ready
                cmd = self._approach(obs, pose, (rep.x, rep.y))
                if cmd is not None:
                    self.mode = "close"
                    return cmd
            self.mode = "engage"
            self._goal = None
            return self._face(bearing, v)
        if cfg.aim_first and seen and d > game.fire_range:
            # in sight beyond the gun's range, with a straight line to it: aim first, then
            # step in along the line (without the line: the map's path, below)
            ahead = self._free_toward(obs, bearing)
            if ahead >= min(d - 0.6, obs.max_range - 0.1):
                self.mode = "aim"
                self._goal = None
                if abs(bearing) > cfg.aim_tol:
                    return self._face(bearing)
                return self._face(bearing, cfg.follow.max_speed)
        if d <= cfg.engage_m and not in_scan_view(obs, bearing):
            self.mode = "engage"
            self._goal = None
            return self._face(bearing)
        if d <= cfg.lost_m or (d <= cfg.engage_m and beam_clear(obs, bearing, d)):
            self._lost[rep.target] = rep.t  # there (or in plain view), and nothing to see
            self._goal = None
            return self.explorer.command(obs)
        if self._regroup(obs, game, rep, d):
            self.mode = "regroup"
            self._goal = None
            return self._face(bearing)
        self.mode = "approach"
        goal = self._flank_goal(obs, game, rep)
        if goal is not None:
            self.mode = "flank"
        cmd = self._approach(obs, pose, goal or (rep.x, rep.y))
        if cmd is None and goal is not None:  # no way round: go straight at it for a while
            self._no_flank[rep.target] = obs.t + cfg.flank_retry_s
            self._flank = None
            cmd = self._approach(obs, pose, (rep.x, rep.y))
        if cmd is None:
            self._lost[rep.target] = rep.t
            return self.explorer.command(obs)
        return cmd

    def _remember(self, obs: Observation, game: GameView) -> None:
        """Keep the last reported place of every enemy for ``memory_s``; one whose fresh
        report (under 5 s old) vanished was eliminated and is forgotten."""
        now = {e.target for e in game.enemies}
        for name, (t, _, _) in list(self._memory.items()):
            if name not in now and (obs.t - t < 5.0 or obs.t - t > self.config.memory_s):
                del self._memory[name]
        for e in game.enemies:
            self._memory[e.target] = (e.t, e.x, e.y)

    def _shooter(self, obs: Observation) -> str | None:
        """The remembered enemy that most likely shot this robot: the nearest outside the
        scan's view (one in view, in line of sight, would be seen)."""
        pose = obs.pose
        best: tuple[float, str] | None = None
        for name, (_, x, y) in self._memory.items():
            bearing = _bearing(pose, x, y)
            if in_scan_view(obs, bearing):
                continue
            d = math.hypot(x - pose.x, y - pose.y)
            if best is None or d < best[0]:
                best = (d, name)
        return None if best is None else best[1]

    def _scan_shooter(self, obs: Observation, game: GameView) -> tuple[float, float] | None:
        """The nearest robot-sized return of the scan within the gun's range (+0.5 m) that
        is neither on this robot's map nor a known teammate (own frame); None if none."""
        pose = obs.pose
        grid = None
        if obs.slam is not None:
            try:
                grid = obs.slam.grid()
            except CollabslamError:
                grid = None
        mates = [(m.x, m.y) for m in game.teammates]
        for bearing, d in scan_bodies(obs.ranges, obs.angles, reach=game.fire_range + 0.5):
            a = pose.theta + bearing
            x, y = pose.x + d * math.cos(a), pose.y + d * math.sin(a)
            if any(math.dist((x, y), m) < 0.5 for m in mates):
                continue
            if grid is not None:
                ring = int(math.ceil(0.15 / grid.resolution))
                cell = grid.world_to_cell(np.array([[x, y]]))
                row, col = int(cell[0, 0]), int(cell[0, 1])
                r0, r1 = max(0, row - ring), min(grid.height, row + ring + 1)
                c0, c1 = max(0, col - ring), min(grid.width, col + ring + 1)
                if r0 < r1 and c0 < c1 and grid.occupied[r0:r1, c0:c1].any():
                    continue  # a wall it has mapped
            return x, y
        return None

    def _spin(self, obs: Observation) -> tuple[float, float]:
        """After a hit from an unseen enemy: turn toward the remembered shooter until it
        lies ahead, else (or then) turn on the spot; or toward the shooter found in the
        scan, then creep toward it."""
        cfg = self.config
        if self._turn_at is not None:
            pose = obs.pose
            bearing = _bearing(pose, *self._turn_at)
            d = math.dist(self._turn_at, (pose.x, pose.y))
            self.mode = "seek"
            if abs(bearing) > 0.3:
                return 0.0, math.copysign(cfg.max_omega, bearing)
            ahead = self._free_toward(obs, bearing)
            v = cfg.close_speed if d > cfg.close_m and ahead >= d - 0.6 else 0.0
            return self._face(bearing, v)
        where = self._memory.get(self._turn_to) if self._turn_to is not None else None
        if where is not None:
            pose = obs.pose
            bearing = _bearing(pose, where[1], where[2])
            if abs(bearing) > 0.3:
                self.mode = "turn"
                return 0.0, math.copysign(cfg.max_omega, bearing)
            self._turn_to = None  # it lies ahead, and nothing is seen there: look around
        self.mode = "spin"
        return 0.0, cfg.max_omega

    def _clear_line(
        self, obs: Observation, game: GameView, rep: EnemyReport, d: float, bearing: float
    ) -> tuple[float, float] | None:
        """A step aside when a teammate in play stands on the line to ``rep`` (within 0.4 m
        of it, nearer than the enemy): the game's line of sight stops at any robot, so from
        behind a teammate this robot cannot shoot. It drives forward at ``close_speed``
        heading 1 rad off the target, on the side away from the teammate; None when the
        line is clear."""
        pose = obs.pose
        ex, ey = rep.x - pose.x, rep.y - pose.y
        for m in game.teammates:
            if m.health <= 0:
                continue
            mx, my = m.x - pose.x, m.y - pose.y
            along = (mx * ex + my * ey) / max(d, 1e-9)
            if not 0.0 < along < d - 0.3:
                continue
            side = (ex * my - ey * mx) / max(d, 1e-9)  # > 0: the teammate is left of the line
            if abs(side) >= 0.4:
                continue
            heading = bearing - math.copysign(1.0, side if side != 0.0 else 1.0)
            ahead = self._free_toward(obs, heading)
            v = self.config.close_speed if ahead > 0.6 and abs(wrap_angle(heading)) < 0.3 else 0.0
            return self._face(heading, v)
        return None

    def _look_around(self, obs: Observation) -> tuple[float, float] | None:
        """A turn on the spot through ``look_deg`` at the start and every ``look_s``
        seconds after the last one ended; None when none is due (or it just ended)."""
        cfg = self.config
        if cfg.look_s <= 0.0:
            return None
        theta = obs.pose.theta
        if self._look is None:
            if obs.t - self._look_t < cfg.look_s:
                return None
            self._look = (obs.t, 0.0, theta)
        t0, turned, last = self._look
        turned += abs(wrap_angle(theta - last))
        span = math.radians(cfg.look_deg)
        # (a turn that does not come round, e.g. against a wall, ends at twice its time)
        if turned >= span - 0.05 or obs.t - t0 > 2.0 * span / cfg.max_omega + 1.0:
            self._look, self._look_t = None, obs.t
            self._look_sign = -self._look_sign  # the next one turns the other way
            return None
        self._look = (t0, turned, theta)
        self.mode = "look"
        return 0.0, self._look_sign * cfg.max_omega

    def _paired(self, obs: Observation, game: GameView) -> bool:
        """Whether a teammate in play is known within ``pair_m``."""
        pose = obs.pose
        return any(
            math.hypot(m.x - pose.x, m.y - pose.y) < self.config.pair_m
            for m in game.teammates
            if m.health > 0
        )

    def _to_teammate(self, obs: Observation, game: GameView) -> tuple[float, float] | None:
        """A step toward the nearest teammate in play farther than ``pair_m``; None when
        none is known, one is beside it, or there is no way."""
        pose = obs.pose
        mates = [m for m in game.teammates if m.health > 0]
        if not mates or self._paired(obs, game):
            return None
        mate = min(mates, key=lambda m: math.hypot(m.x - pose.x, m.y - pose.y))
        return self._approach(obs, pose, (mate.x, mate.y))

    def _track(self, obs: Observation, game: GameView) -> None:
        """Update every reported enemy's track (and so its facing estimate)."""
        cfg = self.config
        pose = obs.pose
        ours = [(pose.x, pose.y)] + [(m.x, m.y) for m in game.teammates if m.health > 0]
        where = {m.name: (m.x, m.y) for m in game.teammates}
        where[obs.robot] = (pose.x, pose.y)
        for e in game.enemies:
            tr = self._tracks.get(e.target)
            if tr is None:
                tr = self._tracks[e.target] = EnemyTrack()
                tr.view, tr.view_m = math.radians(cfg.view_deg), cfg.view_m
            tr.update(
                e.t,
                e.x,
                e.y,
                ours,
                track_s=cfg.track_s,
                moving_m=cfg.moving_m,
                reporter=where.get(e.reporter),
            )
        if game.enemies:
            self._contact_t = max(self._contact_t, max(e.t for e in game.enemies))

    def _faces_me(self, obs: Observation, rep: EnemyReport) -> bool:
        tr = self._tracks.get(rep.target)
        pose = obs.pose
        return tr is None or tr.sees(rep.x, rep.y, pose.x, pose.y, math.radians(15.0))

    def _hold(
        self, obs: Observation, game: GameView, rep: EnemyReport, d: float, dt: float
    ) -> bool:
        """Whether to keep a standoff with ``rep`` (in sight, ``d`` m away): it faces this
        robot, a teammate in play is known (it can come round), and the robot is not yet
        committed inside the gun's range; at most ``hold_s`` in all per target."""
        cfg = self.config
        in_play = any(m.health > 0 for m in game.teammates)
        if cfg.hold_s <= 0.0 or not in_play or self._paired(obs, game):
            return False  # nobody to come round, or the teammate is here: fight together
        tr = self._tracks.get(rep.target)
        if tr is None or tr.moving:  # one coming at it is fought, not backed away from
            return False
        if d < game.fire_range - cfg.hold_from_m or not self._faces_me(obs, rep):
            return False
        held = self._held.get(rep.target, 0.0)
        if held >= cfg.hold_s:
            return False
        self._held[rep.target] = held + dt
        return True

    def _hold_speed(self, obs: Observation, game: GameView, d: float, bearing: float) -> float:
        """Back out of the gun's range, or edge nearer to its rim along a clear line."""
        cfg = self.config
        if d < game.fire_range + 0.05:
            return -0.2
        if d > game.fire_range + cfg.hold_band_m and abs(bearing) < 0.35:
            ahead = self._free_toward(obs, bearing)
            return 0.1 if ahead >= d - 0.6 else 0.0
        return 0.0

    def _flank_goal(
        self, obs: Observation, game: GameView, rep: EnemyReport
    ) -> tuple[float, float] | None:
        """Where to approach a teammate's sighting from: a flanking point outside the
        enemy's estimated view (own frame), kept while the report and its reporter stay
        put; None: straight at the report."""
        cfg = self.config
        tr = self._tracks.get(rep.target)
        if (
            cfg.flank_m <= 0.0
            or rep.reporter == obs.robot
            or tr is None
            or tr.facing is None
            or tr.moving  # a moving enemy is met, not gone round
            or obs.t < self._no_flank.get(rep.target, -math.inf)
        ):
            self._flank = None
            return None
        if (
            self._flank is not None
            and self._flank[0] == rep.target
            and math.dist(self._flank[1], (rep.x, rep.y)) < cfg.moved_m
        ):
            return self._flank[2]
        planned = self._plan_map(obs)
        if planned is None:
            return None
        frame, grid = planned
        pose = compose(frame, obs.pose)
        enemy = _place(frame, (rep.x, rep.y))
        point = flank_point(
            grid,
            enemy,
            tr.facing + frame.theta,
            (pose.x, pose.y),
            radii=(cfg.flank_m, cfg.flank_m + 0.5),
            min_angle=math.radians(cfg.flank_deg),
        )
        if point is None:
            self._flank = None
            return None
        if (
            math.dist(point, (pose.x, pose.y))
            > math.dist(enemy, (pose.x, pose.y)) + cfg.flank_detour_m
        ):
            self._flank = None
            return None  # too far round: the teammate fights alone meanwhile
        own = _place(invert(frame), point)
        self._flank = (rep.target, (rep.x, rep.y), own)
        return own

    def _regroup(self, obs: Observation, game: GameView, rep: EnemyReport, d: float) -> bool:
        """Whether to wait for a teammate before going for ``rep`` (``d`` m away): at most
        ``regroup_s`` in all for one target."""
        cfg = self.config
        if cfg.regroup_m <= 0.0:
            return False
        if self._wait is None or self._wait[0] != rep.target:
            self._wait = (rep.target, 0.0, obs.t)
        target, waited, last = self._wait
        mates = [math.hypot(m.x - rep.x, m.y - rep.y) for m in game.teammates if m.health > 0]
        wait = bool(mates) and min(mates) > d + cfg.regroup_m and waited < cfg.regroup_s
        self._wait = (target, waited + (obs.t - last if wait else 0.0), obs.t)
        return wait

    def _free_toward(self, obs: Observation, bearing: float) -> float:
        """How far (m) the scan shows clear the corridor its body would sweep toward
        ``bearing`` (own frame, radians): :func:`free_ahead` with the body's half width
        and 5 cm to spare."""
        half = self.config.explore.explorer.radius + 0.05
        return free_ahead(obs.ranges, obs.angles - bearing, obs.max_range, half)

    def _closing(self, obs: Observation, d: float, bearing: float) -> float:
        """Speed toward a target in sight ``d`` m away: ``close_speed`` while farther than
        ``close_m``, facing it, with nothing but the target in the corridor its body would
        sweep toward it."""
        cfg = self.config
        if cfg.close_m <= 0.0 or d <= cfg.close_m or abs(bearing) > 0.35:
            return 0.0
        # the corridor its body sweeps along the line to the target
        ahead = self._free_toward(obs, bearing)
        return cfg.close_speed if ahead >= min(d - 0.6, obs.max_range - 0.1) else 0.0

    def _escort(self, obs: Observation, game: GameView) -> tuple[float, float]:
        """No enemy to go for: explore, or keep near the team's leader (the teammate with
        the first name, when it is not this robot)."""
        cfg = self.config
        leaders = [m for m in game.teammates if m.name < obs.robot]
        if self._patrolling(obs):
            cmd = self._patrol_step(obs)
            if cmd is not None:
                self.mode = "patrol"
                return cmd
        if cfg.escort_m <= 0.0 or not leaders:
            self.mode, self._escorting = "explore", False
            return self.explorer.command(obs)
        lead = min(leaders, key=lambda m: m.name)
        pose = obs.pose
        d = math.hypot(lead.x - pose.x, lead.y - pose.y)
        if d > 2.0 * cfg.escort_m:
            self._escorting = True
        elif d < cfg.escort_m:
            self._escorting = False
        if not self._escorting:
            self.mode = "explore"
            return self.explorer.command(obs)
        self.mode = "escort"
        cmd = self._approach(obs, pose, (lead.x, lead.y))
        if cmd is None:
            self._escorting = False
            self._goal = None
            return self.explorer.command(obs)
        return cmd

    def _patrolling(self, obs: Observation) -> bool:
        """Nothing left to explore, and no enemy reported for ``patrol_s``."""
        cfg = self.config
        if cfg.patrol_s <= 0.0:
            return False
        return self.explorer.phase is Phase.DONE and obs.t - self._contact_t > cfg.patrol_s

    def _patrol_step(self, obs: Observation) -> tuple[float, float] | None:
        """A step toward a seeded random free place of the map, the farthest of 64 drawn
        (at least 4 m away; a new one on arrival or when it cannot be reached)."""
        pose = obs.pose
        for _ in range(2):
            if self._patrol is None or math.dist(self._patrol, (pose.x, pose.y)) < 1.0:
                self._patrol = self._patrol_goal(obs)
                self._goal = None
            if self._patrol is None:
                return None
            cmd = self._approach(obs, pose, self._patrol)
            if cmd is not None:
                return cmd
            self._patrol = None
        return None

    def _plan_map(self, obs: Observation) -> tuple[Pose2D, OccupancyGrid] | None:
        """The map this robot plans on and its frame (T_plan_own): the team map once the
        robot is merged into it, else its own SLAM map; None without one."""
        team = obs.team
        source = team.map if team is not None else obs.slam
        if source is None:
            return None
        try:
            grid = source.grid()
        except CollabslamError:
            return None
        return (Pose2D() if team is None else team.transform), grid

    def _patrol_goal(self, obs: Observation) -> tuple[float, float] | None:
        planned = self._plan_map(obs)
        if planned is None:
            return None
        frame, grid = planned
        cells = np.argwhere(grid.free)
        if len(cells) == 0:
            return None
        world = grid.cell_to_world(cells[self._rng.integers(0, len(cells), size=64)])
        me = compose(frame, obs.pose)
        gap = np.hypot(world[:, 0] - me.x, world[:, 1] - me.y)
        k = int(np.argmax(gap))
        if gap[k] < 4.0:
            return None
        return _place(invert(frame), (float(world[k, 0]), float(world[k, 1])))

    def _approach(
        self, obs: Observation, pose: Pose2D, goal: tuple[float, float]
    ) -> tuple[float, float] | None:
        """A step along a path to ``goal``; None when it made no progress for ``stuck_s``."""
        cfg = self.config
        t = obs.t
        if self._goal is None:
            self._progress = (t, pose.x, pose.y)
        t0, x0, y0 = self._progress
        if math.hypot(pose.x - x0, pose.y - y0) >= 0.2:
            self._progress = (t, pose.x, pose.y)
        elif t - t0 > cfg.stuck_s:
            self._goal = None
            return None
        frame = Pose2D() if obs.team is None else obs.team.transform
        if (
            t - self._planned_t >= cfg.replan_s
            or (self._goal is not None and math.dist(goal, self._goal) > cfg.moved_m)
            or (self._goal is not None and frame != self._frame)  # merged, re-fit or dropped
        ):
            self._plan(obs, pose, goal)  # (a failed plan is retried after replan_s)
        elif self._goal is None and self._planned_t < t - 1e-9 and self._fresh_goal(goal):
            self._plan(obs, pose, goal)
        if self._goal is None:  # no map or no path: head for it, avoiding what is ahead
            self._goal = None
            bearing = _bearing(pose, goal[0], goal[1])
            ahead = free_ahead(obs.ranges, obs.angles, obs.max_range, 0.3)
            if abs(bearing) > 0.4 or ahead < 0.6:
                return self._face(bearing if ahead >= 0.6 else bearing + math.pi / 2)
            return self._face(bearing, cfg.follow.max_speed)
        cmd = self.follower.step(compose(self._frame, pose))  # the path's frame
        if cmd.status is FollowStatus.ARRIVED:
            self._planned_t = -math.inf
            return 0.0, 0.0
        if cmd.v > 0.0 and free_ahead(obs.ranges, obs.angles, obs.max_range, 0.25) < 0.35:
            # something in the way: replan with the new scan within half a second
            self._planned_t = min(self._planned_t, t - cfg.replan_s + 0.5)
            return 0.0, cmd.omega
        return cmd.v, cmd.omega

    def _fresh_goal(self, goal: tuple[float, float]) -> bool:
        """A goal other than the one planning last failed for."""
        return self._failed is None or math.dist(goal, self._failed) > self.config.moved_m

    def _plan(self, obs: Observation, pose: Pose2D, goal: tuple[float, float]) -> None:
        self._planned_t = obs.t
        self._failed = goal
        self._goal = None
        team = obs.team
        if obs.slam is None and team is None:
            return
        cfg = self.config
        # the team map (team frame) once this robot is merged into it, else its own map
        self._frame = Pose2D() if team is None else team.transform
        start = compose(self._frame, pose)
        end = _place(self._frame, goal)
        try:
            base = team.map.grid() if team is not None else obs.slam.grid()  # type: ignore[union-attr]
            grid = covering(base, [(start.x, start.y), end], cfg.max_snap_m + 1.0)
            if team is not None and grid is base:  # one costmap for the team per map version
                cm = team.cache.get(
                    ("tactics-costmap", cfg.costmap), lambda: costmap.build(grid, cfg.costmap)
                )
            else:
                cm = costmap.build(grid, cfg.costmap)
            result = astar.plan(cm, (start.x, start.y), end, smooth=True, max_snap_m=cfg.max_snap_m)
        except CollabslamError:
            return
        self.follower.set_path(result.path[1:] if len(result.path) > 1 else result.path)
        self._goal = goal
        self._failed = None


def from_context(ctx: ControllerContext) -> TacticsController:
    """The factory behind ``controller.type: tactics``: parameters from the scenario's
    ``controller.params``; the explorer's corridor uses the robot's own radius."""
    defaults = TacticsConfig()
    explore = defaults.explore
    explore = replace(explore, explorer=replace(explore.explorer, radius=ctx.spec.radius))
    base = replace(defaults, explore=explore)
    cfg = read_config(
        TacticsConfig, ctx.params, where="controller.params", source=ctx.source, base=base
    )
    return TacticsController(cfg, rng=ctx.rng)
