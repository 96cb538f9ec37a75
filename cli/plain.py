"""The parts of the command line that need no typer: exit codes, error lines, JSON output,
the ``merge`` command's body, and ``merge``'s direct path from the shell.

**The direct path** (docs/architecture.md, start-up; docs/merge.md, round 9). Importing
typer (its vendored click, completion, and the stdlib modules they pull in) and building
the ``merge`` click command cost a fresh ``collabslam merge`` about 0.05 s of CPU, a sixth
of its whole start-up. :func:`merge_direct` reads the argument lists every call from a
script uses -- maps, long options as ``--name value`` or ``--name=value``, ``-o PATH`` --
and runs :func:`run_merge`, the same body the typer command runs, without importing
typer. Anything else returns None and the typer app takes over: ``--help``, ``--``,
attached short options, an unknown or misspelt option, a missing, empty or dash-led
value, a number that does not parse or is out of its range, fewer than two maps, names
that do not match the maps. So help, usage errors and their wording stay typer's own, and
an argument list is read here only when typer would read it to the same values
(``tests/cli/test_plain.py`` checks that against typer's parsing on generated argument
lists).
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from collabslam.merge.methods import MergeMethod

if TYPE_CHECKING:
    from collabslam.errors import CollabslamError
    from collabslam.merge.types import MergeResult

#: Exit codes (docs/architecture.md): 0 done, 1 bad input/failure, 2 usage, 3 nothing
#: confident found.
EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_NOT_FOUND = 3


def out_of_range(
    value: Any,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
) -> str | None:
    """Why a number option's value is refused (not finite, or outside the bounds), or None.

    >>> out_of_range(0, ge=1)
    'must be >= 1, got 0'
    >>> out_of_range(float("nan"))
    'must be a finite number, got nan'
    >>> out_of_range(2.5, gt=0, le=45) is None
    True
    """
    if value is None:
        return None
    number = value if isinstance(value, int) else float(value)
    if isinstance(number, float) and not math.isfinite(number):
        return f"must be a finite number, got {value}"
    for bound, ok, op in (
        (ge, number >= (ge or 0), ">="),
        (gt, number > (gt or 0), ">"),
        (le, number <= (le or 0), "<="),
        (lt, number < (lt or 0), "<"),
    ):
        if bound is not None and not ok:
            return f"must be {op} {bound:g}, got {value:g}"
    return None


def error_line(exc: CollabslamError, flags: Mapping[str, str] | None = None) -> str:
    """``str(exc)`` with the setting named by its flag, and the flag that fixes an existing
    output (core names no flags: it says what is wrong, the CLI says what to type)."""
    from collabslam.errors import ImportNotAllowedError, OutputExistsError

    flags = flags or {}
    # a key is a flag's setting only when no file set it (a scenario's own "duration" is not
    # the --duration flag)
    key = None if exc.key is None else flags.get(exc.key, exc.key) if exc.path is None else exc.key
    line = exc.describe(key)
    if isinstance(exc, OutputExistsError):
        line += " (pass --overwrite to replace it)"
    if isinstance(exc, ImportNotAllowedError):
        line += " (pass --allow-imports if you trust this file)"
    return line


def echo_err(message: str) -> None:
    """One line on stderr, flushed (what ``typer.echo(message, err=True)`` writes)."""
    sys.stderr.write(message + "\n")
    sys.stderr.flush()


def emit_json(obj: Any) -> None:
    """One JSON object on stdout."""
    sys.stdout.write(json.dumps(obj, separators=(", ", ": ")) + "\n")
    sys.stdout.flush()


def console(stderr: bool = False) -> Any:
    """A rich Console (stdout for tables, stderr for progress)."""
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


# ---------------------------------------------------------------------------------------
# merge


#: ``merge``'s number options: their bounds (the typer command's callbacks and the direct
#: path check the same ones).
MERGE_BOUNDS: dict[str, dict[str, float]] = {
    "hypotheses": {"ge": 1},
    "epsilon": {"ge": 0, "le": 90},
    "theta_res": {"gt": 0, "le": 45},
    "min_acceptance": {"ge": 0, "le": 1},
    "min_overlap": {"ge": 0},
}

#: ``merge``'s options as the direct path reads them: flag -> (parameter, kind). The
#: parameters, their defaults and kinds are the typer command's (cli/merge.py; a test
#: keeps them equal).
MERGE_OPTIONS: dict[str, tuple[str, str]] = {
    "--out": ("out", "path"),
    "-o": ("out", "path"),
    "--hypotheses": ("hypotheses", "int"),
    "--epsilon": ("epsilon", "float"),
    "--theta-res": ("theta_res", "float"),
    "--min-acceptance": ("min_acceptance", "float"),
    "--min-overlap": ("min_overlap", "int"),
    "--hints": ("hints", "path"),
    "--names": ("names", "str"),
    "--method": ("method", "method"),
    "--overlay": ("overlay", "path"),
    "--json": ("as_json", "flag"),
    "--overwrite": ("overwrite", "flag"),
}

MERGE_DEFAULTS: dict[str, Any] = {
    "out": None,
    "hypotheses": 15,
    "epsilon": 0.0,
    "theta_res": 1.0,
    "min_acceptance": 0.90,
    "min_overlap": 4000,
    "hints": None,
    "names": None,
    "method": MergeMethod.HOUGH,
    "overlay": None,
    "as_json": False,
    "overwrite": False,
}


def _value(kind: str, text: str) -> Any:
    """An option's value as typer converts it; ValueError when it would refuse it."""
    if kind == "int":
        return int(text)  # click's INT: int(text)
    if kind == "float":
        return float(text)  # click's FLOAT: float(text)
    if kind == "path":
        return Path(text)
    if kind == "method":
        choices = {m.value: m for m in MergeMethod}
        if text not in choices:
            raise ValueError(text)
        return choices[text]
    return text


