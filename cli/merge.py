"""``collabslam merge A.yaml B.yaml [C.yaml ...]``: find the transforms between maps, fuse them.

Defaults repeat core's (``collabslam.merge.types.SearchConfig`` / ``Thresholds``) so ``--help``
needs no numpy; a test keeps them equal. The ``--method`` choices come from core's
:class:`~collabslam.merge.methods.MergeMethod`. The work itself is
:func:`collabslam.cli.plain.run_merge`, which the shell's direct path (no typer) runs too.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from collabslam.cli import plain
from collabslam.cli.options import JsonOpt, OutOpt, OverwriteOpt, guarded, within
from collabslam.cli.plain import MERGE_BOUNDS as BOUNDS
from collabslam.merge.methods import MergeMethod

MapsArg = Annotated[
    list[Path], typer.Argument(help="Two or more map YAML files.", show_default=False)
]


@guarded
def merge(
    maps: MapsArg,
    out: OutOpt = None,
    hypotheses: Annotated[
        int,
        typer.Option(
            help="Rotation peaks N (each tried as psi, psi+180).",
            callback=within(**BOUNDS["hypotheses"]),
        ),
    ] = 15,
    epsilon: Annotated[
        float,
        typer.Option(
            help="Also try psi +- this, degrees; 0 = off.", callback=within(**BOUNDS["epsilon"])
        ),
    ] = 0.0,
    theta_res: Annotated[
        float,
        typer.Option(help="Hough spectrum bin, degrees.", callback=within(**BOUNDS["theta_res"])),
    ] = 1.0,
    min_acceptance: Annotated[
        float,
        typer.Option(
            help="Least omega (eq. 1) to be confident.", callback=within(**BOUNDS["min_acceptance"])
        ),
    ] = 0.90,
    min_overlap: Annotated[
        int,
        typer.Option(
            help="Least cells known in both maps.", callback=within(**BOUNDS["min_overlap"])
        ),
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
    labels = plain.robot_names(names, maps)
    if len(labels) != len(maps):
        raise typer.BadParameter(f"{len(labels)} names for {len(maps)} maps", param_hint="--names")
    code = plain.run_merge(
        maps, out, hypotheses, epsilon, theta_res, min_acceptance, min_overlap, hints, names,
        method, overlay, as_json, overwrite,
    )  # fmt: skip
    if code:
        raise typer.Exit(code)


def register(app: typer.Typer) -> None:
    app.command("merge")(merge)
