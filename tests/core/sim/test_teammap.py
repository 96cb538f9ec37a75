"""The team map service on maps cut from the office world (no simulator): adoption,
rendezvous, re-checks, teams, communication range; the coverage measure."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.io.hints import Detection
from collabslam.robot import SlamLike
from collabslam.sim import coverage as cov
from collabslam.sim import loop, scenario, teammerge
from collabslam.sim.scenario import TeamMapConfig
from collabslam.sim.teammap import TeamMapService, VersionCache, consensus, segment_blocked
from tests.helpers.maps import OFFICE, partial_view


class FakeSlam:
    """A SLAM whose map is a fixed grid (the service only calls ``grid``)."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self._grid = grid

    def update(
        self, odom: Pose2D, ranges: np.ndarray, angles: np.ndarray, *, max_range: float
    ) -> Pose2D:
        return odom

    def grid(self) -> OccupancyGrid:
        return self._grid


FRAME_B = Pose2D(14.0, 8.0, math.radians(130.0))  # robot b's frame in the world


def maps() -> tuple[OccupancyGrid, OccupancyGrid, Pose2D]:
    world = mapio.read(OFFICE)
    a = partial_view(world, Pose2D(), (-1.0, 12.5), 0.05)
    b = partial_view(world, FRAME_B, (7.0, 21.0), 0.05)
    return a, b, FRAME_B  # T_ab: b's frame in a's (a's frame is the world)


def service(
    config: TeamMapConfig, *extra: OccupancyGrid, teams: dict[str, tuple[str, ...]] | None = None
) -> TeamMapService:
    a, b, _ = maps()
    grids = [a, b, *extra]
    names = [f"r{i}" for i in range(len(grids))]
    slams: list[SlamLike | None] = [FakeSlam(g) for g in grids]
    return TeamMapService(config, names, teams or {"t": tuple(names)}, slams)


XY = np.zeros((2, 2))


def test_a_confident_merge_is_adopted_at_the_interval_and_logged() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=5.0))
    assert svc.view(0) is not None and svc.view(1) is None  # the anchor is in from the start
    assert svc.update(1.0, XY, []) == []  # not due yet
    events = svc.update(5.0, XY, [])
    assert [e["type"] for e in events] == ["merge"]
    e = events[0]
    assert set(e) == {
        "type",
        "t",
        "team",
        "robot",
        "pair",
        "old",
        "new",
        "omega",
        "source",
        "reason",
    }
    assert e["robot"] == "r1" and e["pair"] == ["r0", "r1"] and e["old"] is None
    assert e["source"] == "hough" and e["omega"] > 0.95
    t = svc.transform(1)
    assert t is not None
    assert math.hypot(t.x - FRAME_B.x, t.y - FRAME_B.y) < 0.1
    assert abs(math.degrees(t.theta - FRAME_B.theta)) < 1.0
    view = svc.view(1)
    assert view is not None and view.transform == t
    team_map = view.map.grid()
    # the team map spans both halves of the office, in r0's (the world) frame
    x0, _, x1, _ = team_map.extent()
    assert x0 < 0.0 and x1 > 20.0
    assert svc.stats.merge_calls == 1
    assert [a.robot for a in svc.adoptions] == ["r0", "r1"]


def test_a_rendezvous_triggers_an_attempt_at_once_with_the_detections_as_candidates() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=100.0))
    # r0 (at the world origin frame, pose (9, 7, 0)) sees r1, and r1 sees r0, at t = 2 s
    p0 = Pose2D(9.0, 7.0, 0.0)
    p1_world = Pose2D(10.5, 7.0, math.pi)
    p1_own = compose(invert(FRAME_B), p1_world)
    d01 = Detection(2.0, "r0", "r1", 1.5, 0.0, p0, p1_own)
    d10 = Detection(2.0, "r1", "r0", 1.5, 0.0, p1_own, p0)
    events = svc.update(2.0, XY, [d01, d10])
    assert len(events) == 1 and events[0]["source"] in ("rendezvous", "hough")
    assert "rendezvous transforms" in events[0]["reason"]
    t = svc.transform(1)
    assert t is not None and math.hypot(t.x - FRAME_B.x, t.y - FRAME_B.y) < 0.1


