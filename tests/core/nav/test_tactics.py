"""Battle tactics and the wander-and-shoot baseline, driven through the robot interface."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TypeVar, cast

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import log
from collabslam.nav.exploration import Phase
from collabslam.nav.tactics import (
    TacticsConfig,
    TacticsController,
    beam_clear,
    focus_target,
    in_scan_view,
)
from collabslam.nav.wander import WanderShootController
from collabslam.robot import EnemyReport, GameView, Observation, Teammate, TeamView
from collabslam.sim import loop as sim
from collabslam.sim import scenario
from tests.helpers.nav import ANGLES, MAX_RANGE

T = TypeVar("T")


class FreeMap:
    """A known, empty 16 x 8 m map around the robot's own frame."""

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(np.zeros((160, 320), np.int8), 0.05, Pose2D(-8.0, -4.0, 0.0))


def view(*enemies: EnemyReport, health: float = 100.0, **kw: object) -> GameView:
    return GameView("blue", health, 100.0, 0.0, 5.0, math.radians(60), enemies=enemies, **kw)  # type: ignore[arg-type]


def obs(
    game: GameView | None,
    *,
    t: float = 1.0,
    pose: Pose2D = Pose2D(),
    ranges: np.ndarray | None = None,
    robot: str = "blue_1",
) -> Observation:
    r = np.full(len(ANGLES), np.inf) if ranges is None else ranges
    return Observation(
        t, robot, r, ANGLES, t, MAX_RANGE, pose, slam_pose=pose, slam=FreeMap(), game=game
    )


def tactics(**kw: object) -> TacticsController:
    """A tactics controller; the look-around off unless asked for (it would turn every
    controller of these tests on the spot at its first command)."""
    kw.setdefault("look_s", 0.0)
    return TacticsController(TacticsConfig(**kw), rng=np.random.default_rng(0))  # type: ignore[arg-type]


def test_focus_target_most_hits_then_freshest_then_name() -> None:
    a = EnemyReport("red_0", 1.0, 0.0, 5.0, "blue_0")
    b = EnemyReport("red_1", 2.0, 0.0, 6.0, "blue_0")
    c = EnemyReport("red_2", 2.0, 0.0, 6.0, "blue_1")
    assert focus_target(view(a, b)).target == "red_1"  # type: ignore[union-attr]
    assert focus_target(view(a, b, team_hits={"red_0": 1})).target == "red_0"  # type: ignore[union-attr]
    assert focus_target(view(c, b)).target == "red_1"  # type: ignore[union-attr]
    assert focus_target(view(a), {"red_0": 5.0}) is None
    assert focus_target(view()) is None


def test_beam_clear_and_scan_view() -> None:
    o = obs(None)
    assert beam_clear(o, 0.3, 3.0) and in_scan_view(o, 0.3)
    blocked = np.full(len(ANGLES), np.inf)
    blocked[np.abs(ANGLES - 0.3) < 0.02] = 1.0
    assert not beam_clear(obs(None, ranges=blocked), 0.3, 3.0)
    assert beam_clear(obs(None, ranges=blocked), 0.3, 1.2)  # the return is the target itself
    assert not beam_clear(o, math.pi, 2.0) and not in_scan_view(o, math.pi)


def test_an_enemy_in_sight_is_faced_and_named() -> None:
    c = tactics()
    seen = EnemyReport("red_0", 2.0, 1.0, 1.0, "blue_1")  # its own sighting, now
    v, omega = c.command(obs(view(seen)))
    assert c.mode == "engage" and c.target == "red_0"
    assert v == 0.0 and omega > 0.0  # turns left, toward the enemy


