"""``collabslam merge``: Merge map_server maps by Hough spectra; print the transforms."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def merge() -> None:
    """Merge map_server maps by Hough spectra; print the transforms. (not built yet)"""
    not_built("merge", 3)


def register(app: typer.Typer) -> None:
    app.command("merge")(merge)
