"""Options shared by every subcommand, spelled once; output and error helpers.

stdout is data (tables or JSON); progress and messages go to stderr.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

F = TypeVar("F", bound=Callable[..., Any])

#: Exit codes (DESIGN.md): 0 done, 1 bad input/failure, 2 usage, 3 nothing confident found.
EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_NOT_FOUND = 3

OutOpt = Annotated[
    Path | None, typer.Option("--out", "-o", help="Output file or directory.", show_default=False)
]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Random seed (recorded in outputs).")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object to stdout.")]
VerboseOpt = Annotated[int, typer.Option("--verbose", "-v", count=True, help="More messages.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summaries.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace existing output files.")]
MapArg = Annotated[
    Path, typer.Argument(help="Map YAML (ROS map_server format).", show_default=False)
]


def guarded(func: F) -> F:
    """Turn collabslam's own errors into one line on stderr and exit code 1.

    Only the :class:`~collabslam.errors.CollabslamError` family is caught; anything else is
    a bug and keeps its traceback.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from collabslam.errors import CollabslamError

        try:
            return func(*args, **kwargs)
        except CollabslamError as exc:
            fail(str(exc))
        except KeyboardInterrupt:
            fail("interrupted")

    return wrapper  # type: ignore[return-value]


def fail(message: str, code: int = EXIT_FAILURE) -> None:
    """Print ``collabslam: error: <message>`` on stderr and exit."""
    typer.echo(f"collabslam: error: {message}", err=True)
    raise typer.Exit(code)


def not_built(command: str) -> None:
    """Refuse plainly for a subcommand that is registered but not built yet."""
    fail(f"'{command}' is not built yet (DESIGN.md, order of work step 5); no output was written")


def emit_json(obj: Any) -> None:
    """One JSON object on stdout."""
    sys.stdout.write(json.dumps(obj, separators=(", ", ": ")) + "\n")
    sys.stdout.flush()


def console(stderr: bool = False) -> Any:
    """A rich Console (stdout for tables, stderr for progress)."""
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)
