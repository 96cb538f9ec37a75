"""Coordinated frontier choice, and Algorithm 3 planning on a team map."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar, cast

import numpy as np
import pytest

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D, apply
from collabslam.grid import OccupancyGrid
from collabslam.nav import astar, costmap
from collabslam.nav.coordination import (
    CoordinationConfig,
    claim_penalty,
    closer_penalty,
    rerank,
    with_mates,
)
from collabslam.nav.exploration import Algorithm3, ExplorationConfig, Phase
from collabslam.nav.frontier import Frontier
from collabslam.robot import Observation, TeamView
from tests.helpers.nav import ANGLES, MAX_RANGE

T = TypeVar("T")


def _f(goal: tuple[float, float], utility: float) -> Frontier:
    return Frontier(10, 0.5, goal, goal, (0, 0), 1.0, utility)


def test_penalty_is_full_at_a_claim_and_fades_to_nothing_at_the_radius() -> None:
    cfg = CoordinationConfig(claim_radius_m=4.0, claim_penalty_m=10.0)
    assert claim_penalty((0.0, 0.0), [(0.0, 0.0)], cfg) == pytest.approx(10.0)
    assert claim_penalty((2.0, 0.0), [(0.0, 0.0), (50.0, 0.0)], cfg) == pytest.approx(5.0)
    assert claim_penalty((4.0, 0.0), [(0.0, 0.0)], cfg) == 0.0
    assert claim_penalty((0.0, 0.0), [], cfg) == 0.0
    with pytest.raises(CollabslamError, match="claim_radius_m"):
        CoordinationConfig(claim_radius_m=0.0)


def test_rerank_sends_the_robot_away_from_a_teammates_goal() -> None:
    near, far = _f((1.0, 0.0), 2.0), _f((10.0, 0.0), -3.0)
    assert [f.goal for f in rerank([near, far], [(1.0, 0.5)])] == [(10.0, 0.0), (1.0, 0.0)]
    # a frontier much better than the rest is still taken
    great = _f((1.0, 0.0), 20.0)
    assert rerank([great, far], [(1.0, 0.0)])[0].goal == (1.0, 0.0)
    assert rerank([near, far], []) == (near, far)


def test_territory_leaves_a_frontier_to_the_teammate_nearer_to_it() -> None:
    cfg = CoordinationConfig(closer_penalty_m=6.0, closer_slack_m=1.0)
    me = (0.0, 0.0)
    # one mate 2 m from the goal (I am 5 m away): one penalty; within the slack: none
    assert closer_penalty((5.0, 0.0), me, [(7.0, 0.0)], cfg) == pytest.approx(6.0)
    assert closer_penalty((5.0, 0.0), me, [(7.0, 0.0), (5.0, 1.0)], cfg) == pytest.approx(12.0)
    assert closer_penalty((5.0, 0.0), me, [(9.5, 0.0)], cfg) == 0.0
    assert (
        closer_penalty((5.0, 0.0), me, [(7.0, 0.0)], CoordinationConfig(closer_penalty_m=0)) == 0.0
    )
    # two robots back to back between two frontiers: each keeps the one on its side
    west, east = _f((-5.0, 0.0), -5.0), _f((5.0, 0.0), -4.0)
    a, b = (-0.5, 0.0), (0.5, 0.0)
    assert rerank([east, west], [], me=a, mates=[b])[0].goal == (5.0, 0.0)  # within the slack
    far_a, far_b = (-3.0, 0.0), (3.0, 0.0)
    assert rerank([east, west], [], me=far_a, mates=[far_b])[0].goal == (-5.0, 0.0)
    assert rerank([east, west], [], me=far_b, mates=[far_a])[0].goal == (5.0, 0.0)
    # without a position of its own the robot only sees the claims
    assert rerank([east, west], [], mates=[far_b]) == (east, west)


def _open_room() -> OccupancyGrid:
    """A 10 x 6 m free room with walls round it."""
    data = np.zeros((60, 100), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return OccupancyGrid(data, 0.1, Pose2D(0.0, 0.0, 0.0))


def test_teammates_add_path_cost_and_the_plan_goes_round_them() -> None:
    cm = costmap.build(_open_room(), costmap.CostmapConfig(robot_radius_m=0.2))
    cfg = CoordinationConfig(mate_radius_m=1.0, mate_cost=4.0)
    mate = (5.0, 3.0)
    out = with_mates(cm, [mate], cfg)
    assert out is not cm and cm.cost.dtype == out.cost.dtype
    r, c = cm.grid().world_to_cell(np.array([mate]))[0]
    assert out.cost[r, c] == pytest.approx(cm.cost[r, c] + 4.0)
    far = cm.grid().world_to_cell(np.array([(1.0, 1.0)]))[0]
    assert out.cost[far[0], far[1]] == cm.cost[far[0], far[1]]
    assert np.array_equal(np.isfinite(out.cost), np.isfinite(cm.cost))  # walls stay walls
    assert with_mates(cm, [], cfg) is cm
    assert with_mates(cm, [mate], CoordinationConfig(mate_cost=0.0)) is cm
    # straight across the room the path passes through the mate; with it, round it
    straight = astar.plan(cm, (1.0, 3.0), (9.0, 3.0), smooth=False)
    around = astar.plan(out, (1.0, 3.0), (9.0, 3.0), smooth=False)

    def gap(p: np.ndarray) -> float:
        return float(np.min(np.hypot(p[:, 0] - mate[0], p[:, 1] - mate[1])))

    assert gap(straight.path) < 0.2 and gap(around.path) >= 0.9


class _Map:
    def __init__(self, grid: OccupancyGrid) -> None:
        self._grid = grid

    def grid(self) -> OccupancyGrid:
        return self._grid


class _Cache:
    def __init__(self) -> None:
        self.items: dict[object, object] = {}
        self.builds = 0

    def get(self, key: object, build: Callable[[], T]) -> T:
        if key not in self.items:
            self.items[key] = build()
            self.builds += 1
        return cast(T, self.items[key])


def _corridor() -> OccupancyGrid:
    """A 12 x 3 m corridor (walls on the long sides), known for x < 6 m, unknown beyond."""
    res = 0.1
    data = np.full((30, 120), -1, np.int8)
    data[:, :60] = 0
    data[0, :60] = data[-1, :60] = 100
    data[:, 0] = 100
    return OccupancyGrid(data, res, Pose2D(0.0, 0.0, 0.0))


def test_algorithm3_plans_on_the_team_map_in_the_team_frame_with_the_shared_costmap() -> None:
    team_grid = _corridor()
    # the robot's own frame sits at (2, 1.5) of the team frame, turned by 90 degrees
    t_team_own = Pose2D(2.0, 1.5, math.pi / 2)
    own_grid = OccupancyGrid(np.full((5, 5), -1, np.int8), 0.1, Pose2D(-0.25, -0.25, 0.0))
    cache = _Cache()
    view = TeamView("a", 1, _Map(team_grid), t_team_own, cache)
    cfg = ExplorationConfig(first_local_s=0.0)
    ctrl = Algorithm3(cfg, rng=np.random.default_rng(0))
    ranges = np.full(ANGLES.shape, np.inf)
    obs = Observation(
        0.1, "r", ranges, ANGLES, 0.1, MAX_RANGE, Pose2D(), Pose2D(), _Map(own_grid), team=view
    )
    ctrl.command(obs)
    assert ctrl.phase is Phase.NAVIGATE and ctrl.plans_in_team_frame
    goal = ctrl.goal
    assert goal is not None and goal[0] > 5.0  # the frontier at x = 6 m of the team map
    path = ctrl.path
    assert path is not None and np.allclose(path[-1], goal)
    # the costmap and the frontier regions came from (and went into) the team's cache
    assert cache.builds == 2
    assert sorted(cast(tuple[str, ...], k)[0] for k in cache.items) == [
        "costmap",
        "frontier_regions",
    ]
    builds = cache.builds
    ctrl._planned_t = -math.inf  # a teammate's (or its own) replan on the same version
    ctrl.command(obs)
    assert cache.builds == builds and ctrl.goal == goal
    # dropped from the team: goal and path are carried back into the own frame
    alone = Observation(
        0.2, "r", ranges, ANGLES, 0.1, MAX_RANGE, Pose2D(), Pose2D(), _Map(own_grid)
    )
    ctrl._sync_frame(alone)
    assert not ctrl.plans_in_team_frame and ctrl.events[-1].what == "frame"
    back = apply(t_team_own, np.array([ctrl.goal or (0.0, 0.0)]))[0]
    assert np.allclose(back, goal, atol=1e-9)
    assert np.allclose(apply(t_team_own, ctrl.follower.path), path, atol=1e-9)
    # the next command replans at once, on the own map (unknown here: nothing to go to)
    ctrl.command(alone)
    assert ctrl.goal is None


def test_blacklisted_goals_stay_where_they_were_across_frames() -> None:
    ctrl = Algorithm3(ExplorationConfig(), rng=np.random.default_rng(0))
    ctrl._frame = Pose2D(2.0, 0.0, 0.0)  # planning on a team map shifted by 2 m
    ctrl._ban((5.0, 1.0), 0.0)
    assert ctrl.blacklist.points == [(3.0, 1.0)]  # stored in the own frame
    assert ctrl._blacklist_here().points == [(5.0, 1.0)]
