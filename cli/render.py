"""``collabslam render SOURCE -o OUT``: a run log or laser records (ROS bag) to a PNG, GIF or
MP4; a run log to a ROS 2 bag (MCAP) or a ROS 1 bag. OUT's extension picks the output."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

from collabslam.cli.options import OverwriteOpt, QuietOpt, console, guarded

SourceArg = Annotated[
    Path, typer.Argument(help="A run's log.jsonl (maps found beside it) or a ROS 1/2 bag.")
]
OutArg = Annotated[
    Path, typer.Option("--out", "-o", help=".png, .gif, .mp4, .mcap (ROS 2) or .bag (ROS 1).")
]
KINDS = ("png", "gif", "mp4", "mcap", "bag")


def _pair(text: str, name: str, n: int) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.replace("x", ",").split(","))
    except ValueError:
        values = ()
    if len(values) != n:
        raise typer.BadParameter(f"expected {n} numbers, got {text!r}", param_hint=name)
    return values


@guarded
def render(
    source: SourceArg,
    out: OutArg,
    time: Annotated[
        float | None, typer.Option("--time", help="PNG: the time, s (default: the end).")
    ] = None,
    fps: Annotated[float, typer.Option(min=0.1, help="Video frames per second.")] = 10.0,
    speed: Annotated[
        float, typer.Option(min=0.01, help="Seconds of the source per second of video.")
    ] = 1.0,
    size: Annotated[str, typer.Option(help="Frame size WIDTHxHEIGHT, pixels.")] = "1280x720",
    t_from: Annotated[float | None, typer.Option("--from", help="Start, s.")] = None,
    t_to: Annotated[float | None, typer.Option("--to", help="End, s.")] = None,
    maps: Annotated[str, typer.Option(help="auto, robots, teams or none.")] = "auto",
    beams: Annotated[bool, typer.Option("--beams", help="Draw the LIDAR beams.")] = False,
    trail: Annotated[
        float | None,
        typer.Option(
            min=0,
            help="Seconds of trail (default: all in a PNG, 30 in a video).",
            show_default=False,
        ),
    ] = None,
    estimates: Annotated[
        bool, typer.Option("--estimates", help="Also draw each robot's own pose estimate.")
    ] = False,
    map_yaml: Annotated[
        Path | None,
        typer.Option("--map", help="Run: the ground-truth map; bag: a map drawn underneath."),
    ] = None,
    map_pose: Annotated[
        str | None,
        typer.Option(
            help="Bag: x,y,theta of --map's (and --trajectory's) frame in the odometry frame."
        ),
    ] = None,
    trajectory: Annotated[
        Path | None, typer.Option(help="Bag: a TUM trajectory (e.g. SLAM) to draw.")
    ] = None,
    scan_topic: Annotated[
        str | None, typer.Option(help="Bag: LaserScan topic (default: found).")
    ] = None,
    odom_frame: Annotated[
        str | None, typer.Option(help="Bag: odometry frame (default: found).")
    ] = None,
    base_frame: Annotated[
        str | None, typer.Option(help="Bag: base frame (default: found).")
    ] = None,
    map_every: Annotated[
        float, typer.Option(min=0.01, help="Export: seconds between map messages.")
    ] = 5.0,
    overwrite: OverwriteOpt = False,
    quiet: QuietOpt = False,
) -> None:
    """Draw a run or a bag as a picture or a video, or export a run as a ROS bag."""
    if out.suffix.lower().lstrip(".") not in KINDS:
        raise typer.BadParameter(f"the output must end in .{', .'.join(KINDS)}", param_hint="-o")
    from collabslam.geometry import Pose2D
    from collabslam.render import export, output, pipeline
    from collabslam.render.scene import MapMode, RenderOptions
    from collabslam.render.sources import SourceOptions

    kind = output.OutputKind(out.suffix.lower().lstrip("."))
    width, height = (int(v) for v in _pair(size, "--size", 2))
    try:
        mode = MapMode(maps)
    except ValueError:
        raise typer.BadParameter(
            "choose auto, robots, teams or none", param_hint="--maps"
        ) from None
    pose = Pose2D(*_pair(map_pose, "--map-pose", 3)) if map_pose else None
    err = console(stderr=True)
    with output.staged(out, overwrite=overwrite) as tmp:  # refuses before any work
        if trail is None:
            trail = float("inf") if kind is output.OutputKind.PNG else 30.0
        opts = RenderOptions(width=width, height=height, maps=mode, beams=beams, trail_s=trail,
                             estimates=estimates)  # fmt: skip
        src = pipeline.open_source(
            source, opts, truth_map=map_yaml, map_pose=pose, trajectory=trajectory,
            scan_options=SourceOptions(scan_topic, odom_frame, base_frame),
        )  # fmt: skip
        for note in src.notes:
            typer.echo(f"collabslam: {source}: {note}", err=True)
        with _bar(
            err,
            f"render {out.name}",
            disable=quiet or kind is output.OutputKind.PNG or not err.is_terminal,
        ) as step:
            done = pipeline.write(
                src, tmp, kind, at=time, fps=fps, speed=speed, t_from=t_from, t_to=t_to,
                export_options=export.ExportOptions(map_every_s=map_every), progress=step,
            )  # fmt: skip
    if quiet:
        return
    if isinstance(done, export.ExportSummary):
        typer.echo(f"{out}: {done.messages} messages on {len(done.topics)} topics, "
                   f"{done.duration_s:.1f} s of the run", err=True)  # fmt: skip
    elif done.frames == 1:
        typer.echo(
            f"{out}: 1 frame at {done.width}x{done.height} in {done.seconds:.1f} s", err=True
        )
    else:
        typer.echo(f"{out}: {done.frames} frames at {done.width}x{done.height} in "
                   f"{done.seconds:.1f} s ({done.frames / max(done.seconds, 1e-9):.0f} frames/s)",
                   err=True)  # fmt: skip


@contextmanager
def _bar(err: Any, label: str, *, disable: bool) -> Iterator[Callable[[int, int], None]]:
    """A rich progress bar on stderr; yields the (done, total) callback."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn())  # fmt: skip
    with Progress(*columns, console=err, transient=True, disable=disable) as bar:
        task = bar.add_task(label, total=None)
        yield lambda done, total: bar.update(task, completed=done, total=total)


def register(app: typer.Typer) -> None:
    app.command("render")(render)