def test_an_enemy_in_sight_far_off_is_closed_on_only_along_a_clear_line() -> None:
    c = tactics(close_m=2.0, close_speed=0.3)
    ahead = EnemyReport("red_0", 4.0, 0.1, 1.0, "blue_1")  # in front, 4 m: drive at it
    v, _ = c.command(obs(view(ahead)))
    assert c.mode == "engage" and v == pytest.approx(0.3)
    near = EnemyReport("red_0", 1.8, 0.0, 1.0, "blue_1")  # within close_m: stand and shoot
    assert c.command(obs(view(near)))[0] == 0.0
    side = EnemyReport("red_0", 2.5, 2.5, 1.0, "blue_1")  # 45 degrees off: turn first
    assert c.command(obs(view(side)))[0] == 0.0
    box = np.full(len(ANGLES), np.inf)
    box[np.abs(ANGLES) < 0.15] = 1.5  # something between it and the enemy
    box[np.abs(ANGLES - 0.025) < 0.01] = np.inf  # (the beam toward the enemy is clear)
    assert c.command(obs(view(ahead), ranges=box))[0] == 0.0
    assert tactics(close_m=0.0).command(obs(view(ahead)))[0] == 0.0  # off: it stands


def test_the_nearer_robot_waits_for_its_teammate_before_going_in() -> None:
    far = EnemyReport("red_0", 6.0, 0.0, 1.0, "blue_0")
    behind = Teammate("blue_0", -4.0, 0.0, 100.0)  # 10 m from the target, this robot 6 m
    c = tactics(regroup_m=1.5, regroup_s=3.0, escort_m=0.0, flank_m=0.0)
    v, _ = c.command(obs(view(far, teammates=(behind,))))
    assert c.mode == "regroup" and v == 0.0
    close = Teammate("blue_0", -1.0, 0.0, 100.0)  # within 1.5 m more than this one: go
    c.command(obs(view(far, teammates=(close,)), t=1.1))
    assert c.mode == "approach"
    modes = [c.command(obs(view(far, teammates=(behind,)), t=1.2 + 0.5 * k)) and c.mode
             for k in range(10)]  # fmt: skip
    assert modes[0] == "regroup" and modes[-1] == "approach"  # waits 3 s at most in all
    alone = tactics(regroup_m=1.5, flank_m=0.0)
    alone.command(obs(view(far)))
    assert alone.mode == "approach"  # no teammate known (not merged): no waiting


def test_a_teammates_report_is_approached_through_the_map() -> None:
    c = tactics()
    far = EnemyReport("red_0", 6.0, 0.0, 1.0, "blue_0")
    cmds = [c.command(obs(view(far), t=1.0 + 0.1 * k)) for k in range(3)]
    assert c.mode == "approach" and c.target == "red_0"
    assert c.follower.path[-1] == pytest.approx((6.0, 0.0), abs=0.1)
    assert cmds[-1][0] > 0.0  # facing it already: drives


def test_a_report_that_leads_nowhere_is_given_up() -> None:
    c = tactics()
    here = EnemyReport("red_0", 0.5, 0.0, 1.0, "blue_0")  # at the spot, but the scan is clear
    c.command(obs(view(here), t=2.0))
    assert c.target == "red_0" and c.mode != "engage"
    c.command(obs(view(here), t=2.1))
    assert c.target is None  # ignored until a newer report
    newer = replace(here, t=2.1, reporter="blue_1")
    c.command(obs(view(newer), t=2.1))
    assert c.target == "red_0"


def test_hit_by_an_unseen_enemy_it_turns_around() -> None:
    c = tactics()
    c.command(obs(view(), t=1.0))
    v, omega = c.command(obs(view(health=75.0), t=1.1))
    assert c.mode == "spin" and v == 0.0 and omega == c.config.max_omega
    c.command(obs(view(health=75.0), t=1.1 + c.config.spin_s + 0.1))
    assert c.mode != "spin"


def test_a_follower_goes_back_to_its_leader() -> None:
    lead = Teammate("blue_0", 5.0, 0.0, 100.0)
    c = tactics()
    c.command(obs(view(teammates=(lead,))))
    assert c.mode == "escort"
    assert c.follower.path[-1] == pytest.approx((5.0, 0.0), abs=0.1)
    near = Teammate("blue_0", 1.0, 0.0, 100.0)
    c.command(obs(view(teammates=(near,)), t=1.1))
    assert c.mode == "explore"
    leader = tactics()
    leader.command(obs(view(teammates=(Teammate("blue_1", 5.0, 0.0, 100.0),)), robot="blue_0"))
    assert leader.mode == "explore"  # the leader explores
    assert tactics(escort_m=0.0).command(obs(view(teammates=(lead,)))) is not None


