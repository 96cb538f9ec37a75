"""``collabslam detect``: Recompute robot detections (Algorithm 1) from a log; write hints JSON."""

from __future__ import annotations

import typer

from collabslam.cli.options import not_built


def detect() -> None:
    """Recompute robot detections (Algorithm 1) from a log; write hints JSON. (not built yet)"""
    not_built("detect", 4)


def register(app: typer.Typer) -> None:
    app.command("detect")(detect)
