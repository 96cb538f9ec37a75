"""The ``collabslam`` typer app: registers one module per subcommand.

Start-up matters (docs/architecture.md, start-up): subcommand modules import heavy libraries
(numpy, OpenCV, pymunk, numba) inside their command functions, so ``collabslam --help``
loads none of them (tests/cli/test_startup.py checks it), and the help is click's plain
text (``rich_markup_mode=None``): typer's rich help imports rich's Markdown renderer, which
doubled the CPU time of ``--help``. A command run from the shell (:func:`main`) builds an
app with only its own subcommand (the others' modules are neither imported nor turned into
click commands, about 20 ms of typer's work); ``app``, the whole app, is built on first
use (``--help``, an unknown command, tests' ``CliRunner``). This module imports no typer
itself: ``collabslam merge`` from the shell runs without it when its arguments are plain
ones (:func:`collabslam.cli.plain.merge_direct`).
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import typer

#: The subcommands, each a module of this package with ``register(app)``, in --help order.
COMMANDS = ("simulate", "detect", "merge", "plan", "sweep", "render", "slam", "info")


def build(commands: tuple[str, ...] = COMMANDS) -> typer.Typer:
    """The typer app with the given subcommands (their modules imported here)."""
    import typer

    from collabslam.cli.root import HELP, root

    out = typer.Typer(
        name="collabslam",
        help=HELP,
        no_args_is_help=True,
        add_completion=False,
        rich_markup_mode=None,
        pretty_exceptions_show_locals=False,
    )
    out.callback()(root)
    for name in commands:
        importlib.import_module(f"collabslam.cli.{name}").register(out)
    return out


_APP: typer.Typer | None = None


def __getattr__(name: str) -> typer.Typer:
    """``app``: the whole app (every subcommand), built once on first use."""
    global _APP
    if name != "app":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if _APP is None:
        _APP = build()
    return _APP


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM (timeout, job schedulers) stops a command like Ctrl-C: outputs in progress
    are discarded, and ``simulate`` ends its log and metrics as for Ctrl-C."""
    raise KeyboardInterrupt


#: Commands that end their process with ``os._exit`` once they have returned (their outputs
#: committed, stdout and stderr flushed) and start numpy with a single OpenBLAS thread
#: (unless OPENBLAS_NUM_THREADS is set): none of them runs a BLAS product large enough to
#: be threaded, nor registers work for the interpreter's shutdown (atexit, child
#: processes). Both are start-up and shutdown costs of a fresh process, measured by
#: bench/startup.py (docs/merge.md, start-up, round 8): OpenBLAS starts its thread pool
#: when numpy is imported and joins it at exit, and the interpreter's teardown frees every
#: module of numpy, OpenCV and typer one by one.
QUICK_EXIT = ("merge", "info", "plan")


def exit_status(code: object) -> int:
    """The process status ``sys.exit(code)`` gives: None is 0, an int itself, anything else
    is printed on stderr and gives 1."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def main(*, quick_exit: bool = True) -> None:
    """Console-script entry point. With ``quick_exit`` (the console script), a command of
    :data:`QUICK_EXIT` ends the process at once when it returns (see there), and ``merge``
    runs without typer when :func:`collabslam.cli.plain.merge_direct` reads its arguments
    (else the typer app parses them, as for every other command); a bug's exception still
    propagates with its traceback."""
    import signal

    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
    # `collabslam CMD ...`: only CMD's module; anything else (--help, --version, a typo)
    # gets the whole app, so its help and "No such command" list every subcommand
    first = sys.argv[1] if len(sys.argv) > 1 else ""
    quick = quick_exit and first in QUICK_EXIT
    if quick:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    status = None
    if quick and first == "merge":  # the direct path: no typer when it reads the arguments
        from collabslam.cli.plain import merge_direct

        status = merge_direct(sys.argv[2:])
    if status is None:
        try:
            build((first,) if first in COMMANDS else COMMANDS)()
        except SystemExit as exc:
            if not quick:
                raise
            status = exit_status(exc.code)
        else:  # pragma: no cover - a standalone click command always raises SystemExit
            if not quick:
                return
            status = 0
    try:
        sys.stdout.flush()
    except OSError:  # a closed pipe (`| head`): what Python's own exit reports
        status = status or 120
    with contextlib.suppress(OSError):
        sys.stderr.flush()
    os._exit(status)