def test_weak_and_cooling_it_retreats_and_fights_again_with_the_gun_ready() -> None:
    close = EnemyReport("red_0", 2.0, 0.0, 1.0, "blue_1")
    cooling = replace(view(close, health=25.0), cooldown_left=4.0)
    c = tactics(retreat_health=50.0, retreat_back=True)
    v, _ = c.command(obs(cooling))
    assert c.mode == "retreat" and v < 0.0  # no teammate known: backs away facing it
    ready = replace(cooling, cooldown_left=1.0)  # the gun is nearly ready: face and fight
    v, _ = c.command(obs(ready, t=1.1))
    assert c.mode == "engage" and v == 0.0
    strong = replace(cooling, health=75.0)
    c = tactics(retreat_health=50.0, retreat_back=True)
    c.command(obs(strong))
    assert c.mode == "engage"  # above retreat_health: it fights
    c = tactics(retreat_health=50.0)
    c.command(obs(cooling))
    assert c.mode == "engage"  # no teammate to retreat to, and backing off is off
    v, _ = tactics(retreat_health=0.0).command(obs(cooling))
    assert v == 0.0  # without the option it stands and fights


def test_a_hit_robot_at_low_health_goes_toward_its_teammate() -> None:
    close = EnemyReport("red_0", 2.0, 0.0, 1.0, "blue_1")
    mate = Teammate("blue_0", -5.0, 0.0, 100.0)
    c = tactics(retreat_health=50.0)
    c.command(obs(replace(view(close, health=75.0, teammates=(mate,)), cooldown_left=4.0)))
    assert c.mode == "engage"
    hit = replace(view(close, health=50.0, teammates=(mate,)), cooldown_left=3.9)
    c.command(obs(hit, t=1.1))
    assert c.mode == "retreat"
    assert c.follower.path[-1] == pytest.approx((-5.0, 0.0), abs=0.1)  # the way to blue_0
    beside = Teammate("blue_0", -1.0, 0.0, 100.0)  # the teammate is here: the two fight
    v, _ = c.command(obs(replace(hit, teammates=(beside,)), t=1.2))
    assert c.mode == "engage" and v == 0.0


def test_hit_from_behind_it_turns_toward_the_enemy_it_remembers_there() -> None:
    behind = EnemyReport("red_0", -3.0, -1.0, 0.5, "blue_1")  # seen earlier, behind it now
    for memory_s, mode, sign in ((30.0, "turn", -1.0), (0.0, "spin", 1.0)):
        c = tactics(memory_s=memory_s)
        c.command(obs(view(behind), t=0.5))
        c.command(obs(view(), t=11.0))  # the report aged out
        v, omega = c.command(obs(view(health=75.0), t=11.1))
        assert c.mode == mode and v == 0.0
        assert omega == pytest.approx(sign * c.config.max_omega)  # right: the short way


def test_a_lone_robot_backs_off_while_its_gun_cools() -> None:
    ahead = EnemyReport("red_0", 3.0, 0.0, 1.0, "blue_1")
    cooling = replace(view(ahead), cooldown_left=4.0)
    c = tactics(cool_back=True)
    v, _ = c.command(obs(cooling))
    assert c.mode == "back" and v < 0.0
    c.command(obs(replace(cooling, cooldown_left=0.0), t=1.1))
    assert c.mode == "engage"  # ready: it fights
    paired = replace(cooling, teammates=(Teammate("blue_0", 0.0, 1.0, 100.0),))
    c = tactics(cool_back=True)
    c.command(obs(paired))
    assert c.mode == "engage"  # its teammate is beside it: the two fight
    c = tactics(cool_back=False)
    c.command(obs(cooling))
    assert c.mode == "engage"  # the option off


