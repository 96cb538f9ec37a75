from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.nav.costmap import UnknownPolicy
from collabslam.nav.exploration import (
    Algorithm3,
    ExplorationConfig,
    Phase,
    config_from_params,
    from_context,
)
from collabslam.robot import ControllerContext, LidarConfig, RobotSpec
from tests.helpers.nav import ANGLES, MAX_RANGE, Obs, longest_stay, rooms_world, run


def test_params_fill_nested_sections() -> None:
    cfg = config_from_params(
        {
            "local_s": 5,
            "smooth": False,
            "costmap": {"robot_radius_m": 0.3, "unknown": "allow"},
            "controller": {"delta_theta": 0.1},
        }
    )
    assert cfg.local_s == 5.0 and cfg.smooth is False
    assert cfg.costmap.robot_radius_m == 0.3 and cfg.costmap.unknown is UnknownPolicy.ALLOW
    assert cfg.controller.delta_theta == 0.1 and cfg.controller.delta_xy == 0.03
    assert cfg.frontier == ExplorationConfig().frontier
    # a nested section changes only the keys it names: the rest keep the parent's defaults
    assert config_from_params({"costmap": {"unknown": "allow"}}).costmap.robot_radius_m == 0.25


@pytest.mark.parametrize(
    ("params", "message"),
    [
        (
            {"local_sec": 5},
            r"controller.params.local_sec: unknown key \(did you mean 'local_s'\?\)",
        ),
        ({"costmap": {"robot_radius": 0.3}}, r"costmap.robot_radius: unknown key"),
        ({"costmap": {"unknown": "maybe"}}, r"costmap.unknown: must be one of forbid, allow"),
        ({"smooth": "yes"}, r"smooth: must be true or false"),
        ({"max_blocked": 1.5}, r"max_blocked: must be an integer"),
        ({"local_s": 0}, r"local_s: must be > 0"),
        ({"controller": {"delta_xy": -1}}, r"controller.params.controller.delta_xy: must be > 0"),
        (
            {"controller": {"realign_rad": 0.1}},
            r"controller.params.controller: controller realign_rad \(0.1\) must be at least",
        ),
        ({"explorer": {"stop_m": 2.0}}, r"controller.params.explorer: explorer stop_m"),
        ({"costmap": {"band_cost": "x"}}, r"costmap.band_cost: must be a number, got 'x'"),
        ({"frontier": 3}, r"frontier: must be a mapping"),
    ],
)
def test_bad_params_name_the_key(params: dict[str, object], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        config_from_params(params)


def test_without_slam_it_explores_locally() -> None:
    ctrl = Algorithm3(rng=np.random.default_rng(0))
    r = np.full(ANGLES.shape, np.inf)
    v, w = ctrl.command(Obs(100.0, r, ANGLES, 100.0, MAX_RANGE, Pose2D()))
    assert v > 0 and ctrl.phase is Phase.LOCAL


@pytest.mark.slow
def test_explores_the_rooms_world_with_a_perfect_map() -> None:
    cfg = config_from_params({"local_s": 4.0})
    ctrl = Algorithm3(cfg, rng=np.random.default_rng(1))
    world = rooms_world()
    track, mapper = run(world, ctrl, Pose2D(1.0, 1.5, 0.0), 180.0, slam=True)
    assert mapper is not None
    known_free = (mapper.data == 0) & world.free
    # interior free space of the world (the hollow-free parts all lie inside the walls)
    assert known_free.sum() / world.free.sum() > 0.9
    kinds = [e.what for e in ctrl.events]
    assert kinds.count("goal") >= 3 and "arrived" in kinds
    done = [e.t for e in ctrl.events if e.what == "done"]
    active = track[: int(done[0] / 0.1)] if done else track  # standing still once done is fine
    assert longest_stay(active, 0.1) < 30.0
    # both rooms were visited (through the doors)
    assert (track[:, 1] > 3.2).any() and (track[(track[:, 1] > 3.2), 0] > 4.2).any()
    assert (track[(track[:, 1] > 3.2), 0] < 3.8).any()
    if ctrl.phase is Phase.DONE:
        assert kinds[-1] == "done"


def test_stops_when_nothing_is_left() -> None:
    cfg = config_from_params({"local_s": 0.5, "first_local_s": 0.0, "done_after": 2})
    ctrl = Algorithm3(cfg, rng=np.random.default_rng(0))

    class Closed:
        def grid(self) -> OccupancyGrid:  # a fully known closed room: no frontier at all
            data = np.zeros((40, 40), np.int8)
            data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
            return OccupancyGrid(data, 0.05, Pose2D(-1.0, -1.0, 0.0))

    r = np.full(ANGLES.shape, np.inf)
    t = 0.0
    while t < 5.0 and ctrl.phase is not Phase.DONE:
        ctrl.command(Obs(t, r, ANGLES, t, MAX_RANGE, Pose2D(), Pose2D(), Closed()))
        t += 0.1
    assert ctrl.phase is Phase.DONE
    assert ctrl.command(Obs(t, r, ANGLES, t, MAX_RANGE, Pose2D(), Pose2D(), Closed())) == (0, 0)
    assert [e.what for e in ctrl.events].count("no_frontier") == 2
    assert math.isclose(t, 0.6, abs_tol=0.25)


def test_factory_takes_scenario_params_and_the_robot_radius() -> None:
    spec = RobotSpec("r", size=0.6)

    def context(params: dict[str, object]) -> ControllerContext:
        return ControllerContext(spec, LidarConfig(), 0.1, params, np.random.default_rng(0))

    ctrl = from_context(context({"local_s": 2.0}))
    assert ctrl.config.local_s == 2.0 and ctrl.config.explorer.radius == 0.3
    assert from_context(context({"explorer": {"radius": 0.2}})).config.explorer.radius == 0.2
    with pytest.raises(ScenarioError, match="did you mean 'local_s'"):
        from_context(context({"locals": 2.0}))


def _room_with_a_sliver() -> OccupancyGrid:
    """A known 3 x 3 m room whose only unknown is a 0.5 m pocket along one wall: its
    frontier (about 0.7 m) is shorter than the first pass's ``min_size_m`` (0.8 m)."""
    data = np.zeros((60, 60), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[1:3, 25:35] = -1
    return OccupancyGrid(data, 0.05, Pose2D(0.0, 0.0, 0.0))


@pytest.mark.parametrize(("last_min_size_m", "goes"), [(0.3, True), (0.8, False)])
def test_end_game_goes_to_slivers_before_stopping(last_min_size_m: float, goes: bool) -> None:
    cfg = config_from_params({"first_local_s": 0.0, "last_min_size_m": last_min_size_m})
    ctrl = Algorithm3(cfg, rng=np.random.default_rng(0))
    room = _room_with_a_sliver()

    class Map:
        def grid(self) -> OccupancyGrid:
            return room

    pose = Pose2D(1.5, 2.5, 0.0)  # across the room from the pocket (rows 1-2 lie at y < 0.15)
    r = np.full(ANGLES.shape, np.inf)
    ctrl.command(Obs(0.0, r, ANGLES, 0.0, MAX_RANGE, pose, pose, Map()))
    kinds = [e.what for e in ctrl.events]
    if goes:  # the pocket is the goal: the robot drives there instead of counting it done
        assert kinds == ["goal"] and ctrl.phase is Phase.NAVIGATE
        assert ctrl.goal is not None and ctrl.goal[1] < 1.0 and 1.0 < ctrl.goal[0] < 2.0
        there = Pose2D(ctrl.goal[0], ctrl.goal[1], -math.pi / 2)
        ctrl.command(Obs(0.1, r, ANGLES, 0.1, MAX_RANGE, there, there, Map()))
        assert [e.what for e in ctrl.events][-1] == "arrived"
        # looked at from close by: banned for good, so the end game ends (no retry loop)
        ctrl.blacklist.expire(1e6, cfg.blacklist_s)
        assert len(ctrl.blacklist) == 1
    else:  # the first pass alone sees nothing to explore
        assert kinds == ["no_frontier"] and ctrl.goal is None
