"""Reading a run log for drawing: arrays, the collaboration fields, partial logs, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import LogFormatError
from collabslam.geometry import Pose2D
from collabslam.render.run import read_run
from tests.helpers import runs


def test_reads_poses_scans_and_detections(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=2.0))
    assert run.names == ["a", "b"] and run.finished and run.notes == ()
    assert len(run.times) == 21 and run.t_end == pytest.approx(2.0)
    a = run.robots[0]
    assert a.start == Pose2D(1.0, 1.0, 0.0) and a.team == "blue"
    assert a.true[10] == pytest.approx([1.5, 1.0, 0.0])
    assert a.own[10] == pytest.approx([0.5, 0.0, 0.0])  # its own frame: its start
    scans = run.scans["b"]
    assert scans.ranges.shape == (21, runs.BEAMS) and scans.tick.tolist() == list(range(21))
    expected = runs.ranges_in_room(*runs.true_pose("b", 1.0))
    got = scans.ranges[10]
    assert np.array_equal(np.isinf(got), np.isinf(expected))  # null -> inf
    assert got[np.isfinite(got)] == pytest.approx(expected[np.isfinite(expected)], abs=6e-4)
    assert [d.t for d in run.detections] == pytest.approx([0.5, 1.5])
    assert run.truth is not None and run.truth.shape == runs.room_grid().shape
    assert run.tick_at(0.55) == 5 and run.tick_at(-1.0) == 0 and run.tick_at(99.0) == 20


def test_collaboration_fields(tmp_path: Path) -> None:
    run = read_run(runs.write_run(tmp_path, duration=3.0, collab=True, merge_t=2.0))
    a, b = run.robots
    assert not np.isfinite(b.team_pose[19, 0]) and np.isfinite(b.team_pose[20, 0])
    assert np.isnan(a.goal[19]).all() and a.goal[25] == pytest.approx([5.0, 1.0])
    # the path was logged at ticks 0 and 20 only: it holds in between
    assert [k for k, _ in a.paths] == [0, 20]
    assert a.path_at(10) == pytest.approx(np.array([[0.0, 0.0], [1.0, 0.0]]))
    late = a.path_at(30)
    assert late is not None and late[-1] == pytest.approx([5.0, 1.0])
    (m,) = run.merges
    assert m.pair == ("a", "b") and m.accepted and m.omega == pytest.approx(0.97)
    assert m.new == Pose2D(7.0, 2.0, math.pi) and m.old is None and m.source == "rendezvous"
    assert run.ignored == {} and not any("not drawn" in n for n in run.notes)
    (shot,) = run.shots
    assert (shot.shooter, shot.target, shot.hit) == ("a", "b", True) and shot.t == m.t
    b0, b1 = run.health_at("b", 0.0), run.health_at("b", m.t)
    assert b0 is not None and b0.health == 100.0 and b1 is not None and b1.health == 75.0
    assert run.health_at("b", m.t - 0.05) == b0
    # the team frame is a's start frame: true * inverse(team pose) for every sample
    frame = run.team_frame("blue")
    assert frame is not None
    assert frame.as_array() == pytest.approx(np.array(runs.STARTS["a"]), abs=1e-5)
    assert run.has_team_poses and run.team_frame("nobody") is None


def test_unfinished_and_cut_logs_keep_what_is_there(tmp_path: Path) -> None:
    path = runs.write_run(tmp_path, duration=1.0, summary=False)
    run = read_run(path)
    assert not run.finished and any("unfinished" in n for n in run.notes)
    data = runs.lines(path)
    path.write_bytes(b"".join(data[:-1]) + data[-1][:30])  # the last scan line cut
    cut = read_run(path)
    assert any(f"line {len(data)} is cut off" in n for n in cut.notes)
    assert len(cut.times) == 11 and cut.scans["b"].t.size == 10  # tick 10's b scan lost


def test_header_only_log_draws_the_starts(tmp_path: Path) -> None:
    path = runs.write_run(tmp_path, duration=1.0)
    path.write_bytes(runs.lines(path)[0])
    run = read_run(path)
    assert len(run.times) == 1 and run.robots[1].true[0] == pytest.approx(runs.STARTS["b"])
    assert any("no ticks" in n for n in run.notes)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda p: runs.set_version(p, 2), "version 2"),
        (lambda p: runs.set_version(p, 0), "version 0"),
        (lambda p: p.write_bytes(b""), "empty file"),
        (lambda p: p.write_bytes(runs.lines(p)[0][:40]), "line 1: truncated"),
        (
            lambda p: p.write_bytes(b"".join(runs.lines(p)[:2]) + b'{"type": "weird", "t": 0}\n'),
            "unexpected record type 'weird'",
        ),  # fmt: skip
        (
            lambda p: p.write_bytes(
                b"".join(runs.lines(p)[:2])
                + b'{"type": "scan", "t": 0, "robot": "a", "ranges_mm": [1]}\n'
            ),
            "line 3: scan of a has 1 ranges",
        ),  # fmt: skip
        (
            lambda p: p.write_bytes(b"".join(runs.lines(p)[:1]) + b'{"type": "tick", "t": 0}\n'),
            "line 2: record without the fields",
        ),  # fmt: skip
    ],
)
def test_bad_logs_name_the_file_and_problem(tmp_path: Path, mutate, message: str) -> None:  # type: ignore[no-untyped-def]
    path = runs.write_run(tmp_path, duration=0.5)
    mutate(path)
    with pytest.raises(LogFormatError, match=message) as info:
        read_run(path)
    assert "log.jsonl" in str(info.value)


def test_missing_truth_map_is_a_note_and_run_folder_is_accepted(tmp_path: Path) -> None:
    runs.write_run(tmp_path, duration=0.5)
    (tmp_path / "room.yaml").unlink()
    run = read_run(tmp_path)  # the folder
    assert run.truth is None and any("room.yaml not found" in n for n in run.notes)
    assert set(run.robot_maps) == set()  # the synthetic run writes no robot maps


def test_final_maps_beside_the_log(tmp_path: Path) -> None:
    from collabslam.io import mapio

    runs.write_run(tmp_path, duration=0.5)
    mapio.write(tmp_path / "a.yaml", runs.room_grid())
    mapio.write(tmp_path / "team_red.yaml", runs.room_grid())
    run = read_run(tmp_path / "log.jsonl")
    assert set(run.robot_maps) == {"a"} and set(run.team_maps) == {"red"}
