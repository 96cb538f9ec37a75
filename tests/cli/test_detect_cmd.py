"""``collabslam detect``: hints out, options, and bad logs reported with their line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app

runner = CliRunner()


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # The default scenario with the simple 'wander' driver and without SLAM (detection
    # needs neither): its robots drive down the corridor towards each other, so they detect
    # each other within 20 s.
    folder = tmp_path_factory.mktemp("det")
    text = Path("scenarios/office_2robots.yaml").read_text()
    text = (
        text.replace("type: explore", "type: wander")
        .replace("../maps/office.yaml", str(Path("maps/office.yaml").resolve()))
        .replace("enabled: true", "enabled: false")
    )
    scenario = folder / "wander.yaml"
    scenario.write_text(text)
    out = folder / "run"
    res = runner.invoke(app, ["simulate", str(scenario), "-o", str(out), "--duration", "20", "-q"])
    assert res.exit_code == 0, res.output
    return out / "log.jsonl"


def test_detect_writes_hints_matching_the_run(run_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "hints.json"
    res = runner.invoke(app, ["detect", str(run_log), "-o", str(out)])
    assert res.exit_code == 0, res.output
    hints = json.loads(out.read_text())
    online = json.loads((run_log.parent / "detections.json").read_text())
    assert hints["format"] == "collabslam-hints" and hints["version"] == 1
    key = {(d["t"], d["detector"], d["target"]) for d in hints["detections"]}
    assert key == {(d["t"], d["detector"], d["target"]) for d in online["detections"]}
    assert key, "the office scenario's robots meet in the corridor"
    assert f"{len(key)} detections" in res.stderr


def test_narrower_sensor_and_detector_subset_to_stdout(run_log: Path) -> None:
    res = runner.invoke(
        app, ["detect", str(run_log), "--fov", "30", "--range", "3", "--detectors", "robot_1"]
    )
    assert res.exit_code == 0, res.output
    hints = json.loads(res.stdout)
    assert all(d["detector"] == "robot_1" and d["range"] <= 3.1 for d in hints["detections"])
    assert all(abs(d["bearing"]) <= 0.27 for d in hints["detections"])


@pytest.mark.parametrize(
    "args, words",
    [
        (["--fov", "270"], ["--fov"]),
        (["--detectors", "robot_9"], ["robot_9"]),
    ],
)
def test_impossible_settings(run_log: Path, args: list[str], words: list[str]) -> None:
    res = runner.invoke(app, ["detect", str(run_log), *args])
    assert res.exit_code == 1 and all(w in res.output for w in words)


def test_truncated_log_names_the_line(run_log: Path, tmp_path: Path) -> None:
    data = run_log.read_bytes().splitlines(keepends=True)
    cut = tmp_path / "cut.jsonl"
    cut.write_bytes(b"".join(data[:40]) + data[40][:15])
    out = tmp_path / "never.json"
    res = runner.invoke(app, ["detect", str(cut), "-o", str(out)])
    assert res.exit_code == 1 and "line 41: truncated mid-line" in res.output
    assert not out.exists()


def test_not_a_log(tmp_path: Path) -> None:
    other = tmp_path / "x.jsonl"
    other.write_text('{"hello": 1}\n')
    res = runner.invoke(app, ["detect", str(other)])
    assert res.exit_code == 1 and "line 1" in res.output
    assert len(res.output.strip().splitlines()) == 1
