"""``collabslam sweep``: the paper's merge study and simulation studies over a grid.

A sweep specification (YAML, docs/sweep.md) or the equivalent options; cells run on a
local process pool (``--workers``, default the CPU count), on a Dask LocalCluster
(``--dask-local N``) or on a running Dask scheduler (``--scheduler tcp://HOST:PORT``).
Writes OUT/results.csv, results.jsonl, the plots and a summary; a rerun resumes.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from collabslam.cli.options import (
    JsonOpt,
    OutOpt,
    OverwriteOpt,
    QuietOpt,
    console,
    emit_json,
    error_line,
    fail,
)

if TYPE_CHECKING:
    from collabslam.sweep.runner import SweepResult
    from collabslam.sweep.spec import Spec

SpecArg = Annotated[
    Path | None,
    typer.Argument(
        help="Sweep specification (YAML); options below add to or replace it.", show_default=False
    ),
]

#: The specification key each option sets (an error about that key names the option).
FLAGS = {
    "merge.grid.hypotheses": "--hypotheses",
    "merge.grid.epsilon": "--epsilon",
    "merge.grid.theta_res": "--theta-res",
    "merge.pairs": "--pair/--run/--pair-scenario",
    "simulate.scenario": "--scenario",
    "simulate.duration": "--duration",
    "simulate.grid": "--grid",
    "repeats": "--repeats",
    "seed": "--seed",
    "workers": "--workers",
    "dask_local": "--dask-local",
    "scheduler": "--scheduler",
}


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def _scalar(text: str) -> Any:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def build_mapping(
    spec_file: Path | None,
    *,
    pairs: list[str],
    runs: list[str],
    pair_scenario: Path | None,
    stages: str | None,
    hypotheses: str | None,
    epsilon: str | None,
    theta_res: str | None,
    scenario: Path | None,
    grid: list[str],
    duration: float | None,
    repeats: int | None,
    seed: int | None,
) -> tuple[dict[str, Any], set[str]]:
    """The specification mapping: the file's, with every given option set in it (paths
    of options made absolute, as they are relative to the working folder). Also returns
    the keys the options set."""
    from collabslam.errors import SweepError
    from collabslam.io.textio import load_yaml

    data: dict[str, Any] = {}
    if spec_file is not None:
        loaded = load_yaml(spec_file, error=SweepError, what="sweep specification")
        if not isinstance(loaded, dict):
            raise SweepError("must be a mapping", path=spec_file)
        data = loaded
    given: set[str] = set()
    new_pairs: list[dict[str, Any]] = []
    for i, text in enumerate(pairs):
        name, eq, files = text.rpartition("=")
        parts = _split(files)
        if len(parts) != 2:
            raise SweepError(f"--pair takes [NAME=]A.yaml,B.yaml; got {text!r}")
        a, b = (str(Path(p).resolve()) for p in parts)
        new_pairs.append({"name": name if eq else f"pair{i}", "a": a, "b": b})
    for i, run in enumerate(runs):
        new_pairs.append({"name": Path(run).name or f"run{i}", "run": str(Path(run).resolve())})
    if pair_scenario is not None:
        new_pairs.append(
            {
                "name": pair_scenario.stem,
                "scenario": str(pair_scenario.resolve()),
                "stages": [_scalar(s) for s in _split(stages or "")],
            }
        )
    merge = data.get("merge") if isinstance(data.get("merge"), dict) else None
    if new_pairs or hypotheses or epsilon or theta_res:
        merge = dict(merge or {})
        data["merge"] = merge
        grid_m = dict(merge.get("grid") or {})
        if new_pairs:
            merge["pairs"] = new_pairs
            given.add("merge.pairs")
        if hypotheses is not None:
            grid_m["hypotheses"] = hypotheses
            given.add("merge.grid.hypotheses")
        if epsilon is not None:
            grid_m["epsilon"] = [_scalar(e) for e in _split(epsilon)]
            given.add("merge.grid.epsilon")
        if theta_res is not None:
            grid_m["theta_res"] = [_scalar(t) for t in _split(theta_res)]
            given.add("merge.grid.theta_res")
        merge["grid"] = grid_m
    if scenario is not None or grid or duration is not None:
        sim = dict(data.get("simulate") or {})
        data["simulate"] = sim
        if scenario is not None:
            sim["scenario"] = str(scenario.resolve())
            given.add("simulate.scenario")
        if duration is not None:
            sim["duration"] = duration
            given.add("simulate.duration")
        if grid:
            g = dict(sim.get("grid") or {})
            for item in grid:
                key, eq, values = item.partition("=")
                if not eq or not key.strip():
                    raise SweepError(f"--grid takes KEY=V1,V2,...; got {item!r}")
                vals = [_scalar(v) for v in _split(values)]
                if key.strip() == "map":
                    vals = [str(Path(str(v)).resolve()) for v in vals]
                g[key.strip()] = vals
            sim["grid"] = g
            given.add("simulate.grid")
    if repeats is not None:
        data["repeats"] = repeats
        given.add("repeats")
    if seed is not None:
        data["seed"] = seed
        given.add("seed")
    return data, given


def sweep(
    spec_file: SpecArg = None,
    out: OutOpt = None,
    workers: Annotated[
        int | None, typer.Option(help="Local worker processes (default: the CPU count).")
    ] = None,
    dask_local: Annotated[
        int | None,
        typer.Option("--dask-local", help="Start a Dask LocalCluster of N worker processes."),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Run on a Dask distributed scheduler at tcp://HOST:PORT."),
    ] = None,
    connect_timeout: Annotated[
        float,
        typer.Option("--connect-timeout", help="Seconds to wait for a Dask scheduler."),
    ] = 10.0,
    pair: Annotated[
        list[str] | None,
        typer.Option(
            help="Merge study: a map pair [NAME=]A.yaml,B.yaml (repeatable).", show_default=False
        ),
    ] = None,
    run: Annotated[
        list[str] | None,
        typer.Option(
            help="Merge study: a simulation run folder's first two maps (repeatable).",
            show_default=False,
        ),
    ] = None,
    pair_scenario: Annotated[
        Path | None,
        typer.Option("--pair-scenario", help="Merge study: a scenario simulated to --stages."),
    ] = None,
    stages: Annotated[
        str | None, typer.Option(help="Seconds at which --pair-scenario's maps are taken.")
    ] = None,
    hypotheses: Annotated[
        str | None, typer.Option(help="Merge study: N values, '1..21' or '1,5,10'.")
    ] = None,
    epsilon: Annotated[
        str | None, typer.Option(help="Merge study: epsilon values, degrees or theta_r/K.")
    ] = None,
    theta_res: Annotated[
        str | None, typer.Option("--theta-res", help="Merge study: theta_r values, degrees.")
    ] = None,
    scenario: Annotated[
        Path | None, typer.Option(help="Simulation study: the base scenario.")
    ] = None,
    grid: Annotated[
        list[str] | None,
        typer.Option(help="Simulation study: KEY=V1,V2,... (repeatable).", show_default=False),
    ] = None,
    duration: Annotated[
        float | None, typer.Option(help="Simulation study: simulated seconds per run.")
    ] = None,
    repeats: Annotated[int | None, typer.Option(help="Repeats of every cell.")] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed (simulation cells, scenario pairs).")
    ] = None,
    overwrite: OverwriteOpt = False,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Draw the PNG plots.")] = True,
    json_out: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Run a merge study (the paper's Fig. 3: best omega vs N, epsilon, theta_r; runtime
    per hypothesis) and/or a simulation study (a grid over scenario fields, metrics.json
    of every run) and write OUT/results.csv, results.jsonl and plots. --pair A,B and --run
    are repeatable; so is --grid KEY=V1,V2 (KEY: robots, map, seed, duration or a dotted
    scenario key such as team_map.coordination)."""
    from collabslam.errors import CollabslamError

    if out is None:
        raise typer.BadParameter("-o/--out OUT_DIR is required", param_hint="'--out'")
    given: set[str] = set()
    try:
        from collabslam.sweep import execute
        from collabslam.sweep import spec as spec_mod

        data, given = build_mapping(
            spec_file,
            pairs=pair or [],
            runs=run or [],
            pair_scenario=pair_scenario,
            stages=stages,
            hypotheses=hypotheses,
            epsilon=epsilon,
            theta_res=theta_res,
            scenario=scenario,
            grid=grid or [],
            duration=duration,
            repeats=repeats,
            seed=seed,
        )
        if spec_file is None and not data:
            fail("give a sweep specification or the options of a study (see --help)")
        base = spec_file.parent if spec_file is not None else Path(".")
        spec = spec_mod.parse(data, base=base, source=spec_file)
        executor = execute.make_executor(
            workers=workers, scheduler=scheduler, dask_local=dask_local, timeout_s=connect_timeout
        )
        given |= {"workers", "dask_local", "scheduler"}
        result = _run(spec, out, executor, overwrite=overwrite, plots=plots, quiet=quiet)
    except CollabslamError as exc:
        flags = {
            k: v
            for k, v in FLAGS.items()
            if k in given or k in ("workers", "dask_local", "scheduler")
        }
        fail(error_line(exc, flags))
        return
    except KeyboardInterrupt:
        fail("interrupted")
        return
    _report(result, spec, json_out=json_out, quiet=quiet)
    if result.interrupted:
        fail(
            f"interrupted: {result.skipped + result.ran} of {result.total} cells done and kept "
            f"in {out}; run the same command again to resume"
        )