def test_wander_shoot_faces_only_what_it_sees_itself() -> None:
    c = WanderShootController(rng=np.random.default_rng(0))
    mine = EnemyReport("red_0", 1.0, -1.0, 1.0, "blue_1")
    v, omega = c.command(obs(view(mine)))
    assert c.target == "red_0" and v == 0.0 and omega < 0.0
    theirs = replace(mine, reporter="blue_0")
    c.command(obs(view(theirs)))
    assert c.target is None  # a teammate's report is not "on sight"
    old = replace(mine, t=-5.0)
    c.command(obs(view(old)))
    assert c.target is None


def test_tactics_turns_on_an_enemy_behind_it_and_shoots_back(tmp_path: Path) -> None:
    # blue faces west; red, 3 m east, faces it and stands still shooting (wander_shoot
    # without room to wander: it sees blue at once). Blue is hit, turns, and fires back.
    robots = [
        {"name": "blue_0", "team": "blue", "start": [2.5, 7.1, math.pi]},
        {"name": "red_0", "team": "red", "start": [5.5, 7.1, math.pi]},
    ]
    s = scenario.parse(
        {
            "map": "office.yaml",
            "duration": 15.0,
            "seed": 2,
            "robots": robots,
            "game": {
                "damage": 10.0,
                "cooldown": 2.0,
                "teams": {
                    "blue": {"controller": {"type": "tactics"}},
                    "red": {"controller": {"type": "wander_shoot"}},
                },
            },
        },
        base=Path("maps"),
    )
    sim.run(s, tmp_path / "run")
    shots = [r for r in log.read_records(tmp_path / "run" / "log.jsonl") if r["type"] == "shot"]
    assert shots[0]["shooter"] == "red_0"
    assert any(r["shooter"] == "blue_0" and r["target"] == "red_0" for r in shots)


class SmallMap:
    """Only 2 x 2 m around the robot known (free); everything else not in the map."""

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(np.zeros((40, 40), np.int8), 0.05, Pose2D(-1.0, -1.0, 0.0))


def test_a_target_beyond_the_robots_map_is_still_planned_to() -> None:
    c = tactics()
    far = EnemyReport("red_0", 6.0, 2.0, 1.0, "blue_0")
    o = replace(obs(view(far)), slam=SmallMap())
    c.command(o)
    assert c.mode == "approach"
    assert c.follower.path[-1] == pytest.approx((6.0, 2.0), abs=0.1)


class BigMap:
    """A known, empty 16 x 16 m team map."""

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(np.zeros((320, 320), np.int8), 0.05, Pose2D(-8.0, -8.0, 0.0))


class DictCache:
    def __init__(self) -> None:
        self.built: dict[object, object] = {}

    def get(self, key: object, build: Callable[[], T]) -> T:
        if key not in self.built:
            self.built[key] = build()
        return cast(T, self.built[key])


def test_on_a_team_map_the_path_is_planned_in_the_team_frame_with_the_shared_costmap() -> None:
    # the robot's own frame sits at (2, 1) rotated 90 degrees in the team frame
    frame = Pose2D(2.0, 1.0, math.pi / 2)
    cache = DictCache()
    team = TeamView("blue", 1, BigMap(), frame, cache)
    c = tactics(flank_m=0.0)  # straight at the report (flanking: its own test)
    far = EnemyReport("red_0", 4.0, 0.0, 1.0, "blue_0")  # own frame: 4 m ahead
    o = replace(obs(view(far)), team=team)
    c.command(o)
    assert c.mode == "approach"
    # 4 m ahead in the own frame is (2, 5) in the team frame
    assert c.follower.path[-1] == pytest.approx((2.0, 5.0), abs=0.1)
    assert len(cache.built) == 1  # the costmap, for teammates to reuse
    v, _ = c.command(replace(o, t=1.1))
    assert v >= 0.0