def test_a_wrong_transform_is_replaced_at_a_recheck() -> None:
    world = mapio.read(OFFICE)
    c = partial_view(world, Pose2D(3.0, 2.0, 0.4), (4.0, 16.0), 0.05)
    svc = service(TeamMapConfig(confirm=False, interval=1.0, recheck_every=1), c)
    svc.update(1.0, XY, [])
    assert svc.transform(1) is not None and svc.transform(2) is not None
    wrong = Pose2D(3.0 + 1.5, 2.0 - 1.0, 0.4 + 0.5)
    svc._members[2].transform = wrong  # plant a bad adoption, made when the maps were small
    svc._members[2].tried_at = (0.0, 0.0)
    events = svc.update(2.0, XY, [])
    fixed = svc.transform(2)
    assert fixed is not None and math.hypot(fixed.x - 3.0, fixed.y - 2.0) < 0.1
    [e] = [e for e in events if e["robot"] == "r2"]
    assert e["old"]["x"] == pytest.approx(wrong.x) and "clearly better" in e["reason"]


def test_teammates_bodies_are_cleared_from_the_fused_map() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=1.0))
    svc.update(1.0, XY, [])
    fused = svc.teams["t"].grid()
    wall = fused.cell_to_world(np.argwhere(fused.occupied)[:1])[0]  # r0 "stands" on a wall
    t1 = svc.transform(1)
    assert t1 is not None
    r1_pose = compose(invert(t1), Pose2D(10.0, 7.0, 0.0))  # r1 at (10, 7) of the team frame
    svc.update(3.0, XY, [], [Pose2D(float(wall[0]), float(wall[1]), 0.0), r1_pose])
    team = svc.teams["t"].grid()
    for x, y in (wall, (10.0, 7.0)):
        cells = team.world_to_cell(np.array([[x, y]]))
        assert team.data[cells[0, 0], cells[0, 1]] == 0
    assert team.occupied.sum() < fused.occupied.sum()


def test_coordination_passes_teammates_goals_and_team_frame_positions() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=1.0))
    p1_team = Pose2D(10.0, 7.0, 0.0)
    svc.update(1.0, XY, [])
    t1 = svc.transform(1)
    assert t1 is not None
    svc.update(1.1, XY, [], [Pose2D(1.0, 2.0, 0.0), compose(invert(t1), p1_team)])
    svc.set_goals({0: (3.0, 4.0), 1: (8.0, 8.0)})
    v0, v1 = svc.view(0), svc.view(1)
    assert v0 is not None and v1 is not None
    assert v0.claims == ((8.0, 8.0),) and v1.claims == ((3.0, 4.0),)
    assert np.allclose(v0.mates, [(10.0, 7.0)]) and np.allclose(v1.mates, [(1.0, 2.0)])
    off = service(TeamMapConfig(confirm=False, interval=1.0, coordination=False))
    off.update(1.0, XY, [], [Pose2D(), Pose2D()])
    off.set_goals({0: (3.0, 4.0)})
    v = off.view(1)
    assert v is not None and v.claims == () and v.mates == ()


def test_nothing_is_retried_until_a_map_grew() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=1.0, recheck_every=1))
    svc.update(1.0, XY, [])
    calls = svc.stats.merge_calls
    svc.update(2.0, XY, [])
    svc.update(3.0, XY, [])
    assert svc.stats.merge_calls == calls  # the same maps: no re-check is worth its cost
    # a re-check needs 15 % growth of a map since the last look (an attempt 5 %)
    m = svc._members[1]
    own, team = m.tried_at
    m.tried_at = (own / 1.10, team / 1.10)
    svc.update(4.0, XY, [])
    assert svc.stats.merge_calls == calls
    m.tried_at = (own / 1.20, team)
    svc.update(5.0, XY, [])
    assert svc.stats.merge_calls == calls + 1


