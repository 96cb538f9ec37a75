"""The loop: outputs, determinism, interruption, crash records, plug-ins, offline detection."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from collabslam.errors import (
    ImportNotAllowedError,
    LogFormatError,
    OutputExistsError,
    ScenarioError,
)
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import log
from collabslam.robot import Observation, SlamContext
from collabslam.sim import detect, scenario
from collabslam.sim import loop as sim

ROBOTS = [{"name": "a", "start": [2.5, 7.1, 0.0]}, {"name": "b", "start": [5.0, 7.1, 3.14159]}]


def make(**changes: Any) -> scenario.Scenario:
    data = {"map": "office.yaml", "duration": 2.0, "seed": 3, "robots": ROBOTS, **changes}
    return scenario.parse(data, base=Path("maps"))


def test_run_writes_a_valid_log_and_summaries(tmp_path: Path) -> None:
    result = sim.run(make(), tmp_path / "run")
    assert not result.interrupted and result.ticks == 20
    records = list(log.read_records(tmp_path / "run" / "log.jsonl"))
    kinds = [r["type"] for r in records]
    assert kinds[0] == "header" and kinds[-1] == "summary"
    assert kinds.count("tick") == 21  # t = 0 .. 2.0
    assert kinds.count("scan") == 2 * 21  # 10 Hz, both robots, every scan logged
    assert records[0]["robots"][0]["start"] == [2.5, 7.1, 0.0]
    first_tick = records[1]
    assert first_tick["robots"]["a"]["odom"] == [0.0, 0.0, 0.0]
    assert first_tick["robots"]["a"]["contact"] is False
    # The two robots face each other 2.5 m apart: both detect the other.
    assert {d.detector for d in result.detections} == {"a", "b"}
    hints = json.loads((tmp_path / "run" / "detections.json").read_text())
    assert hints["format"] == "collabslam-hints"
    assert len(hints["detections"]) == kinds.count("detection") == len(result.detections)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["interrupted"] is False and metrics["ticks"] == 20


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path: Path) -> None:
    for name, seed in (("one", 3), ("two", 3), ("three", 4)):
        sim.run(make(seed=seed), tmp_path / name)
    one, two, three = ((tmp_path / n / "log.jsonl").read_bytes() for n in ("one", "two", "three"))
    assert one == two and one != three


def test_opencv_runs_on_one_thread_during_a_run_and_is_restored(tmp_path: Path) -> None:
    # A seed's run must not depend on the machine's core count: OpenCV's parallel kernels
    # round differently with the thread count, so the loop runs them on one thread.
    import cv2

    seen: list[int] = []
    previous = cv2.getNumThreads()
    cv2.setNumThreads(4)
    try:
        hooks = sim.SimHooks(on_tick=lambda tick: seen.append(cv2.getNumThreads()))
        sim.run(make(duration=0.3), tmp_path / "run", hooks=hooks)
        assert seen and set(seen) == {1}
        assert cv2.getNumThreads() == 4
    finally:
        cv2.setNumThreads(previous)


def test_scan_decimation(tmp_path: Path) -> None:
    sim.run(make(scans_every=5), tmp_path / "run")
    kinds = [r["type"] for r in log.read_records(tmp_path / "run" / "log.jsonl")]
    assert kinds.count("scan") == 2 * 5  # scans 0, 5, 10, 15, 20
    offline = detect.detect_log(tmp_path / "run" / "log.jsonl", rng=np.random.default_rng(0))
    assert offline.scan_steps == 5


def test_offline_detection_needs_logged_scans(tmp_path: Path) -> None:
    sim.run(make(scans_every=1000), tmp_path / "run")  # only the scan at t = 0 is logged
    assert (
        detect.detect_log(tmp_path / "run" / "log.jsonl", rng=np.random.default_rng(0)).scan_steps
        == 1
    )
    sim.run(make(scans_every=1000, duration=0.1), tmp_path / "short")
    path = tmp_path / "short" / "log.jsonl"
    lines = [ln for ln in path.read_text().splitlines(keepends=True) if '"type":"scan"' not in ln]
    path.write_text("".join(lines))
    with pytest.raises(LogFormatError, match="scans_every"):
        detect.detect_log(path, rng=np.random.default_rng(0))


class Interrupting:
    def __init__(self, at: float, error: type[BaseException]) -> None:
        self.at, self.error = at, error

    def command(self, obs: Observation) -> tuple[float, float]:
        if obs.t >= self.at:
            raise self.error("stop")
        return 0.2, 0.0


def test_ctrl_c_leaves_a_valid_log_ending_at_the_last_full_tick(tmp_path: Path) -> None:
    hooks = sim.SimHooks(controller=lambda ctx: Interrupting(1.0, KeyboardInterrupt))
    result = sim.run(make(), tmp_path / "run", hooks=hooks)
    assert result.interrupted and result.t_end == pytest.approx(1.0)
    records = list(log.read_records(tmp_path / "run" / "log.jsonl"))
    ticks = [r for r in records if r["type"] == "tick"]
    assert ticks[-1]["t"] == pytest.approx(1.0)
    assert records[-1]["type"] == "summary" and records[-1]["interrupted"] is True
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["interrupted"] is True


def test_a_crash_is_recorded_and_re_raised(tmp_path: Path) -> None:
    hooks = sim.SimHooks(controller=lambda ctx: Interrupting(0.5, RuntimeError))
    with pytest.raises(RuntimeError):
        sim.run(make(), tmp_path / "run", hooks=hooks)
    records = list(log.read_records(tmp_path / "run" / "log.jsonl"))
    assert records[-1]["interrupted"] is True
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["interrupted"] is True and "RuntimeError" in metrics["error"]


class FakeSlam:
    """Trusts odometry and maps nothing but a 2 x 2 free patch (enough to test the hook)."""

    def __init__(self) -> None:
        self.updates = 0

    def update(
        self, odom: Pose2D, ranges: np.ndarray, angles: np.ndarray, *, max_range: float
    ) -> Pose2D:
        self.updates += 1
        return Pose2D(odom.x + 1.0, odom.y, odom.theta)

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid(np.zeros((2, 2), np.int8), 0.05)


def test_slam_hook_gets_scans_and_its_maps_are_written(tmp_path: Path) -> None:
    made: list[FakeSlam] = []

    def factory(ctx: SlamContext) -> FakeSlam:
        made.append(FakeSlam())
        return made[-1]

    seen: list[Pose2D | None] = []

    class Watch:
        def command(self, obs: Observation) -> tuple[float, float]:
            seen.append(obs.slam_pose)
            return 0.1, 0.0

    result = sim.run(
        make(slam={"enabled": True, "every": 1.0}),
        tmp_path / "run",
        hooks=sim.SimHooks(controller=lambda ctx: Watch(), slam=factory),
    )
    assert [s.updates for s in made] == [21, 21]
    assert seen[0] == Pose2D(1.0, 0.0, 0.0)
    assert sorted(p.name for p in result.maps) == ["a.yaml", "b.yaml"]
    assert (tmp_path / "run" / "a.pgm").exists()
    tick = next(r for r in log.read_records(tmp_path / "run" / "log.jsonl") if r["type"] == "tick")
    assert tick["robots"]["a"]["slam"] == [1.0, 0.0, 0.0]


def test_controller_by_import_path_and_unknown_names(tmp_path: Path) -> None:
    allow = sim.SimHooks(allow_imports=True)
    by_path = sim.run(
        make(controller={"type": "collabslam.nav.wander:from_context"}), tmp_path, hooks=allow
    )
    by_name = sim.run(make(controller={"type": "wander"}), tmp_path / "w")
    assert by_path.robots == by_name.robots  # the same factory, the same run
    s = make(controller={"type": "collabslam.nav.wander:nope"})
    with pytest.raises(ScenarioError, match="controller.type: cannot import"):
        sim.run(s, tmp_path / "x", hooks=allow)
    with pytest.raises(ImportNotAllowedError, match="is an import path"):
        sim.run(make(controller={"type": "os:system"}), tmp_path / "v")
    assert not (tmp_path / "v").exists()
    with pytest.raises(ScenarioError, match="unknown controller 'nope'"):
        sim.run(make(controller={"type": "nope"}), tmp_path / "y")
    with pytest.raises(ScenarioError, match="controller.params.sped"):
        sim.run(make(controller={"params": {"sped": 1}}), tmp_path / "z")
    assert not (tmp_path / "x").exists() and not (tmp_path / "z").exists()


def test_existing_outputs_and_bad_starts_write_nothing(tmp_path: Path) -> None:
    sim.run(make(), tmp_path / "run")
    before = (tmp_path / "run" / "log.jsonl").read_bytes()
    with pytest.raises(OutputExistsError):
        sim.run(make(seed=9), tmp_path / "run")
    assert (tmp_path / "run" / "log.jsonl").read_bytes() == before
    in_wall = make(robots=[{"name": "a", "start": [0.05, 0.05, 0.0]}])
    with pytest.raises(ScenarioError, match=r"robots\[0\]\.start"):
        sim.run(in_wall, tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    with pytest.raises(ScenarioError, match="map: .*not found"):
        sim.run(make(map="missing.yaml"), tmp_path / "bad")


def test_offline_detection_reproduces_the_online_one(tmp_path: Path) -> None:
    result = sim.run(make(), tmp_path / "run")
    offline = detect.detect_log(tmp_path / "run" / "log.jsonl", rng=np.random.default_rng(0))
    key = {(d.t, d.detector, d.target) for d in result.detections}
    assert key and key == {(d.t, d.detector, d.target) for d in offline.detections}
    narrow = detect.detect_log(
        tmp_path / "run" / "log.jsonl", fov_deg=10.0, detectors=["a"], rng=np.random.default_rng(0)
    )
    assert {d.detector for d in narrow.detections} <= {"a"}
    assert len(narrow.detections) < len(offline.detections)
    with pytest.raises(ScenarioError, match="max_range: must be in"):
        detect.detect_log(
            tmp_path / "run" / "log.jsonl", max_range=9.0, rng=np.random.default_rng(0)
        )


def test_wander_moves_and_turns_away_from_walls(tmp_path: Path) -> None:
    # Facing the corridor's end wall 1.5 m away: the robot must turn instead of pushing it.
    s = make(duration=20.0, robots=[{"name": "a", "start": [1.5, 7.1, 3.14159]}])
    seen: list[float] = []
    result = sim.run(s, tmp_path / "run", progress=seen.append)
    assert result.robots["a"].distance_m > 3.0
    ticks = [r for r in log.read_records(tmp_path / "run" / "log.jsonl") if r["type"] == "tick"]
    xs = [r["robots"]["a"]["true"][0] for r in ticks]
    assert min(xs) > 0.15 + 0.225 + 0.05  # the end wall's face is at x = 0.15
    assert seen[0] == 0.0 and seen[-1] == pytest.approx(20.0)
