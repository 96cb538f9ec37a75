"""CLI tests of ``collabslam merge``: outputs reopened, exit codes, contract, bad input."""

from __future__ import annotations

import inspect
import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from collabslam.cli import merge as merge_cmd
from collabslam.cli.app import app
from collabslam.geometry import Pose2D, compose, invert, relative
from collabslam.io import hints, mapio
from collabslam.merge import evaluation as ev
from collabslam.merge.methods import MergeMethod
from collabslam.merge.types import SearchConfig, Thresholds
from tests.helpers.maps import OFFICE, partial_view

runner = CliRunner()
TRUE = Pose2D(3.0, -1.0, math.radians(30.0))


@pytest.fixture(scope="module")
def maps(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """robot_0.yaml, robot_1.yaml (overlapping, T_01 = TRUE) and far.yaml (no overlap)."""
    world = mapio.read(OFFICE)
    d = tmp_path_factory.mktemp("maps")
    mapio.write(d / "robot_0.yaml", partial_view(world, Pose2D(), (-1.0, 12.5), 0.05))
    mapio.write(d / "robot_1.yaml", partial_view(world, TRUE, (7.0, 21.0), 0.05))
    mapio.write(d / "far.yaml", partial_view(world, Pose2D(1.0, 1.0, 2.0), (14.0, 21.0), 0.05))
    return d / "robot_0.yaml", d / "robot_1.yaml", d / "far.yaml"


def test_defaults_match_core() -> None:
    params = inspect.signature(merge_cmd.merge).parameters
    thr, cfg = Thresholds(), SearchConfig()
    assert params["min_acceptance"].default == thr.min_acceptance
    assert params["min_overlap"].default == thr.min_overlap
    assert params["hypotheses"].default == cfg.hypotheses
    assert params["epsilon"].default == cfg.epsilon_deg
    assert params["theta_res"].default == cfg.theta_res_deg
    assert params["method"].default is MergeMethod.HOUGH


def test_method_choices_are_core_s() -> None:
    res = runner.invoke(app, ["merge", "--help"])
    assert res.exit_code == 0
    for m in MergeMethod:
        assert m.value in res.stdout


def test_confident_merge_writes_map_overlay_and_json(
    maps: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    a, b, _ = maps
    out, png = tmp_path / "merged.yaml", tmp_path / "overlay.png"
    res = runner.invoke(
        app, ["merge", str(a), str(b), "-o", str(out), "--overlay", str(png), "--json"]
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert {"transform", "acceptance", "confident", "hypotheses", "time_s"} <= set(doc)
    assert doc["confident"] is True
    assert {"x", "y", "theta", "acceptance"} <= set(doc["hypotheses"][0])
    found = Pose2D.from_json(doc["transform"])
    assert ev.rms_error(mapio.read(b), found, TRUE) < 1.5
    merged = mapio.read(out)
    assert merged.resolution == 0.05 and merged.width > mapio.read(a).width
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_table_output(maps: tuple[Path, Path, Path]) -> None:
    a, b, _ = maps
    res = runner.invoke(app, ["merge", str(a), str(b)])
    assert res.exit_code == 0, res.output
    assert "confident" in res.stdout and "robot_1" in res.stdout


def test_not_confident_exits_3_and_writes_no_map(
    maps: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    a, _, far = maps
    out = tmp_path / "merged.yaml"
    res = runner.invoke(app, ["merge", str(a), str(far), "-o", str(out), "--json"])
    assert res.exit_code == 3, res.output
    doc = json.loads(res.stdout)
    assert doc["confident"] is False and doc["hypotheses"]
    assert not out.exists() and not out.with_suffix(".pgm").exists()


def test_hints_and_names(maps: tuple[Path, Path, Path], tmp_path: Path) -> None:
    a, b, _ = maps
    a_pose, b_pose = Pose2D(9.0, 6.0, 0.0), Pose2D(10.5, 6.5, 3.0)  # in a's frame
    b_own = compose(invert(TRUE), b_pose)
    rel_ab, rel_ba = relative(a_pose, b_pose), relative(b_pose, a_pose)
    dets = [
        hints.Detection(
            5.0,
            "left",
            "right",
            math.hypot(rel_ab.x, rel_ab.y),
            math.atan2(rel_ab.y, rel_ab.x),
            a_pose,
        ),
        hints.Detection(
            5.1,
            "right",
            "left",
            math.hypot(rel_ba.x, rel_ba.y),
            math.atan2(rel_ba.y, rel_ba.x),
            b_own,
        ),
        hints.Detection(6.0, "left", "robot_9", 1.0, 0.0, a_pose),
    ]
    path = tmp_path / "hints.json"
    path.write_text(json.dumps(hints.hints_json(dets)))
    res = runner.invoke(
        app, ["merge", str(a), str(b), "--hints", str(path), "--names", "left,right", "--json"]
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert any(h["source"] == "hint" for h in doc["hypotheses"])
    assert any("robot_9" in w for w in doc["warnings"])
    # default names are the file stems, which this file does not mention
    res = runner.invoke(app, ["merge", str(a), str(b), "--hints", str(path)])
    assert res.exit_code == 1 and "names two of the maps" in res.stderr


def test_thresholds_options_reach_the_decision(maps: tuple[Path, Path, Path]) -> None:
    a, b, _ = maps
    res = runner.invoke(app, ["merge", str(a), str(b), "--min-overlap", "10000000", "--json"])
    assert res.exit_code == 3, res.output
    assert any("< 10000000 cells" in r for r in json.loads(res.stdout)["pairs"][0]["reasons"])


def test_bad_search_option_is_one_line(maps: tuple[Path, Path, Path]) -> None:
    a, b, _ = maps
    res = runner.invoke(app, ["merge", str(a), str(b), "--hypotheses", "0"])
    assert res.exit_code == 2  # outside the option's own range: a usage error
    assert "--hypotheses" in res.stderr and "must be >= 1, got 0" in res.stderr


@pytest.mark.parametrize("args", [["--method", "magic"], ["--names", "x"]])
def test_usage_errors(maps: tuple[Path, Path, Path], args: list[str]) -> None:
    a, b, _ = maps
    res = runner.invoke(app, ["merge", str(a), str(b), *args])
    assert res.exit_code == 2


def test_bad_map_is_one_line(maps: tuple[Path, Path, Path], tmp_path: Path) -> None:
    a, _, _ = maps
    res = runner.invoke(app, ["merge", str(a), str(tmp_path / "missing.yaml")])
    assert res.exit_code == 1
    assert res.stderr.count("\n") == 1 and "missing.yaml" in res.stderr
    res = runner.invoke(app, ["merge", str(a)])
    assert res.exit_code == 2


def test_the_same_map_twice_is_the_identity(maps: tuple[Path, Path, Path]) -> None:
    a, _, _ = maps
    res = runner.invoke(app, ["merge", str(a), str(a), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["names"] == ["robot_0", "robot_0_2"]
    t = Pose2D.from_json(doc["transform"])
    assert abs(t.x) < 0.05 and abs(t.y) < 0.05 and abs(t.theta) < 0.01
