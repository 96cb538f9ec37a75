"""``collabslam slam``: build a map from a ROS 1/2 bag or a CARMEN log with the per-robot SLAM."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from collabslam.cli.options import JsonOpt, OverwriteOpt, QuietOpt, emit_json, guarded, within

SourceArg = Annotated[
    Path, typer.Argument(help="ROS 1 .bag file, ROS 2 bag folder, or CARMEN log (.log/.clf[.gz]).")
]


def _drift(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    parts = text.split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise typer.BadParameter(f"expected 'a,b' (two numbers >= 0), got {text!r}") from None
    if not (a >= 0 and b >= 0) or a == float("inf") or b == float("inf"):
        raise typer.BadParameter(f"expected two finite numbers >= 0, got {text!r}")
    return a, b


@guarded
def slam(
    source: SourceArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Map YAML to write.")],
    scan_topic: Annotated[
        str | None,
        typer.Option(help="LaserScan topic, or CARMEN laser message (default: the only one)."),
    ] = None,
    odom_frame: Annotated[str, typer.Option(help="Odometry frame of /tf (bags).")] = "odom",
    base_frame: Annotated[str, typer.Option(help="Robot base frame of /tf (bags).")] = "base_link",
    resolution: Annotated[
        float, typer.Option(help="Map cell size, metres.", callback=within(ge=0.005, le=10.0))
    ] = 0.05,
    no_matching: Annotated[
        bool, typer.Option("--no-matching", help="Map at the odometry poses (no scan matching).")
    ] = False,
    no_loop_closure: Annotated[
        bool, typer.Option("--no-loop-closure", help="Scan matching without loop closure.")
    ] = False,
    max_range: Annotated[
        float | None,
        typer.Option(min=0.1, help="Usable range, metres: longer readings count as no return."),
    ] = None,
    max_scans: Annotated[
        int | None, typer.Option(min=1, help="Use only the first N scans.")
    ] = None,
    trajectory: Annotated[
        Path | None,
        typer.Option("--trajectory", help="Also write the SLAM trajectory (TUM, one line a scan)."),
    ] = None,
    odom_noise: Annotated[
        str | None,
        typer.Option(
            "--odom-noise",
            help="Add seeded odometry drift a,b (relative translation, rotation error).",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of --odom-noise.")] = 0,
    probabilities: Annotated[
        Path | None,
        typer.Option("--probabilities", help="Also write probabilities (scale-mode YAML + PNG)."),
    ] = None,
    deskew: Annotated[
        bool, typer.Option("--deskew", help="Undo the motion during each sweep (bags).")
    ] = False,
    overwrite: OverwriteOpt = False,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Build a map_server map from a bag's or a CARMEN log's laser scans and odometry."""
    import numpy as np
    from rich.progress import Progress

    from collabslam.cli.options import console
    from collabslam.io import mapio
    from collabslam.io.outputs import OutputSet
    from collabslam.io.scans import encode_tum, read_scans
    from collabslam.slam.mapper import SlamConfig, write_probabilities
    from collabslam.slam.offline import OdometryDrift, run_log

    drift = _drift(odom_noise)
    # Every output is checked before any work; the map, the probabilities and the
    # trajectory appear together or not at all.
    targets = [*mapio.map_files(out)]
    if probabilities is not None:
        targets += mapio.map_files(probabilities, ".png")
    if trajectory is not None:
        targets.append(trajectory)
    with OutputSet(targets, overwrite=overwrite) as outputs:
        data = read_scans(
            source, scan_topic=scan_topic, odom_frame=odom_frame, base_frame=base_frame,
            max_scans=max_scans, deskew=deskew,
        )  # fmt: skip
        config = SlamConfig(
            resolution=resolution, matching=not no_matching,
            loop_closure=not (no_matching or no_loop_closure),
        )  # fmt: skip
        with Progress(console=console(stderr=True), disable=quiet, transient=True) as progress:
            task = progress.add_task(f"slam {source.name}", total=len(data.scans))
            run = run_log(
                data, config, max_range=max_range,
                drift=None if drift is None else OdometryDrift(*drift),
                rng=np.random.default_rng(seed),
                progress=lambda n: progress.update(task, completed=n),
            )  # fmt: skip
        grid = run.slam.grid()
        mapio.stage(outputs, out, grid)
        if probabilities is not None:
            write_probabilities(probabilities, run.slam.probabilities(), out=outputs)
        if trajectory is not None:
            outputs.stage_bytes(trajectory, encode_tum(run.stamps, run.trajectory))
        outputs.commit()
    stats = run.slam.stats
    summary = {
        "source": str(source), "bag": str(source), "map": str(out), "topic": data.topic,
        "scans": len(data.scans),
        "dropped_scans": data.dropped, "invalid_beams": data.invalid_beams,
        "duration_s": data.duration, "size_cells": [grid.width, grid.height],
        "max_range_m": run.max_range, "final_pose": run.slam.pose.to_json(),
        "matching": stats.to_json(), "time_s": run.seconds,
        "trajectory": None if trajectory is None else str(trajectory),
    }  # fmt: skip
    if as_json:
        emit_json(summary)
    elif not quiet:
        console(stderr=True).print(
            f"{out}: {grid.width} x {grid.height} cells at {resolution} m from {len(data.scans)} "
            f"scans on {data.topic} ({data.duration:.0f} s of data, {data.dropped} dropped); "
            f"matched {stats.matched}, rejected {stats.rejected}, loops closed "
            f"{stats.loop_closures}; {run.seconds:.1f} s"
        )


def register(app: typer.Typer) -> None:
    app.command("slam")(slam)
