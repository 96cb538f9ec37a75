"""``collabslam detect LOG``: re-run robot detection (Algorithm 1) on a log; write hints."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from collabslam.cli.options import (
    OutOpt,
    OverwriteOpt,
    SeedOpt,
    console,
    emit_json,
    guarded,
    within,
)

LogArg = Annotated[Path, typer.Argument(help="Run log (log.jsonl).", show_default=False)]


@guarded(flags={"fov_deg": "--fov", "max_range": "--range", "detectors": "--detectors"})
def detect(
    log_file: LogArg,
    out: OutOpt = None,
    fov: Annotated[
        float | None,
        typer.Option(
            help="Field of view, degrees (at most the logged LIDAR's).",
            callback=within(gt=0, le=360),
        ),
    ] = None,
    range_m: Annotated[
        float | None,
        typer.Option(
            "--range",
            help="Detection range, metres (at most the logged LIDAR's).",
            callback=within(gt=0),
        ),
    ] = None,
    detectors: Annotated[
        str | None, typer.Option(help="Comma-separated detector robots (default: the scenario's).")
    ] = None,
    seed: SeedOpt = None,
    overwrite: OverwriteOpt = False,
) -> None:
    """Recompute detections from a log's true poses and logged scans; write the hints JSON
    that `merge --hints` reads (to -o, or to stdout)."""
    import numpy as np

    from collabslam.io import log, outputs
    from collabslam.sim import detect as algorithm

    if out is not None:
        outputs.check_target(out, overwrite=overwrite)  # before any work
    if seed is None:
        seed = log.read_log_header(log_file).seed
    names = None if detectors is None else [n.strip() for n in detectors.split(",") if n.strip()]
    result = algorithm.detect_log(
        log_file, fov_deg=fov, max_range=range_m, detectors=names, rng=np.random.default_rng(seed)
    )
    for warning in result.warnings:
        typer.echo(f"collabslam: warning: {log_file}: {warning}", err=True)
    from collabslam.io.hints import hints_json

    hints = hints_json(list(result.detections))
    if out is None:
        emit_json(hints)
    else:
        outputs.write_bytes(out, (json.dumps(hints, indent=1) + "\n").encode(), overwrite=overwrite)
    target = f" -> {out}" if out else ""
    console(stderr=True).print(result.summary() + target, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("detect")(detect)
