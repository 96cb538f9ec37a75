"""One reader for every configuration section: a mapping (from YAML or JSON) into a frozen
dataclass, checked against the dataclass's own field types and bounds.

Every section a user writes goes through :func:`read_config`: the scenario's sections,
controller and SLAM parameters, Algorithm 3's nested costmap / frontier / controller / explorer
settings, hints-file detections. So an unknown key, a wrong type or a value out of bounds
reads the same everywhere, as one line naming the file and the key path::

    scenario.yaml: controller.params.costmap.robot_radiu: unknown key (did you mean
        'robot_radius_m'?); known keys: band_cost, cost_scaling, ...
    scenario.yaml: lidar.fov_deg: must be <= 360, got 400

The schema is the dataclass. Types come from its annotations:

- ``bool`` (true/false only), ``int`` (not a bool), ``float`` (an int or float, finite,
  stored as ``float``), ``str`` (a string; an integer such as ``team: 1`` reads as ``"1"``);
- a ``str`` Enum: one of its values;
- :class:`~collabslam.geometry.Pose2D`: ``[x, y, theta]`` or ``{x, y, theta}``;
- another dataclass: a nested section (its fields default to the parent's default value of
  that field, so a nested section only changes the keys it names);
- ``tuple[X, ...]`` (a list of any length) and ``tuple[X, Y, Z]`` (exactly that many);
- ``X | None`` (``null`` allowed); ``Mapping[str, Any]`` (any mapping, copied, left to the
  plug-in it belongs to); ``Any``.

Field metadata adds what a type cannot say (every key is checked, a typo is a TypeError):

- ``gt``, ``ge``, ``lt``, ``le``: bounds of a number;
- ``none_if``: a string that stands for ``None`` (a robot's ``start: random``);
- ``theta_optional``: a pose may leave out theta (``[x, y]``, ``{x, y}``), read as 0;
- ``read``: False for a field the file does not set (it keeps its default).

The same bounds are checked on construction by :func:`check_bounds` (called from a
dataclass's ``__post_init__``), so a configuration built in code obeys them too.

>>> from dataclasses import dataclass, field
>>> @dataclass(frozen=True)
... class Fan:
...     rpm: float = field(default=1.0, metadata={"ge": 0.0})
...     on: bool = True
>>> read_config(Fan, {"rpm": 2})
Fan(rpm=2.0, on=True)
>>> read_config(Fan, {"rmp": 2}, where="fan")
Traceback (most recent call last):
...
collabslam.errors.ScenarioError: fan.rmp: unknown key (did you mean 'rpm'?); known keys: on, rpm
>>> read_config(Fan, {"rpm": -1}, where="fan", source="a.yaml")
Traceback (most recent call last):
...
collabslam.errors.ScenarioError: a.yaml: fan.rpm: must be >= 0, got -1
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from collabslam.errors import CollabslamError, ScenarioError, shown
from collabslam.geometry import Pose2D

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")

#: Integers read must lie strictly within +-2**63 (they go to numpy, JSON logs, seeds).
INT_LIMIT = 2**63
#: Deepest nesting of a free-form mapping (plug-in params).
MAX_DEPTH = 32

#: The field-metadata keys this reader understands (module docstring).
METADATA_KEYS = frozenset({"gt", "ge", "lt", "le", "none_if", "theta_optional", "read"})


class _Reader:
    """Where a value sits (file, key path) and which error family reports it."""

    def __init__(
        self, source: Path | None, error: type[CollabslamError], ignore_unknown: bool = False
    ) -> None:
        self.source = source
        self.error = error
        self.ignore_unknown = ignore_unknown

    def fail(self, where: str, problem: str) -> CollabslamError:
        return self.error(problem, path=self.source, key=where or "top level")

    def section(self, cls: type[T], data: Any, where: str, base: T | None) -> T:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise self.fail(where, f"must be a mapping, got {type(data).__name__}")
        fields = [f for f in dataclasses.fields(cls) if f.init]
        if not self.ignore_unknown:
            self.known_keys(data, [f.name for f in fields if f.metadata.get("read", True)], where)
        hints = _type_hints(cls)
        values: dict[str, Any] = {}
        for f in fields:
            default = _default(f, base)
            if f.name not in data:
                if default is dataclasses.MISSING:
                    raise self.fail(_join(where, f.name), "is required")
                values[f.name] = default
                continue
            nested_base = default if dataclasses.is_dataclass(default) else None
            values[f.name] = self.value(
                hints[f.name], data[f.name], _join(where, f.name), f.metadata, nested_base
            )
        try:
            return cls(**values)
        except (CollabslamError, ValueError) as exc:  # a check across fields in __post_init__
            message = exc.message if isinstance(exc, CollabslamError) else str(exc)
            raise self.fail(where, message) from None

    def known_keys(self, data: Mapping[Any, Any], known: list[str], where: str) -> None:
        """Refuse a key that is not in ``known``, suggesting the closest known one."""
        for key in data:
            if key not in known:
                close = difflib.get_close_matches(str(key), known, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                listed = ", ".join(sorted(known))
                raise self.fail(_join(where, str(key)), f"unknown key{hint}; known keys: {listed}")

    def value(self, kind: Any, value: Any, where: str, meta: Mapping[str, Any], base: Any) -> Any:
        origin = typing.get_origin(kind)
        args = typing.get_args(kind)
        none_if = meta.get("none_if")
        if none_if is not None and value == none_if:
            return None
        if origin in (typing.Union, types.UnionType):
            options = [a for a in args if a is not type(None)]
            if value is None and len(options) < len(args):
                return None
            if len(options) != 1:
                raise TypeError(f"{where}: the reader handles X | None, not {kind}")
            return self.value(options[0], value, where, meta, base)
        if kind is Any:
            return value
        if kind is bool:
            if not isinstance(value, bool):
                raise self.fail(where, f"must be true or false, got {shown(value)}")
            return value
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise self.fail(where, f"must be an integer, got {shown(value)}")
            if not -INT_LIMIT < value < INT_LIMIT:
                raise self.fail(where, f"must be a 64-bit integer, got {shown(value)}")
            self.bounds(where, value, meta)
            return int(value)
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise self.fail(where, f"must be a number, got {shown(value)}")
            try:
                number = float(value)
            except OverflowError:
                raise self.fail(where, f"must be finite, got {shown(value)}") from None
            if not math.isfinite(number):
                raise self.fail(where, f"must be finite, got {number}")
            self.bounds(where, number, meta)
            return number
        if kind is str:
            if isinstance(value, bool) or not isinstance(value, str | int):
                raise self.fail(where, f"must be a string, got {shown(value)}")
            return str(value)
        if isinstance(kind, type) and issubclass(kind, enum.Enum):
            try:
                return kind(value)
            except ValueError:
                choices = ", ".join(str(m.value) for m in kind)
                raise self.fail(where, f"must be one of {choices}, got {shown(value)}") from None
        if kind is Pose2D:
            return self.pose(value, where, bool(meta.get("theta_optional", False)))
        if isinstance(kind, type) and dataclasses.is_dataclass(kind):
            return self.section(kind, value, where, base)
        if origin is tuple:
            return self.items(args, value, where, meta)
        if origin in (Mapping, dict):
            if not isinstance(value, Mapping):
                raise self.fail(where, f"must be a mapping, got {shown(value)}")
            self.plain(value, where, 0)
            return dict(value)
        raise TypeError(f"{where}: the reader has no rule for {kind!r}")

    def items(self, args: tuple[Any, ...], value: Any, where: str, meta: Mapping[str, Any]) -> Any:
        if not isinstance(value, list | tuple):
            raise self.fail(where, f"must be a list, got {shown(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            kinds = [args[0]] * len(value)
        else:
            kinds = list(args)
            if len(value) != len(kinds):
                raise self.fail(where, f"must be a list of {len(kinds)} items, got {shown(value)}")
        item_meta = {k: v for k, v in meta.items() if k in ("gt", "ge", "lt", "le")}
        return tuple(
            self.value(k, v, f"{where}[{i}]", item_meta, None)
            for i, (k, v) in enumerate(zip(kinds, value, strict=True))
        )

    def pose(self, value: Any, where: str, theta_optional: bool) -> Pose2D:
        if isinstance(value, Mapping):
            self.known_keys(value, ["x", "y", "theta"], where)
            parts = []
            for key in ("x", "y", "theta"):
                if key in value:
                    parts.append(self.value(float, value[key], _join(where, key), {}, None))
                elif key == "theta" and theta_optional:
                    parts.append(0.0)
                else:
                    raise self.fail(_join(where, key), "is required")
            return Pose2D(*parts)
        lengths = (2, 3) if theta_optional else (3,)
        if isinstance(value, list | tuple) and len(value) in lengths:
            nums = [self.value(float, v, f"{where}[{i}]", {}, None) for i, v in enumerate(value)]
            return Pose2D(nums[0], nums[1], nums[2] if len(nums) == 3 else 0.0)
        raise self.fail(where, f"must be [x, y, theta] or {{x, y, theta}}, got {shown(value)}")

    def plain(self, value: Any, where: str, depth: int) -> None:
        """A free-form section (a plug-in's ``params``) holds only what JSON can record in a
        log header: string keys, finite numbers, 64-bit integers, strings, booleans, null,
        lists and mappings, nested at most :data:`MAX_DEPTH` deep."""
        if depth > MAX_DEPTH:
            raise self.fail(where, f"nested more than {MAX_DEPTH} levels deep")
        if isinstance(value, Mapping):
            for key, item in value.items():
                if not isinstance(key, str):
                    raise self.fail(where, f"keys must be strings, got {shown(key)}")
                self.plain(item, _join(where, key), depth + 1)
        elif isinstance(value, list | tuple):
            for i, item in enumerate(value):
                self.plain(item, f"{where}[{i}]", depth + 1)
        elif isinstance(value, bool) or value is None or isinstance(value, str):
            return
        elif isinstance(value, int):
            if not -INT_LIMIT < value < INT_LIMIT:
                raise self.fail(where, f"must be a 64-bit integer, got {shown(value)}")
        elif isinstance(value, float):
            if not math.isfinite(value):
                raise self.fail(where, f"must be finite, got {value}")
        else:
            raise self.fail(where, f"must be a number, string, list or mapping, got {shown(value)}")

    def bounds(self, where: str, value: float, meta: Mapping[str, Any]) -> None:
        problem = bounds_problem(value, meta)
        if problem is not None:
            raise self.fail(where, problem)


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _default(f: dataclasses.Field[Any], base: Any) -> Any:
    if base is not None:
        return getattr(base, f.name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


_HINTS: dict[type[DataclassInstance], dict[str, Any]] = {}


def _type_hints(cls: type[DataclassInstance]) -> dict[str, Any]:
    """The resolved field types of ``cls`` (checked once: metadata keys are known)."""
    hints = _HINTS.get(cls)
    if hints is None:
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            unknown = set(f.metadata) - METADATA_KEYS
            if unknown:
                raise TypeError(f"{cls.__name__}.{f.name}: unknown metadata {sorted(unknown)}")
        _HINTS[cls] = hints
    return hints


def bounds_problem(value: float, meta: Mapping[str, Any]) -> str | None:
    """What is wrong with ``value`` under the ``gt/ge/lt/le`` bounds of ``meta`` (None: ok).

    >>> bounds_problem(0.0, {"gt": 0.0}), bounds_problem(0.5, {"ge": 0.0, "le": 1.0})
    ('must be > 0, got 0', None)
    """
    for key, op, ok in (
        ("gt", ">", lambda v, b: v > b),
        ("ge", ">=", lambda v, b: v >= b),
        ("lt", "<", lambda v, b: v < b),
        ("le", "<=", lambda v, b: v <= b),
    ):
        bound = meta.get(key)
        if bound is not None and not ok(value, bound):
            return f"must be {op} {bound:g}, got {value:g}"
    return None


def read_config(
    cls: type[T],
    data: Any,
    *,
    where: str = "",
    source: str | Path | None = None,
    error: type[CollabslamError] = ScenarioError,
    base: T | None = None,
    ignore_unknown: bool = False,
) -> T:
    """Build the frozen dataclass ``cls`` from the mapping ``data`` (module docstring).

    Parameters
    ----------
    cls : the dataclass that is the section's schema.
    data : the mapping as loaded from YAML/JSON (``None`` reads as an empty section).
    where : key path of the section inside its file (``"controller.params"``), for messages.
    source : the file, for messages.
    error : the error family of the file (ScenarioError for scenarios, MergeError for hints).
    base : an instance whose values are the defaults (instead of the field defaults).
    ignore_unknown : skip keys the schema does not have (for files written by a program,
        such as log headers, where a later version may add keys); people's files keep the
        default, every key checked.

    Raises
    ------
    error
        ``<file>: <key.path>: <problem>`` for an unknown key (with the closest known key),
        a missing required key, a value of the wrong type or out of bounds, and for a check
        across fields that the dataclass's ``__post_init__`` makes.
    """
    path = None if source is None else Path(source)
    return _Reader(path, error, ignore_unknown).section(cls, data, where, base)


def check_bounds(obj: Any, *, what: str) -> None:
    """Check the numeric fields of dataclass instance ``obj`` against their metadata bounds
    (finite, ``gt/ge/lt/le``); for ``__post_init__``, so code-built configurations obey the
    same bounds as read ones.

    Raises
    ------
    CollabslamError
        with key ``"<what>.<field>"``: ``"costmap.robot_radius_m: must be >= 0, got -1"``
        (a command maps that key to the flag that set it).
    """
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        if not math.isfinite(value):
            raise CollabslamError(f"must be finite, got {value}", key=f"{what}.{f.name}")
        problem = bounds_problem(value, f.metadata)
        if problem is not None:
            raise CollabslamError(problem, key=f"{what}.{f.name}")
