"""Scenario schema: defaults, pose forms, beam angles, and every validation error."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import ScenarioError
from collabslam.geometry import Pose2D
from collabslam.robot import PIONEER_SIZE_M, LidarConfig, RobotSpec
from collabslam.sim import scenario

BASE = {"map": "m.yaml", "robots": [{"name": "a", "start": [1.0, 2.0, 0.5]}]}


def parse(**changes: object) -> scenario.Scenario:
    return scenario.parse({**BASE, **changes}, base=Path("/w"))


def test_defaults_and_relative_map_path() -> None:
    s = parse()
    assert s.map_path == Path("/w/m.yaml")
    assert s.dt == 0.1 and s.duration == 120.0 and s.ticks == 1200
    assert s.robots[0].start == Pose2D(1.0, 2.0, 0.5)
    assert s.robots[0].size == PIONEER_SIZE_M
    assert (s.lidar.beams, s.lidar.fov_deg, s.lidar.max_range) == (500, 180.0, 5.6)
    assert s.controller.type == "wander" and not s.slam.enabled


def test_file_defaults_are_the_dataclass_defaults() -> None:
    # A scenario that sets nothing else is the Scenario built in code with its defaults.
    robot = RobotSpec("a", start=Pose2D(1.0, 2.0, 0.5))
    assert parse() == scenario.Scenario(Path("/w/m.yaml"), (robot,))
    assert parse(robots=[{}, {}]).robots[1].name == "robot_1"


@pytest.mark.parametrize(
    "start, expected",
    [
        ({"x": 1, "y": 2}, Pose2D(1.0, 2.0, 0.0)),
        ([3, 4], Pose2D(3.0, 4.0, 0.0)),
        ("random", None),
        (None, None),
    ],
)
def test_start_forms(start: object, expected: Pose2D | None) -> None:
    s = parse(robots=[{"name": "a", "start": start}])
    assert s.robots[0].start == expected


def test_half_circle_angles_reach_both_edges() -> None:
    a = LidarConfig(beams=5, fov_deg=180).angles()
    assert np.allclose(a, [-math.pi / 2, -math.pi / 4, 0, math.pi / 4, math.pi / 2])


def test_full_circle_angles_do_not_repeat_the_first_beam() -> None:
    lid = LidarConfig(beams=360, fov_deg=360)
    a = lid.angles()
    assert a[0] == -math.pi and math.isclose(a[-1] + lid.angle_increment, math.pi)
    assert np.allclose(np.diff(a), 2 * math.pi / 360)


@pytest.mark.parametrize(
    "changes, words",
    [
        ({"dt": 0}, ["dt", ">= 0.0001"]),
        ({"dt": -0.1}, ["dt"]),
        ({"duration": -1}, ["duration"]),
        ({"lidar": {"max_range": -2}}, ["lidar.max_range"]),
        ({"lidar": {"beems": 10}}, ["lidar.beems", "did you mean 'beams'"]),
        ({"lidar": {"fov_deg": 400}}, ["lidar.fov_deg", "<= 360"]),
        ({"odometry": {"translation_std": -1}}, ["odometry.translation_std"]),
        ({"robotz": []}, ["robotz", "did you mean 'robots'"]),
        ({"robots": []}, ["robots", "non-empty"]),
        ({"robots": [{"name": "a", "sise": 1}]}, ["robots[0].sise", "did you mean 'size'"]),
        ({"robots": [{"name": "a", "start": [1, "x"]}]}, ["robots[0].start"]),
        ({"robots": [{"name": "a", "start": {"x": 1}}]}, ["robots[0].start.y"]),
        ({"robots": [{"name": "a"}, {"name": "a"}]}, ["used twice"]),
        ({"detectors": ["zed"]}, ["detectors", "zed"]),
        ({"controller": {"type": "wander", "parms": {}}}, ["controller.parms"]),
        ({"seed": 1.5}, ["seed", "integer"]),
        ({"unknown_is_free": "yes"}, ["unknown_is_free", "true or false"]),
        ({"duration": 0.05}, ["shorter than one time step"]),
    ],
)
def test_bad_values_name_the_key(changes: dict[str, object], words: list[str]) -> None:
    with pytest.raises(ScenarioError) as err:
        parse(**changes)
    for word in words:
        assert word in str(err.value)


def test_missing_map_key() -> None:
    with pytest.raises(ScenarioError, match="map: is required"):
        scenario.parse({"robots": [{"name": "a"}]}, base=Path("."))


def test_detectors_subset() -> None:
    s = parse(robots=[{"name": "a"}, {"name": "b"}], detectors=["b"])
    assert [r.detector for r in s.robots] == [False, True]


def test_overrides_are_checked() -> None:
    s = parse().with_overrides(duration=5.0, seed=3, scans_every=2)
    assert (s.duration, s.seed, s.scans_every) == (5.0, 3, 2)
    with pytest.raises(ScenarioError, match="duration"):
        parse().with_overrides(duration=0.0)
    with pytest.raises(ScenarioError, match="scans_every"):
        parse().with_overrides(scans_every=0)
    with pytest.raises(ScenarioError, match="at least one time step"):
        parse().with_overrides(duration=0.01)
    with pytest.raises(ScenarioError, match="seed"):
        parse().with_overrides(seed=-1)
    assert parse().with_overrides(unknown_is_free=True).unknown_is_free


def test_load_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not found"):
        scenario.load(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: [unclosed\n")
    with pytest.raises(ScenarioError, match=r"bad\.yaml: not valid YAML at line"):
        scenario.load(bad)
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n- 2\n")
    with pytest.raises(ScenarioError, match="must be a mapping"):
        scenario.load(listy)


#: Sweep specifications shipped beside the scenarios (tests/core/sweep reads them).
SWEEP_SPECS = {"sweep_smoke.yaml", "sweep_fig3.yaml", "sweep_collab.yaml", "sweep_battle.yaml"}


@pytest.mark.parametrize(
    "path", [p for p in sorted(Path("scenarios").glob("*.yaml")) if p.name not in SWEEP_SPECS]
)
def test_shipped_scenarios_load_and_point_at_bundled_maps(path: Path) -> None:
    s = scenario.load(path)
    shared = Path("../shared/maps").resolve()
    if s.map_path.resolve().parent == shared and not s.map_path.exists():
        pytest.skip(f"{s.map_path} not present (the real maps live in ../shared)")
    assert s.map_path.exists()
    assert s.map_path.resolve().parent in (Path("maps").resolve(), shared)
    assert len({r.name for r in s.robots}) == len(s.robots) >= 2
