"""``collabslam slam``: Build a map from a ROS bag with the per-robot SLAM."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def slam() -> None:
    """Build a map from a ROS bag with the per-robot SLAM. (not built yet)"""
    not_built("slam", 5)


def register(app: typer.Typer) -> None:
    app.command("slam")(slam)
