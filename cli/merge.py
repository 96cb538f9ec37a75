"""``collabslam merge A.yaml B.yaml [C.yaml ...]``: find the transforms between maps, fuse them.

Defaults repeat core's (``collabslam.merge.pair.DEFAULT_*``) so ``--help`` needs no numpy; a test
keeps them equal.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from collabslam.cli.options import (
    EXIT_NOT_FOUND,
    JsonOpt,
    OutOpt,
    OverwriteOpt,
    console,
    emit_json,
    guarded,
)

MapsArg = Annotated[
    list[Path], typer.Argument(help="Two or more map YAML files.", show_default=False)
]


@guarded
def merge(
    maps: MapsArg,
    out: OutOpt = None,
    hypotheses: Annotated[
        int, typer.Option(help="Rotation peaks N (each tried as psi, psi+180).")
    ] = 15,
    epsilon: Annotated[float, typer.Option(help="Also try psi +- this, degrees; 0 = off.")] = 0.0,
    theta_res: Annotated[float, typer.Option(help="Hough spectrum bin, degrees.")] = 1.0,
    min_acceptance: Annotated[
        float, typer.Option(help="Least omega (eq. 1) to be confident.")
    ] = 0.90,
    min_overlap: Annotated[int, typer.Option(help="Least cells known in both maps.")] = 4000,
    hints: Annotated[
        Path | None, typer.Option(help="Rendezvous hints JSON (docs/merge.md).", show_default=False)
    ] = None,
    names: Annotated[
        str | None,
        typer.Option(
            help="Robot names of the maps, a,b,... (default: file stems).", show_default=False
        ),
    ] = None,
    method: Annotated[str, typer.Option(help="hough or features (OpenCV baseline).")] = "hough",
    overlay: Annotated[
        Path | None,
        typer.Option(help="Write a PNG of the maps in two colours.", show_default=False),
    ] = None,
    as_json: JsonOpt = False,
    overwrite: OverwriteOpt = False,
) -> None:
    """Merge map_server maps by Hough spectra; print the transforms into the first map's
    frame. Exit 3 (and write no map) when the merge is not confident."""
    if len(maps) < 2:
        raise typer.BadParameter("give at least two maps", param_hint="MAPS")
    from collabslam.io import hints as hintsio
    from collabslam.io import mapio
    from collabslam.merge import pair as merging

    try:
        how = merging.MergeMethod(method)
    except ValueError:
        choices = ", ".join(m.value for m in merging.MergeMethod)
        raise typer.BadParameter(f"choose one of {choices}", param_hint="--method") from None
    robot_names = names.split(",") if names else _stems(maps)
    if len(robot_names) != len(maps):
        raise typer.BadParameter(
            f"{len(robot_names)} names for {len(maps)} maps", param_hint="--names"
        )
    grids = [mapio.read(p) for p in maps]
    result = merging.merge_maps(
        grids,
        names=robot_names,
        labels=[str(p) for p in maps],
        hints=hintsio.read_hints(hints) if hints else (),
        hypotheses=hypotheses,
        epsilon_deg=epsilon,
        theta_res_deg=theta_res,
        min_acceptance=min_acceptance,
        min_overlap=min_overlap,
        method=how,
    )
    for w in result.warnings:
        typer.echo(f"collabslam: warning: {w}", err=True)
    if result.grid is not None and out is not None:
        mapio.write(out, result.grid, overwrite=overwrite)
    if overlay is not None:
        from collabslam.render.figures import merge_overlay_png

        png = merge_overlay_png(grids, result.best_guess())
        mapio.write_bytes_atomic(overlay, png, overwrite=overwrite)
    if as_json:
        emit_json(result.to_json())
    else:
        console().print(merging.summary_table(result))
    if not result.confident:
        raise typer.Exit(EXIT_NOT_FOUND)


def _stems(maps: list[Path]) -> list[str]:
    """File stems as robot names; a repeated stem gets _2, _3, ... (the same map twice)."""
    out: list[str] = []
    for p in maps:
        name, k = p.stem, 2
        while name in out:
            name, k = f"{p.stem}_{k}", k + 1
        out.append(name)
    return out


def register(app: typer.Typer) -> None:
    app.command("merge")(merge)