def test_teams_merge_only_within_themselves_and_sharing_can_be_off() -> None:
    apart = service(
        TeamMapConfig(confirm=False, interval=1.0), teams={"red": ("r0",), "blue": ("r1",)}
    )
    assert apart.update(1.0, XY, []) == []
    assert apart.transform(1) == Pose2D()  # r1 anchors its own team
    off = service(TeamMapConfig(confirm=False, enabled=False, interval=1.0))
    assert off.update(1.0, XY, []) == [] and off.view(0) is None and off.view(1) is None
    assert off.team_grids() == {}


def test_out_of_range_robots_do_not_exchange_maps() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=1.0, comm_range=5.0))
    far = np.array([[0.0, 0.0], [9.0, 0.0]])
    assert svc.update(1.0, far, []) == [] and svc.transform(1) is None
    near = np.array([[0.0, 0.0], [4.0, 0.0]])
    assert len(svc.update(2.0, near, [])) == 1 and svc.view(1) is not None
    svc.update(2.5, far, [])
    assert svc.view(1) is None and svc.transform(1) is not None  # merged, but alone now


def test_line_of_sight_through_the_true_map() -> None:
    data = np.zeros((10, 10), np.int8)
    data[:, 5] = 100
    blocked = segment_blocked(OccupancyGrid(data, 0.1))
    assert blocked(np.array([0.1, 0.5]), np.array([0.9, 0.5]))
    assert not blocked(np.array([0.1, 0.5]), np.array([0.4, 0.1]))


def test_rendezvous_consensus_is_robust_to_an_outlier_and_needs_a_few() -> None:
    rng = np.random.default_rng(0)
    good = [
        Pose2D(2.0 + rng.normal(0, 0.01), rng.normal(0, 0.01), math.pi + rng.normal(0, 0.005))
        for _ in range(9)
    ]
    c = consensus([*good, Pose2D(5.0, 3.0, 0.0)])
    assert c is not None and math.hypot(c.x - 2.0, c.y) < 0.02
    assert abs(math.remainder(c.theta - math.pi, 2 * math.pi)) < 0.01  # across +-pi
    assert consensus(good[:2]) is None


def test_a_map_fit_far_from_the_rendezvous_consensus_is_not_taken_as_it_is() -> None:
    a, b, truth = maps()
    svc = service(TeamMapConfig(confirm=False))
    slid = Pose2D(truth.x + 0.3, truth.y, truth.theta)  # a fit slid along a corridor
    ans = teammerge.PairAnswer(
        slid, True, teammerge.Evidence(0.97, 0.9, 0.4, 1000), "hough", (), 0.1
    )
    new, source, why = svc._checked(a, b, ans, truth)
    assert new == truth and source == "rendezvous" and "consensus" in why
    # a consensus the maps do not support: nothing is adopted
    bogus = Pose2D(truth.x + 3.0, truth.y - 2.0, truth.theta + 1.0)
    new, _, why = svc._checked(a, b, ans, bogus)
    assert new is None and why.startswith("declined")
    # close enough: the map answer stands
    near = Pose2D(slid.x + 0.05, slid.y, slid.theta)
    assert svc._checked(a, b, ans, near)[0] == slid


def test_version_cache_builds_once_per_key() -> None:
    cache = VersionCache()
    calls = []
    for _ in range(3):
        cache.get("k", lambda: calls.append(1) or len(calls))  # type: ignore[func-returns-value]
    assert calls == [1] and cache.builds == 1
    cache.clear()
    cache.get("k", lambda: 0)
    assert cache.builds == 2


