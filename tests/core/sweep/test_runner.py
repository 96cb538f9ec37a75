"""Running sweeps: rows, tables, resuming, interruption, executors agreeing, bad folders."""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from collabslam.errors import OutputExistsError, SweepError
from collabslam.geometry import Pose2D
from collabslam.io import mapio
from collabslam.sweep import execute, runner, tasks
from collabslam.sweep import spec as sp
from tests.helpers.maps import OFFICE, pair

SIM = "scenarios/office_2robots.yaml"


def timing(col: str) -> bool:
    return "time" in col or "wall" in col


def untimed(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if not timing(k)} for r in rows]


@pytest.fixture(scope="module")
def pair_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Pose2D]:
    d = tmp_path_factory.mktemp("pair")
    a, b, truth = pair(mapio.read(OFFICE), 30.0)
    mapio.write(d / "a.yaml", a)
    mapio.write(d / "b.yaml", b)
    return d / "a.yaml", d / "b.yaml", truth


def merge_spec(files: tuple[Path, Path, Pose2D], **grid: Any) -> sp.Spec:
    a, b, truth = files
    data = {
        "merge": {
            "pairs": [{"name": "office", "a": str(a), "b": str(b), "truth": truth.to_json()}],
            "grid": {"hypotheses": "1..2", "epsilon": [0, "theta_r/2"], **grid},
        }
    }
    return sp.parse(data, base=Path("."))


def sim_spec(**grid: Any) -> sp.Spec:
    data = {
        "repeats": 1,
        "simulate": {
            "scenario": SIM,
            "duration": 1.0,
            "grid": {
                "robots": [1, 2],
                "controller.type": ["wander"],
                "slam.enabled": [False],
                **grid,
            },
        },
    }
    return sp.parse(data, base=Path("."))


