"""The configuration reader: every supported type, defaults, and every kind of bad value."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from collabslam.errors import CollabslamError, MergeError, ScenarioError
from collabslam.geometry import Pose2D
from collabslam.io.config import check_bounds, read_config


class Mode(str, enum.Enum):
    FAST = "fast"
    SAFE = "safe"


@dataclass(frozen=True, slots=True)
class Inner:
    gain: float = field(default=1.0, metadata={"gt": 0.0})
    steps: int = 3

    def __post_init__(self) -> None:
        check_bounds(self, what="inner")


@dataclass(frozen=True, slots=True)
class Outer:
    name: str
    size: float = field(default=0.5, metadata={"gt": 0.0, "le": 2.0})
    count: int = field(default=1, metadata={"ge": 1})
    on: bool = True
    mode: Mode = Mode.SAFE
    pose: Pose2D = field(default_factory=Pose2D)
    start: Pose2D | None = field(
        default=None, metadata={"none_if": "random", "theta_optional": True}
    )
    weights: tuple[float, ...] = field(default=(), metadata={"ge": 0.0})
    pair: tuple[int, str] = (0, "a")
    limit: float | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    inner: Inner = field(default_factory=lambda: Inner(gain=2.0))
    derived: bool = field(default=False, metadata={"read": False})

    def __post_init__(self) -> None:
        if self.count > 5 and self.on:
            raise CollabslamError("count above 5 needs on: false")


def test_every_type_reads_into_its_field() -> None:
    cfg = read_config(
        Outer,
        {
            "name": 7,
            "size": 2,
            "count": 4,
            "on": False,
            "mode": "fast",
            "pose": [1, 2, 0.5],
            "start": {"x": 1, "y": 2},
            "weights": [1, 2.5],
            "pair": [3, "b"],
            "limit": None,
            "params": {"anything": [1, 2]},
            "inner": {"steps": 9},
        },
    )
    assert cfg.name == "7" and cfg.size == 2.0 and isinstance(cfg.size, float)
    assert (cfg.count, cfg.on, cfg.mode) == (4, False, Mode.FAST)
    assert cfg.pose == Pose2D(1.0, 2.0, 0.5) and cfg.start == Pose2D(1.0, 2.0, 0.0)
    assert cfg.weights == (1.0, 2.5) and cfg.pair == (3, "b") and cfg.limit is None
    assert cfg.params == {"anything": [1, 2]}
    # a nested section changes only what it names; the rest is the parent's default
    assert cfg.inner == Inner(gain=2.0, steps=9)


def test_defaults_base_and_none_words() -> None:
    assert read_config(Outer, {"name": "a"}) == Outer("a")
    assert read_config(Outer, None, base=Outer("b", count=3)) == Outer("b", count=3)
    assert read_config(Outer, {"name": "a", "start": "random"}).start is None
    assert read_config(Outer, {"name": "a", "start": [3, 4]}).start == Pose2D(3.0, 4.0, 0.0)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"name": "a", "sise": 1}, r"^c\.yaml: sise: unknown key \(did you mean 'size'\?\); known"),
        ({}, r"name: is required"),
        ({"name": "a", "size": 0}, r"size: must be > 0, got 0"),
        ({"name": "a", "size": 3}, r"size: must be <= 2, got 3"),
        ({"name": "a", "size": "big"}, r"size: must be a number, got 'big'"),
        ({"name": "a", "size": True}, r"size: must be a number, got True"),
        ({"name": "a", "size": float("inf")}, r"size: must be finite"),
        ({"name": "a", "count": 1.5}, r"count: must be an integer, got 1.5"),
        ({"name": "a", "count": 0}, r"count: must be >= 1, got 0"),
        ({"name": "a", "on": "yes"}, r"on: must be true or false, got 'yes'"),
        ({"name": "a", "mode": "slow"}, r"mode: must be one of fast, safe, got 'slow'"),
        ({"name": ["a"]}, r"name: must be a string"),
        ({"name": "a", "pose": [1, 2]}, r"pose: must be \[x, y, theta\] or \{x, y, theta\}"),
        ({"name": "a", "pose": {"x": 1, "y": 2}}, r"pose\.theta: is required"),
        ({"name": "a", "pose": {"x": 1, "y": 2, "th": 0}}, r"pose\.th: unknown key"),
        ({"name": "a", "pose": [1, "x", 0]}, r"pose\[1\]: must be a number"),
        ({"name": "a", "start": "somewhere"}, r"start: must be \[x, y, theta\]"),
        ({"name": "a", "weights": [1, -1]}, r"weights\[1\]: must be >= 0, got -1"),
        ({"name": "a", "weights": 3}, r"weights: must be a list, got 3"),
        ({"name": "a", "pair": [1]}, r"pair: must be a list of 2 items"),
        ({"name": "a", "params": [1]}, r"params: must be a mapping"),
        ({"name": "a", "inner": {"gain": -1}}, r"inner\.gain: must be > 0, got -1"),
        ({"name": "a", "inner": {"gian": 1}}, r"inner\.gian: unknown key \(did you mean 'gain'"),
        ({"name": "a", "inner": 5}, r"inner: must be a mapping, got int"),
        ({"name": "a", "derived": True}, r"derived: unknown key"),
        ({"name": "a", "count": 6}, r"c\.yaml: top level: count above 5 needs on: false"),
    ],
)
def test_bad_values_name_the_file_and_the_key(data: dict[str, Any], message: str) -> None:
    with pytest.raises(ScenarioError, match=message):
        read_config(Outer, data, source=Path("c.yaml"))


def test_key_paths_and_error_family() -> None:
    with pytest.raises(MergeError, match=r"h\.json: detections\[2\]\.size: must be > 0") as info:
        read_config(
            Outer,
            {"name": "a", "size": -1},
            where="detections[2]",
            source="h.json",
            error=MergeError,
        )
    assert info.value.key == "detections[2].size" and info.value.message == "must be > 0, got -1"
    with pytest.raises(ScenarioError, match=r"^top level: must be a mapping, got list"):
        read_config(Outer, [1, 2])


def test_check_bounds_guards_code_built_configs() -> None:
    with pytest.raises(CollabslamError, match=r"^inner\.gain: must be > 0, got 0$") as info:
        Inner(gain=0.0)
    assert info.value.key == "inner.gain"
    with pytest.raises(CollabslamError, match=r"inner\.gain: must be finite"):
        Inner(gain=float("nan"))


def test_metadata_typos_are_programming_errors() -> None:
    @dataclass(frozen=True)
    class Typo:
        x: float = field(default=1.0, metadata={"gte": 0.0})

    with pytest.raises(TypeError, match="unknown metadata"):
        read_config(Typo, {})
