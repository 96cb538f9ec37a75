"""The app's root: its ``--version`` option and its help (cli/app.py builds the app on
them; a module of its own so that importing cli/app.py, the console script's entry point,
imports no typer)."""

from __future__ import annotations

from typing import Annotated

import typer

HELP = (
    "Multi-robot collaborative exploration and mapping in 2D simulation. "
    "Subcommands read and write ROS map_server maps (YAML + PGM/PNG) and JSON logs."
)


def _version(value: bool) -> None:
    if value:
        from collabslam import __version__

        typer.echo(f"collabslam {__version__}")
        raise typer.Exit(0)


def root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    """Multi-robot collaborative exploration and mapping in 2D simulation."""
