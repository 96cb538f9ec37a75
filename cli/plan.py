"""``collabslam plan``: plan an A* path (or pick the frontier to explore) on a map."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from collabslam.cli.options import (
    EXIT_NOT_FOUND,
    JsonOpt,
    MapArg,
    OverwriteOpt,
    emit_json,
    fail,
    guarded,
    within,
)

PointOpt = Annotated[
    str | None, typer.Option(help="x,y in the map's world frame, metres.", show_default=False)
]


def _point(text: str | None, name: str) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise typer.BadParameter(f"expected x,y in metres, got {text!r}", param_hint=name) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise typer.BadParameter(f"x and y must be finite, got {text!r}", param_hint=name)
    return (x, y)


@guarded(
    flags={
        "costmap.robot_radius_m": "--robot-radius",
        "costmap.inflation_radius_m": "--inflation-radius",
    }
)
def plan(
    map_yaml: MapArg,
    start: PointOpt = None,
    goal: PointOpt = None,
    frontier: Annotated[
        bool,
        typer.Option(
            "--frontier", help="Go to the frontier the robot would choose instead of --goal."
        ),
    ] = False,
    robot_radius: Annotated[
        float, typer.Option(help="Robot radius, m (Pioneer).", callback=within(ge=0, le=100))
    ] = 0.225,
    inflation_radius: Annotated[
        float,
        typer.Option(
            help="Width of the decaying cost band beyond the robot radius, m; 0 turns it off.",
            callback=within(ge=0, le=100),
        ),
    ] = 0.3,
    allow_unknown: Annotated[
        bool,
        typer.Option(
            "--allow-unknown", help="Plan through unknown cells at a cost (default: they block)."
        ),
    ] = False,
    smooth: Annotated[
        bool, typer.Option("--smooth", help="Shortcut the grid path by line of sight.")
    ] = False,
    png: Annotated[
        Path | None, typer.Option(help="Write a picture of the plan.", show_default=False)
    ] = None,
    as_json: JsonOpt = False,
    overwrite: OverwriteOpt = False,
) -> None:
    """Plan a collision-free path for a disc robot; print it in world coordinates. Exit 3
    when there is no path or no frontier."""
    if start is None or (goal is None) == (not frontier):
        raise typer.BadParameter("give --start and exactly one of --goal or --frontier")
    s = _point(start, "--start")
    assert s is not None
    target = _point(goal, "--goal")
    from collabslam.io import outputs

    if png is not None:
        outputs.check_target(png, overwrite=overwrite)  # before any work
    from collabslam.errors import NoPathError
    from collabslam.geometry import Pose2D
    from collabslam.io import mapio
    from collabslam.nav import astar, costmap
    from collabslam.nav import frontier as frontiers

    grid = mapio.read(map_yaml)
    policy = costmap.UnknownPolicy.ALLOW if allow_unknown else costmap.UnknownPolicy.FORBID
    cm = costmap.build(
        grid,
        costmap.CostmapConfig(
            robot_radius_m=robot_radius, inflation_radius_m=inflation_radius, unknown=policy
        ),
    )
    found: tuple[frontiers.Frontier, ...] = ()
    if frontier:
        found = frontiers.find_unexplored(grid, Pose2D(*s), costmap=cm)
        if not found:
            fail(f"{map_yaml}: no reachable frontier from ({s[0]:g}, {s[1]:g})", EXIT_NOT_FOUND)
        target = found[0].goal
    assert target is not None
    try:
        result = astar.plan(cm, s, target, smooth=smooth)
    except NoPathError as exc:
        fail(f"{map_yaml}: {exc}", EXIT_NOT_FOUND)
        return
    if png is not None:
        from collabslam.render.figures import plan_png

        picture = plan_png(
            grid, cm, result.path, start=result.start.point, goal=result.goal.point,
            frontiers=[f.goal for f in found],
            caption=[f"{map_yaml.name}: {result.length_m:.2f} m, cost {result.cost:.2f}"],
        )  # fmt: skip
        outputs.write_bytes(png, picture, overwrite=overwrite)
    for end, snap in (("start", result.start), ("goal", result.goal)):
        if snap.snapped:
            typer.echo(
                f"{end} snapped to ({snap.point[0]:.3f}, {snap.point[1]:.3f}), "
                f"{snap.distance_m:.3f} m from the request",
                err=True,
            )
    if as_json:
        emit_json(result.to_json())
        return
    for x, y in result.path:
        typer.echo(f"{x:.3f} {y:.3f}")
    typer.echo(
        f"{len(result.path)} points, length {result.length_m:.3f} m, cost "
        f"{result.cost:.3f}, {1000 * result.time_s:.1f} ms",
        err=True,
    )


def register(app: typer.Typer) -> None:
    app.command("plan")(plan)
