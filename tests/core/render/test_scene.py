"""Frames of a run and of laser records: robots where the log puts them, maps that grow,
coverage, detections and merge events while they last."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import RenderError
from collabslam.geometry import Pose2D
from collabslam.io.bag import BagScan, BagScans
from collabslam.render import draw
from collabslam.render.run import read_run
from collabslam.render.scene import (
    MapMode,
    Overlay,
    RenderOptions,
    RunScene,
    ScanScene,
    clear_range,
    frame_times,
)
from collabslam.render.sources import Trajectory
from tests.helpers import runs

SMALL = RenderOptions(width=640, height=360, trail_s=math.inf)


def has_colour(img: np.ndarray, colour: tuple, tol: int = 30) -> bool:
    """Some pixel within ``tol`` of ``colour`` (a blended banner is not exactly it)."""
    return bool(np.any(np.all(np.abs(img.astype(int) - colour) < tol, axis=2)))


def colour_at(img: np.ndarray, scene: RunScene | ScanScene, xy: tuple[float, float]) -> tuple:
    col, row = scene.layout.view.pixel_of(np.array([xy]))[0]
    return tuple(int(v) for v in img[row, col])


def test_robots_at_their_true_poses_in_their_colours(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=2.0))
    scene = RunScene(run, SMALL)
    img = scene.frame(1.0)
    assert img.shape == (360, 640, 3)
    for name, colour in zip(run.names, scene.colours, strict=True):
        x, y, th = runs.true_pose(name, 1.0)
        # a point beside the heading wedge, inside the disc
        side = (x - 0.15 * math.sin(th) * 1.2, y + 0.15 * math.cos(th) * 1.2)
        assert colour_at(img, scene, side) == colour
    assert scene.colours[0] == draw.NAMED_COLOURS["blue"]  # team names are colours
    assert scene.colours[1] == draw.NAMED_COLOURS["red"]


def test_maps_grow_and_coverage_rises(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=4.0))
    scene = RunScene(run, SMALL)
    covers: list[float] = []
    for t in (0.0, 1.0, 2.0, 4.0):
        scene.frame(t)
        assert scene._coverage is not None
        covers.append(scene._coverage)
    assert covers == sorted(covers) and covers[0] > 0.3 and covers[-1] > 0.95
    assert scene.mode is MapMode.ROBOTS and scene.rebuilt
    # going back in time starts over and gives the same picture
    again = scene.frame(1.0)
    fresh = RunScene(run, SMALL).frame(1.0)
    assert np.array_equal(again, fresh)


def test_walls_of_a_robots_map_are_drawn_in_its_colour(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=1.0))
    scene = RunScene(run, RenderOptions(width=1280, height=720, trail_s=0))
    img = scene.frame(1.0)
    # robot a (bottom-left, 1 m from the bottom wall) sees the bottom wall under it
    wall = colour_at(img, scene, (1.5, -0.025))
    assert wall == draw.shade(scene.colours[0], 0.85)
    # the far top-right corner is out of everyone's range: the faint true wall shows
    assert colour_at(img, scene, (10.025, 6.025)) == draw.FAINT_WALL


def test_detection_line_lasts_its_hold(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=3.0))
    scene = RunScene(run, RenderOptions(width=640, height=360, trail_s=0, detection_hold_s=0.3))
    a, b = runs.true_pose("a", 1.5), runs.true_pose("b", 1.5)
    mid = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
    detector = scene.colours[1]  # b detects a (at 0.5, 1.5 and 2.5 s)
    assert colour_at(scene.frame(1.4), scene, mid) != detector
    assert colour_at(scene.frame(1.5), scene, mid) == detector
    assert colour_at(scene.frame(1.7), scene, mid) == detector  # drawn where it happened
    assert colour_at(scene.frame(1.9), scene, mid) != detector  # 0.3 s later: gone


def test_team_maps_merge_banner_and_omega(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=3.0, collab=True, merge_t=2.0))
    scene = RunScene(run, SMALL)
    assert scene.mode is MapMode.TEAMS
    before = scene.frame(1.9)
    assert set(scene.team_layers) == {"blue"} and scene.team_layers["blue"].raster.scans == 0
    during = scene.frame(2.5)
    team = scene.team_layers["blue"]
    assert team.raster.scans > 0
    assert not scene.robot_layers["a"].visible  # a's own map folded into the team's
    banner = during[: scene.layout.view.height // 8, : scene.layout.view_width]
    assert has_colour(banner, scene.team_colours["blue"])
    assert not has_colour(before[:40, : scene.layout.view_width], scene.team_colours["blue"])
    short = RunScene(run, RenderOptions(width=640, height=360, merge_flash_s=0.5))
    later = short.frame(2.6)  # the flash is over
    assert not has_colour(later[:40, : short.layout.view_width], short.team_colours["blue"])
    robots_only = RunScene(run, RenderOptions(width=640, height=360, maps=MapMode.ROBOTS))
    robots_only.frame(2.5)
    assert robots_only.team_layers == {}


def test_final_maps_when_no_scans_were_logged(tmp_path: Path) -> None:
    from collabslam.io import mapio

    runs.write_run(tmp_path, duration=1.0, scans=False)
    own = runs.room_grid()
    # a's final map in its own frame: the room moved by a's start (1, 1)
    mapio.write(tmp_path / "a.yaml", own.with_data(own.data))
    run = read_run(tmp_path / "log.jsonl")
    scene = RunScene(run, SMALL)
    assert not scene.rebuilt and set(scene.robot_layers) == {"a"}
    img = scene.frame(0.5)
    # the map's wall at own-frame (-1.025, 2) is drawn at world (-0.025, 3)
    assert colour_at(img, scene, (-0.025 + 1.0, 3.0)) != draw.FAINT_WALL
    assert scene._coverage is not None and scene._coverage > 0.5


def test_frame_times() -> None:
    assert frame_times(0.0, 60.0, fps=10, speed=1).size == 601
    assert frame_times(10.0, 20.0, fps=10, speed=4).tolist()[:3] == pytest.approx(
        [10.0, 10.4, 10.8]
    )
    assert frame_times(0.0, 0.0, fps=10, speed=1).tolist() == [0.0]
    with pytest.raises(RenderError):
        frame_times(5.0, 1.0, fps=10, speed=1)
    with pytest.raises(RenderError):
        RenderOptions(width=10, height=10)


def records(n: int = 30) -> BagScans:
    """A robot driving along x at 1 m/s in the synthetic room, a scan every 0.1 s."""
    angles = runs.angles()
    scans = []
    for k in range(n):
        t = 100.0 + 0.1 * k
        pose = (1.0 + 0.1 * k, 1.0, 0.0)
        scans.append(BagScan(t, Pose2D(*pose), runs.ranges_in_room(*pose), angles))
    return BagScans(Path("x.bag"), "/scan", "laser", Pose2D(), runs.MAX_RANGE, tuple(scans), 0, 0)


def test_scan_scene_draws_the_odometry_and_a_trajectory() -> None:
    rec = records()
    traj = Trajectory(np.array([100.0, 103.0]), np.array([[1.0, 2.0, 0.0], [4.0, 2.0, 0.0]]))
    scene = ScanScene(rec, SMALL, overlay=Overlay(trajectory=traj), name="x.bag")
    assert scene.t_end == pytest.approx(2.9)
    img = scene.frame(2.9)
    x, y, _ = (1.0 + 2.9, 1.0, 0.0)
    assert colour_at(img, scene, (x, y + 0.15)) == draw.PALETTE[0]  # the odometry robot
    assert colour_at(img, scene, (2.0, 1.0)) == draw.PALETTE[0]  # its trail

    def slam_line_at(img: np.ndarray, x: float) -> bool:
        col, row = scene.layout.view.pixel_of(np.array([[x, 2.0]]))[0]
        return has_colour(img[row - 1 : row + 2, col : col + 1], draw.PALETTE[1])

    assert slam_line_at(img, 2.5)  # the trajectory, as far as its pose at 2.9 s (3.9 m)
    early = scene.frame(1.0)
    assert slam_line_at(early, 1.5) and not slam_line_at(early, 3.0)
    assert scene.raster.scans == 11 and scene.raster.occupied.any()  # restarted for 1.0 s
    assert clear_range(rec) <= runs.MAX_RANGE


def _count(img: np.ndarray, colour: tuple[int, int, int], view_width: int) -> int:
    """Pixels of ``colour`` in the map view (left of the legend panel, whose key has the
    same colours)."""
    view = img[:, :view_width]
    return int(np.count_nonzero(np.all(view == np.array(colour, np.uint8), axis=2)))


def test_battle_shots_and_health_bars_are_drawn(tmp_path: Path) -> None:
    import dataclasses

    from collabslam.render import scene as scenes

    run = read_run(runs.write_run(tmp_path, duration=3.0, collab=True, merge_t=2.0))
    (shot,) = run.shots
    plain = dataclasses.replace(run, shots=(), health=())
    vw = RunScene(run, SMALL).layout.view_width
    at_shot = RunScene(run, SMALL).frame(shot.t)
    without = RunScene(plain, SMALL).frame(shot.t)
    # the hit's red ring on the target, and the health bars (green: b at 75 of 100, a full)
    assert _count(at_shot, scenes.SHOT_HIT, vw) > _count(without, scenes.SHOT_HIT, vw) + 20
    assert _count(at_shot, scenes.HEALTH_OK, vw) > _count(without, scenes.HEALTH_OK, vw) + 20
    # the shot line is gone once shot_hold_s has passed; the bars stay
    later = RunScene(run, SMALL).frame(shot.t + 0.8)
    later_plain = RunScene(plain, SMALL).frame(shot.t + 0.8)
    assert _count(later, scenes.SHOT_HIT, vw) <= _count(later_plain, scenes.SHOT_HIT, vw)
    assert _count(later, scenes.HEALTH_OK, vw) > _count(later_plain, scenes.HEALTH_OK, vw) + 20


def test_an_eliminated_robot_gets_a_cross_not_a_bar(tmp_path: Path) -> None:
    import dataclasses

    from collabslam.render import scene as scenes
    from collabslam.render.run import HealthEvent

    run = read_run(runs.write_run(tmp_path, duration=3.0, collab=True, merge_t=2.0))
    out = dataclasses.replace(
        run,
        health=(
            HealthEvent(0.0, "a", 100.0, False),
            HealthEvent(0.0, "b", 100.0, False),
            HealthEvent(1.0, "b", 0.0, True),
        ),  # fmt: skip
    )
    before, after = RunScene(out, SMALL).frame(0.5), RunScene(out, SMALL).frame(1.5)
    vw = RunScene(out, SMALL).layout.view_width
    # one bar fewer after b is out
    assert _count(after, scenes.HEALTH_OK, vw) < _count(before, scenes.HEALTH_OK, vw)
    assert out.health_at("b", 1.5) == HealthEvent(1.0, "b", 0.0, True)
