"""``collabslam plan``: Plan an A* path (or pick a frontier) on a map."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def plan() -> None:
    """Plan an A* path (or pick a frontier) on a map. (not built yet)"""
    not_built("plan", 6)


def register(app: typer.Typer) -> None:
    app.command("plan")(plan)