def test_coverage_counts_the_reachable_free_area_seen_by_the_team() -> None:
    data = np.full((40, 80), 0, np.int8)  # a 4 x 8 m room at 0.1 m
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    world = OccupancyGrid(data, 0.1)
    starts = [Pose2D(2.0, 2.0, 0.0), Pose2D(6.0, 2.0, math.pi)]
    tracker = cov.CoverageTracker(world, starts, [0.2, 0.2], {"t": (0, 1)})
    area = tracker.teams["t"].area_m2
    assert 25.0 < area < 32.0
    # each robot's map shows its own half as free (in its own frame: its start pose)
    left = np.full((40, 40), 0, np.int8)
    half = OccupancyGrid(left, 0.1, Pose2D(-2.0, -2.0, 0.0))
    right = OccupancyGrid(left.copy(), 0.1, Pose2D(-2.0, -2.0, 0.0))  # turned by pi
    tracker.sample(0.0, [half, None])
    tracker.sample(5.0, [half, right])
    curve = tracker.teams["t"].curve
    assert 0.4 < curve[0][1] < 0.6 and curve[1][1] > 0.95
    j = tracker.to_json()["t"]
    assert j["t90_s"] == 5.0 and j["t95_s"] == 5.0 and j["final"] == curve[1][1].__round__(4)


