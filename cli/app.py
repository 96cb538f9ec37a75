"""The ``collabslam`` typer app: registers one module per subcommand.

Start-up matters (docs/architecture.md, start-up): subcommand modules import heavy libraries
(numpy, OpenCV, pymunk, numba) inside their command functions, so ``collabslam --help``
loads none of them (tests/cli/test_startup.py checks it), and the help is click's plain
text (``rich_markup_mode=None``): typer's rich help imports rich's Markdown renderer, which
doubled the CPU time of ``--help``.
"""

from __future__ import annotations

from typing import Annotated

import typer

from collabslam.cli import detect, info, merge, plan, render, simulate, slam, sweep

app = typer.Typer(
    name="collabslam",
    help="Multi-robot collaborative exploration and mapping in 2D simulation. "
    "Subcommands read and write ROS map_server maps (YAML + PGM/PNG) and JSON logs.",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,
    pretty_exceptions_show_locals=False,
)


def _version(value: bool) -> None:
    if value:
        from collabslam import __version__

        typer.echo(f"collabslam {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
) -> None:
    """Multi-robot collaborative exploration and mapping in 2D simulation."""


for _module in (simulate, detect, merge, plan, sweep, render, slam, info):
    _module.register(app)


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM (timeout, job schedulers) stops a command like Ctrl-C: outputs in progress
    are discarded, and ``simulate`` ends its log and metrics as for Ctrl-C."""
    raise KeyboardInterrupt


def main() -> None:
    """Console-script entry point."""
    import signal

    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    app()
