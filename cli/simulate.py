"""``collabslam simulate``: run a scenario (YAML or Stage .world) headless; write the run."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from collabslam.cli.options import (
    OutOpt,
    OverwriteOpt,
    QuietOpt,
    SeedOpt,
    console,
    fail,
    guarded,
    within,
)

if TYPE_CHECKING:
    from collabslam.sim.loop import RunResult
    from collabslam.sim.scenario import Scenario

ScenarioArg = Annotated[
    Path, typer.Argument(help="Scenario YAML, or a Stage .world file.", show_default=False)
]


@guarded(flags={"duration": "--duration", "seed": "--seed", "scans_every": "--scans-every"})
def simulate(
    scenario_file: ScenarioArg,
    out: OutOpt = None,
    duration: Annotated[
        float | None,
        typer.Option(
            help="Simulated seconds (overrides the scenario; .world default 120).",
            callback=within(gt=0),
        ),
    ] = None,
    seed: SeedOpt = None,
    overwrite: OverwriteOpt = False,
    scans_every: Annotated[
        int | None,
        typer.Option(
            "--scans-every",
            help="Log every K-th scan (detect can only use logged scans).",
            callback=within(ge=1),
        ),
    ] = None,
    unknown_free: Annotated[
        bool | None,
        typer.Option(
            "--unknown-free/--unknown-solid",
            help="Treat the map's unknown cells as free (as Stage does) or as walls "
            "(overrides the scenario; default: walls).",
            show_default=False,
        ),
    ] = None,
    allow_imports: Annotated[
        bool,
        typer.Option(
            "--allow-imports",
            help="Let the scenario name its controller or SLAM by import path "
            "(module:factory), which runs that code: only for files you trust.",
        ),
    ] = False,
    quiet: QuietOpt = False,
) -> None:
    """Run a scenario headless; write RUN_DIR/log.jsonl, detections.json, metrics.json and,
    when SLAM runs, one map per robot (RUN_DIR/<robot>.yaml + .pgm)."""
    if out is None:
        raise typer.BadParameter("-o/--out RUN_DIR is required", param_hint="'--out'")
    from collabslam.sim import loop as sim
    from collabslam.sim import scenario, stage

    if scenario_file.suffix.lower() == ".world":
        loaded = stage.load(scenario_file)
    else:
        loaded = scenario.load(scenario_file)
    loaded = loaded.with_overrides(
        duration=duration, seed=seed, scans_every=scans_every, unknown_is_free=unknown_free
    )
    result = _run(loaded, out, overwrite=overwrite, quiet=quiet, allow_imports=allow_imports)
    if result.interrupted:
        fail(
            f"interrupted at t = {result.t_end:.1f} s; {out / sim.LOG_NAME} is valid up to "
            "there and metrics.json says interrupted"
        )
    if not quiet:
        console().print(result.summary(), soft_wrap=True)


def _run(
    loaded: Scenario, out: Path, *, overwrite: bool, quiet: bool, allow_imports: bool
) -> RunResult:
    """Run with a rich progress bar on stderr (simulated time and real-time factor)."""
    from collabslam.sim import loop as sim

    hooks = sim.SimHooks(allow_imports=allow_imports)
    if quiet:
        return sim.run(loaded, out, overwrite=overwrite, hooks=hooks)
    import time

    from rich.progress import BarColumn, Progress, TextColumn

    columns = (TextColumn("simulate"), BarColumn(), TextColumn("{task.fields[status]}"))
    with Progress(*columns, console=console(stderr=True), transient=True) as bar:
        task = bar.add_task("run", total=loaded.duration, status="")
        start = time.perf_counter()

        def progress(t: float) -> None:
            wall = max(time.perf_counter() - start, 1e-9)
            bar.update(
                task,
                completed=t,
                status=f"{t:.1f} / {loaded.duration:g} s  {t / wall:.0f}x real time",
            )

        return sim.run(loaded, out, overwrite=overwrite, hooks=hooks, progress=progress)


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