def test_an_enemy_facing_it_is_held_just_out_of_range_while_a_teammate_can_come() -> None:
    mate = Teammate("blue_0", -6.0, 3.0, 100.0)
    ahead = EnemyReport("red_0", 4.6, 0.0, 1.0, "blue_1")  # its own sighting, inside 5 m
    c = tactics()
    v, _ = c.command(obs(view(ahead, teammates=(mate,))))
    assert c.mode == "hold" and v < 0.0  # backs out of the gun's range, facing it
    rim = EnemyReport("red_0", 5.2, 0.0, 1.1, "blue_1")
    v, _ = c.command(obs(view(rim, teammates=(mate,)), t=1.1))
    assert c.mode == "hold" and v == 0.0  # in the band: neither can hit
    alone = tactics()
    v, _ = alone.command(obs(view(ahead)))
    assert alone.mode == "engage" and v > 0.0  # no teammate known: it closes and fights
    brief = tactics(hold_s=0.5)
    modes = [
        brief.command(obs(view(replace(rim, t=1.0 + 0.1 * k), teammates=(mate,)), t=1.0 + 0.1 * k))
        and brief.mode
        for k in range(10)
    ]
    assert modes[0] == "hold" and modes[-1] != "hold"  # the standoff is bounded


def test_an_enemy_moving_away_is_attacked_not_held() -> None:
    mate = Teammate("blue_0", -6.0, 3.0, 100.0)
    c = tactics()
    for k in range(12):  # the enemy drives away from this robot (+x): its back is turned
        t = 1.0 + 0.1 * k
        rep = EnemyReport("red_0", 4.0 + 0.03 * k, 0.0, t, "blue_1")
        v, _ = c.command(obs(view(rep, teammates=(mate,)), t=t))
    assert c.mode == "engage" and v > 0.0


def test_an_enemy_coming_at_it_is_fought_not_backed_away_from() -> None:
    mate = Teammate("blue_0", -6.0, 3.0, 100.0)
    c = tactics()
    for k in range(12):  # the enemy drives at this robot (-x): it faces it, but it comes
        t = 1.0 + 0.1 * k
        rep = EnemyReport("red_0", 4.9 - 0.03 * k, 0.0, t, "blue_1")
        c.command(obs(view(rep, teammates=(mate,)), t=t))
    assert c.mode == "engage"


def test_a_teammates_sighting_is_flanked_from_outside_the_enemys_view() -> None:
    # blue_0 at (8, 0) holds red_0 at (3, 0): red_0 faces it (+x); this robot comes round
    # to the enemy's back, not straight at the report
    holder = Teammate("blue_0", 8.0, 0.0, 100.0)
    rep = EnemyReport("red_0", 3.0, 0.0, 1.0, "blue_0")
    c = tactics(regroup_m=0.0)
    c.command(obs(view(rep, teammates=(holder,)), pose=Pose2D(0.0, -3.0, 0.0)))
    assert c.mode == "flank" and c.target == "red_0"
    gx, gy = c.follower.path[-1]
    assert math.hypot(gx - 3.0, gy) == pytest.approx(2.5, abs=0.6)
    off = abs(math.atan2(gy, gx - 3.0))  # from the enemy's facing (+x)
    assert off >= math.radians(110.0) - 0.05
    moving = tactics(regroup_m=0.0)
    for k in range(12):  # the same sighting, but the enemy drives off: met, not gone round
        t = 1.0 + 0.1 * k
        r = EnemyReport("red_0", 3.0, 0.05 * k, t, "blue_0")
        moving.command(obs(view(r, teammates=(holder,)), t=t, pose=Pose2D(0.0, -3.0, 0.0)))
    assert moving.mode == "approach"
    straight = tactics(regroup_m=0.0, flank_m=0.0)
    straight.command(obs(view(rep, teammates=(holder,)), pose=Pose2D(0.0, -3.0, 0.0)))
    assert straight.mode == "approach"
    assert straight.follower.path[-1] == pytest.approx((3.0, 0.0), abs=0.1)