def parse_merge(argv: list[str]) -> dict[str, Any] | None:
    """The keyword arguments of :func:`run_merge` (with ``maps``) for ``collabslam merge
    ARGV``, or None when the argument list is not one the direct path reads (see the
    module's docstring): typer then parses it, and reports its errors."""
    kwargs = dict(MERGE_DEFAULTS)
    maps: list[Path] = []
    k = 0
    while k < len(argv):
        token = argv[k]
        k += 1
        if not token.startswith("-"):
            if not token:
                return None
            maps.append(Path(token))
            continue
        flag, eq, attached = token.partition("=")
        spec = MERGE_OPTIONS.get(flag)
        if spec is None or (eq and flag == "-o"):
            return None  # --help, --, -x, -oPATH, -o=PATH, a typo: typer's
        dest, kind = spec
        if kind == "flag":
            if eq:
                return None
            kwargs[dest] = True
            continue
        if eq:
            text = attached
        elif k < len(argv):
            text = argv[k]
            k += 1
        else:
            return None
        if not text or text.startswith("-"):
            return None
        try:
            kwargs[dest] = _value(kind, text)
        except ValueError:
            return None
    for name, bounds in MERGE_BOUNDS.items():
        if out_of_range(kwargs[name], **bounds) is not None:
            return None
    if len(maps) < 2 or len(robot_names(kwargs["names"], maps)) != len(maps):
        return None
    return {"maps": maps, **kwargs}


def merge_direct(argv: list[str]) -> int | None:
    """Run ``collabslam merge ARGV`` without typer and return its exit status, or None
    (nothing done) when :func:`parse_merge` leaves the argument list to typer. Errors are
    what the typer command gives: collabslam's own errors one line and 1, Ctrl-C
    "interrupted" and 1, a closed stdout pipe 1 (click's main)."""
    kwargs = parse_merge(argv)
    if kwargs is None:
        return None
    from collabslam.errors import CollabslamError

    try:
        return run_merge(**kwargs)
    except CollabslamError as exc:
        echo_err(f"collabslam: error: {error_line(exc)}")
    except KeyboardInterrupt:
        echo_err("collabslam: error: interrupted")
    except BrokenPipeError:
        pass
    return EXIT_FAILURE


def robot_names(names: str | None, maps: list[Path]) -> list[str]:
    """``--names`` split at commas, else the maps' file stems (a repeated stem gets _2,
    _3, ...: the same map twice)."""
    if names:
        return names.split(",")
    out: list[str] = []
    for p in maps:
        name, k = p.stem, 2
        while name in out:
            name, k = f"{p.stem}_{k}", k + 1
        out.append(name)
    return out


