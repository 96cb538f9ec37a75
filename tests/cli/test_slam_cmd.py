"""``collabslam slam``: a short slice of the real bag, synthetic bags for the error cases."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app
from collabslam.io import mapio
from collabslam.io.scans import read_tum
from tests.conftest import SHARED_BAGS
from tests.helpers.bags import BagSpec, write_bag
from tests.helpers.rays import box_ranges

runner = CliRunner()


def real_bag() -> Path:
    bag = SHARED_BAGS / "seed_lgfloor2.bag"
    if not bag.exists():
        pytest.skip(f"{bag} not present (the real bag lives in ../shared, see README)")
    return bag


def test_slam_builds_a_map_from_the_real_bag(tmp_path: Path) -> None:
    out = tmp_path / "lg.yaml"
    res = runner.invoke(app, ["slam", str(real_bag()), "-o", str(out), "--max-scans", "150",
                              "--json", "-q"])  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["scans"] == 150 and summary["topic"] == "/base_scan"
    fused = summary["matching"]["updates"] - summary["matching"]["coasted"]
    assert summary["matching"]["matched"] == fused - 1 >= 3  # the robot drives off
    grid = mapio.read(out)
    assert grid.resolution == pytest.approx(0.05)
    assert grid.occupied.sum() > 200 and grid.free.sum() > 5000
    assert summary["size_cells"] == [grid.width, grid.height]


def test_no_matching_and_resolution_options(tmp_path: Path) -> None:
    out = tmp_path / "odo.yaml"
    res = runner.invoke(app, ["slam", str(real_bag()), "-o", str(out), "--max-scans", "20",
                              "--no-matching", "--resolution", "0.1", "--json", "-q"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["matching"]["matched"] == 0
    assert mapio.read(out).resolution == pytest.approx(0.1)


def test_probabilities_are_written_next_to_the_map(tmp_path: Path) -> None:
    out, probs = tmp_path / "m.yaml", tmp_path / "m_prob.yaml"
    args = ["slam", str(real_bag()), "-o", str(out), "--max-scans", "80", "-q"]
    res = runner.invoke(app, [*args, "--probabilities", str(probs)])
    assert res.exit_code == 0, res.output
    grid, scaled = mapio.read(out), mapio.read(probs)
    assert scaled.shape == grid.shape
    assert grid.unknown[scaled.data == -1].all()  # never observed: unknown in both
    # free: log odds < -0.5, p < 0.378, which scale mode reads as at most 40
    assert (scaled.data[grid.free] <= 40).all() and (scaled.data[grid.free] >= 0).all()
    assert (scaled.data[grid.occupied] == 100).all()
    res = runner.invoke(app, [*args, "--probabilities", str(probs)])
    assert res.exit_code == 1 and "exists" in res.stderr


def test_existing_output_is_refused_without_overwrite(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(), ros1=True)
    out = tmp_path / "m.yaml"
    assert runner.invoke(app, ["slam", str(bag), "-o", str(out), "-q"]).exit_code == 0
    before = out.read_bytes()
    res = runner.invoke(app, ["slam", str(bag), "-o", str(out), "-q"])
    assert res.exit_code == 1 and "--overwrite" in res.stderr
    assert out.read_bytes() == before
    assert (
        runner.invoke(app, ["slam", str(bag), "-o", str(out), "-q", "--overwrite"]).exit_code == 0
    )


@pytest.mark.parametrize(
    ("spec", "args", "message"),
    [
        (BagSpec(scan_topics=()), [], "no sensor_msgs/LaserScan topic"),
        (BagSpec(odom_frame="world"), [], "no transform odom -> base_link"),
        (BagSpec(), ["--base-frame", "base_footprint"], "no transform odom -> base_footprint"),
        (BagSpec(), ["--scan-topic", "/other"], "no LaserScan topic '/other'"),
        (BagSpec(angle_increment=0.0), [], "angle_increment 0.0"),
    ],
)
def test_bad_bags_give_one_line_and_no_output(
    tmp_path: Path, spec: BagSpec, args: list[str], message: str
) -> None:
    bag = write_bag(tmp_path, spec, ros1=False)
    out = tmp_path / "m.yaml"
    res = runner.invoke(app, ["slam", str(bag), "-o", str(out), *args])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(bag) in lines[0]
    assert not out.exists() and not out.with_suffix(".pgm").exists()


def test_scans_of_nan_and_inf_give_a_map_without_walls(tmp_path: Path) -> None:
    nan, inf = float("nan"), float("inf")
    spec = BagSpec(ranges=[nan, inf, -inf, 0.0, nan, inf, 9.0, nan, inf])
    bag = write_bag(tmp_path, spec, ros1=False)
    out = tmp_path / "m.yaml"
    res = runner.invoke(app, ["slam", str(bag), "-o", str(out), "--json", "-q"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["invalid_beams"] == 3 * 5
    grid = mapio.read(out)
    assert not grid.occupied.any() and grid.free.any()  # no-return beams still clear space


def test_output_must_be_yaml(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(), ros1=True)
    res = runner.invoke(app, ["slam", str(bag), "-o", str(tmp_path / "m.pgm")])
    assert res.exit_code == 1 and ".yaml" in res.stderr


def room_log(path: Path, n: int = 40) -> Path:
    """A CARMEN FLASER log: a robot driving 0.1 m a scan down an 8 m x 4 m room."""
    angles = -math.pi / 2 + math.pi / 180 * np.arange(180)
    lines = ["PARAM robot_frontlaser_offset 0.0 host 0\n"]
    for i in range(n):
        x = 1.0 + 0.1 * i
        r = " ".join(f"{v:.3f}" for v in box_ranges(x, 0.0, angles, (0.0, -2.0, 8.0, 2.0)))
        lines.append(f"FLASER 180 {r} {x} 0 0 {x} 0 0 {i * 0.5} host {i * 0.5}\n")
    path.write_text("".join(lines))
    return path


def test_a_carmen_log_gives_a_map_and_a_tum_trajectory(tmp_path: Path) -> None:
    log = room_log(tmp_path / "room.log")
    out, traj = tmp_path / "m.yaml", tmp_path / "t.tum"
    args = ["slam", str(log), "-o", str(out), "--trajectory", str(traj), "--json", "-q"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["topic"] == "FLASER" and summary["scans"] == 40
    assert summary["trajectory"] == str(traj)
    stamps, poses = read_tum(traj)
    assert stamps == pytest.approx(0.5 * np.arange(40))
    assert poses[-1] == pytest.approx([3.9, 0.0, 0.0], abs=0.05)
    assert mapio.read(out).occupied.sum() > 100
    # --trajectory to an existing file is refused without --overwrite (nothing written)
    out.unlink()
    out.with_suffix(".pgm").unlink()
    res = runner.invoke(app, args)
    assert res.exit_code == 1 and "t.tum: exists (pass --overwrite" in res.stderr
    assert not out.exists()
    assert runner.invoke(app, [*args, "--overwrite"]).exit_code == 0


def test_seeded_odometry_noise_and_max_range(tmp_path: Path) -> None:
    log = room_log(tmp_path / "room.log")

    def run(*extra: str) -> dict[str, Any]:
        out = tmp_path / "m.yaml"
        res = runner.invoke(app, ["slam", str(log), "-o", str(out), "--overwrite", "--json",
                                  "-q", "--no-matching", *extra])  # fmt: skip
        assert res.exit_code == 0, res.output
        return cast(dict[str, Any], json.loads(res.stdout))

    clean = run()["final_pose"]
    a = run("--odom-noise", "0.1,0.1", "--seed", "3")["final_pose"]
    assert a == run("--odom-noise", "0.1,0.1", "--seed", "3")["final_pose"]
    assert a != run("--odom-noise", "0.1,0.1", "--seed", "4")["final_pose"]
    assert a != clean and clean["x"] == pytest.approx(3.9)
    assert run("--max-range", "3")["max_range_m"] == 3.0
    res = runner.invoke(app, ["slam", str(log), "-o", str(tmp_path / "m.yaml"),
                              "--odom-noise", "0.1"])  # fmt: skip
    assert res.exit_code == 2 and "a,b" in res.stderr


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("FLASER 3 1 2 oops 0 0 0 0 0 0 1 h 1\n", "line 1 (FLASER): 'oops' is not a number"),
        ("ODOM 0 0 0 0 0 0 1 h 1\n", "no FLASER or ROBOTLASER1 or RAWLASER1 laser records"),
    ],
)
def test_bad_carmen_logs_give_one_line(tmp_path: Path, text: str, message: str) -> None:
    log = tmp_path / "bad.log"
    log.write_text(text)
    out = tmp_path / "m.yaml"
    res = runner.invoke(app, ["slam", str(log), "-o", str(out)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(log) in lines[0]
    assert not out.exists()
