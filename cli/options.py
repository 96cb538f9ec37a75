"""Options shared by every subcommand, spelled once; output and error helpers.

stdout is data (tables or JSON); progress and messages go to stderr.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Annotated, Any, TypeVar, cast, overload

import typer

# the typer-free pieces (cli/plain.py), re-exported: the command modules import them here
from collabslam.cli.plain import EXIT_FAILURE as EXIT_FAILURE
from collabslam.cli.plain import EXIT_NOT_FOUND as EXIT_NOT_FOUND
from collabslam.cli.plain import EXIT_OK as EXIT_OK
from collabslam.cli.plain import EXIT_USAGE as EXIT_USAGE
from collabslam.cli.plain import console as console
from collabslam.cli.plain import emit_json as emit_json
from collabslam.cli.plain import error_line as error_line
from collabslam.cli.plain import out_of_range

F = TypeVar("F", bound=Callable[..., Any])

OutOpt = Annotated[
    Path | None, typer.Option("--out", "-o", help="Output file or directory.", show_default=False)
]
SeedOpt = Annotated[
    int | None,
    typer.Option(
        "--seed",
        help="Random seed, 0 or more (recorded in outputs).",
        callback=lambda v: within(ge=0, lt=2**63)(v),
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object to stdout.")]
VerboseOpt = Annotated[int, typer.Option("--verbose", "-v", count=True, help="More messages.")]
QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="No progress or summaries.")]
OverwriteOpt = Annotated[bool, typer.Option("--overwrite", help="Replace existing output files.")]
MapArg = Annotated[
    Path, typer.Argument(help="Map YAML (ROS map_server format).", show_default=False)
]


def within(
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
) -> Callable[[Any], Any]:
    """A typer callback for a number option: finite and within the bounds, else a usage
    error (exit 2, like a malformed value). The rule for option values (README, Exit codes):
    a value that is malformed or outside the option's own range is a usage error, 2; a value
    that is valid but does not fit the input (a range beyond the logged LIDAR's) is 1."""

    def check(value: Any) -> Any:
        why = out_of_range(value, ge=ge, gt=gt, le=le, lt=lt)
        if why is not None:
            raise typer.BadParameter(why)
        return value

    return check


@overload
def guarded(func: F) -> F: ...


@overload
def guarded(*, flags: Mapping[str, str]) -> Callable[[F], F]: ...


def guarded(func: F | None = None, *, flags: Mapping[str, str] | None = None) -> Any:
    """Turn collabslam's own errors into one line on stderr and exit code 1.

    Only the :class:`~collabslam.errors.CollabslamError` family is caught; anything else is
    a bug and keeps its traceback. ``flags`` maps the core's names of settings (an error's
    ``key``, e.g. ``"max_range"``) to the command's flags (``"--range"``), so the message
    names what the user typed. Use as ``@guarded`` or ``@guarded(flags={...})``.
    """

    def decorate(inner: F) -> F:
        @functools.wraps(inner)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            from collabslam.errors import CollabslamError

            try:
                return inner(*args, **kwargs)
            except CollabslamError as exc:
                fail(error_line(exc, flags or {}))
            except KeyboardInterrupt:
                fail("interrupted")

        return cast(F, wrapper)

    return decorate if func is None else decorate(func)


def fail(message: str, code: int = EXIT_FAILURE) -> None:
    """Print ``collabslam: error: <message>`` on stderr and exit."""
    typer.echo(f"collabslam: error: {message}", err=True)
    raise typer.Exit(code)
