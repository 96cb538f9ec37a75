"""``collabslam simulate``: Run a scenario headless; write a JSON Lines log and per-robot maps."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def simulate() -> None:
    """Run a scenario headless; write a JSON Lines log and per-robot maps. (not built yet)"""
    not_built("simulate", 4)


def register(app: typer.Typer) -> None:
    app.command("simulate")(simulate)