def run_merge(
    maps: list[Path],
    out: Path | None,
    hypotheses: int,
    epsilon: float,
    theta_res: float,
    min_acceptance: float,
    min_overlap: int,
    hints: Path | None,
    names: str | None,
    method: MergeMethod,
    overlay: Path | None,
    as_json: bool,
    overwrite: bool,
) -> int:
    """``collabslam merge``'s work once its arguments are valid (at least two maps, as many
    names): read the maps, merge them, write the outputs, print the JSON or the table.
    Returns 0, or 3 when the merge is not confident (no map is written then);
    collabslam's errors propagate."""
    from collabslam.io import hints as hintsio
    from collabslam.io import mapio
    from collabslam.io.outputs import OutputSet
    from collabslam.merge import fusion
    from collabslam.merge.types import SearchConfig, Thresholds

    labels = robot_names(names, maps)
    # Every output is checked before any work; the merged map and the overlay appear
    # together or not at all.
    targets = [*(mapio.map_files(out) if out is not None else ()), *([overlay] if overlay else [])]
    with OutputSet(targets, overwrite=overwrite) as outputs:
        grids = [mapio.read(p) for p in maps]
        result = fusion.merge_maps(
            grids,
            names=labels,
            labels=[str(p) for p in maps],
            hints=hintsio.read_hints(hints) if hints else (),
            method=method,
            search=SearchConfig(
                hypotheses=hypotheses,
                epsilon_deg=epsilon,
                theta_res_deg=theta_res,
                threads=min(2, os.cpu_count() or 1),  # the two maps prepared side by side
            ),
            thresholds=Thresholds(min_acceptance=min_acceptance, min_overlap=min_overlap),
            fused=out is not None,  # the fused grid only when it is written
        )
        for w in result.warnings:
            echo_err(f"collabslam: warning: {w}")
        if result.grid is not None and out is not None:
            mapio.stage(outputs, out, result.grid)
        if overlay is not None:
            from collabslam.render.figures import merge_overlay_png

            outputs.stage_bytes(overlay, merge_overlay_png(grids, result.best_guess()))
        outputs.commit()
        if as_json:
            emit_json(result.to_json())
        else:
            print_tables(summary_tables(result))
    return EXIT_OK if result.confident else EXIT_NOT_FOUND


#: One table of a summary: (title, column headings, rows of cells).
TableSpec = tuple[str, tuple[str, ...], list[tuple[str, ...]]]


def summary_tables(result: MergeResult) -> list[TableSpec]:
    """The summary's tables: one row per map (transform into the first map's frame), one
    per pair (evidence, why not confident), and the first pair's hypotheses."""
    maps: list[tuple[str, ...]] = []
    for k, (name, t) in enumerate(zip(result.names, result.transforms, strict=True)):
        via = (
            next(
                (f"{result.names[i]}-{result.names[j]}" for i, j in result.tree if k in (i, j)), "-"
            )
            if k
            else "reference"
        )
        if t is None:
            maps.append((name, "-", "-", "-", "not joined"))
        else:
            maps.append((name, f"{t.x:.3f}", f"{t.y:.3f}", f"{math.degrees(t.theta):.2f}", via))
    pairs: list[tuple[str, ...]] = [
        (
            f"{result.names[e.i]}-{result.names[e.j]}",
            f"{e.result.acceptance:.3f}",
            str(e.result.overlap),
            f"{e.result.wall_agreement:.2f}",
            f"{e.result.contradiction:.2f}",
            f"{e.result.margin:.2f}",
            "yes" if e.result.confident else "no",
            "; ".join(e.result.reasons),
        )
        for e in result.pairs
    ]
    first = result.edge(0, 1)
    hyps: list[tuple[str, ...]] = [
        (
            str(n),
            f"{h.transform.x:.3f}",
            f"{h.transform.y:.3f}",
            f"{math.degrees(h.transform.theta):.2f}",
            f"{h.acceptance:.3f}",
            f"{h.score:.3f}",
            str(h.overlap),
            h.source.value,
        )
        for n, h in enumerate(first.hypotheses[:10] if first else ())
    ]
    return [
        (
            "merge: " + ("confident" if result.confident else "NOT confident"),
            ("map", "x (m)", "y (m)", "theta (deg)", "via"),
            maps,
        ),
        (
            "pairs (best hypothesis)",
            ("pair", "omega", "overlap", "walls", "contra", "margin", "confident", "why not"),
            pairs,
        ),
        (
            f"hypotheses {result.names[0]}-{result.names[1]} (best first)",
            ("#", "x (m)", "y (m)", "theta (deg)", "omega", "score", "overlap", "source"),
            hyps,
        ),
    ]