def test_two_tactics_robots_pick_the_same_target() -> None:
    # each sees nothing itself; both have the team's two reports (different reporters)
    a = EnemyReport("red_0", 6.0, 2.0, 3.0, "blue_0")
    b = EnemyReport("red_1", -6.0, 0.0, 4.0, "blue_1")
    targets = set()
    for robot in ("blue_0", "blue_1"):
        c = tactics(flank_m=0.0)
        c.command(obs(view(a, b, team_hits={"red_0": 1}), t=4.1, robot=robot))
        targets.add(c.target)
    assert targets == {"red_0"}  # focus fire: the one the team has hit


def test_with_the_map_explored_and_nothing_reported_for_long_it_patrols() -> None:
    c = tactics(patrol_s=30.0)
    c.command(obs(view(), t=40.0))
    assert c.mode == "explore"  # frontiers left: it explores
    c.explorer.phase = Phase.DONE  # Algorithm 3 found nothing left to explore
    c.command(obs(view(), t=41.0))
    assert c.mode == "patrol"
    gx, gy = c.follower.path[-1]
    assert math.hypot(gx, gy) >= 4.0  # a place of the map away from it
    fresh = tactics(patrol_s=30.0)
    fresh.explorer.phase = Phase.DONE
    fresh.command(obs(view(EnemyReport("red_0", 9.0, 3.0, 20.0, "blue_0")), t=21.0))
    fresh.command(obs(view(), t=40.0))
    assert fresh.mode != "patrol"  # an enemy was reported 20 s ago: not yet


def test_an_enemy_seen_beyond_the_guns_range_is_aimed_at_before_it_steps_in() -> None:
    side = EnemyReport("red_0", 5.0, 2.0, 1.0, "blue_1")  # 5.4 m, 22 degrees left: turn first
    c = tactics()
    v, omega = c.command(obs(view(side)))
    assert c.mode == "aim" and v == 0.0 and omega > 0.0
    ahead = EnemyReport("red_0", 5.4, 0.05, 1.0, "blue_1")  # faced: step in along the line
    v, _ = c.command(obs(view(ahead)))
    assert c.mode == "aim" and v == pytest.approx(c.config.follow.max_speed)
    wall = np.full(len(ANGLES), np.inf)
    wall[np.abs(ANGLES) < 0.2] = 2.0  # something in the way, beside the beam toward it
    wall[np.abs(ANGLES - 0.01) < 0.005] = np.inf
    c.command(obs(view(ahead), ranges=wall))
    assert c.mode == "approach"  # no straight line: the map's path
    off = tactics(aim_first=False)
    off.command(obs(view(side)))
    assert off.mode == "approach"  # before: straight along the path, turning as it goes


class WallMap:
    """FreeMap with a mapped post at (2.1, -3.2) (own frame)."""

    def grid(self) -> OccupancyGrid:
        g = FreeMap().grid()
        data = g.data.copy()
        cell = g.world_to_cell(np.array([[2.1, -3.2]]))[0]
        data[cell[0] - 3 : cell[0] + 4, cell[1] - 3 : cell[1] + 4] = 100
        return OccupancyGrid(data, g.resolution, g.origin)


def test_hit_by_an_unseen_enemy_it_turns_to_a_robot_shaped_return_in_its_scan() -> None:
    body = np.full(len(ANGLES), np.inf)
    body[np.abs(ANGLES + 1.0) < 0.05] = 3.8  # 0.38 m across, 57 degrees right, 3.8 m
    for scan_search, mode, sign in ((True, "seek", -1.0), (False, "spin", 1.0)):
        c = tactics(scan_search=scan_search)
        c.command(obs(view(), t=1.0, ranges=body))
        v, omega = c.command(obs(view(health=75.0), t=1.1, ranges=body))
        assert c.mode == mode and v == 0.0 and math.copysign(1.0, omega) == sign
    c = tactics()
    c.command(obs(view(), t=1.0, ranges=body))
    faced = Pose2D(0.0, 0.0, -1.0)  # then it creeps toward it
    v, _ = c.command(obs(view(health=75.0), t=1.1, ranges=body))
    v, _ = c.command(obs(view(health=75.0), t=1.2, pose=faced, ranges=np.roll(body, 57)))
    assert c.mode == "seek" and v == pytest.approx(c.config.close_speed)
    mapped = tactics()  # the same return on its map is a wall: it turns on the spot
    o = obs(view(), t=1.0, ranges=body)
    o = replace(o, slam=WallMap())
    mapped.command(o)
    mapped.command(replace(o, t=1.1, game=view(health=75.0)))
    assert mapped.mode == "spin"


