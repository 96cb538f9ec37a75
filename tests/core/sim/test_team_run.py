"""Collaborative exploration through the loop: logs, team maps, metrics, end reasons,
determinism, the scenario section's checks, and the render reader on the result."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from collabslam.errors import ScenarioError
from collabslam.grid import OccupancyGrid
from collabslam.io import log, mapio
from collabslam.render.run import read_run
from collabslam.sim import loop as sim
from collabslam.sim import scenario
from collabslam.sim import team as team_mod
from tests.helpers.teams import office_team


def make(team_map: dict[str, Any] | None, **changes: Any) -> scenario.Scenario:
    return office_team(team_map, **{"scans_every": 50, **changes})


@pytest.mark.slow
def test_team_run_logs_merges_team_poses_plans_and_writes_the_team_map(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    result = sim.run(make({"interval": 2.0}), run_dir)
    records = list(log.read_records(run_dir / "log.jsonl"))
    assert records[0]["scenario"]["team_map"]["interval"] == 2.0
    merges = [r for r in records if r["type"] == "merge"]
    adopted = [m for m in merges if m["new"] is not None]
    assert adopted, "the robots met at the start and mapped the same corridor"
    m = adopted[0]
    assert m["team"] == "blue" and m["robot"] == "b" and m["pair"] == ["a", "b"]
    assert m["source"] in ("hough", "rendezvous") and m["omega"] > 0.9
    # the adopted transform is the truth: b's start in a's start frame is (2, 0, pi)
    new = m["new"]
    assert math.hypot(new["x"] - 2.0, new["y"]) < 0.1
    assert abs(math.degrees(math.remainder(new["theta"] - math.pi, 2 * math.pi))) < 1.0
    ticks = [r for r in records if r["type"] == "tick"]
    first = ticks[0]["robots"]
    assert first["a"]["team_pose"] == [0.0, 0.0, 0.0] and first["b"]["team_pose"] is None
    assert "goal" in first["a"] and "path" in first["a"]
    last = ticks[-1]["robots"]["b"]
    assert last["team_pose"] is not None
    # b's team pose is its true pose in a's start frame (SLAM error aside)
    tx, ty = last["true"][0] - 1.0, last["true"][1] - 13.0
    assert math.hypot(last["team_pose"][0] - tx, last["team_pose"][1] - ty) < 0.3
    goals = [t["robots"]["b"]["goal"] for t in ticks if t["robots"]["b"].get("goal")]
    assert goals, "b chose frontiers"
    assert records[-1]["type"] == "summary" and records[-1]["end_reason"] == "time_up"
    team = mapio.read(run_dir / "team_blue.yaml")
    assert team.free.sum() > mapio.read(run_dir / "a.yaml").free.sum()
    assert run_dir / "team_blue.yaml" in result.maps
    metrics = json.loads((run_dir / "metrics.json").read_text())
    c = metrics["coverage"]["blue"]
    assert set(c) >= {"t90_s", "t95_s", "final", "curve"} and 0.0 < c["final"] <= 1.0
    assert [p[0] for p in c["curve"][:3]] == [0.0, 5.0, 10.0]
    tm = metrics["team_maps"]["blue"]
    assert tm["omega_truth"] > 0.9 and 0.0 < tm["wall_agreement_truth"] <= 1.0
    assert 0.9 < tm["planning_omega_truth"] <= 1.0  # the map the robots planned on
    assert tm["adopted"] and all(
        a["error_m"] < 0.1 and a["error_deg"] < 1.0 and not a["wrong"] for a in tm["adopted"]
    )
    assert set(tm["adopted"][0]) >= {
        "robot",
        "t",
        "x",
        "y",
        "theta",
        "error_m",
        "error_deg",
        "source",
    }
    assert metrics["team_map_service"]["merge_calls"] >= 1
    # render reads the run: merges, team poses, the team map beside the log
    run = read_run(run_dir)
    assert run.has_team_poses and run.merges and "blue" in run.team_maps
    assert run.merges[0].robot == "b"


@pytest.mark.slow
def test_same_seed_same_bytes_with_a_team_map(tmp_path: Path) -> None:
    for name in ("one", "two"):
        sim.run(make({"interval": 2.0}, duration=8.0), tmp_path / name)
    one, two = ((tmp_path / n / "log.jsonl").read_bytes() for n in ("one", "two"))
    assert one == two


def test_without_sharing_each_robot_stays_alone_and_coverage_is_the_union(tmp_path: Path) -> None:
    sim.run(make({"enabled": False}, duration=10.0), tmp_path / "run")
    records = list(log.read_records(tmp_path / "run" / "log.jsonl"))
    assert not [r for r in records if r["type"] == "merge"]
    assert all(t["robots"]["b"]["team_pose"] is None for t in records if t["type"] == "tick")
    assert not (tmp_path / "run" / "team_blue.yaml").exists()
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["team_maps"] == {} and metrics["coverage"]["blue"]["final"] > 0.0


def test_without_the_section_nothing_changes(tmp_path: Path) -> None:
    sim.run(make(None, duration=3.0), tmp_path / "run")
    records = list(log.read_records(tmp_path / "run" / "log.jsonl"))
    assert "team_map" not in records[0]["scenario"]
    tick = next(r for r in records if r["type"] == "tick")
    assert "team_pose" not in tick["robots"]["a"] and "end_reason" not in records[-1]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert "coverage" not in metrics and "team_maps" not in metrics


def test_exploration_ends_when_no_frontier_is_left(tmp_path: Path) -> None:
    data = np.zeros((50, 70), np.int8)  # a 3.5 x 2.5 m room at 0.05 m
    data[:2, :] = data[-2:, :] = data[:, :2] = data[:, -2:] = 100
    mapio.write(tmp_path / "room.yaml", OccupancyGrid(data, 0.05))
    one = [{"name": "a", "start": [1.0, 1.25, 0.0]}]
    s = scenario.parse(
        {
            "map": "room.yaml",
            "duration": 120.0,
            "robots": one,
            "controller": {"type": "explore"},
            "slam": {"enabled": True},
            "scans_every": 1000,
            "team_map": {},
        },
        base=tmp_path,
    )
    result = sim.run(s, tmp_path / "run")
    assert result.t_end < 120.0  # stopped early
    summary = list(log.read_records(tmp_path / "run" / "log.jsonl"))[-1]
    assert summary["end_reason"] in ("no_frontiers", "all_blacklisted")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["exploration"]["end_reason"] == summary["end_reason"]
    assert metrics["exploration"]["robots"]["a"] == summary["end_reason"]
    assert metrics["coverage"]["0"]["final"] > 0.9  # a one-robot team has coverage too


@pytest.mark.parametrize(
    ("team_map", "words"),
    [
        ({"teams": ["red"]}, ["team_map.teams", "'red' has no robots", "blue"]),
        ({"interval": 0}, ["team_map.interval", "> 0"]),
        ({"interval": -2.0}, ["team_map.interval"]),
        ({"comm_range": -1.0}, ["team_map.comm_range", ">= 0"]),
        ({"intervall": 2.0}, ["team_map.intervall", "did you mean 'interval'"]),
    ],
)
def test_bad_team_map_sections_are_one_clear_line(
    team_map: dict[str, Any], words: list[str]
) -> None:
    with pytest.raises(ScenarioError) as err:
        make(team_map)
    message = str(err.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_a_team_map_needs_slam() -> None:
    with pytest.raises(ScenarioError, match="slam.enabled"):
        make({}, slam={"enabled": False})


def _add_records_plain(
    self: team_mod.TeamRun,
    out: list[dict[str, Any]],
    controllers: Sequence[Any],
    slam_poses: Sequence[Any],
) -> None:
    """TeamRun.add_records as it was: every tick's goal moved to the team frame, rounded
    and compared with the last logged one (no per-robot key of goal, transform, frame)."""
    robots = out[0]["robots"]
    for i, name in enumerate(self.names):
        rec = robots[name]
        t = self.service.transform(i)
        s = slam_poses[i]
        if t is not None and s is not None:
            p = team_mod.compose(t, s)
            rec["team_pose"] = team_mod.runlog.pose_list(p.x, p.y, p.theta)
        else:
            rec["team_pose"] = None
        goal, path, team_frame = team_mod._goal_of(controllers[i])
        g = self._in_team_frame(
            i, None if goal is None else np.array([goal], np.float64), team_frame
        )
        g_log = None if g is None else np.round(g[0], team_mod.PATH_DECIMALS).tolist()
        if g_log != self._logged_goal[i]:
            rec["goal"] = g_log
            self._logged_goal[i] = g_log
        key = (path, t, team_frame)
        if not team_mod._same_key(key, self._path_key[i]):
            self._path_key[i] = key
            pth = self._in_team_frame(i, path, team_frame)
            p_log = None if pth is None else np.round(pth, team_mod.PATH_DECIMALS).tolist()
            if p_log != self._logged_path[i]:
                rec["path"] = p_log
                self._logged_path[i] = p_log
    out += self._events
    self._events = []


def test_goal_records_are_those_of_the_plain_per_tick_version(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Skipping an unchanged (goal, transform, frame) writes the same log bytes."""
    sim.run(make({"interval": 2.0}, duration=6.0), tmp_path / "new")
    monkeypatch.setattr(team_mod.TeamRun, "add_records", _add_records_plain)
    sim.run(make({"interval": 2.0}, duration=6.0), tmp_path / "plain")
    new, plain = ((tmp_path / n / "log.jsonl").read_bytes() for n in ("new", "plain"))
    assert b'"goal":[' in new and b'"team_pose":[' in new
    assert new == plain
