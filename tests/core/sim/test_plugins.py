"""The plug-in registry: built-in names, import paths, and SLAM parameters from a scenario."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.nav.exploration import Algorithm3
from collabslam.nav.tactics import TacticsController
from collabslam.nav.wander import WanderController, WanderShootController
from collabslam.robot import ControllerContext, LidarConfig, RobotSpec, SlamContext
from collabslam.sim import plugins
from collabslam.sim.scenario import PluginConfig
from collabslam.slam.mapper import Slam, SlamConfig

SPEC = RobotSpec("r")


def controller(
    kind: str, params: dict[str, Any] | None = None, *, allow_imports: bool = True
) -> Any:
    factory = plugins.controller_factory(
        PluginConfig(kind), source=Path("s.yaml"), allow_imports=allow_imports
    )
    ctx = ControllerContext(SPEC, LidarConfig(), 0.1, params or {}, np.random.default_rng(0))
    return factory(ctx)


def slam_config(params: dict[str, Any], mount_x: float = 0.0) -> SlamConfig:
    ctx = SlamContext(
        SPEC, LidarConfig(mount_x=mount_x), params, np.random.default_rng(0), Path("s.yaml")
    )
    slam = plugins.default_slam(ctx)
    assert isinstance(slam, Slam)
    return slam.config


def test_every_built_in_name_has_a_factory() -> None:
    assert set(plugins.CONTROLLERS) == set(plugins.ControllerType)
    assert set(plugins.SLAM_BACKENDS) == set(plugins.SlamType)
    assert isinstance(controller("explore"), Algorithm3)
    assert isinstance(controller("wander"), WanderController)
    assert isinstance(controller("tactics"), TacticsController)
    assert isinstance(controller("wander_shoot"), WanderShootController)


def test_wander_params_are_read_and_checked() -> None:
    assert controller("wander", {"speed": 0.3}).config.speed == 0.3
    with pytest.raises(ScenarioError, match=r"controller\.params\.sped: .*did you mean 'speed'"):
        controller("wander", {"sped": 0.3})
    with pytest.raises(ScenarioError, match=r"controller\.params\.jitter: must be >= 0"):
        controller("wander", {"jitter": -1})


def test_import_paths_and_unknown_names() -> None:
    assert isinstance(controller("collabslam.nav.wander:from_context"), WanderController)
    with pytest.raises(ScenarioError, match=r"s\.yaml: controller\.type: cannot import"):
        controller("no_such_module:factory")
    with pytest.raises(ScenarioError, match=r"controller\.type: .* is not callable"):
        controller("collabslam.nav.wander:__doc__")
    with pytest.raises(
        ScenarioError,
        match=r"unknown controller 'nope'; known: explore, tactics, wander, wander_shoot",
    ):
        controller("nope")
    with pytest.raises(ScenarioError, match=r"unknown slam 'x'; known: default"):
        plugins.slam_factory(PluginConfig("x"))


def test_slam_params_go_through_the_reader() -> None:
    assert slam_config({}, mount_x=0.2).laser_pose == Pose2D(0.2, 0.0, 0.0)
    cfg = slam_config({"laser_pose": [0.1, 0, 0], "resolution": 0.1, "theta_step": None})
    assert cfg.laser_pose == Pose2D(0.1, 0.0, 0.0) and cfg.resolution == 0.1
    assert slam_config({"laser_pose": {"x": 0.1, "y": 0.0, "theta": 0.1}}).laser_pose.theta == 0.1
    cases: list[tuple[dict[str, Any], str]] = [
        ({"resolutin": 0.1}, r"s\.yaml: slam\.params\.resolutin: unknown key \(did you mean"),
        ({"laser_pose": [0.1, 0]}, r"slam\.params\.laser_pose: must be \[x, y, theta\]"),
        ({"matching": "no"}, r"slam\.params\.matching: must be true or false"),
        ({"coarse_factor": 2.5}, r"slam\.params\.coarse_factor: must be an integer"),
        ({"l_free": 0.3}, r"slam\.params: SlamConfig\.l_free must be negative"),
    ]
    for params, message in cases:
        with pytest.raises(ScenarioError, match=message):
            slam_config(params)


def test_import_paths_need_the_opt_in_and_installed_plugins_do_not(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import importlib.metadata as md

    from collabslam.errors import ImportNotAllowedError

    with pytest.raises(ImportNotAllowedError, match=r"'os:system' is an import path"):
        controller("os:system", allow_imports=False)
    # an installed package's entry point runs without the opt-in, checked for the protocol
    points = [
        md.EntryPoint("mine", "collabslam.nav.wander:from_context", "collabslam.controllers"),
        md.EntryPoint("broken", "builtins:repr", "collabslam.controllers"),
    ]
    monkeypatch.setattr(md, "entry_points", lambda group: [p for p in points if p.group == group])
    assert isinstance(controller("mine", allow_imports=False), WanderController)
    with pytest.raises(ScenarioError, match=r"'broken' made a str, which has no command"):
        controller("broken", allow_imports=False)
