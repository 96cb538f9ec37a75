"""``collabslam slam``: a short slice of the real bag, synthetic bags for the error cases."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app
from collabslam.io import mapio
from tests.conftest import SHARED_BAGS
from tests.helpers.bags import BagSpec, write_bag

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
