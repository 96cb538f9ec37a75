"""``collabslam render``: outputs by extension, frame counts, refusals before work, bad
input as one line, no partial files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app
from tests.conftest import SHARED_BAGS
from tests.helpers import runs
from tests.helpers.bags import BagSpec, write_bag
from tests.helpers.images import read_image
from tests.helpers.rays import box_ranges

runner = CliRunner()
SMALL = ["--size", "320x180"]


@pytest.fixture
def log(tmp_path: Path) -> Path:
    return runs.write_run(tmp_path / "run", duration=3.0, collab=True, merge_t=1.0)


def files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def one_error_line(result: object, text: str) -> None:
    """Exit 1 with one error line (after any notes about the source), no traceback."""
    stderr = result.stderr  # type: ignore[attr-defined]
    assert result.exit_code == 1, stderr  # type: ignore[attr-defined]
    lines = stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("collabslam: error: ")]
    assert len(errors) == 1 and lines[-1] == errors[0] and text in errors[0], stderr
    assert all(line.startswith("collabslam: ") for line in lines)


def test_png_of_a_run(tmp_path: Path, log: Path) -> None:
    out = tmp_path / "last.png"
    result = runner.invoke(app, ["render", str(log), "-o", str(out), *SMALL])
    assert result.exit_code == 0, result.output
    img = read_image(out, cv2.IMREAD_COLOR)
    assert img.shape == (180, 320, 3)
    assert "1 frame at 320x180" in result.stderr and "not drawn" not in result.stderr
    at = tmp_path / "t1.png"
    assert (
        runner.invoke(app, ["render", str(log), "-o", str(at), "--time", "1", *SMALL]).exit_code
        == 0
    )
    assert not np.array_equal(read_image(at, cv2.IMREAD_COLOR), img)
    late = runner.invoke(app, ["render", str(log), "-o", str(tmp_path / "x.png"), "--time", "9"])
    one_error_line(late, "--time 9 s lies outside")


@pytest.mark.parametrize("ext", ["gif", "mp4"])
def test_video_frame_counts(tmp_path: Path, log: Path, ext: str) -> None:
    out = tmp_path / f"v.{ext}"
    args = ["render", str(log), "-o", str(out), *SMALL, "--fps", "5", "--speed", "2",
            "--from", "1", "--to", "3", "--beams"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    cap = cv2.VideoCapture(str(out))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 6  # 1, 1.4, ... 3 s
    assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (320, 180)
    cap.release()
    assert files(tmp_path) == ["run", out.name]  # nothing else left beside it


def test_overwrite_is_checked_before_any_work(tmp_path: Path, log: Path) -> None:
    out = tmp_path / "v.mp4"
    out.write_bytes(b"keep me")
    runs.set_version(log, 2)  # a bad log too: the existing output is reported first
    result = runner.invoke(app, ["render", str(log), "-o", str(out)])
    one_error_line(result, "exists (pass --overwrite to replace it)")
    assert result.stderr.count("--overwrite") == 1, result.stderr  # said once
    assert out.read_bytes() == b"keep me"
    runs.set_version(log, 1)
    ok = runner.invoke(app, ["render", str(log), "-o", str(out), "--overwrite", *SMALL])
    assert ok.exit_code == 0 and out.read_bytes() != b"keep me"


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda p: runs.set_version(p, 2), "log schema version 2"),
        (lambda p: p.write_bytes(b""), "empty file"),
        (lambda p: p.write_bytes(b"not json\n"), "line 1: not valid JSON"),
    ],
)
def test_bad_logs_one_line_and_no_output(tmp_path: Path, log: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    mutate(log)
    out = tmp_path / "x.mp4"
    one_error_line(runner.invoke(app, ["render", str(log), "-o", str(out)]), message)
    assert files(tmp_path) == ["run"]


def test_unfinished_log_renders_and_says_so(tmp_path: Path) -> None:
    log = runs.write_run(tmp_path / "run", duration=1.0, summary=False)
    data = runs.lines(log)
    log.write_bytes(b"".join(data[:-1]) + data[-1][:25])  # killed mid-line too
    result = runner.invoke(app, ["render", str(log), "-o", str(tmp_path / "a.png"), *SMALL])
    assert result.exit_code == 0, result.output
    assert "unfinished log" in result.stderr and "cut off mid-way" in result.stderr


def test_usage_errors(tmp_path: Path, log: Path) -> None:
    for args in (["-o", str(tmp_path / "x.avi")], ["-o", str(tmp_path / "x.png"), "--size", "big"],
                 ["-o", str(tmp_path / "x.png"), "--maps", "all"]):  # fmt: skip
        assert runner.invoke(app, ["render", str(log), *args]).exit_code == 2
    odd = runner.invoke(
        app, ["render", str(log), "-o", str(tmp_path / "x.mp4"), "--size", "321x180"]
    )
    one_error_line(odd, "even width and height")
    assert files(tmp_path) == ["run"]


def test_unwritable_output(tmp_path: Path, log: Path) -> None:
    (tmp_path / "file").write_text("x")
    result = runner.invoke(app, ["render", str(log), "-o", str(tmp_path / "file" / "a.png")])
    one_error_line(result, "cannot write here")


def test_interrupt_leaves_no_partial_file(
    tmp_path: Path, log: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from collabslam.render.scene import RunScene

    real = RunScene.frame
    calls = {"n": 0}

    def frame(self: RunScene, t: float) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(self, t)

    monkeypatch.setattr(RunScene, "frame", frame)
    out = tmp_path / "v.mp4"
    result = runner.invoke(app, ["render", str(log), "-o", str(out), *SMALL])
    one_error_line(result, "interrupted")
    assert files(tmp_path) == ["run"]


@pytest.mark.parametrize("ext", ["mcap", "bag"])
def test_export_writes_a_readable_bag(tmp_path: Path, log: Path, ext: str) -> None:
    from rosbags.highlevel import AnyReader

    out = tmp_path / f"run.{ext}"
    result = runner.invoke(app, ["render", str(log), "-o", str(out), "--map-every", "1"])
    assert result.exit_code == 0, result.output
    assert "messages on 13 topics" in result.stderr and files(tmp_path) == ["run", out.name]
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/a/scan"] == 31 and counts["/team_blue/map"] == 3 and counts["/merges"] == 1
    assert counts["/shots"] == 1 and counts["/b/health"] == 2  # the run's battle records


def test_bag_source(tmp_path: Path) -> None:
    bag = write_bag(tmp_path, BagSpec(), ros1=True)
    out = tmp_path / "bag.png"
    result = runner.invoke(app, ["render", str(bag), "-o", str(out), *SMALL])
    assert result.exit_code == 0, result.output
    assert "scans: /scan" in result.stderr and "odometry: odom -> base_link" in result.stderr
    assert read_image(out, cv2.IMREAD_COLOR).shape == (180, 320, 3)
    refused = runner.invoke(app, ["render", str(bag), "-o", str(tmp_path / "x.mcap")])
    one_error_line(refused, "needs a run log")
    (tmp_path / "e").mkdir()
    empty = write_bag(tmp_path / "e", BagSpec(scan_topics=()), ros1=True)
    one_error_line(runner.invoke(app, ["render", str(empty), "-o", str(tmp_path / "y.png")]),
                   "no sensor_msgs/LaserScan topic")  # fmt: skip
    assert not (tmp_path / "y.png").exists() and not (tmp_path / "x.mcap").exists()


def test_real_bag_in_its_odometry_frame(tmp_path: Path) -> None:
    bag = SHARED_BAGS / "seed_lgfloor2.bag"
    if not bag.exists():
        pytest.skip(f"{bag} not present (the real bag lives in ../shared, see README)")
    out = tmp_path / "lg.png"
    result = runner.invoke(app, ["render", str(bag), "-o", str(out), *SMALL, "--time", "20"])
    assert result.exit_code == 0, result.output
    assert "scans: /base_scan (1640 messages" in result.stderr
    assert "odometry: odom -> base_link" in result.stderr
    assert read_image(out, cv2.IMREAD_COLOR).shape == (180, 320, 3)


def _carmen_square(path: Path) -> Path:
    """A CARMEN log of a robot driving 2 m along x inside a 4 m square room (FLASER, 181
    beams over 180 degrees, odometry in the records)."""
    angles = np.linspace(-np.pi / 2, np.pi / 2, 181)
    lines = []
    for k in range(21):
        x = -1.0 + 0.1 * k
        # distance to the walls x = +-2, y = +-2 along each beam (robot heading +x)
        ranges = " ".join(f"{v:.3f}" for v in box_ranges(x, 0.0, angles, (-2.0, -2.0, 2.0, 2.0)))
        t = 10.0 + 0.5 * k
        lines.append(f"FLASER 181 {ranges} {x:.3f} 0 0 {x:.3f} 0 0 {t:.3f} host {t:.3f}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_png_of_a_carmen_log(tmp_path: Path) -> None:
    log = _carmen_square(tmp_path / "square.log")
    out = tmp_path / "square.png"
    result = runner.invoke(app, ["render", str(log), "-o", str(out), *SMALL])
    assert result.exit_code == 0, result.output
    assert "scans: FLASER (21 records of a CARMEN log)" in result.stderr
    img = read_image(out, cv2.IMREAD_COLOR)
    assert img.shape == (180, 320, 3)
    # the room's walls are drawn: some pixels of the map colour, not only background
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 5


def test_carmen_log_without_lasers_is_one_line(tmp_path: Path) -> None:
    log = tmp_path / "odom.log"
    log.write_text("ODOM 0 0 0 0 0 0 0 host 0\n")
    result = runner.invoke(app, ["render", str(log), "-o", str(tmp_path / "x.png")])
    one_error_line(result, "no FLASER")
    assert not (tmp_path / "x.png").exists()