def test_with_clear_line_a_robot_behind_its_teammate_steps_aside_to_shoot() -> None:
    enemy = EnemyReport("red_0", 4.0, 0.0, 1.0, "blue_1")  # in sight, straight ahead
    front = Teammate("blue_0", 1.5, 0.2, 100.0)  # on the line, a little to its left
    c = tactics(clear_line=True)
    v, omega = c.command(obs(view(enemy, teammates=(front,))))
    assert c.mode == "sidestep" and omega < 0.0  # turns right, away from the teammate
    turned = Pose2D(0.0, 0.0, -1.0)
    v, _ = c.command(obs(view(enemy, teammates=(front,)), pose=turned))
    assert c.mode == "sidestep" and v == pytest.approx(c.config.close_speed)
    aside = Teammate("blue_0", 1.5, 1.0, 100.0)  # off the line: it fights
    c.command(obs(view(enemy, teammates=(aside,))))
    assert c.mode == "engage"
    off = tactics()  # the option is off by default: it faces the enemy behind its teammate
    off.command(obs(view(enemy, teammates=(front,))))
    assert off.mode == "engage"


def test_with_clear_line_a_teammates_report_behind_it_is_also_stepped_aside_from() -> None:
    reported = EnemyReport("red_0", 4.0, 0.0, 1.0, "blue_0")  # the teammate in front sees it
    front = Teammate("blue_0", 1.5, -0.2, 100.0)  # on the line, a little to its right
    c = tactics(clear_line=True)
    _, omega = c.command(obs(view(reported, teammates=(front,))))
    assert c.mode == "sidestep" and omega > 0.0  # turns left, away from the teammate


def test_with_look_s_it_turns_round_at_the_start_and_again_after_look_s() -> None:
    c = tactics(look_s=10.0)
    theta, t, turns = 0.0, 0.0, []
    while t < 30.0:  # no enemy: the turn's own commands move the heading
        v, omega = c.command(obs(view(), t=t, pose=Pose2D(0.0, 0.0, theta)))
        turns.append((round(t, 1), c.mode, v, omega))
        theta += omega * 0.1
        t += 0.1
    looks = [x for x in turns if x[1] == "look"]
    assert turns[0][1] == "look" and turns[0][2] == 0.0  # at the start, on the spot
    assert turns[0][3] == pytest.approx(c.config.max_omega)
    first = [x for x in looks if x[0] < 10.0]
    assert 4.0 <= len(first) * 0.1 <= 4.5  # one full turn at 1.5 rad/s, then it goes on
    end = first[-1][0]
    assert all(x[1] != "look" for x in turns if end + 0.15 < x[0] < end + 10.0)
    again = [x for x in looks if x[0] > end + 9.9]
    assert again and again[0][0] == pytest.approx(end + 10.1, abs=0.15)
    assert again[0][3] == pytest.approx(-c.config.max_omega)  # the other way round
    seen = EnemyReport("red_0", 2.0, 1.0, t, "blue_1")  # an enemy breaks the turn off
    c.command(obs(view(seen), t=t, pose=Pose2D(0.0, 0.0, theta)))
    assert c.mode == "engage"
    assert TacticsConfig().look_s == 20.0  # on by default
    off = tactics(look_s=0.0)  # off: no look-around
    off.command(obs(view(), t=0.0))
    assert off.mode == "explore"
