"""``collabslam sweep``: Parameter sweeps of merge acceptance index and runtime."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def sweep() -> None:
    """Parameter sweeps of merge acceptance index and runtime. (not built yet)"""
    not_built("sweep")


def register(app: typer.Typer) -> None:
    app.command("sweep")(sweep)
