"""``collabslam merge A.yaml B.yaml [C.yaml ...]``: find the transforms between maps, fuse them.

Defaults repeat core's (``collabslam.merge.types.SearchConfig`` / ``Thresholds``) so ``--help``
needs no numpy; a test keeps them equal. The ``--method`` choices come from core's
:class:`~collabslam.merge.methods.MergeMethod`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from collabslam.cli.options import (
    EXIT_NOT_FOUND,
    JsonOpt,
    OutOpt,
    OverwriteOpt,
    console,
    emit_json,
    guarded,
    within,
)
from collabslam.merge.methods import MergeMethod

if TYPE_CHECKING:
    from collabslam.merge.types import MergeResult

MapsArg = Annotated[
    list[Path], typer.Argument(help="Two or more map YAML files.", show_default=False)
]


@guarded
def merge(
    maps: MapsArg,
    out: OutOpt = None,
    hypotheses: Annotated[
        int,
        typer.Option(help="Rotation peaks N (each tried as psi, psi+180).", callback=within(ge=1)),
    ] = 15,
    epsilon: Annotated[
        float,
        typer.Option(help="Also try psi +- this, degrees; 0 = off.", callback=within(ge=0, le=90)),
    ] = 0.0,
    theta_res: Annotated[
        float, typer.Option(help="Hough spectrum bin, degrees.", callback=within(gt=0, le=45))
    ] = 1.0,
    min_acceptance: Annotated[
        float,
        typer.Option(help="Least omega (eq. 1) to be confident.", callback=within(ge=0, le=1)),
    ] = 0.90,
    min_overlap: Annotated[
        int, typer.Option(help="Least cells known in both maps.", callback=within(ge=0))
    ] = 4000,
    hints: Annotated[
        Path | None, typer.Option(help="Rendezvous hints JSON (docs/merge.md).", show_default=False)
    ] = None,
    names: Annotated[
        str | None,
        typer.Option(
            help="Robot names of the maps, a,b,... (default: file stems).", show_default=False
        ),
    ] = None,
    method: Annotated[
        MergeMethod, typer.Option(help="Search method (features: the OpenCV ORB baseline).")
    ] = MergeMethod.HOUGH,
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
    from collabslam.io import mapio
    from collabslam.io.outputs import OutputSet

    robot_names = names.split(",") if names else _stems(maps)
    if len(robot_names) != len(maps):
        raise typer.BadParameter(
            f"{len(robot_names)} names for {len(maps)} maps", param_hint="--names"
        )
    # Every output is checked before any work; the merged map and the overlay appear
    # together or not at all.
    targets = [*(mapio.map_files(out) if out is not None else ()), *([overlay] if overlay else [])]
    with OutputSet(targets, overwrite=overwrite) as outputs:
        _merge(
            maps, outputs, out, overlay, robot_names, hypotheses, epsilon, theta_res,
            min_acceptance, min_overlap, hints, method, as_json,
        )  # fmt: skip


def _merge(
    maps: list[Path],
    outputs: Any,
    out: Path | None,
    overlay: Path | None,
    robot_names: list[str],
    hypotheses: int,
    epsilon: float,
    theta_res: float,
    min_acceptance: float,
    min_overlap: int,
    hints: Path | None,
    method: MergeMethod,
    as_json: bool,
) -> None:
    from collabslam.io import hints as hintsio
    from collabslam.io import mapio
    from collabslam.merge import fusion
    from collabslam.merge.types import SearchConfig, Thresholds

    grids = [mapio.read(p) for p in maps]
    result = fusion.merge_maps(
        grids,
        names=robot_names,
        labels=[str(p) for p in maps],
        hints=hintsio.read_hints(hints) if hints else (),
        method=method,
        search=SearchConfig(hypotheses=hypotheses, epsilon_deg=epsilon, theta_res_deg=theta_res),
        thresholds=Thresholds(min_acceptance=min_acceptance, min_overlap=min_overlap),
        fused=out is not None,  # the fused grid only when it is written
    )
    for w in result.warnings:
        typer.echo(f"collabslam: warning: {w}", err=True)
    if result.grid is not None and out is not None:
        mapio.stage(outputs, out, result.grid)
    if overlay is not None:
        from collabslam.render.figures import merge_overlay_png

        outputs.stage_bytes(overlay, merge_overlay_png(grids, result.best_guess()))
    outputs.commit()
    if as_json:
        emit_json(result.to_json())
    else:
        console().print(summary_table(result))
    if not result.confident:
        raise typer.Exit(EXIT_NOT_FOUND)


def summary_table(result: MergeResult) -> Any:
    """A rich renderable: one row per map (transform into the first map's frame), one per
    pair (evidence, why not confident), and the first pair's hypotheses."""
    from rich.console import Group
    from rich.table import Table

    table = Table(title="merge: " + ("confident" if result.confident else "NOT confident"))
    for col in ("map", "x (m)", "y (m)", "theta (deg)", "via"):
        table.add_column(col)
    for k, (name, t) in enumerate(zip(result.names, result.transforms, strict=True)):
        via = (
            next(
                (f"{result.names[i]}-{result.names[j]}" for i, j in result.tree if k in (i, j)), "-"
            )
            if k
            else "reference"
        )
        if t is None:
            table.add_row(name, "-", "-", "-", "not joined")
        else:
            table.add_row(name, f"{t.x:.3f}", f"{t.y:.3f}", f"{math.degrees(t.theta):.2f}", via)
    pairs = Table(title="pairs (best hypothesis)")
    for col in ("pair", "omega", "overlap", "walls", "contra", "margin", "confident", "why not"):
        pairs.add_column(col)
    for e in result.pairs:
        r = e.result
        pairs.add_row(
            f"{result.names[e.i]}-{result.names[e.j]}",
            f"{r.acceptance:.3f}",
            str(r.overlap),
            f"{r.wall_agreement:.2f}",
            f"{r.contradiction:.2f}",
            f"{r.margin:.2f}",
            "yes" if r.confident else "no",
            "; ".join(r.reasons),
        )
    hyps = Table(title=f"hypotheses {result.names[0]}-{result.names[1]} (best first)")
    for col in ("#", "x (m)", "y (m)", "theta (deg)", "omega", "score", "overlap", "source"):
        hyps.add_column(col)
    first = result.edge(0, 1)
    for n, h in enumerate(first.hypotheses[:10] if first else ()):
        t = h.transform
        hyps.add_row(
            str(n),
            f"{t.x:.3f}",
            f"{t.y:.3f}",
            f"{math.degrees(t.theta):.2f}",
            f"{h.acceptance:.3f}",
            f"{h.score:.3f}",
            str(h.overlap),
            h.source.value,
        )
    return Group(table, pairs, hyps)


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
