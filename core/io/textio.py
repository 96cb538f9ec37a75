"""Reading the text files the suite takes as input (map YAMLs, scenarios, world files,
hints), with the error family's one-line messages.

Every reader of a user-supplied text file goes through :func:`read_text` (and
:func:`load_yaml` for YAML), so a missing file, a directory, bad UTF-8 or a YAML syntax
error read the same everywhere and name the file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from collabslam.errors import CollabslamError


def read_text(path: str | Path, *, error: type[CollabslamError], what: str) -> str:
    """The UTF-8 text of ``path``; ``error(..., path=path)`` naming ``what`` otherwise."""
    p = Path(path)
    if "\0" in str(p):
        raise error(f"{what} path contains a NUL byte", path=printable(p))
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} not found", path=p) from None
    except IsADirectoryError:
        raise error(f"is a directory, expected a {what}", path=p) from None
    except UnicodeDecodeError as exc:
        raise error(f"cannot read {what} (not UTF-8 text: {exc.reason})", path=p) from None
    except OSError as exc:
        raise error(f"cannot read {what} ({exc.strerror or exc})", path=p) from None


def printable(path: str | Path) -> str:
    """A path for a one-line message: control characters (a NUL byte) escaped."""
    text = str(path)
    if text.isprintable():
        return text
    return text.encode("unicode_escape").decode("ascii")


#: Integers longer than this (digits) are refused by the YAML reader: nothing a collabslam
#: file holds needs more than 64 bits, and Python refuses to parse above 4300 digits.
MAX_INT_DIGITS = 30

_LOADER: Any = None


def _loader() -> Any:
    """PyYAML's safe loader without the timestamp type (a date-like value such as
    ``2001-13-45`` stays a string, so the key's own check reports it) and with integers
    limited to :data:`MAX_INT_DIGITS` digits."""
    global _LOADER
    if _LOADER is not None:
        return _LOADER
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    timestamp = "tag:yaml.org,2002:timestamp"
    Loader.yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag != timestamp]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }

    def construct_str(loader: Any, node: Any) -> Any:
        return str(loader.construct_scalar(node))

    Loader.add_constructor(timestamp, construct_str)

    def construct_int(loader: Any, node: Any) -> Any:
        text = str(loader.construct_scalar(node))
        digits = sum(ch.isdigit() for ch in text)
        if digits > MAX_INT_DIGITS:
            raise yaml.constructor.ConstructorError(
                None, None, f"integer with {digits} digits is out of range", node.start_mark
            )
        return yaml.SafeLoader.construct_yaml_int(loader, node)

    Loader.add_constructor("tag:yaml.org,2002:int", construct_int)
    _LOADER = Loader
    return Loader


def parse_yaml(text: str, *, path: str | Path, error: type[CollabslamError]) -> Any:
    """Parse YAML text (see :func:`load_yaml`)."""
    import yaml

    try:
        return yaml.load(text, Loader=_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None)
        detail = f" ({problem})" if problem else ""
        raise error(f"not valid YAML{where}{detail}", path=path) from None
    except (ValueError, RecursionError) as exc:  # a value PyYAML's constructors refuse
        raise error(f"not valid YAML ({str(exc)[:80]})", path=path) from None


def load_yaml(path: str | Path, *, error: type[CollabslamError], what: str) -> Any:
    """Parse ``path`` as YAML (PyYAML's safe loader, without the timestamp type: dates stay
    strings); syntax errors name the line.

    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.yaml"
    >>> _ = p.write_text("resolution: 2001-13-45")
    >>> load_yaml(p, error=CollabslamError, what="map YAML")
    {'resolution': '2001-13-45'}
    """
    text = read_text(path, error=error, what=what)
    return parse_yaml(text, path=path, error=error)


def _json_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise ValueError(f"integer with {digits} digits is out of range")
    return int(text)


def _json_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:20]} is out of range")
    return value


def _json_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def json_loads(data: str | bytes) -> Any:
    """``json.loads`` as every collabslam JSON reader uses it: integers of at most
    :data:`MAX_INT_DIGITS` digits, finite numbers only (no ``NaN``/``Infinity``, which
    JSON does not have). Raises ValueError (``json.JSONDecodeError`` for syntax) or
    RecursionError (absurd nesting); callers turn both into their error.

    >>> json_loads('{"a": [1, 2.5]}')
    {'a': [1, 2.5]}
    >>> json_loads('{"a": NaN}')
    Traceback (most recent call last):
    ...
    ValueError: NaN is not a JSON number
    """
    return json.loads(
        data, parse_int=_json_int, parse_float=_json_float, parse_constant=_json_constant
    )
