"""``collabslam slam``: build a map from a ROS 1 or ROS 2 bag with the per-robot SLAM."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from collabslam.cli.options import JsonOpt, OverwriteOpt, QuietOpt, emit_json, guarded, within

BagArg = Annotated[Path, typer.Argument(help="ROS 1 .bag file or ROS 2 bag folder.")]


@guarded
def slam(
    bag: BagArg,
    out: Annotated[Path, typer.Option("--out", "-o", help="Map YAML to write.")],
    scan_topic: Annotated[
        str | None, typer.Option(help="LaserScan topic (default: the only one).")
    ] = None,
    odom_frame: Annotated[str, typer.Option(help="Odometry frame of /tf.")] = "odom",
    base_frame: Annotated[str, typer.Option(help="Robot base frame of /tf.")] = "base_link",
    resolution: Annotated[
        float, typer.Option(help="Map cell size, metres.", callback=within(ge=0.005, le=10.0))
    ] = 0.05,
    no_matching: Annotated[
        bool, typer.Option("--no-matching", help="Map at the odometry poses (no scan matching).")
    ] = False,
    max_scans: Annotated[
        int | None, typer.Option(min=1, help="Use only the first N scans.")
    ] = None,
    probabilities: Annotated[
        Path | None,
        typer.Option("--probabilities", help="Also write probabilities (scale-mode YAML + PNG)."),
    ] = None,
    deskew: Annotated[
        bool, typer.Option("--deskew", help="Undo the motion during each sweep (time_increment).")
    ] = False,
    overwrite: OverwriteOpt = False,
    as_json: JsonOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Build a map_server map from a bag's laser scans and /tf odometry."""
    from collabslam.io import mapio
    from collabslam.io.outputs import OutputSet

    # Every output is checked before any work; the map and the probabilities appear
    # together or not at all.
    targets = [*mapio.map_files(out)]
    if probabilities is not None:
        targets += mapio.map_files(probabilities, ".png")
    with OutputSet(targets, overwrite=overwrite) as outputs:
        _slam(
            bag, out, outputs, scan_topic, odom_frame, base_frame, resolution, no_matching,
            max_scans, probabilities, deskew, as_json, quiet,
        )  # fmt: skip


def _slam(
    bag: Path,
    out: Path,
    outputs: Any,
    scan_topic: str | None,
    odom_frame: str,
    base_frame: str,
    resolution: float,
    no_matching: bool,
    max_scans: int | None,
    probabilities: Path | None,
    deskew: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    import time

    from rich.progress import Progress

    from collabslam.cli.options import console
    from collabslam.io import mapio
    from collabslam.io.bag import read_scans
    from collabslam.slam.mapper import Slam, SlamConfig, write_probabilities

    data = read_scans(
        bag, scan_topic=scan_topic, odom_frame=odom_frame, base_frame=base_frame,
        max_scans=max_scans, deskew=deskew,
    )  # fmt: skip
    mapper = Slam(
        SlamConfig(resolution=resolution, matching=not no_matching, laser_pose=data.laser_pose)
    )
    start = time.perf_counter()
    with Progress(console=console(stderr=True), disable=quiet, transient=True) as progress:
        task = progress.add_task(f"slam {bag.name}", total=len(data.scans))
        for scan in data.scans:
            mapper.update(scan.odom, scan.ranges, scan.angles, max_range=data.range_max)
            progress.advance(task)
    elapsed = time.perf_counter() - start
    grid = mapper.grid()
    mapio.stage(outputs, out, grid)
    if probabilities is not None:
        write_probabilities(probabilities, mapper.probabilities(), out=outputs)
    outputs.commit()
    stats = mapper.stats
    summary = {
        "bag": str(bag), "map": str(out), "topic": data.topic, "scans": len(data.scans),
        "dropped_scans": data.dropped, "invalid_beams": data.invalid_beams,
        "duration_s": data.duration, "size_cells": [grid.width, grid.height],
        "final_pose": mapper.pose.to_json(), "matching": stats.to_json(), "time_s": elapsed,
    }  # fmt: skip
    if as_json:
        emit_json(summary)
    elif not quiet:
        console(stderr=True).print(
            f"{out}: {grid.width} x {grid.height} cells at {resolution} m from {len(data.scans)} "
            f"scans on {data.topic} ({data.duration:.0f} s of data, {data.dropped} dropped); "
            f"matched {stats.matched}, rejected {stats.rejected}; {elapsed:.1f} s"
        )


def register(app: typer.Typer) -> None:
    app.command("slam")(slam)
