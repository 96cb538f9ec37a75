from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.nav import astar
from collabslam.nav.costmap import CostmapConfig, body_fits, build
from tests.helpers.images import read_image

runner = CliRunner()


def two_rooms(tmp_path: Path) -> Path:
    """6 x 3 m, a wall at x = 3 m with a 0.8 m door near the top; unknown beyond x = 3 m."""
    data = np.zeros((60, 120), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[:, 60] = 100
    data[40:56, 60] = 0
    data[1:-1, 80:119] = -1
    path = tmp_path / "rooms.yaml"
    mapio.write(path, OccupancyGrid(data, 0.05, Pose2D(-1.0, -1.0, 0.0)))
    return path


def test_plan_json_path_is_free_and_shortest(tmp_path: Path) -> None:
    m = two_rooms(tmp_path)
    args = [
        "plan",
        str(m),
        "--start",
        "0.0,0.0",
        "--goal",
        "2.5,0.0",
        "--json",
        "--inflation-radius",
        "0",
        "--png",
        str(tmp_path / "p.png"),
    ]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout)
    assert set(doc) >= {"path", "length_m", "cost", "goal", "time_s"}
    pts = np.array(doc["path"])
    assert np.allclose(pts[0], [0.025, 0.025], atol=0.03) and doc["goal"] == pytest.approx(
        [2.525, 0.025], abs=0.03
    )
    grid = mapio.read(m)
    cells = grid.world_to_cell(pts)
    assert all(body_fits(grid, (int(r), int(c)), 0.225) for r, c in cells[::5])
    assert pts[:, 1].max() > 1.0  # went up through the door
    cm = build(grid, CostmapConfig(inflation_radius_m=0.0))
    field = astar.distance_field(cm.cost, tuple(cells[0]))
    assert doc["length_m"] <= 1.1 * field[tuple(cells[-1])] * 0.05
    from collabslam.render import figures
    from collabslam.render.draw import PixelFrame

    img = read_image(tmp_path / "p.png")[:, :, ::-1]
    k = figures.plan_scale(grid)  # the map scaled up by whole pixels per cell
    assert img.shape == (60 * k, 120 * k, 3)
    frame = PixelFrame.of_grid(grid, k)
    (sc, sr), (gc, gr) = frame.pixel_of(np.array([doc["path"][0], doc["goal"]]))
    assert tuple(img[sr, sc]) == figures.START_COLOUR and tuple(img[gr, gc]) == figures.GOAL_COLOUR


def test_plan_text_output_and_smooth(tmp_path: Path) -> None:
    m = two_rooms(tmp_path)
    plain = runner.invoke(app, ["plan", str(m), "--start", "0,0", "--goal", "2.5,0"])
    smooth = runner.invoke(app, ["plan", str(m), "--start", "0,0", "--goal", "2.5,0", "--smooth"])
    assert plain.exit_code == 0 and smooth.exit_code == 0
    n_plain = len(plain.stdout.strip().splitlines())
    n_smooth = len(smooth.stdout.strip().splitlines())
    assert 2 <= n_smooth < n_plain
    assert "length" in plain.stderr


def test_plan_frontier_and_unknown_policy(tmp_path: Path) -> None:
    m = two_rooms(tmp_path)
    result = runner.invoke(app, ["plan", str(m), "--start", "0,0", "--frontier", "--json"])
    assert result.exit_code == 0, result.output
    goal = json.loads(result.stdout)["goal"]
    assert 2.0 < goal[0] < 3.0  # in front of the unknown part at x >= 3 m
    # through unknown: blocked by default, allowed with --allow-unknown
    into = ["plan", str(m), "--start", "0,0", "--goal", "4.6,0.5"]
    assert runner.invoke(app, into).exit_code == 1
    assert runner.invoke(app, [*into, "--allow-unknown"]).exit_code == 0


def test_plan_exit_3_without_path_or_frontier(tmp_path: Path) -> None:
    m = two_rooms(tmp_path)
    wide = runner.invoke(
        app, ["plan", str(m), "--start", "0,0", "--goal", "2.5,0", "--robot-radius", "0.45"]
    )
    assert wide.exit_code == 3 and "no path" in wide.stderr
    data = np.zeros((40, 40), np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    closed = tmp_path / "closed.yaml"
    mapio.write(closed, OccupancyGrid(data, 0.05))
    result = runner.invoke(app, ["plan", str(closed), "--start", "1,1", "--frontier"])
    assert result.exit_code == 3 and "no reachable frontier" in result.stderr


def test_plan_bad_input_one_line(tmp_path: Path) -> None:
    m = two_rooms(tmp_path)
    outside = runner.invoke(app, ["plan", str(m), "--start", "50,0", "--goal", "1,1"])
    assert outside.exit_code == 1 and "outside the map" in outside.stderr
    assert len(outside.stderr.strip().splitlines()) == 1
    unknown = tmp_path / "unknown.yaml"
    mapio.write(unknown, OccupancyGrid(np.full((20, 20), -1, np.int8), 0.05))
    r = runner.invoke(app, ["plan", str(unknown), "--start", "0.5,0.5", "--goal", "0.2,0.2"])
    assert r.exit_code == 1 and "no free cells" in r.stderr
    assert runner.invoke(app, ["plan", str(m), "--start", "0,0"]).exit_code == 2
    assert runner.invoke(app, ["plan", str(m), "--start", "0;0", "--goal", "1,1"]).exit_code == 2
    missing = runner.invoke(
        app,
        [
            "plan",
            str(tmp_path / "nope.yaml"),
            "--start",
            "0,0",
            "--goal",
            "1,1",
            "--png",
            str(tmp_path / "x.png"),
        ],
    )
    assert missing.exit_code == 1 and not (tmp_path / "x.png").exists()
    negative = runner.invoke(
        app, ["plan", str(m), "--start", "0,0", "--goal", "1,1", "--robot-radius", "-0.1"]
    )
    assert negative.exit_code == 2  # outside the option's own range: a usage error
    assert "--robot-radius" in negative.stderr and "must be >= 0, got -0.1" in negative.stderr
