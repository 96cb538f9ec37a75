"""``collabslam simulate``: outputs, overrides, refusals and bad input as one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app

runner = CliRunner()
SCENARIO = "scenarios/office_2robots.yaml"


def test_simulate_writes_the_run_and_summarises(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = runner.invoke(
        app,
        [
            "simulate",
            SCENARIO,
            "-o",
            str(out),
            "--duration",
            "1",
            "--seed",
            "5",
            "--scans-every",
            "2",
        ],
    )
    assert res.exit_code == 0, res.output
    assert "10 ticks" in res.stdout and "robot_0" in res.stdout
    header = json.loads((out / "log.jsonl").read_text().splitlines()[0])
    assert header["seed"] == 5 and header["scenario"]["duration"] == 1.0
    assert header["scenario"]["scans_every"] == 2
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ticks"] == 10 and not metrics["interrupted"]
    assert json.loads((out / "detections.json").read_text())["format"] == "collabslam-hints"
    # The shipped scenario runs SLAM: one map per robot, readable by map_server rules.
    from collabslam.io import mapio

    assert mapio.read(out / "robot_0.yaml").resolution == 0.05
    assert sorted(metrics["maps"]) == ["robot_0.yaml", "robot_1.yaml"]


def test_existing_run_needs_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["simulate", SCENARIO, "-o", str(out), "--duration", "0.5", "-q"]
    assert runner.invoke(app, args).exit_code == 0
    res = runner.invoke(app, args)
    assert res.exit_code == 1 and "--overwrite" in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert runner.invoke(app, [*args, "--overwrite"]).exit_code == 0


def test_bad_scenario_is_one_line_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        Path(SCENARIO)
        .read_text()
        .replace("duration:", "duratoin:")
        .replace("../maps/office.yaml", str(Path("maps/office.yaml").resolve()))
    )
    res = runner.invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "run")])
    assert res.exit_code == 1
    assert "duratoin" in res.output and "did you mean 'duration'" in res.output
    assert len(res.output.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_missing_map_and_missing_out(tmp_path: Path) -> None:
    bad = tmp_path / "s.yaml"
    bad.write_text("map: nowhere.yaml\nrobots: [{name: a, start: [1, 1, 0]}]\n")
    res = runner.invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "run")])
    assert res.exit_code == 1 and "nowhere.yaml" in res.output
    assert runner.invoke(app, ["simulate", SCENARIO]).exit_code == 2


@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_ctrl_c_or_sigterm_on_the_command_leaves_a_valid_interrupted_run(
    tmp_path: Path, signame: str
) -> None:
    """SIGTERM (what timeout and job schedulers send) stops the run like Ctrl-C."""
    import signal
    import subprocess
    import sys
    import time

    # the console script's entry point, run by this interpreter (no PATH lookup, no skip)
    exe = [sys.executable, "-c", "from collabslam.cli.app import main; main()"]
    scenario = tmp_path / "s.yaml"
    scenario.write_text(
        Path(SCENARIO)
        .read_text()
        .replace("../maps/office.yaml", str(Path("maps/office.yaml").resolve()))
        .replace("enabled: true", "enabled: false")
    )
    out = tmp_path / "run"
    proc = subprocess.Popen(  # SIGINT must not be ignored in the child (it is for background jobs)
        [*exe, "simulate", str(scenario), "-o", str(out), "--duration", "3600", "-q"],
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    log_file = out / "log.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (
        not log_file.exists() or log_file.read_bytes().count(b'"type":"tick"') < 20
    ):
        time.sleep(0.1)
    proc.send_signal(getattr(signal, signame))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "interrupted at t =" in err
    from collabslam.io import log

    records = list(log.read_records(log_file))  # every line valid
    assert records[-1]["type"] == "summary" and records[-1]["interrupted"] is True
    last_tick = [r for r in records if r["type"] == "tick"][-1]
    assert records[-1]["t"] == last_tick["t"] > 0
    assert json.loads((out / "metrics.json").read_text())["interrupted"] is True


def test_simulate_battle_prints_the_game_and_writes_its_metrics(tmp_path: Path) -> None:
    out = tmp_path / "battle"
    res = runner.invoke(
        app, ["simulate", "scenarios/battle_2v2.yaml", "-o", str(out), "--duration", "2"]
    )
    assert res.exit_code == 0, res.output
    assert "game: draw at 2 s" in res.stdout
    game = json.loads((out / "metrics.json").read_text())["game"]
    assert game["winner"] is None and game["t_end"] == 2.0
    assert set(game["robots"]) == {"blue_0", "blue_1", "red_0", "red_1"}
    kinds = [json.loads(line)["type"] for line in (out / "log.jsonl").read_text().splitlines()]
    assert kinds.count("health") == 4  # every robot at t = 0


def test_a_bad_game_section_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "battle.yaml"
    bad.write_text(
        "map: " + str(Path("maps/office.yaml").resolve()) + "\n"
        "robots: [{name: a, team: blue}, {name: b, team: red}]\n"
        "game: {cooldown: -1}\n"
    )
    res = runner.invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "run")])
    assert res.exit_code == 1
    assert res.stderr.strip() == (f"collabslam: error: {bad}: game.cooldown: must be >= 0, got -1")


@pytest.mark.slow
def test_team_scenario_runs_and_writes_the_team_map(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = runner.invoke(
        app, ["simulate", "scenarios/office_team.yaml", "-o", str(out), "--duration", "2"]
    )
    assert res.exit_code == 0, res.output
    assert "exploration ended: time_up" in res.stdout and "team blue: coverage" in res.stdout
    assert (out / "team_blue.yaml").exists() and (out / "team_blue.pgm").exists()
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["coverage"]) == {"blue"} and "blue" in metrics["team_maps"]
    # the team map is an output like the others: not replaced without --overwrite
    again = runner.invoke(
        app, ["simulate", "scenarios/office_team.yaml", "-o", str(out), "--duration", "2"]
    )
    assert again.exit_code == 1 and "--overwrite" in again.output


@pytest.mark.parametrize(
    ("section", "words"),
    [
        ("team_map: {teams: [red]}", "team_map.teams: team 'red' has no robots"),
        ("team_map: {interval: 0}", "team_map.interval: must be > 0"),
        ("team_map: {comm_range: -3}", "team_map.comm_range: must be >= 0"),
    ],
)
def test_bad_team_map_is_one_line(tmp_path: Path, section: str, words: str) -> None:
    text = Path("scenarios/office_team.yaml").read_text().split("team_map:")[0]
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        text.replace("../maps/office.yaml", str(Path("maps/office.yaml").resolve()))
        + section
        + "\n"
    )
    res = runner.invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "run")])
    assert res.exit_code == 1
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert len(lines) == 1 and words in lines[0] and "bad.yaml" in lines[0], res.output
    assert not (tmp_path / "run").exists()
