"""Battle mode: shots, cooldown, hits and health, elimination, enemy reports, the game's
end and its metrics, the game's own random stream, and the ``game`` section's errors."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.io import log
from collabslam.io.hints import Detection
from collabslam.robot import ControllerContext, Observation
from collabslam.sim import game, scenario
from collabslam.sim import loop as sim


class Still:
    """Stands where it is; keeps every observation it was given."""

    def __init__(self, seen: dict[str, list[Observation]], name: str) -> None:
        self.seen = seen.setdefault(name, [])

    def command(self, obs: Observation) -> tuple[float, float]:
        self.seen.append(obs)
        return 0.0, 0.0


def still(seen: dict[str, list[Observation]]) -> sim.SimHooks:
    return sim.SimHooks(controller=lambda ctx: Still(seen, ctx.spec.name))


def make(robots: list[dict[str, Any]], **changes: Any) -> scenario.Scenario:
    data = {"map": "office.yaml", "duration": 30.0, "seed": 3, "robots": robots, **changes}
    return scenario.parse(data, base=Path("maps"))


# In the office corridor: a faces east toward b, 2.5 m away, facing west.
DUEL = [
    {"name": "a", "team": "blue", "start": [2.5, 7.1, 0.0]},
    {"name": "b", "team": "red", "start": [5.0, 7.1, math.pi]},
]


def records(run_dir: Path, kind: str) -> list[dict[str, Any]]:
    return [r for r in log.read_records(run_dir / "log.jsonl") if r["type"] == kind]


def test_hit_probability_falls_linearly_with_distance() -> None:
    cfg = scenario.GameConfig(range=5.0, hit_near=0.9, hit_far=0.4)
    p = [game.hit_probability(d, cfg) for d in np.linspace(0.0, 5.0, 11)]
    assert p[0] == pytest.approx(0.9) and p[-1] == pytest.approx(0.4)
    assert all(x > y for x, y in zip(p, p[1:], strict=False))
    assert game.hit_probability(5.01, cfg) == 0.0


def test_report_point_is_the_target_in_the_detectors_frame_from_the_sensor() -> None:
    d = Detection(1.0, "a", "b", 2.0, math.pi / 2, Pose2D(1.0, 0.0, 0.0))
    assert game.report_point(d) == pytest.approx((1.0, 2.0))
    assert game.report_point(d, mount_x=0.1) == pytest.approx((1.1, 2.0))


def test_duel_shots_respect_cooldown_hits_take_health_and_the_game_ends(tmp_path: Path) -> None:
    s = make(DUEL, game={"damage": 50.0, "cooldown": 2.0, "hit_near": 1.0, "hit_far": 1.0})
    result = sim.run(s, tmp_path / "run", hooks=still({}))
    shots = records(tmp_path / "run", "shot")
    hits = records(tmp_path / "run", "hit")
    health = records(tmp_path / "run", "health")
    # every shot hits (p = 1): both fire at t = 0 (first scan), again 2 s later; two hits
    # of 50 eliminate both in the same tick: a draw
    assert [(r["t"], r["shooter"], r["target"]) for r in shots] == [
        (0.0, "a", "b"),
        (0.0, "b", "a"),
        (2.0, "a", "b"),
        (2.0, "b", "a"),
    ]
    assert all(r["hit"] and r["p_hit"] == 1.0 and r["range"] == pytest.approx(2.5) for r in shots)
    assert [(r["target"], r["health"]) for r in hits] == [("b", 50), ("a", 50), ("b", 0), ("a", 0)]
    assert [r["health"] for r in health if r["robot"] == "a"] == [100.0, 50.0, 0.0]
    assert health[-1]["eliminated"] is True
    assert result.game is not None and result.game.winner is None
    assert result.t_end == pytest.approx(2.0) and result.ticks == 20  # stopped at the end
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    g = metrics["game"]
    assert (g["winner"], g["t_end"], g["shots"], g["hits"]) == (None, 2.0, 4, 4)
    assert {e["robot"] for e in g["eliminated"]} == {"a", "b"}
    assert g["robots"]["a"]["damage_dealt"] == 100.0 and g["robots"]["b"]["damage_taken"] == 100.0


def test_cooldown_spaces_the_shots_of_each_robot(tmp_path: Path) -> None:
    s = make(DUEL, duration=12.0, game={"damage": 1.0, "cooldown": 5.0})
    sim.run(s, tmp_path / "run", hooks=still({}))
    for name in ("a", "b"):
        times = [r["t"] for r in records(tmp_path / "run", "shot") if r["shooter"] == name]
        assert times == [0.0, 5.0, 10.0]


def test_a_winner_eliminated_robot_stops_and_stays_in_the_world(tmp_path: Path) -> None:
    # a is faster to kill b: b's gun (10 degrees) does not cover a, which is off its axis
    robots = [
        {"name": "a", "team": "blue", "start": [2.5, 7.1, 0.0]},
        {"name": "b", "team": "red", "start": [5.0, 7.4, math.pi + 0.6]},
        {"name": "c", "team": "red", "start": [1.5, 7.1, math.pi]},  # faces away from a
    ]
    s = make(
        robots,
        duration=20.0,
        game={"damage": 50.0, "cooldown": 1.0, "fov_deg": 40.0, "hit_near": 1.0, "hit_far": 1.0},
    )
    result = sim.run(s, tmp_path / "run", hooks=still({}))
    assert result.game is not None
    assert [e.robot for e in result.game.eliminated] == ["b"]
    assert result.game.winner is None  # c is still in play, never faced: a draw at the limit
    ticks = records(tmp_path / "run", "tick")
    out_at = result.game.eliminated[0].t
    after = [r["robots"]["b"]["true"] for r in ticks if r["t"] > out_at + 1.0]
    assert after and all(p == after[0] for p in after)  # stopped, still in the world
    assert all(r["target"] != "b" for r in records(tmp_path / "run", "shot") if r["t"] > out_at)
    assert result.game.teams == {"blue": 1, "red": 1}


def test_a_robot_in_the_line_blocks_the_shot(tmp_path: Path) -> None:
    robots = [
        {"name": "a", "team": "blue", "start": [2.5, 7.1, 0.0]},
        {"name": "c", "team": "blue", "start": [3.7, 7.1, 0.0]},  # between a and b
        {"name": "b", "team": "red", "start": [5.0, 7.1, math.pi]},
    ]
    s = make(robots, duration=6.0, game={"damage": 1.0, "cooldown": 1.0})
    sim.run(s, tmp_path / "run", hooks=still({}))
    shots = records(tmp_path / "run", "shot")
    assert shots and {r["shooter"] for r in shots} == {"c", "b"}  # a never has a line
    assert {r["target"] for r in shots if r["shooter"] == "b"} == {"c"}


TRIO = [
    {"name": "a", "team": "blue", "start": [2.5, 7.1, 0.0]},
    {"name": "c", "team": "blue", "start": [1.5, 7.1, math.pi]},  # looks west, sees no one
    {"name": "b", "team": "red", "start": [5.0, 7.1, math.pi]},
]
# c's own frame in the team frame (a's start frame): 1 m west of a, facing west
T_C = Pose2D(-1.0, 0.0, math.pi)


def _trio(share: bool = True) -> game.Game:
    section = {"damage": 1.0, "teams": {"blue": {"share_reports": share}, "red": {}}}
    s = make(TRIO, game=section)
    starts = [Pose2D(2.5, 7.1, 0.0), Pose2D(1.5, 7.1, math.pi), Pose2D(5.0, 7.1, math.pi)]
    return game.Game(s, starts, [], tolerance=0.05)


def _tell(
    state: game.Game,
    t: float,
    detections: list[Detection],
    frames: list[Pose2D | None] | None,
    own: list[Pose2D] | None = None,
) -> None:
    poses, scans = np.zeros((3, 3)), np.full((3, 180), np.inf)
    state.step(t, poses, scans, detections, scanned=False, own_poses=own, transforms=frames)


def test_a_teammates_report_goes_through_both_adopted_team_transforms() -> None:
    state = _trio()
    _tell(state, 0.0, [Detection(0.0, "a", "b", 2.5, 0.0, Pose2D())], [Pose2D(), T_C, None])
    ax, ay = game.report_point(Detection(0.0, "a", "b", 2.5, 0.0, Pose2D()), state.mount_x)
    c, a = state.view(1, 0.1), state.view(0, 0.1)
    assert c is not None and a is not None
    (rep,) = c.enemies
    assert (rep.target, rep.reporter) == ("b", "a")
    # b is 3.5 m east of c, which faces west: straight behind c in c's own frame
    assert (rep.x, rep.y) == pytest.approx((-(ax + 1.0), -ay), abs=1e-9)
    assert [(e.x, e.y) for e in a.enemies] == [(ax, ay)]  # its own, in its own frame


def test_a_report_is_not_placed_by_a_robot_without_the_team_frame() -> None:
    det = [Detection(0.0, "a", "b", 2.5, 0.0, Pose2D())]
    for frames in ([Pose2D(), None, None], [None, T_C, None], None):
        state = _trio()
        _tell(state, 0.0, det, frames)
        c, a = state.view(1, 0.1), state.view(0, 0.1)
        assert c is not None and c.enemies == ()  # c, or the reporter a, is not merged
        assert a is not None and [e.target for e in a.enemies] == ["b"]
    state = _trio(share=False)  # merged, but the team does not share reports
    _tell(state, 0.0, det, [Pose2D(), T_C, None])
    c = state.view(1, 0.1)
    assert c is not None and c.enemies == () and c.teammates == ()


def test_a_robot_keeps_its_own_report_when_a_newer_one_cannot_be_placed() -> None:
    state = _trio()
    mine = Detection(0.0, "c", "b", 1.0, 0.5, Pose2D())
    _tell(state, 0.0, [mine], [Pose2D(), None, None])
    _tell(state, 0.5, [Detection(0.5, "a", "b", 2.5, 0.0, Pose2D())], [Pose2D(), None, None])
    c = state.view(1, 0.6)
    assert c is not None and [(e.reporter, e.t) for e in c.enemies] == [("c", 0.0)]
    _tell(state, 0.7, [], [Pose2D(), T_C, None])  # c merged: a's newer report is placed
    c = state.view(1, 0.8)
    assert c is not None and [(e.reporter, e.t) for e in c.enemies] == [("a", 0.5)]


def test_teammates_positions_are_shared_in_the_team_frame() -> None:
    state = _trio()
    own = [Pose2D(1.0, 0.0, 0.0), Pose2D(), Pose2D()]
    _tell(state, 0.0, [], [Pose2D(), T_C, None], own)
    c = state.view(1, 0.1)
    assert c is not None
    (mate,) = c.teammates
    assert mate.name == "a" and (mate.x, mate.y) == pytest.approx((-2.0, 0.0), abs=1e-9)
    _tell(state, 0.1, [], [Pose2D(), None, None], own)
    c = state.view(1, 0.2)
    assert c is not None and c.teammates == ()


def test_without_a_team_map_teammates_reports_stay_with_the_reporter(tmp_path: Path) -> None:
    seen: dict[str, list[Observation]] = {}
    section = {"damage": 1.0}
    sim.run(make(TRIO, duration=1.0, game=section), tmp_path / "run", hooks=still(seen))
    views = [o.game for o in seen["c"]] + [o.game for o in seen["a"]]
    assert all(v is not None for v in views)
    c_last, a_last = seen["c"][-1].game, seen["a"][-1].game
    assert c_last is not None and c_last.enemies == () and c_last.teammates == ()
    assert a_last is not None and [e.target for e in a_last.enemies] == ["b"]
    assert c_last.health == 100.0 and c_last.fire_range == 5.0


def test_reports_age_out(tmp_path: Path) -> None:
    g = scenario.GameConfig(report_ttl=1.0)
    s = make(DUEL, game={"report_ttl": 1.0})
    assert s.game is not None and s.game.report_ttl == g.report_ttl
    state = game.Game(s, [Pose2D(2.5, 7.1, 0.0), Pose2D(5.0, 7.1, math.pi)], [], tolerance=0.05)
    d = Detection(0.0, "a", "b", 2.5, 0.0, Pose2D())
    state.step(0.0, np.zeros((2, 3)), np.full((2, 500), np.inf), [d], scanned=False)
    fresh, stale = state.view(0, 0.5), state.view(0, 1.5)
    assert fresh is not None and [e.target for e in fresh.enemies] == ["b"]
    assert stale is not None and stale.enemies == ()


def test_game_draws_do_not_change_the_simulation(tmp_path: Path) -> None:
    # same wandering robots with and without a game that never eliminates anyone: the
    # ticks, scans and detections are the same, only shot/hit/health records are added
    robots = [
        {"name": "a", "team": "blue", "start": [2.5, 7.1, 0.0]},
        {"name": "b", "team": "red", "start": [5.0, 7.1, math.pi]},
    ]
    sim.run(make(robots, duration=5.0), tmp_path / "plain")
    sim.run(make(robots, duration=5.0, game={"damage": 0.01}), tmp_path / "game")
    plain = list(log.read_records(tmp_path / "plain" / "log.jsonl"))[1:]
    played = list(log.read_records(tmp_path / "game" / "log.jsonl"))[1:]
    core = [r for r in played if r["type"] not in ("shot", "hit", "health")]
    assert core == plain
    assert any(r["type"] == "shot" for r in played)


def test_same_seed_same_game(tmp_path: Path) -> None:
    s = make(DUEL, duration=20.0, game={"damage": 30.0, "cooldown": 1.0})
    for name in ("one", "two"):
        sim.run(s, tmp_path / name, hooks=still({}))
    assert (tmp_path / "one" / "log.jsonl").read_bytes() == (
        tmp_path / "two" / "log.jsonl"
    ).read_bytes()


def test_team_controllers_come_from_the_game_section() -> None:
    s = make(
        DUEL,
        controller={"type": "explore"},
        game={"teams": {"blue": {"controller": {"type": "tactics"}}, "red": {}}},
    )
    assert s.controller_for("blue").type == "tactics"
    assert s.controller_for("red").type == "explore"
    assert s.game_teams() == ("blue", "red")
    state = sim.RunState(s, sim.SimHooks())
    assert [type(c).__name__ for c in state.controllers] == ["TacticsController", "Algorithm3"]


def test_a_scenario_without_game_has_no_game_anything(tmp_path: Path) -> None:
    s = make(DUEL, duration=2.0)
    result = sim.run(s, tmp_path / "run")
    assert result.game is None and "game" not in s.to_json()
    kinds = {r["type"] for r in log.read_records(tmp_path / "run" / "log.jsonl")}
    assert not kinds & {"shot", "hit", "health"}
    assert "game" not in json.loads((tmp_path / "run" / "metrics.json").read_text())


@pytest.mark.parametrize(
    ("section", "robots", "message"),
    [
        ({}, [{"name": "a", "team": "x"}, {"name": "b", "team": "x"}], "at least two teams"),
        ({"teams": {"blue": {}}}, DUEL, "at least two teams with robots, found 1 (blue)"),
        ({"teams": {"blue": {}, "green": {}}}, DUEL, "game.teams: team 'green' has no robots"),
        ({"cooldwn": 1.0}, DUEL, "game.cooldwn: unknown key (did you mean 'cooldown'?)"),
        ({"cooldown": -1.0}, DUEL, "game.cooldown: must be >= 0, got -1"),
        ({"damage": -5.0}, DUEL, "game.damage: must be > 0, got -5"),
        ({"hit_near": 1.5}, DUEL, "game.hit_near: must be <= 1"),
        ({"hit_near": 0.2, "hit_far": 0.5}, DUEL, "game.hit_far: 0.5 is above hit_near"),
        ({"fov_deg": 270.0}, DUEL, "game.fov_deg: 270 degrees is wider than the LIDAR"),
        (
            {"teams": {"blue": {"share_report": False}, "red": {}}},
            DUEL,
            "game.teams.blue.share_report: unknown key (did you mean 'share_reports'?)",
        ),
        (
            {"teams": {"blue": {"controller": {"tipe": "x"}}, "red": {}}},
            DUEL,
            "game.teams.blue.controller.tipe: unknown key",
        ),
    ],
)
def test_bad_game_sections_are_clear_errors(
    section: dict[str, Any], robots: list[dict[str, Any]], message: str
) -> None:
    with pytest.raises(ScenarioError, match=re.escape(message)):
        scenario.parse(
            {"map": "office.yaml", "robots": robots, "game": section},
            base=Path("maps"),
            source=Path("battle.yaml"),
        )


def test_the_shipped_battle_scenario_reads() -> None:
    s = scenario.load("scenarios/battle_2v2.yaml")
    assert s.game is not None and s.game_teams() == ("blue", "red")
    assert s.controller_for("blue").type == "tactics"
    assert s.controller_for("red").type == "wander_shoot"
    assert s.map_path.resolve() == Path("maps/office.yaml").resolve()


def test_controller_context_params_are_the_teams(tmp_path: Path) -> None:
    got: list[ControllerContext] = []

    def factory(ctx: ControllerContext) -> Still:
        got.append(ctx)
        return Still({}, ctx.spec.name)

    s = make(
        DUEL,
        game={
            "teams": {
                "blue": {"controller": {"type": "tactics", "params": {"engage_m": 2.0}}},
                "red": {},
            }
        },
    )
    sim.RunState(s, sim.SimHooks(controller=factory))  # a hook's factory still gets the params
    assert [dict(c.params) for c in got] == [{"engage_m": 2.0}, {}]
