"""Issue 10's cases, command by command: every bad input and every failed write is one line
and a non-zero exit, no half-written or stale outputs, option values out of range are usage
errors (exit 2), scenario files cannot run import paths unless allowed.

Unwritable outputs point into a path under a regular file (``blocker/out.yaml``), which
fails for root too, so these tests run the same in any container.
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from collabslam.cli.app import app
from collabslam.io import log as runlog
from collabslam.io import mapio
from tests.helpers import runs
from tests.helpers.bags import BagSpec, write_bag
from tests.helpers.fuzz import png_claiming
from tests.helpers.maps import OFFICE

runner = CliRunner()


def one_line_error(res: Result, code: int = 1, *words: str) -> str:
    """The single stderr line of a failed command (no traceback), checked for ``words``."""
    assert res.exit_code == code, (res.exit_code, res.output)
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    if code == 1:
        assert lines[0].startswith("collabslam: error: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.is_file())


@pytest.fixture
def blocker(tmp_path: Path) -> Path:
    """A regular file: any output path under it cannot be created, even by root."""
    b = tmp_path / "blocker"
    b.write_text("not a folder")
    return b


def scenario(tmp_path: Path, extra: str = "", *, slam: bool = False, robots: int = 1) -> Path:
    text = (
        f"map: {OFFICE.resolve()}\nduration: 0.5\nseed: 1\n"
        "robots:\n"
        + "".join(f"  - {{name: r{i}, start: [{2.5 + 3 * i}, 7.1, 0.0]}}\n" for i in range(robots))
        + "lidar: {beams: 60}\n"
        + f"slam: {{enabled: {str(slam).lower()}}}\n"
        + extra
    )
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return runs.write_run(tmp_path_factory.mktemp("run"), duration=2.0)


# --------------------------------------------------------------------------------------
# 1. failed writes are one line, and nothing is left
# --------------------------------------------------------------------------------------
def test_every_writing_command_refuses_an_unwritable_output_in_one_line(
    tmp_path: Path, blocker: Path, run_log: Path
) -> None:
    bag = write_bag(tmp_path, BagSpec(), ros1=True)
    bad = blocker / "out"
    cases = [
        ["plan", str(OFFICE), "--start", "2.5,7.1", "--goal", "4,7.1", "--png", f"{bad}.png"],
        ["merge", str(OFFICE), str(OFFICE), "-o", f"{bad}.yaml"],
        ["merge", str(OFFICE), str(OFFICE), "--overlay", f"{bad}.png"],
        ["detect", str(run_log), "-o", f"{bad}.json"],
        ["slam", str(bag), "-o", f"{bad}.yaml", "-q"],
        ["slam", str(bag), "-o", str(tmp_path / "ok.yaml"), "--probabilities", f"{bad}.yaml"],
        ["simulate", str(scenario(tmp_path)), "-o", str(bad)],
    ]
    for args in cases:
        before = files(tmp_path)
        one_line_error(runner.invoke(app, args), 1, str(blocker), "not a folder")
        assert files(tmp_path) == before, args  # nothing written, not even the good half


def test_an_output_that_is_a_directory_is_refused(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").mkdir()
    res = runner.invoke(app, ["merge", str(OFFICE), str(OFFICE), "-o", str(tmp_path / "m.yaml")])
    one_line_error(res, 1, "is a directory")


def test_a_full_disk_leaves_a_valid_log_and_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real_write = os.write

    def write(fd: int, data: bytes | memoryview) -> int:
        if b'"t":0.3,' in bytes(data):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)
    out = tmp_path / "run"
    res = runner.invoke(app, ["simulate", str(scenario(tmp_path)), "-o", str(out), "-q"])
    one_line_error(res, 1, "log.jsonl", "No space left on device")
    records = list(runlog.read_records(out / "log.jsonl"))  # every line complete
    assert [r["t"] for r in records if r["type"] == "tick"] == [0.0, 0.1, 0.2]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and "No space left" in metrics["error"]


# --------------------------------------------------------------------------------------
# 2. partial and stale outputs
# --------------------------------------------------------------------------------------
def test_merge_refuses_before_work_so_no_map_is_left_without_its_overlay(tmp_path: Path) -> None:
    (tmp_path / "o.png").write_bytes(b"old")
    res = runner.invoke(app, ["merge", str(OFFICE), str(OFFICE), "-o", str(tmp_path / "m.yaml"),
                              "--overlay", str(tmp_path / "o.png")])  # fmt: skip
    one_line_error(res, 1, "o.png: exists", "--overwrite")
    assert files(tmp_path) == ["o.png"]
    res = runner.invoke(app, ["merge", str(OFFICE), str(OFFICE), "-o", str(tmp_path / "m.yaml"),
                              "--overlay", str(tmp_path / "o.png"), "--overwrite"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert files(tmp_path) == ["m.pgm", "m.yaml", "o.png"]
    assert (tmp_path / "o.png").read_bytes()[:4] == b"\x89PNG"


def test_slam_probabilities_and_map_are_written_together(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(), ros1=True)
    (tmp_path / "p.png").write_bytes(b"old")
    args = ["slam", str(bag), "-o", str(tmp_path / "m.yaml"), "--probabilities",
            str(tmp_path / "p.yaml"), "-q"]  # fmt: skip
    one_line_error(runner.invoke(app, args), 1, "p.png: exists")
    assert not (tmp_path / "m.yaml").exists() and not (tmp_path / "m.pgm").exists()
    assert runner.invoke(app, [*args, "--overwrite"]).exit_code == 0
    assert {"m.yaml", "m.pgm", "p.yaml", "p.png"} <= set(files(tmp_path))


def test_plan_png_is_refused_when_it_exists_and_replaced_with_overwrite(tmp_path: Path) -> None:
    png = tmp_path / "plan.png"
    png.write_bytes(b"old")
    args = ["plan", str(OFFICE), "--start", "2.5,7.1", "--goal", "4,7.1", "--png", str(png)]
    one_line_error(runner.invoke(app, args), 1, "plan.png: exists", "--overwrite")
    assert png.read_bytes() == b"old"
    assert runner.invoke(app, [*args, "--overwrite"]).exit_code == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_simulate_overwrite_removes_the_earlier_runs_robot_maps(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (tmp_path / "a").mkdir()
    with_slam = scenario(tmp_path / "a", slam=True)
    assert runner.invoke(app, ["simulate", str(with_slam), "-o", str(out), "-q"]).exit_code == 0
    assert (out / "r0.yaml").exists() and (out / "r0.pgm").exists()
    (tmp_path / "b").mkdir()
    no_slam = scenario(tmp_path / "b", slam=False)
    res = runner.invoke(app, ["simulate", str(no_slam), "-o", str(out), "-q", "--overwrite"])
    assert res.exit_code == 0, res.output
    assert files(out) == ["detections.json", "log.jsonl", "metrics.json"]


def test_a_header_that_cannot_be_written_leaves_no_log(tmp_path: Path) -> None:
    with (
        pytest.raises(ValueError, match="JSON compliant"),
        runlog.LogWriter(tmp_path / "log.jsonl", {"x": float("nan")}),
    ):
        pass
    assert files(tmp_path) == []


# --------------------------------------------------------------------------------------
# 3./4. loader crashes and values that crashed later
# --------------------------------------------------------------------------------------
MAP_YAML = "image: m.pgm\nresolution: {res}\norigin: {origin}\n"


@pytest.mark.parametrize(
    ("res", "origin", "image", "words"),
    [
        ("2001-13-45", "[0, 0, 0]", None, ["'resolution' must be a finite number", "2001-13-45"]),
        ("1" * 400, "[0, 0, 0]", None, ["integer with 400 digits"]),
        ("9" * 5000, "[0, 0, 0]", None, ["integer with 5000 digits"]),
        ("1e-300", "[0, 0, 0]", None, ["'resolution' must be 0.0001 to 1000"]),
        ("1.0e+300", "[0, 0, 0]", None, ["'resolution' must be 0.0001 to 1000"]),
        ("0.05", "[1.0e+300, 0, 0]", None, ["'origin' must have |x|, |y| <= 1e+08"]),
        ("0.05", "[0, 0, 0]", b"P2\n2 1\n255\n0 9223372036854775808\n", ["exceeds maxval"]),
        ("0.05", "[0, 0, 0]", png_claiming(100000, 100000), ["100000 x 100000", "cells"]),
    ],
)
def test_bad_maps_are_one_line(
    tmp_path: Path, res: str, origin: str, image: bytes | None, words: list[str]
) -> None:
    if image is not None and image.startswith(b"\x89PNG"):
        (tmp_path / "m.png").write_bytes(image)
        text = MAP_YAML.replace("m.pgm", "m.png")
    else:
        (tmp_path / "m.pgm").write_bytes(image or b"P5\n1 1\n255\n\xfe")
        text = MAP_YAML
    (tmp_path / "m.yaml").write_text(text.format(res=res, origin=origin))
    one_line_error(runner.invoke(app, ["info", str(tmp_path / "m.yaml")]), 1, *words)


@pytest.mark.parametrize(
    ("image", "words"),
    [('"a\\0b.pgm"', ["NUL byte"]), ('"~nosuchuser/x.pgm"', ["image file not found"])],
)
def test_odd_image_paths_are_one_line(tmp_path: Path, image: str, words: list[str]) -> None:
    (tmp_path / "m.yaml").write_text(f"image: {image}\nresolution: 0.05\norigin: [0, 0, 0]\n")
    one_line_error(runner.invoke(app, ["info", str(tmp_path / "m.yaml")]), 1, *words)


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        ("", ["seed: must be an integer, got '2001-02-30'"]),
        ("lidar2: 1\n", ["lidar2: unknown key"]),
        ("controller: {type: wander, params: {speed: .inf}}\n", ["speed: must be finite"]),
        ("controller: {type: wander, params: {speed: .nan}}\n", ["speed: must be finite"]),
        ("physics_substeps: 100000000000\n", ["physics_substeps: must be <= 1000"]),
        ("dt: 1.0e-9\n", ["dt: must be >= 0.0001"]),
        ("duration: 100000\ndt: 0.001\n", ["duration:", "ticks"]),
        (f"seed: {'4' * 400}\n", ["integer with 400 digits"]),
    ],
)
def test_bad_scenarios_are_one_line_and_write_nothing(
    tmp_path: Path, extra: str, words: list[str]
) -> None:
    path = scenario(tmp_path, extra)
    if not extra:
        path.write_text(path.read_text().replace("seed: 1", "seed: 2001-02-30"))
    elif extra.startswith(("dt:", "duration:", "seed:")):
        key = extra.split(":")[0]
        text = "\n".join(ln for ln in path.read_text().splitlines() if not ln.startswith(key))
        path.write_text(text + "\n" + extra)
    out = tmp_path / "run"
    one_line_error(runner.invoke(app, ["simulate", str(path), "-o", str(out)]), 1, *words)
    assert not out.exists()


def test_lidar_beams_beyond_memory_is_one_line(tmp_path: Path) -> None:
    path = scenario(tmp_path)
    path.write_text(path.read_text().replace("lidar: {beams: 60}", "lidar: {beams: 1e11}"))
    res = runner.invoke(app, ["simulate", str(path), "-o", str(tmp_path / "run")])
    one_line_error(res, 1, "lidar.beams: must be an integer")
    path.write_text(path.read_text().replace("beams: 1e11", "beams: 100000000000"))
    res = runner.invoke(app, ["simulate", str(path), "-o", str(tmp_path / "run")])
    one_line_error(res, 1, "lidar.beams: must be <= 100000")


WORLD = """\
interval_sim 100
floorplan ( bitmap "cave.png" size [2 2 0.5] pose [0 0 0 0] )
position ( name "r0" pose [0 0 0 0] ranger ( sensor ( range [0 {rmax}] fov 180 samples {n} ) ) )
{extra}
"""


@pytest.mark.parametrize(
    ("rmax", "n", "extra", "words"),
    [
        ("5", "inf", "", ["samples must be finite"]),
        ("1e400", "90", "", ["range must be finite"]),
        ("5", "90", "m ( " * 5000 + ")" * 5000, ["nested more than 64 deep"]),
        ("5", "90", 'include "bad.inc"', ["not UTF-8"]),
        ("5", "1e11", "", ["beams: must be <= 100000"]),
    ],
)
def test_bad_stage_worlds_are_one_line(
    tmp_path: Path, rmax: str, n: str, extra: str, words: list[str]
) -> None:
    (tmp_path / "bad.inc").write_bytes(b"\xff\xfe not utf-8")
    world = tmp_path / "w.world"
    world.write_text(WORLD.format(rmax=rmax, n=n, extra=extra))
    one_line_error(
        runner.invoke(app, ["simulate", str(world), "-o", str(tmp_path / "run")]), 1, *words
    )


def test_slam_on_a_plain_folder_and_infinite_resolution(tmp_path: Path) -> None:
    (tmp_path / "plain").mkdir()
    res = runner.invoke(app, ["slam", str(tmp_path / "plain"), "-o", str(tmp_path / "m.yaml")])
    one_line_error(res, 1, "folder without metadata.yaml")
    bag = write_bag(tmp_path, BagSpec(), ros1=True)
    res = runner.invoke(app, ["slam", str(bag), "-o", str(tmp_path / "m.yaml"),
                              "--resolution", "inf"])  # fmt: skip
    assert res.exit_code == 2 and "must be a finite number" in res.output


def header_edit(run_log: Path, folder: Path, edit: dict[str, object]) -> Path:
    """A copy of ``run_log`` whose header has ``edit`` applied (dotted keys)."""
    lines = run_log.read_text().splitlines(keepends=True)
    header = json.loads(lines[0])
    for dotted, value in edit.items():
        target = header
        *path, last = dotted.split(".")
        for k in path:
            target = target[k]
        target[last] = value
    out = folder / "log.jsonl"
    out.write_text(json.dumps(header) + "\n" + "".join(lines[1:]))
    return out


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        ({"scenario": "x"}, ["header.scenario: must be a mapping"]),
        ({"lidar.beams": -5}, ["header.lidar.beams: must be >= 1, got -5"]),
        ({"lidar.angle_increment": 0}, ["header.lidar: angle_increment must be 1e-06"]),
        ({"robots": {}}, ["header.robots: must be a list"]),
        ({"seed": "abc"}, ["header.seed: must be an integer"]),
        ({"seed": -4}, ["header.seed: must be >= 0, got -4"]),
        ({"lidar.beams": 100000000000}, ["header.lidar.beams: must be <= 100000"]),
        ({"version": 0}, ["version 0 is not supported"]),
    ],
)
def test_detect_checks_the_log_header(
    tmp_path: Path, run_log: Path, edit: dict[str, object], words: list[str]
) -> None:
    log = header_edit(run_log, tmp_path, edit)
    one_line_error(runner.invoke(app, ["detect", str(log)]), 1, str(log), *words)


def test_a_nan_pose_string_in_a_tick_is_refused(tmp_path: Path, run_log: Path) -> None:
    lines = run_log.read_text().splitlines(keepends=True)
    tick = json.loads(lines[1])
    tick["robots"]["a"]["true"] = ["nan", 1.0, 0.0]
    (tmp_path / "log.jsonl").write_text(lines[0] + json.dumps(tick) + "\n" + "".join(lines[2:]))
    res = runner.invoke(app, ["detect", str(tmp_path / "log.jsonl")])
    one_line_error(res, 1, "line 2: tick record without valid robot poses")


# --------------------------------------------------------------------------------------
# 5. unfinished logs
# --------------------------------------------------------------------------------------
def test_detect_warns_about_an_unfinished_log(tmp_path: Path) -> None:
    log = runs.write_run(tmp_path, duration=2.0, summary=False)
    res = runner.invoke(app, ["detect", str(log), "-o", str(tmp_path / "h.json")])
    assert res.exit_code == 0, res.output
    warning = [ln for ln in res.stderr.splitlines() if "warning" in ln]
    assert len(warning) == 1 and "unfinished log (no summary line" in warning[0]
    finished = runs.write_run(tmp_path / "done", duration=2.0)
    res = runner.invoke(app, ["detect", str(finished), "-o", str(tmp_path / "h2.json")])
    assert res.exit_code == 0 and "warning" not in res.stderr


# --------------------------------------------------------------------------------------
# 6. plug-in import paths
# --------------------------------------------------------------------------------------
def test_a_scenario_cannot_run_an_import_path_without_the_opt_in(tmp_path: Path) -> None:
    path = scenario(tmp_path, "controller: {type: 'os:system'}\n")
    out = tmp_path / "run"
    res = runner.invoke(app, ["simulate", str(path), "-o", str(out)])
    one_line_error(res, 1, "'os:system' is an import path", "--allow-imports")
    assert not out.exists()
    # opted in, the object must still be a controller (repr makes a str: no command())
    path = scenario(tmp_path, "controller: {type: 'builtins:repr'}\n")
    res = runner.invoke(app, ["simulate", str(path), "-o", str(out), "--allow-imports"])
    one_line_error(res, 1, "made a str, which has no command")
    path = scenario(tmp_path, "controller: {type: 'collabslam.nav.wander:from_context'}\n")
    res = runner.invoke(app, ["simulate", str(path), "-o", str(out), "--allow-imports", "-q"])
    assert res.exit_code == 0, res.output


# --------------------------------------------------------------------------------------
# 7. exit codes: option values out of range are usage errors, like malformed ones
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args",
    [
        ["simulate", "S", "-o", "OUT", "--duration", "-5"],
        ["simulate", "S", "-o", "OUT", "--duration", "abc"],
        ["simulate", "S", "-o", "OUT", "--duration", "nan"],
        ["detect", "LOG", "--seed", "-1"],
        ["merge", "M", "M", "--min-acceptance", "nan"],
        ["merge", "M", "M", "--min-acceptance", "2"],
        ["merge", "M", "M", "--min-overlap", "-1"],
        ["plan", "M", "--start", "nan,0", "--goal", "1,1"],
        ["plan", "M", "--start", "0,0", "--goal", "inf,1"],
    ],
)
def test_option_values_out_of_range_are_usage_errors(
    tmp_path: Path, run_log: Path, args: list[str]
) -> None:
    subst = {"S": str(scenario(tmp_path)), "OUT": str(tmp_path / "run"), "LOG": str(run_log),
             "M": str(OFFICE)}  # fmt: skip
    res = runner.invoke(app, [subst.get(a, a) for a in args])
    assert res.exit_code == 2, res.output
    assert "Warning" not in res.stderr and "Traceback" not in res.output
    assert not (tmp_path / "run").exists()


def test_duration_shorter_than_dt_fits_no_input_so_exit_1(tmp_path: Path) -> None:
    res = runner.invoke(app, ["simulate", str(scenario(tmp_path)), "-o", str(tmp_path / "r"),
                              "--duration", "0.01"])  # fmt: skip
    one_line_error(res, 1, "--duration: must be at least one time step")


def test_a_map_written_by_the_command_reads_back(tmp_path: Path) -> None:
    # the set-writing path keeps map_server's round trip
    grid = mapio.read(OFFICE)
    mapio.write(tmp_path / "o.yaml", grid)
    assert (mapio.read(tmp_path / "o.yaml").data == grid.data).all()
    assert files(tmp_path) == ["o.pgm", "o.yaml"]


def test_merging_maps_of_wildly_different_resolutions_is_one_line(tmp_path: Path) -> None:
    # both maps pass info's bounds; resampling one onto the other would need terabytes
    image = OFFICE.resolve().with_suffix(".pgm")
    for name, cell in (("fine", "0.0001"), ("coarse", "1000")):
        (tmp_path / f"{name}.yaml").write_text(
            f"image: {image}\nresolution: {cell}\norigin: [1.0e+8, -1.0e+8, 3.0]\n"
        )
    res = runner.invoke(app, ["merge", str(tmp_path / "fine.yaml"), str(tmp_path / "coarse.yaml")])
    one_line_error(res, 1, "fine.yaml", "differ more than 64-fold")