def _run(
    spec: Spec, out: Path, executor: Any, *, overwrite: bool, plots: bool, quiet: bool
) -> SweepResult:
    from collabslam.sweep import runner

    if quiet:
        return runner.run_sweep(spec, out, executor, overwrite=overwrite, plots=plots)
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("sweep {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console(stderr=True), transient=True) as bar:
        tasks: dict[str, Any] = {}

        def progress(phase: str, done: int, total: int) -> None:
            if phase not in tasks:
                label = "simulating pairs" if phase == "pairs" else f"cells ({executor.name})"
                tasks[phase] = bar.add_task(label, total=total)
            bar.update(tasks[phase], completed=done, total=total)

        return runner.run_sweep(
            spec, out, executor, overwrite=overwrite, plots=plots, progress=progress
        )


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _report(result: SweepResult, spec: Spec, *, json_out: bool, quiet: bool) -> None:
    from collabslam.sweep import summary

    rows = list(result.rows)
    merge = summary.merge_summary(rows)
    grid_keys = [k for k, _ in spec.sim_grid]
    sim = summary.sim_summary(rows, grid_keys)
    battle = summary.battle_summary(
        rows,
        grid_keys,
        {name: dict(c.sides) for name, c in spec.sim_cases.items()},
        limit=spec.sim_duration,
    )
    head = {
        "out": str(result.out_dir),
        "executor": result.executor,
        "cells": result.total,
        "ran": result.ran,
        "skipped": result.skipped,
        "interrupted": result.interrupted,
        "wall_s": round(result.wall_s, 3),
        "cells_per_s": round(result.cells_per_s, 3),
        "plots": [p.name for p in result.plots],
        "notes": list(result.notes),
    }
    if json_out:
        emit_json({**head, "merge": merge, "simulate": sim, "battle": battle})
        return
    err = console(stderr=True)
    for note in result.notes:
        err.print(f"collabslam: {note}", soft_wrap=True)
    if quiet:
        return
    from rich import box
    from rich.table import Table

    con = console()
    if not con.is_terminal:  # a pipe or file gets whole tables, not 80-column ones
        con.width = 160
    if merge:
        theta = sorted({m["theta_res_deg"] for m in merge})
        t = Table(
            title="merge study: best omega so far over N; CPU time per hypothesis (ms)",
            box=box.SIMPLE_HEAD,
            padding=(0, 1),
        )
        cols = [
            "pair",
            "stage",
            *(["θr"] if len(theta) > 1 else []),
            "ε",
            "N",
            "ω@Nmax",
            "ω best",
            "N flat",
            "ms/hyp",
            "±",
            "ok",
            "err",
        ]
        for c in cols:
            t.add_column(c, justify="left" if c in ("pair", "stage") else "right", no_wrap=True)
        for m in merge:
            cells = [str(m["pair"]), str(m["stage"])]
            if len(theta) > 1:
                cells.append(f"{m['theta_res_deg']:g}")
            eps = str(m["epsilon"]).replace("theta_r", "θr")
            cells += [
                eps,
                f"{m['n'][0]}..{m['n'][-1]}",
                _fmt(m["omega_at_n_max"]),
                _fmt(m["omega_so_far"][-1]),
                str(m["n_flat"]),
                _fmt(1000 * (m["cpu_time_per_hypothesis_mean_s"] or 0.0), 1),
                _fmt(1000 * (m["cpu_time_per_hypothesis_std_s"] or 0.0), 1),
                _fmt(m.get("success_rate"), 2),
                _fmt(m.get("error_cells_median"), 1),
            ]
            t.add_row(*cells)
        con.print(t)
    if sim:
        keys = [k for k in grid_keys if k != "seed"]
        t = Table(title="simulation study (mean over seeds)", box=box.SIMPLE_HEAD, padding=(0, 1))
        for c in [*keys, "runs", "t90 s", "std", "t95 s", "coverage", "x real time"]:
            t.add_column(c, justify="right")
        for s in sim:
            t.add_row(
                *(str(s[k]) for k in keys),
                str(s["runs"]),
                _fmt(s["t90_s_mean"], 1),
                _fmt(s["t90_s_std"], 1),
                _fmt(s["t95_s_mean"], 1),
                _fmt(s["coverage_final_mean"]),
                _fmt(s["real_time_factor_mean"], 1),
            )
        con.print(t)
    if battle:
        keys = [k for k in grid_keys if k not in ("seed", "case")]
        t = Table(
            title="battle tournament (both cases of a match-up together)",
            box=box.SIMPLE_HEAD,
            padding=(0, 1),
        )
        for c in [
            *keys,
            "match-up (A vs B)",
            "games",
            "A wins",
            "B wins",
            "draws",
            "A win rate",
            "median t_end s",
            "ended",
        ]:
            t.add_column(c, justify="left" if c.startswith("match") else "right")
        for b in battle:
            wins = list(b["wins"].values()) + [0, 0]
            t.add_row(
                *(str(b[k]) for k in keys),
                b["matchup"],
                str(b["games"]),
                str(wins[0]),
                str(sum(wins[1:])),
                str(b["draws"]),
                f"{b['win_rate']:.0%}",
                _fmt(b["t_end_median"], 0),
                f"{b['ended_before_limit']}/{b['games']}",
            )
        con.print(t)
    err.print(
        f"{result.out_dir}: {result.ran} cells run, {result.skipped} already done, "
        f"{result.total} in all, {result.wall_s:.1f} s on {result.executor} "
        f"({result.cells_per_s:.2f} cells/s); results.csv, results.jsonl"
        + (f", {len(result.plots)} plots" if result.plots else ""),
        soft_wrap=True,
    )


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)
