"""``collabslam render``: Render a run log or ROS bag to frames / GIF / MP4."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def render() -> None:
    """Render a run log or ROS bag to frames / GIF / MP4. (not built yet)"""
    not_built("render")


def register(app: typer.Typer) -> None:
    app.command("render")(render)