def test_merge_sweep_rows_and_tables(tmp_path: Path, pair_files: Any) -> None:
    spec = merge_spec(pair_files)
    res = runner.run_sweep(spec, tmp_path / "out", execute.InlineExecutor(), plots=False)
    assert (res.total, res.ran, res.skipped, res.interrupted) == (4, 4, 0, False)
    rows = list(res.rows)
    assert [(r["hypotheses"], r["epsilon"]) for r in rows] == [
        (1, "0"),
        (1, "theta_r/2"),
        (2, "0"),
        (2, "theta_r/2"),
    ]
    for r in rows:
        assert r["study"] == "merge" and r["package_version"] == "0.1.0"
        assert r["truth_known"] and r["success"] and r["error_cells"] < 3.0
        assert r["omega_best"] >= r["omega"] > 0.9
        assert r["time_per_hypothesis_s"] == pytest.approx(r["time_s"] / r["hypotheses_evaluated"])
    assert [r["hypotheses_evaluated"] for r in rows] == [2, 6, 4, 12]
    with (tmp_path / "out" / "results.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == 4 and table[1]["epsilon_deg"] == "0.5"
    assert table[0]["cell"] == rows[0]["cell"]
    lines = (tmp_path / "out" / "results.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == rows
    assert res.plots == ()  # plots=False


def test_rerun_resumes_and_another_spec_is_refused(tmp_path: Path, pair_files: Any) -> None:
    out = tmp_path / "out"
    spec = merge_spec(pair_files)
    first = runner.run_sweep(spec, out, execute.InlineExecutor(), plots=False)
    again = runner.run_sweep(spec, out, execute.InlineExecutor(), plots=False)
    assert (again.ran, again.skipped) == (0, 4)
    assert untimed(again.rows) == untimed(first.rows)
    assert again.rows == first.rows  # the stored rows themselves, timings included
    (out / "cells" / f"{first.rows[2]['cell']}.json").unlink()
    third = runner.run_sweep(spec, out, execute.InlineExecutor(), plots=False)
    assert (third.ran, third.skipped) == (1, 3)
    other = merge_spec(pair_files, hypotheses="1..3")
    with pytest.raises(OutputExistsError, match="another sweep specification"):
        runner.run_sweep(other, out, execute.InlineExecutor(), plots=False)
    fresh = runner.run_sweep(other, out, execute.InlineExecutor(), plots=False, overwrite=True)
    assert (fresh.ran, fresh.skipped, fresh.total) == (6, 0, 6)


class _StopAfter:
    """An executor that is interrupted (Ctrl-C) after ``n`` results."""

    name = "stop"
    workers = 1

    def __init__(self, n: int) -> None:
        self.n = n

    def run(self, jobs: Sequence[execute.Task]) -> Iterator[tuple[int, Any]]:
        for i, item in enumerate(execute.InlineExecutor().run(jobs)):
            if i == self.n:
                raise KeyboardInterrupt
            yield item

    def close(self) -> None:
        pass


def test_ctrl_c_keeps_finished_cells_and_a_rerun_finishes(tmp_path: Path, pair_files: Any) -> None:
    out = tmp_path / "out"
    spec = merge_spec(pair_files)
    cut = runner.run_sweep(spec, out, _StopAfter(2), plots=False)
    assert cut.interrupted and cut.ran == 2 and len(cut.rows) == 2
    assert len((out / "results.csv").read_text().splitlines()) == 3  # header + 2 rows
    assert not list((out / "cells").glob(".*.tmp"))
    rest = runner.run_sweep(spec, out, execute.InlineExecutor(), plots=False)
    assert (rest.ran, rest.skipped, len(rest.rows)) == (2, 2, 4)


def test_simulation_study_collects_metrics_per_cell(tmp_path: Path) -> None:
    res = runner.run_sweep(
        sim_spec(seed=[4]), tmp_path / "out", execute.InlineExecutor(), plots=False
    )
    rows = list(res.rows)
    assert [(r["robots"], r["robot_count"], r["seed"]) for r in rows] == [(1, 1, 4), (2, 2, 4)]
    for r in rows:
        assert r["study"] == "simulate" and r["ticks"] == 10 and r["interrupted"] is False
        assert "cpu_time_s" in r and "wall_s" in r and "cpu_s" not in r
        assert "robots.robot_0.distance_m" in r
        assert r["series"] == {"maps": []}
    assert "robots.robot_1.distance_m" in rows[1] and "robots.robot_1.distance_m" not in rows[0]
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0].split(",")
    assert "robots.robot_1.distance_m" in header and "series" not in header
    assert res.notes == ()


def test_repeats_without_a_seed_key_step_the_seed(tmp_path: Path) -> None:
    spec = sp.parse(
        {
            "seed": 10,
            "repeats": 2,
            "simulate": {
                "scenario": SIM,
                "duration": 0.5,
                "grid": {"robots": [1], "slam.enabled": [False], "controller.type": ["wander"]},
            },
        },
        base=Path("."),
    )
    res = runner.run_sweep(spec, tmp_path / "o", execute.InlineExecutor(), plots=False)
    assert [r["seed"] for r in res.rows] == [10, 11]


def both_spec(files: tuple[Path, Path, Pose2D]) -> sp.Spec:
    """The merge and the simulation study in one specification."""
    s = sim_spec(seed=[2])
    return replace(
        merge_spec(files),
        sim_scenario=s.sim_scenario,
        sim_duration=s.sim_duration,
        sim_grid=s.sim_grid,
    )


@pytest.mark.slow
def test_pool_and_dask_local_cluster_give_the_local_results(
    tmp_path: Path, pair_files: Any
) -> None:
    pytest.importorskip(
        "distributed", reason="dask[distributed] not installed (extra 'distributed')"
    )
    spec = both_spec(pair_files)
    inline = runner.run_sweep(spec, tmp_path / "i", execute.InlineExecutor(), plots=False)
    assert inline.total == 6 and {r["study"] for r in inline.rows} == {"merge", "simulate"}
    pool = execute.PoolExecutor(2)
    try:
        pooled = runner.run_sweep(spec, tmp_path / "p", pool, plots=False)
    finally:
        pool.close()
    dask = execute.DaskExecutor(local=2)  # a LocalCluster of two worker processes
    try:
        assert dask.workers == 2
        dasked = runner.run_sweep(spec, tmp_path / "d", dask, plots=False)
    finally:
        dask.close()
    assert (pooled.executor, dasked.executor) == ("pool", "dask-local:2")
    assert len(inline.rows) == len(pooled.rows) == len(dasked.rows) == 6
    assert untimed(inline.rows) == untimed(pooled.rows) == untimed(dasked.rows)


def test_an_unreachable_scheduler_fails_within_the_timeout() -> None:
    pytest.importorskip(
        "distributed", reason="dask[distributed] not installed (extra 'distributed')"
    )
    import time

    t = time.perf_counter()
    with pytest.raises(SweepError, match="cannot reach the Dask scheduler within 1 s"):
        execute.DaskExecutor(address="tcp://127.0.0.1:9", timeout_s=1.0)
    assert time.perf_counter() - t < 15.0
    with pytest.raises(SweepError, match="must look like tcp://HOST:PORT"):
        execute.DaskExecutor(address="localhost:8786")


def test_executor_choice_and_bad_counts() -> None:
    assert isinstance(execute.make_executor(workers=1), execute.InlineExecutor)
    pool = execute.make_executor(workers=3)
    assert isinstance(pool, execute.PoolExecutor) and pool.workers == 3
    with pytest.raises(SweepError, match="not both"):
        execute.make_executor(scheduler="tcp://h:1", dask_local=2)
    with pytest.raises(SweepError, match=">= 1"):
        execute.make_executor(workers=0)


def test_an_unwritable_results_folder_is_one_error(tmp_path: Path, pair_files: Any) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(SweepError, match="cannot write the results folder"):
        runner.run_sweep(merge_spec(pair_files), blocker / "out", execute.InlineExecutor())
    if os.geteuid() != 0:  # root writes anywhere; everyone else is refused a read-only one
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        try:
            with pytest.raises(SweepError, match="Permission denied"):
                runner.run_sweep(merge_spec(pair_files), locked / "o", execute.InlineExecutor())
        finally:
            locked.chmod(0o700)


@pytest.mark.slow
def test_scenario_pairs_take_both_slam_maps_at_each_stage_with_the_true_transform() -> None:
    from collabslam.geometry import relative
    from collabslam.sim import scenario

    sc = scenario.load(SIM).with_overrides(duration=2.0)
    res = tasks.run_pair_stages(sc, (1.0, 2.0), None)
    assert res["robots"] == ("robot_0", "robot_1")
    assert list(res["stages"]) == ["t=1s", "t=2s"]
    a1, _ = res["stages"]["t=1s"]
    a2, b2 = res["stages"]["t=2s"]
    assert (a2.data != -1).sum() >= (a1.data != -1).sum() > 0 and (b2.data != -1).sum() > 0
    s0, s1 = (r.start for r in sc.robots)
    assert s0 is not None and s1 is not None
    assert res["truth"] == relative(s0, s1)
    t = res["truth"]
    assert math.hypot(t.x, t.y) == pytest.approx(15.0, abs=1e-6)


def test_flatten_keeps_lists_apart() -> None:
    scalars, series = tasks.flatten(
        {"a": 1, "coverage": {"blue": {"t90_s": None, "curve": [[0, 0.1]]}}, "maps": ["x"]}
    )
    assert scalars == {"a": 1, "coverage.blue.t90_s": None}
    assert series == {"coverage.blue.curve": [[0, 0.1]], "maps": ["x"]}


class _Counting:
    """The inline executor, counting the tasks of each function."""

    name = "counting"
    workers = 1

    def __init__(self) -> None:
        self.calls: dict[str, int] = {}

    def run(self, jobs: Sequence[execute.Task]) -> Iterator[tuple[int, Any]]:
        for fn, _ in jobs:
            self.calls[fn.__name__] = self.calls.get(fn.__name__, 0) + 1
        yield from execute.InlineExecutor().run(jobs)

    def close(self) -> None:
        pass


@pytest.mark.slow
def test_scenario_pairs_are_simulated_once_and_reused(tmp_path: Path) -> None:
    def spec(n: str) -> sp.Spec:
        pairs = [{"name": "office", "scenario": SIM, "stages": [2.0]}]
        return sp.parse({"merge": {"pairs": pairs, "grid": {"hypotheses": n}}}, base=Path("."))

    out = tmp_path / "out"
    first = _Counting()
    a = runner.run_sweep(spec("1"), out, first, plots=False)
    assert first.calls == {"run_pair_stages": 1, "run_merge_cell": 1}
    assert a.rows[0]["stage"] == "t=2s" and a.rows[0]["truth_known"]
    assert "error_rms_m" in a.rows[0] and (out / "pairs/office/t=2s/a.yaml").exists()
    second = _Counting()
    b = runner.run_sweep(spec("1..2"), out, second, plots=False, overwrite=True)
    assert second.calls == {"run_merge_cell": 2}  # the stored maps, not a new simulation
    assert untimed(b.rows[:1]) == untimed(a.rows)


def test_a_pair_that_cannot_be_merged_is_a_failed_cell() -> None:
    import numpy as np

    from collabslam.grid import OccupancyGrid

    a, b, truth = pair(mapio.read(OFFICE), 30.0)
    empty = OccupancyGrid(np.full((20, 20), -1, np.int8), 0.05)
    cell = sp.Cell(
        "merge", {"pair": "p", "hypotheses": 2, "epsilon_deg": 0.0, "theta_res_deg": 1.0}, 0
    )
    row = tasks.run_merge_cell(cell, tasks.PairData(a, empty, truth))
    assert row["omega"] == 0.0 and row["success"] is False and not row["confident"]
    assert "every cell is unknown" in row["merge_error"]


def test_something_that_is_not_a_scheduler_is_one_error() -> None:
    pytest.importorskip(
        "distributed", reason="dask[distributed] not installed (extra 'distributed')"
    )
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def answer() -> None:  # an HTTP server, say: reads a little, answers, hangs up
        for _ in range(2):
            try:
                conn, _ = server.accept()
            except OSError:
                return
            with conn:
                conn.settimeout(2.0)
                try:
                    conn.recv(4096)
                    conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n" + b"x" * 64)
                except OSError:
                    pass

    t = threading.Thread(target=answer, daemon=True)
    t.start()
    try:
        with pytest.raises(SweepError, match=rf"tcp://127.0.0.1:{port}"):
            execute.DaskExecutor(address=f"tcp://127.0.0.1:{port}", timeout_s=2.0)
    finally:
        server.close()
