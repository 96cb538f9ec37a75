"""Options shared by every subcommand, spelled once; output and error helpers.

stdout is data (tables or JSON); progress and messages go to stderr.
"""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar, cast, overload

import typer

if TYPE_CHECKING:
    from collabslam.errors import CollabslamError

F = TypeVar("F", bound=Callable[..., Any])

#: Exit codes (docs/architecture.md): 0 done, 1 bad input/failure, 2 usage, 3 nothing
#: confident found.
EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_NOT_FOUND = 3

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
        if value is None:
            return value
        number = value if isinstance(value, int) else float(value)
        if isinstance(number, float) and not math.isfinite(number):
            raise typer.BadParameter(f"must be a finite number, got {value}")
        for bound, ok, op in (
            (ge, number >= (ge or 0), ">="),
            (gt, number > (gt or 0), ">"),
            (le, number <= (le or 0), "<="),
            (lt, number < (lt or 0), "<"),
        ):
            if bound is not None and not ok:
                raise typer.BadParameter(f"must be {op} {bound:g}, got {value:g}")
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


def error_line(exc: CollabslamError, flags: Mapping[str, str]) -> str:
    """``str(exc)`` with the setting named by its flag, and the flag that fixes an existing
    output (core names no flags: it says what is wrong, the CLI says what to type)."""
    from collabslam.errors import ImportNotAllowedError, OutputExistsError

    # a key is a flag's setting only when no file set it (a scenario's own "duration" is not
    # the --duration flag)
    key = None if exc.key is None else flags.get(exc.key, exc.key) if exc.path is None else exc.key
    line = exc.describe(key)
    if isinstance(exc, OutputExistsError):
        line += " (pass --overwrite to replace it)"
    if isinstance(exc, ImportNotAllowedError):
        line += " (pass --allow-imports if you trust this file)"
    return line


def fail(message: str, code: int = EXIT_FAILURE) -> None:
    """Print ``collabslam: error: <message>`` on stderr and exit."""
    typer.echo(f"collabslam: error: {message}", err=True)
    raise typer.Exit(code)


def emit_json(obj: Any) -> None:
    """One JSON object on stdout."""
    sys.stdout.write(json.dumps(obj, separators=(", ", ": ")) + "\n")
    sys.stdout.flush()


def console(stderr: bool = False) -> Any:
    """A rich Console (stdout for tables, stderr for progress)."""
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)