def rich_tables(specs: list[TableSpec]) -> Any:
    """The tables as rich renders them (``Table(title=...)``, default style)."""
    from rich.console import Group
    from rich.table import Table

    tables = []
    for title, heads, rows in specs:
        table = Table(title=title)
        for col in heads:
            table.add_column(col)
        for row in rows:
            table.add_row(*row)
        tables.append(table)
    return Group(*tables)


def print_tables(specs: list[TableSpec]) -> None:
    """Print the tables on stdout: as plain text (:func:`plain_tables`, no rich import)
    when stdout is not a terminal and the text is what rich would print, else with rich."""
    width = _plain_width()
    text = None if width is None else plain_tables(specs, width)
    if text is None:
        console().print(rich_tables(specs))
        return
    sys.stdout.write(text)
    sys.stdout.flush()


#: Environment variables by which rich treats a pipe as a terminal (styles, another width).
_RICH_TERMINAL_ENV = ("FORCE_COLOR", "TTY_COMPATIBLE", "TTY_INTERACTIVE", "JUPYTER_COLUMNS")


def _plain_width() -> int | None:
    """The width rich's Console would give stdout when it would style nothing and draw
    Unicode boxes (not a terminal, UTF-8, not forced, not Windows, not Jupyter), else
    None. rich's rule: the first of stdin, stdout, stderr that is a terminal gives the
    width, COLUMNS (digits) overrides it, 80 without either."""
    import builtins

    stdout = sys.stdout
    if sys.platform == "win32" or hasattr(builtins, "get_ipython"):
        return None
    if any(name in os.environ for name in _RICH_TERMINAL_ENV):
        return None
    try:
        if stdout.isatty():
            return None
    except (AttributeError, ValueError):
        return None
    if not (getattr(stdout, "encoding", None) or "utf-8").lower().startswith("utf"):
        return None
    width = None
    for fd in (0, 1, 2):
        try:
            width = os.get_terminal_size(fd)[0]
            break
        except (AttributeError, ValueError, OSError):
            pass
    columns = os.environ.get("COLUMNS")
    if columns is not None and columns.isdigit():
        width = int(columns)
    return width or 80


def plain_tables(specs: list[TableSpec], width: int) -> str | None:
    """The tables as rich prints them on a console ``width`` wide that is not a terminal
    (its default heavy-headed box, a centred title, cells padded by one space), or None
    when rich would lay them out otherwise: a table or a title wider than ``width`` (rich
    wraps them), or text that is not plain printable ASCII with single inner spaces."""
    out: list[str] = []
    for title, heads, rows in specs:
        cells = [*heads, *(c for row in rows for c in row), title]
        if (
            not title
            or not all(_plain(c) for c in cells)
            or any(len(r) != len(heads) for r in rows)
        ):
            return None
        widths = [max(len(c) for c in col) + 2 for col in zip(heads, *rows, strict=True)]
        total = sum(widths) + len(widths) + 1
        if total > width or len(title) > total:
            return None
        left = (total - len(title)) // 2
        out.append(" " * left + title + " " * (total - len(title) - left))
        out.append("┏" + "┳".join("━" * w for w in widths) + "┓")
        out.append("┃" + "┃".join(_cells(heads, widths)) + "┃")
        out.append("┡" + "╇".join("━" * w for w in widths) + "┩")
        out.extend("│" + "│".join(_cells(row, widths)) + "│" for row in rows)
        out.append("└" + "┴".join("─" * w for w in widths) + "┘")
    return "".join(line + "\n" for line in out)


def _cells(row: tuple[str, ...], widths: list[int]) -> list[str]:
    """Each cell left-justified in its column, one space each side."""
    return [f" {c:<{w - 2}} " for c, w in zip(row, widths, strict=True)]


def _plain(text: str) -> bool:
    """Printable ASCII without leading, trailing or doubled spaces (rich lays it out as
    one line of ``len(text)`` cells)."""
    return text.isascii() and text.isprintable() and text == text.strip() and "  " not in text