@pytest.mark.parametrize("seed", range(4))
def test_team_coverage_is_the_union_of_each_members_free_cells(seed: int) -> None:
    """The sample looks a point up in a member's map only while no earlier member shows
    it free; the fraction is the plain union of every member's :func:`fraction_free`,
    over maps that grow (whole-cell origin shifts), other origins and missing maps."""
    rng = np.random.default_rng(seed)
    data = np.zeros((50, 70), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    world = OccupancyGrid(data, 0.1)
    starts = [
        Pose2D(float(rng.uniform(1, 6)), float(rng.uniform(1, 4)), float(rng.uniform(-3, 3)))
        for _ in range(3)
    ]
    tracker = cov.CoverageTracker(world, starts, [0.2] * 3, {"t": (0, 1, 2)})
    xy = tracker.teams["t"].world_xy
    for k in range(5):
        grids: list[OccupancyGrid | None] = []
        for _ in range(3):
            if rng.random() < 0.2:
                grids.append(None)
                continue
            h, w = int(rng.integers(20, 60)), int(rng.integers(20, 60))
            cells = np.where(rng.random((h, w)) < 0.6, 0, -1).astype(np.int8)
            cells[rng.random((h, w)) < 0.05] = 100
            shift = (int(rng.integers(-5, 5)), int(rng.integers(-5, 5)))  # whole cells
            off = 0.0 if rng.random() < 0.7 else 0.037  # off the first map's lattice
            grids.append(
                OccupancyGrid(
                    cells, 0.1, Pose2D(-2.0 + shift[0] * 0.1 + off, -2.0 + shift[1] * 0.1)
                )
            )
        tracker.sample(5.0 * k, grids)
        seen = np.zeros(len(xy), bool)
        for i, g in enumerate(grids):
            if g is not None:
                seen |= cov.fraction_free(g, starts[i], xy)
        assert tracker.teams["t"].curve[-1][1] == float(seen.mean())


def walls_a_cell_apart(shape: tuple[int, int], col: int) -> tuple[np.ndarray, np.ndarray]:
    """Two maps of ``shape`` seeing one wall across every row from the left: free up to it,
    unknown behind it; in the first the wall is column ``col``, in the second ``col + 1``."""
    maps = []
    for wall in (col, col + 1):
        m = np.full(shape, -1, np.int8)
        m[:, :wall] = 0
        m[:, wall] = 100
        maps.append(m)
    return maps[0], maps[1]


def test_a_wall_two_robots_see_a_cell_apart_is_one_wall_in_the_estimate() -> None:
    """Map b sees the wall one cell further than map a (a few centimetres of
    misalignment). Planning fusion (ties to occupied) keeps both cells as wall; the best
    estimate (ties to free) keeps only b's, where a saw nothing, and frees a's, which b's
    beams crossed."""
    a, b = walls_a_cell_apart((5, 20), 10)
    ga, gb = OccupancyGrid(a, 0.05), OccupancyGrid(b, 0.05)
    plan = teammerge.fuse([ga, gb], [Pose2D(), Pose2D()])
    best = teammerge.fuse([ga, gb], [Pose2D(), Pose2D()], ties="free")
    assert (plan.data[:, 10:12] == 100).all() and (plan.data[:, :10] == 0).all()
    assert (best.data[:, 10] == 0).all() and (best.data[:, 11] == 100).all()
    assert (best.data[:, 12:] == -1).all() and (best.data[:, :10] == 0).all()
    # the majority still wins either way: two walls against one free cell stay a wall
    c = a.copy()
    fused = teammerge.fuse([ga, gb, OccupancyGrid(c, 0.05)], [Pose2D()] * 3, ties="free")
    assert (fused.data[:, 10] == 100).all()
    with pytest.raises(ValueError, match="ties"):
        teammerge.fuse([ga, gb], [Pose2D(), Pose2D()], ties="unknown")  # type: ignore[arg-type]


def test_the_saved_team_map_is_the_estimate_and_robots_plan_on_ties_to_occupied() -> None:
    """Two merged robots whose maps put one wall a cell apart: the team map the robots
    plan on (and its version cache) keeps both cells as wall, the saved map (the best
    estimate) only the one nobody's beams crossed."""
    a, b = walls_a_cell_apart((6, 30), 15)
    slams: list[SlamLike | None] = [
        FakeSlam(OccupancyGrid(a, 0.05)),
        FakeSlam(OccupancyGrid(b, 0.05)),
    ]
    svc = TeamMapService(TeamMapConfig(interval=5.0), ["r0", "r1"], {"t": ("r0", "r1")}, slams)
    svc._members[1].transform = Pose2D()  # merged, in the anchor's frame
    plan = svc.team_grids(planning=True)["t"]
    best = svc.team_grids()["t"]
    version = svc.teams["t"].version
    rows = plan.data.any(axis=1) & (plan.data[:, 0] >= 0)  # the rows both maps cover
    assert rows.sum() == 6 and plan.origin == Pose2D()
    assert (plan.data[rows, 15:17] == 100).all()
    assert (best.data[rows, 15] == 0).all() and (best.data[rows, 16] == 100).all()
    assert svc.teams["t"].version == version  # the estimate is no new planning version
    assert plan.shape == best.shape and plan.origin == best.origin


def test_adoption_errors_against_the_true_starts() -> None:
    from collabslam.sim.teammap import Adoption

    starts = [Pose2D(1.0, 1.0, 0.5), Pose2D(4.0, 2.0, -1.0)]
    truth = cov.true_transform(starts, 0, 1)
    off = Pose2D(truth.x + 0.6, truth.y, truth.theta)
    rows = cov.adoption_errors(
        [Adoption("t", "b", 3.0, truth, "hough"), Adoption("t", "b", 9.0, off, "refit")],
        starts,
        ["a", "b"],
        {"t": "a"},
    )["t"]
    assert rows[0]["error_m"] < 1e-6 and not rows[0]["wrong"]
    assert rows[1]["error_m"] == pytest.approx(0.6) and rows[1]["wrong"]


class GrowingSlam(FakeSlam):
    """A fake SLAM whose map can be swapped for a larger one (the robot explored)."""

    def grow(self, grid: OccupancyGrid) -> None:
        self._grid = grid


def test_a_map_only_answer_is_held_until_a_later_one_on_grown_maps_agrees() -> None:
    world = mapio.read(OFFICE)
    a = partial_view(world, Pose2D(), (-1.0, 12.5), 0.05)
    small = partial_view(world, FRAME_B, (7.0, 17.0), 0.05)
    b = GrowingSlam(small)
    svc = TeamMapService(TeamMapConfig(interval=5.0), ["r0", "r1"], {"t": ("r0", "r1")}, [
        FakeSlam(a), b])  # fmt: skip
    [held] = svc.update(5.0, XY, [])
    assert held["new"] is None and held["reason"].startswith("held: first map-only answer")
    assert svc.transform(1) is None and svc.view(1) is None
    assert svc.update(10.0, XY, []) == []  # nothing grew: no second attempt, still held
    assert svc.transform(1) is None
    b.grow(partial_view(world, FRAME_B, (7.0, 21.0), 0.05))
    [adopted] = svc.update(15.0, XY, [])
    assert "confirms the answer held at 5 s" in adopted["reason"]
    t = svc.transform(1)
    assert t is not None and math.hypot(t.x - FRAME_B.x, t.y - FRAME_B.y) < 0.1
    assert [(x.robot, x.t) for x in svc.adoptions] == [("r0", 0.0), ("r1", 15.0)]


def test_an_answer_the_rendezvous_consensus_agrees_with_is_adopted_at_once() -> None:
    svc = service(TeamMapConfig(interval=100.0))  # confirm on (the default)
    p0 = Pose2D(9.0, 7.0, 0.0)
    p1_own = compose(invert(FRAME_B), Pose2D(10.5, 7.0, math.pi))
    dets = [
        d
        for t in (2.0, 2.1, 2.2)
        for d in (
            Detection(t, "r0", "r1", 1.5, 0.0, p0, p1_own),
            Detection(t, "r1", "r0", 1.5, 0.0, p1_own, p0),
        )
    ]
    events = svc.update(2.2, XY, dets)
    assert len(events) == 1 and events[0]["new"] is not None, events
    t = svc.transform(1)
    assert t is not None and math.hypot(t.x - FRAME_B.x, t.y - FRAME_B.y) < 0.1


def test_the_early_wrong_hough_answer_of_battle_seed_15_is_not_adopted(tmp_path: Path) -> None:
    """battle_2v2.yaml, seed 15: at 5 s, with a few square metres of map each, the merge
    called a transform 10.8 m / 90 degrees off confident (omega 0.989) and it was adopted
    (no detection supported it). Now it is held, and nothing wrong is adopted. (Blue's
    tactics without round 9's look-around, which changes what the maps hold at 5 s.)"""
    s = replace(scenario.load("scenarios/battle_2v2.yaml"), seed=15, duration=12.0)
    assert s.game is not None and s.game.teams is not None
    blue_team = s.game.teams["blue"]
    tactics = replace(blue_team.controller, params={"look_s": 0.0})
    teams = {**s.game.teams, "blue": replace(blue_team, controller=tactics)}
    s = replace(s, game=replace(s.game, teams=teams))
    result = loop.run(s, tmp_path / "run", overwrite=True)
    blue = result.team["team_maps"]["blue"]
    assert all(not a["wrong"] for a in blue["adopted"]), blue["adopted"]
    merges = [
        json.loads(line)
        for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()
        if '"type":"merge"' in line
    ]
    assert any(m["t"] == 5.0 and m["reason"].startswith("held") for m in merges), merges


def test_a_recheck_that_finds_the_transform_in_place_makes_the_next_wait_longer() -> None:
    svc = service(TeamMapConfig(confirm=False, interval=1.0, recheck_every=1))
    svc.update(1.0, XY, [])
    m = svc._members[1]
    assert m.transform is not None and m.recheck_growth == pytest.approx(0.15)
    m.tried_at = (0.0, 0.0)  # as if both maps had grown
    calls = svc.stats.merge_calls
    assert svc.update(2.0, XY, []) == []  # re-checked: found where it was, nothing logged
    assert svc.stats.merge_calls == calls + 1
    assert m.recheck_growth == pytest.approx(0.3)
    known = m.tried_at
    m.tried_at = (known[0] / 1.2, known[1])  # grown 20 %: enough before, not now
    assert svc.update(3.0, XY, []) == [] and svc.stats.merge_calls == calls + 1
    m.tried_at = (known[0] / 1.35, known[1])  # grown 35 %: re-checked again
    svc.update(4.0, XY, [])
    assert svc.stats.merge_calls == calls + 2 and m.recheck_growth == pytest.approx(0.6)


def test_each_tick_state_carries_the_runs_latest_coverage(tmp_path: Path) -> None:
    s = replace(scenario.load("scenarios/office_team.yaml"), duration=6.0)
    seen: dict[float, float] = {}
    hooks = loop.SimHooks(on_tick=lambda st: seen.__setitem__(st.t, st.coverage["blue"]))
    loop.run(s, tmp_path / "run", overwrite=True, hooks=hooks)
    curve = json.loads((tmp_path / "run" / "metrics.json").read_text())["coverage"]["blue"]
    for t, fraction in curve["curve"][:-1]:  # the last sample is taken after the run
        assert seen[t] == pytest.approx(fraction, abs=1e-4)
    assert seen[4.9] == seen[0.0] and seen[5.0] > 0.0  # held until the next sample


def test_coverage_of_a_growing_map_is_looked_up_by_whole_cell_shifts() -> None:
    world = mapio.read(OFFICE)
    start = Pose2D(9.0, 7.0, 0.3)
    tracker = cov.CoverageTracker(world, [start], [0.25], {"t": (0,)})
    xy = tracker.teams["t"].world_xy
    full = partial_view(world, start, (-1.0, 21.0), 0.05)
    assert len(xy) > 1000
    for x1 in (8.0, 12.0, 21.0):  # the map grows: windows of one grid, origins cells apart
        rows, cols = np.nonzero(full.data >= 0)
        keep = full.cell_to_world(np.stack([rows, cols], axis=1))[:, 0] <= x1 - start.x
        r0, c0 = rows[keep].min(), cols[keep].min()
        data = full.data[r0 : rows[keep].max() + 1, c0 : cols[keep].max() + 1]
        origin = Pose2D(full.origin.x + c0 * 0.05, full.origin.y + r0 * 0.05, 0.0)
        g = OccupancyGrid(data.copy(), 0.05, origin)
        tracker.sample(x1, [g])
        want = cov.fraction_free(g, start, xy).mean()
        assert tracker.teams["t"].curve[-1][1] == pytest.approx(want, abs=1e-4)
    assert tracker.teams["t"].curve[-1][1] > tracker.teams["t"].curve[0][1] > 0.0
    assert len(tracker._cells) == 1  # one lookup, then shifts


def test_the_free_side_cell_of_a_one_sided_wall_band_is_free_in_the_estimate() -> None:
    """A wall two or three cells thick seen from one side (free before it, unknown behind)
    loses its cell nearest the free side; a one-cell wall, a band seen from both sides
    and the unknown behind are kept as they are."""
    from collabslam.sim.teammap import thin_one_sided

    d = np.full((12, 20), -1, np.int8)
    d[0:3, :8] = 0
    d[0:3, 8:10] = 100  # two cells, unknown behind: cell 8 is the thickening
    d[3:6, :8] = 0
    d[3:6, 8:11] = 100  # three cells: only the free-side one goes
    d[6:9, :8] = 0
    d[6:9, 8] = 100  # one cell: kept
    d[9:12, :8] = 0
    d[9:12, 8:10] = 100
    d[9:12, 10:] = 0  # seen from both sides: kept
    out = thin_one_sided(OccupancyGrid(d, 0.05)).data
    assert (out[0:3, 8] == 0).all() and (out[0:3, 9] == 100).all()
    assert (out[3:6, 8] == 0).all() and (out[3:6, 9:11] == 100).all()
    assert (out[6:9, 8] == 100).all()
    assert (out[9:12, 8:10] == 100).all()
    assert (out[d < 0] == -1).all()  # nothing unknown becomes known
    assert (out[(d >= 0) & (d <= 19)] == 0).all()  # nothing free becomes a wall
    # the other three directions, by symmetry
    for k in (1, 2, 3):
        rot = thin_one_sided(OccupancyGrid(np.ascontiguousarray(np.rot90(d, k)), 0.05)).data
        assert (rot == np.rot90(out, k)).all()


def test_a_wall_drawn_by_slam_at_the_true_poses_lands_on_the_truths_cells() -> None:
    """The conventions end to end: a truth of 3.7 cm cells with one-cell walls, a robot
    whose start is off the truth's lattice and turned a quarter turn, its SLAM map (5 cm
    cells) drawn at the true poses from exact ranges: its wall cells sit on the true walls
    (mean signed distance of their centres to the wall surface within 1 cm: no half-cell
    offset from the grid origin, the cell a return is drawn in, the warp or the metric),
    and the map scores nearly what the truth rendered at 5 cm does."""
    import cv2

    from collabslam.geometry import apply
    from collabslam.robot import LidarConfig
    from collabslam.sim.sensors import Lidar
    from collabslam.sim.world import map_info
    from collabslam.slam.mapper import Slam, SlamConfig

    res = 0.037
    d = np.zeros((120, 150), np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[60, 20:90] = 100  # a one-cell interior wall
    d[60:100, 110] = 100
    truth = OccupancyGrid(d, res, Pose2D(-1.013, -0.571, 0.0))
    lidar = Lidar(LidarConfig(beams=720, fov_deg=360.0, range_std=0.0), map_info(truth))
    start = Pose2D(1.31, 0.523, math.pi / 2)
    slam = Slam(SlamConfig(matching=False, loop_closure=False))
    for k in range(12):
        p = compose(start, Pose2D(0.0, -0.17 * k, 0.1 * k))
        ranges = lidar.true_ranges(np.array([[p.x, p.y, p.theta]]), np.array([0.2]))[0]
        slam.update(p, ranges, lidar.angles, max_range=5.6)
    g = slam.grid()
    wall = truth.occupied
    out = cv2.distanceTransform((~wall).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    inside = cv2.distanceTransform(wall.astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    signed = np.where(wall, -(inside - 0.5), out - 0.5) * res
    xy = apply(start, g.cell_to_world(np.argwhere(g.occupied)))
    rc = truth.world_to_cell(xy)
    assert truth.in_bounds(rc).all() and len(rc) > 300
    assert abs(float(signed[rc[:, 0], rc[:, 1]].mean())) < 0.01
    omega, _ = cov.team_map_truth(truth, g, start)
    assert omega is not None and omega > 0.97


def test_a_slam_map_is_kept_while_its_version_is_unchanged() -> None:
    """KeptGrid asks the SLAM again only after it drew a scan or rebuilt its map; a scan
    it only dead-reckons (too little motion) keeps the map and its version, and the kept
    map equals a fresh one."""
    from collabslam.robot import LidarConfig
    from collabslam.sim.sensors import Lidar
    from collabslam.sim.teammap import KeptGrid
    from collabslam.sim.world import map_info
    from collabslam.slam.mapper import Slam

    d = np.zeros((80, 80), np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[40, 10:50] = 100
    truth = OccupancyGrid(d, 0.05)
    lidar = Lidar(LidarConfig(beams=360, fov_deg=360.0, range_std=0.0), map_info(truth))
    slam = Slam()
    kept = KeptGrid(slam)
    calls = 0
    real_grid = slam.grid

    def counting() -> OccupancyGrid:
        nonlocal calls
        calls += 1
        return real_grid()

    slam.grid = counting  # type: ignore[method-assign]

    def scan(p: Pose2D) -> None:
        r = lidar.true_ranges(np.array([[p.x, p.y, p.theta]]), np.array([0.2]))[0]
        kept.update(p, r, lidar.angles, max_range=5.6)

    scan(Pose2D(1.0, 1.0, 0.0))
    first = kept.grid()
    assert kept.grid() is first and calls == 1
    v = slam.map_version
    scan(Pose2D(1.02, 1.0, 0.0))  # 2 cm: dead-reckoned, nothing drawn
    assert slam.map_version == v and kept.grid() is first and calls == 1
    scan(Pose2D(1.6, 1.2, 0.3))  # far enough: a scan drawn
    assert slam.map_version != v
    second = kept.grid()
    assert calls == 2 and second is not first
    fresh = real_grid()
    assert (second.data == fresh.data).all() and second.origin == fresh.origin
    # a SLAM without a version is asked every time
    plain = KeptGrid(FakeSlam(truth))
    assert plain.grid() is truth and plain.grid() is truth
