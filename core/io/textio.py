"""Reading the text files the suite takes as input (map YAMLs, scenarios, world files,
hints), with the error family's one-line messages.

Every reader of a user-supplied text file goes through :func:`read_text` (and
:func:`load_yaml` for YAML), so a missing file, a directory, bad UTF-8 or a YAML syntax
error read the same everywhere and name the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from collabslam.errors import CollabslamError


def read_text(path: str | Path, *, error: type[CollabslamError], what: str) -> str:
    """The UTF-8 text of ``path``; ``error(..., path=path)`` naming ``what`` otherwise."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} not found", path=p) from None
    except IsADirectoryError:
        raise error(f"is a directory, expected a {what}", path=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read {what} ({exc})", path=p) from None


def load_yaml(path: str | Path, *, error: type[CollabslamError], what: str) -> Any:
    """Parse ``path`` as YAML (PyYAML's safe loader); syntax errors name the line."""
    import yaml

    text = read_text(path, error=error, what=what)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise error(f"not valid YAML{where}", path=path) from None
