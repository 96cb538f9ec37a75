"""The collabslam error family.

Core code raises only these for bad input or impossible requests; the CLI catches exactly
this family, prints ``str(error)`` as one line on stderr and exits 1. Anything else escaping
core is a bug and keeps its traceback.

Messages name the file (when there is one), the key or field, and the bad value, and say
what is wrong in the library's own terms (a parameter or a scenario key, never a
command-line flag): ``str(error)`` is ``"<path>: <key>: <message>"``, each part when known.
The CLI may name the flag that set ``key`` instead, and adds the flag that helps (for an
:class:`OutputExistsError`, ``--overwrite``).

>>> str(ScenarioError("must be > 0, got -1", path="a.yaml", key="max_range"))
'a.yaml: max_range: must be > 0, got -1'
"""

from __future__ import annotations

from pathlib import Path


def shown(value: object, limit: int = 60) -> str:
    """``repr(value)`` for a message, cut to ``limit`` characters (a 5000-digit number or a
    long list stays one readable line).

    >>> print(shown("x" * 100, limit=10))
    'xxxxxx...
    """
    try:
        text = repr(value)
    except ValueError:  # an int above Python's digit limit for str()
        text = f"<an integer of about {value.bit_length() * 0.30103:.0f} digits>"  # type: ignore[attr-defined]
    return text if len(text) <= limit else text[: limit - 3] + "..."


class CollabslamError(Exception):
    """Base of every error core raises on purpose."""

    def __init__(
        self, message: str, *, path: str | Path | None = None, key: str | None = None
    ) -> None:
        self.path = None if path is None else Path(path)
        self.key = key
        self.message = message
        super().__init__(self.describe())

    def describe(self, key: str | None = None) -> str:
        """The one-line message, naming the setting ``key`` (default: :attr:`key`)."""
        named = key if key is not None else self.key
        parts = [str(self.path)] if self.path is not None else []
        if named is not None:
            parts.append(named)
        return ": ".join([*parts, self.message])


class MapFormatError(CollabslamError):
    """A map YAML or image that cannot be read the way ROS map_server reads it."""


class ScenarioError(CollabslamError):
    """A scenario file with unknown keys or impossible values."""


class ImportNotAllowedError(ScenarioError):
    """A scenario names a plug-in by import path (``module:factory``) where import paths were
    not allowed (a scenario file is data: it runs built-in and installed plug-ins only, unless
    the caller opts in; the CLI adds the flag that does)."""


class LogFormatError(CollabslamError):
    """A JSON Lines log that is truncated, malformed or not a collabslam log."""


class MergeError(CollabslamError):
    """Maps or hints that cannot be merged at all (not: merged without confidence)."""


class NoPathError(CollabslamError):
    """A planning request with no path or no frontier (the CLI exits 3 for this one)."""


class BagError(CollabslamError):
    """A ROS bag without the topics, frames or messages a command needs."""


class OutputError(CollabslamError):
    """An output that cannot be written: read-only, a directory, under a regular file, the
    disk full. Nothing of the command's outputs is left half-written (collabslam.io.outputs)."""


class OutputExistsError(OutputError):
    """An output file that exists where the command was not allowed to overwrite it."""


class RenderError(CollabslamError):
    """A picture, video or bag export that cannot be made (bad options, unwritable output)."""


class SweepError(CollabslamError):
    """A sweep specification, results folder or executor that cannot be used."""
