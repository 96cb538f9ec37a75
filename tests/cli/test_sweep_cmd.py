"""``collabslam sweep``: the results folder, options equal to a specification, bad input."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from collabslam.cli.app import app
from collabslam.io import mapio
from tests.helpers.maps import OFFICE, pair

runner = CliRunner()


@pytest.fixture(scope="module")
def maps(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("maps")
    a, b, _ = pair(mapio.read(OFFICE), 30.0)
    mapio.write(d / "a.yaml", a)
    mapio.write(d / "b.yaml", b)
    return d / "a.yaml", d / "b.yaml"


def write_spec(path: Path, maps: tuple[Path, Path], grid: str = 'hypotheses: "1..2"') -> Path:
    path.write_text(
        f"merge:\n  pairs: [{{name: office, a: {maps[0]}, b: {maps[1]}}}]\n"
        f"  grid: {{{grid}, epsilon: [0, theta_r/2]}}\n"
    )
    return path


def rows(out: Path) -> list[dict[str, str]]:
    with (out / "results.csv").open() as f:
        return list(csv.DictReader(f))


def untimed(table: list[dict[str, str]]) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if "time" not in k and "wall" not in k} for r in table]


def test_sweep_writes_results_and_summarises(tmp_path: Path, maps: tuple[Path, Path]) -> None:
    spec = write_spec(tmp_path / "s.yaml", maps)
    out = tmp_path / "out"
    res = runner.invoke(app, ["sweep", str(spec), "-o", str(out), "--workers", "1", "--no-plots"])
    assert res.exit_code == 0, res.output
    assert "merge study" in res.stdout and "office" in res.stdout
    table = rows(out)
    assert len(table) == 4 and {r["study"] for r in table} == {"merge"}
    assert {"time_s", "time_per_hypothesis_s", "package_version"} <= set(table[0])
    assert (out / "results.jsonl").exists() and (out / "sweep.json").exists()
    again = runner.invoke(
        app, ["sweep", str(spec), "-o", str(out), "--workers", "1", "--no-plots", "--json"]
    )
    assert again.exit_code == 0, again.output
    summary = json.loads(again.stdout)
    assert (summary["ran"], summary["skipped"], summary["cells"]) == (0, 4, 4)
    assert summary["merge"][0]["n"] == [1, 2] and summary["executor"] == "inline"


def test_options_run_the_same_cells_as_the_file(tmp_path: Path, maps: tuple[Path, Path]) -> None:
    spec = write_spec(tmp_path / "s.yaml", maps)
    a = runner.invoke(
        app, ["sweep", str(spec), "-o", str(tmp_path / "a"), "--workers", "1", "--no-plots", "-q"]
    )
    b = runner.invoke(
        app,
        [
            "sweep",
            "-o",
            str(tmp_path / "b"),
            "--workers",
            "1",
            "--no-plots",
            "-q",
            "--pair",
            f"office={maps[0]},{maps[1]}",
            "--hypotheses",
            "1..2",
            "--epsilon",
            "0,theta_r/2",
        ],
    )
    assert a.exit_code == 0 and b.exit_code == 0, a.output + b.output
    assert untimed(rows(tmp_path / "a")) == untimed(rows(tmp_path / "b"))
    # an option replaces the file's value
    c = runner.invoke(
        app,
        [
            "sweep",
            str(spec),
            "-o",
            str(tmp_path / "c"),
            "--workers",
            "1",
            "--no-plots",
            "-q",
            "--hypotheses",
            "3",
        ],
    )
    assert c.exit_code == 0, c.output
    assert {r["hypotheses"] for r in rows(tmp_path / "c")} == {"3"}


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--hypotheses", "0..2"], "--hypotheses: every N must be >= 1"),
        (["--epsilon", "big"], "--epsilon: 'big' is not degrees"),
        (["--workers", "0"], "--workers: must be >= 1"),
        (["--scheduler", "localhost:1"], "--scheduler: scheduler address 'localhost:1' must look"),
        (["--dask-local", "2", "--scheduler", "tcp://h:1"], "not both"),
    ],
)
def test_bad_options_are_one_line(
    tmp_path: Path, maps: tuple[Path, Path], args: list[str], needle: str
) -> None:
    res = runner.invoke(
        app, ["sweep", "-o", str(tmp_path / "o"), "--pair", f"{maps[0]},{maps[1]}", *args]
    )
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("collabslam: error: "), res.stderr
    assert needle in lines[0]


def test_bad_specifications_and_folders_are_one_line(
    tmp_path: Path, maps: tuple[Path, Path]
) -> None:
    bad = write_spec(tmp_path / "bad.yaml", maps, grid="hypothesis: 3")
    res = runner.invoke(app, ["sweep", str(bad), "-o", str(tmp_path / "o")])
    assert res.exit_code == 1
    assert res.stderr.strip() == (
        f"collabslam: error: {bad}: merge.grid.hypothesis: unknown key (did you mean "
        "'hypotheses'?); known keys: epsilon, hypotheses, theta_res"
    )
    empty = write_spec(tmp_path / "empty.yaml", maps, grid="hypotheses: []")
    res = runner.invoke(app, ["sweep", str(empty), "-o", str(tmp_path / "o")])
    assert res.exit_code == 1 and "merge.grid.hypotheses: is empty" in res.stderr
    good = write_spec(tmp_path / "good.yaml", maps)
    out = tmp_path / "o"
    assert (
        runner.invoke(
            app, ["sweep", str(good), "-o", str(out), "--workers", "1", "--no-plots", "-q"]
        ).exit_code
        == 0
    )
    other = write_spec(tmp_path / "other.yaml", maps, grid='hypotheses: "1..3"')
    res = runner.invoke(app, ["sweep", str(other), "-o", str(out), "--workers", "1"])
    assert res.exit_code == 1
    assert "another sweep specification (pass --overwrite to replace it)" in res.stderr
    res = runner.invoke(app, ["sweep", "-o", str(out)])
    assert res.exit_code == 1 and "give a sweep specification or the options" in res.stderr


def test_dask_options_without_dask_say_how_to_install(
    tmp_path: Path, maps: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    res = runner.invoke(
        app,
        ["sweep", "-o", str(tmp_path / "o"), "--pair", f"{maps[0]},{maps[1]}", "--dask-local", "2"],
    )
    assert res.exit_code == 1
    assert "pip install 'collabslam[distributed]'" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_an_unreachable_scheduler_is_one_line(tmp_path: Path, maps: tuple[Path, Path]) -> None:
    pytest.importorskip(
        "distributed", reason="dask[distributed] not installed (extra 'distributed')"
    )
    res = runner.invoke(
        app,
        [
            "sweep",
            "-o",
            str(tmp_path / "o"),
            "--pair",
            f"{maps[0]},{maps[1]}",
            "--scheduler",
            "tcp://127.0.0.1:9",
        ],
    )
    assert res.exit_code == 1
    assert "--scheduler: cannot reach the Dask scheduler within 10 s" in res.stderr
