"""Stage ``.world`` files (the subset the paper's ROS + Stage setup uses) as scenarios.

Stage (Vaughan 2008, "Massively multi-robot simulation in Stage") worlds are nested
``name ( key value ... )`` blocks with ``define NEW BASE ( ... )`` macros. This reader
parses the whole syntax (comments, strings, ``[ ]`` lists, nested blocks, ``define``
inheritance, ``include``) and uses:

- ``interval_sim`` (milliseconds per step) -> ``dt``;
- the model with a ``bitmap`` (the floorplan): ``bitmap`` (relative to the world file),
  ``size [x y z]`` and ``pose [x y z yaw_deg]``; the bitmap is stretched over ``size`` and
  centred at ``pose``, so Stage world coordinates are the map frame;
- every ``position`` model (directly or through defines): ``pose [x y z yaw_deg]`` (or
  Stage 3's ``[x y yaw_deg]``),
  ``name`` (default ``robot_<i>``), ``size [x y z]`` (the disc diameter is the larger side);
- ``odom_error [x y z yaw]`` (the largest fraction becomes the odometry ``scale_error``)
  and ``localization "gps"`` (perfect odometry) of the first position model that has them;
- the first ``ranger`` (or old-style ``laser``) inside a position model: ``sensor( range
  [min max] fov DEG samples N )`` (Stage 4) or ``range_max``/``fov``/``samples`` (Stage 3),
  and its ``pose [x ...]`` as the LIDAR mount offset ahead of the robot centre.

Everything else (window, colours, gui flags, ``origin``, ``resolution``) is read and
ignored. A world has no duration: :data:`DEFAULT_DURATION_S` unless overridden.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

from collabslam.errors import ScenarioError, shown
from collabslam.geometry import Pose2D
from collabslam.io.config import read_config
from collabslam.io.textio import read_text
from collabslam.robot import LidarConfig, RobotSpec
from collabslam.sim.scenario import (
    MAX_DT,
    MIN_DT,
    Floorplan,
    OdometryNoise,
    Scenario,
    check_size,
)

DEFAULT_DURATION_S = 120.0
#: Largest floorplan side, metres.
MAX_FLOORPLAN_M = 1e5
#: Stage's own default simulation step, milliseconds.
DEFAULT_INTERVAL_MS = 100.0
_TOKEN = re.compile(r'\s+|#[^\n]*|"(?:[^"\\]|\\.)*"|[()\[\]]|[^\s()\[\]"#]+')
_MAX_INCLUDE_DEPTH = 8
#: Deepest nesting of ``( )`` blocks (real worlds nest three or four).
MAX_BLOCK_DEPTH = 64

Value = float | str | list[float | str]


@dataclass
class Block:
    """One ``type ( ... )`` block: properties in order and nested blocks."""

    type: str
    line: int
    props: dict[str, Value] = field(default_factory=dict)
    children: list[Block] = field(default_factory=list)


@dataclass
class _Define:
    base: str
    body: Block


def tokenize(text: str, path: Path) -> list[tuple[str, int]]:
    """(token, line) pairs; strings keep their quotes so they differ from words."""
    out: list[tuple[str, int]] = []
    line = 1
    pos = 0
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:  # pragma: no cover - the pattern matches any character class
            raise ScenarioError(f"line {line}: cannot read {text[pos : pos + 10]!r}", path=path)
        tok = m.group(0)
        if not tok.isspace() and not tok.startswith("#"):
            out.append((tok, line))
        line += tok.count("\n")
        pos = m.end()
    return out


class _Parser:
    def __init__(self, tokens: list[tuple[str, int]], path: Path) -> None:
        self.tokens = tokens
        self.i = 0
        self.path = path

    def error(self, problem: str) -> ScenarioError:
        line = self.tokens[min(self.i, len(self.tokens) - 1)][1] if self.tokens else 1
        return ScenarioError(f"line {line}: {problem}", path=self.path)

    def peek(self, k: int = 0) -> str | None:
        j = self.i + k
        return self.tokens[j][0] if j < len(self.tokens) else None

    def take(self) -> tuple[str, int]:
        if self.i >= len(self.tokens):
            raise self.error("unexpected end of file (a '(' or '[' is not closed)")
        tok = self.tokens[self.i]
        self.i += 1
        return tok

    def value(self) -> Value:
        tok, _ = self.take()
        if tok == "[":
            items: list[float | str] = []
            while self.peek() != "]":
                if self.peek() in ("(", ")", "[", None):
                    raise self.error("bad list (expected numbers or strings up to ']')")
                items.append(_scalar(self.take()[0]))
            self.take()
            return items
        if tok in ("(", ")", "]"):
            raise self.error(f"expected a value, got {tok!r}")
        return _scalar(tok)

    def body(self, block: Block, defines: dict[str, _Define], *, top: bool, depth: int = 0) -> None:
        """Statements until ')' (or the end of the file at the top level)."""
        if depth > MAX_BLOCK_DEPTH:
            raise self.error(f"blocks nested more than {MAX_BLOCK_DEPTH} deep")
        while True:
            tok = self.peek()
            if tok is None:
                if top:
                    return
                raise self.error("unexpected end of file (a '(' is not closed)")
            if tok == ")":
                if top:
                    raise self.error("')' without a matching '('")
                self.take()
                return
            word, line = self.take()
            if word.startswith('"') or word in ("(", "[", "]"):
                raise self.error(f"expected a name, got {word!r}")
            if top and word == "define":
                name, _ = self.take()
                base, _ = self.take()
                if self.take()[0] != "(":
                    raise self.error(f"define {name}: expected '('")
                inner = Block(base, line)
                self.body(inner, defines, top=False, depth=depth + 1)
                defines[name] = _Define(base, inner)
            elif self.peek() == "(":
                self.take()
                child = Block(word, line)
                self.body(child, defines, top=False, depth=depth + 1)
                block.children.append(child)
            else:
                block.props[word] = self.value()


def _scalar(tok: str) -> float | str:
    if tok.startswith('"'):
        return tok[1:-1]
    try:
        return float(tok)
    except ValueError:
        return tok


def _inline_includes(text: str, path: Path, depth: int = 0) -> str:
    """Replace ``include "file"`` lines by the file's text (relative to the including file)."""
    if depth > _MAX_INCLUDE_DEPTH:
        raise ScenarioError("include nesting too deep (a cycle?)", path=path)

    def repl(m: re.Match[str]) -> str:
        target = path.parent / m.group(1)
        inner = read_text(target, error=ScenarioError, what=f"included world file (from {path})")
        return _inline_includes(inner, target, depth + 1)

    return re.sub(r'^\s*include\s+"([^"]+)"', repl, text, flags=re.MULTILINE)


def parse_world(text: str, path: Path) -> tuple[Block, dict[str, _Define]]:
    """Parse world text into a root block (top-level properties and models) and defines."""
    tokens = tokenize(_inline_includes(text, path), path)
    root = Block("world", 1)
    defines: dict[str, _Define] = {}
    _Parser(tokens, path).body(root, defines, top=True)
    return root, defines


def resolve(block: Block, defines: dict[str, _Define], depth: int = 0) -> Block:
    """Expand defines: the block's root Stage type, inherited properties (the instance's
    win) and inherited child blocks (each resolved too)."""
    if depth > 32:
        raise ScenarioError(f"define {block.type!r} inherits from itself")
    if block.type in defines:
        d = defines[block.type]
        base = resolve(
            Block(d.base, block.line, dict(d.body.props), list(d.body.children)), defines, depth + 1
        )
        props = {**base.props, **block.props}
        children = base.children + [resolve(c, defines, depth + 1) for c in block.children]
        return Block(base.type, block.line, props, children)
    return Block(
        block.type,
        block.line,
        dict(block.props),
        [resolve(c, defines, depth + 1) for c in block.children],
    )


def _numbers(value: Value | None, n: int, key: str, line: int, path: Path) -> list[float]:
    if value is None:
        return [0.0] * n
    items = value if isinstance(value, list) else [value]
    if len(items) < n or not all(isinstance(v, float) for v in items[:n]):
        raise ScenarioError(
            f"line {line}: {key} must have {n} numbers, got {shown(value)}", path=path
        )
    numbers = [float(v) for v in items[:n]]
    if not all(math.isfinite(v) for v in numbers):
        raise ScenarioError(f"line {line}: {key} must be finite, got {shown(value)}", path=path)
    return numbers


def _pose(block: Block, path: Path) -> Pose2D:
    """``pose [x y z yaw_deg]`` (Stage 4) or ``pose [x y yaw_deg]`` (Stage 3)."""
    value = block.props.get("pose")
    if isinstance(value, list) and len(value) == 3:
        x, y, yaw = _numbers(value, 3, "pose", block.line, path)
    else:
        x, y, _, yaw = _numbers(value, 4, "pose", block.line, path)
    return Pose2D(x, y, math.radians(yaw))


def _lidar(block: Block, path: Path) -> LidarConfig | None:
    for child in block.children:
        if child.type not in ("ranger", "laser"):
            continue
        sensor = next((c for c in child.children if c.type == "sensor"), child)
        props = sensor.props
        if "range" in props:
            _, max_range = _numbers(props["range"], 2, "range", sensor.line, path)
        else:
            max_range = _numbers(props.get("range_max", 8.0), 1, "range_max", sensor.line, path)[0]
        fov = _numbers(props.get("fov", 180.0), 1, "fov", sensor.line, path)[0]
        samples = _numbers(props.get("samples", 180.0), 1, "samples", sensor.line, path)[0]
        mount = _numbers(child.props.get("pose"), 4, "pose", child.line, path)[0]
        if samples != int(samples):
            raise ScenarioError(
                f"line {sensor.line}: samples must be a whole number, got {samples:g}", path=path
            )
        fields = {"beams": int(samples), "fov_deg": fov, "max_range": max_range, "mount_x": mount}
        return read_config(LidarConfig, fields, where=f"line {sensor.line}: ranger", source=path)
    return None


def _odometry(block: Block, path: Path) -> OdometryNoise | None:
    """``localization "gps"``: perfect odometry; ``odom_error [x y z yaw]`` (fractions): the
    largest of x, y and yaw becomes the per-robot scale error (Stage draws one per axis)."""
    if block.props.get("localization") == "gps":
        return OdometryNoise(0.0, 0.0, 0.0, 0.0)
    if "odom_error" not in block.props:
        return None
    x, y, _, yaw = _numbers(block.props["odom_error"], 4, "odom_error", block.line, path)
    worst = max(abs(x), abs(y), abs(yaw))
    if worst > 0.5:
        raise ScenarioError(f"line {block.line}: odom_error above 0.5 is not supported", path=path)
    return replace(OdometryNoise(), scale_error=worst)


def load(path: str | Path, *, seed: int = 0) -> Scenario:
    """Read a Stage world file as a :class:`Scenario` (defaults for what Stage lacks)."""
    path = Path(path)
    text = read_text(path, error=ScenarioError, what="world file")
    root, defines = parse_world(text, path)
    models = [resolve(b, defines) for b in root.children]
    plans = [m for m in models if "bitmap" in m.props]
    if not plans:
        raise ScenarioError("no floorplan (a model with a bitmap)", path=path)
    plan = plans[0]
    bitmap = plan.props["bitmap"]
    if not isinstance(bitmap, str):
        raise ScenarioError(f"line {plan.line}: bitmap must be a file name", path=path)
    sx, sy = _numbers(plan.props.get("size"), 2, "size", plan.line, path)  # [x y] or [x y z]
    if not (0 < sx <= MAX_FLOORPLAN_M and 0 < sy <= MAX_FLOORPLAN_M):
        raise ScenarioError(
            f"line {plan.line}: floorplan size must be positive and at most "
            f"{MAX_FLOORPLAN_M:g} m, got [{sx:g} {sy:g}]",
            path=path,
        )
    robots: list[RobotSpec] = []
    lidar: LidarConfig | None = None
    odometry: OdometryNoise | None = None
    for m in models:
        if m.type != "position":
            continue
        odometry = odometry or _odometry(m, path)
        name = m.props.get("name", f"robot_{len(robots)}")
        size = _numbers(m.props.get("size", [0.45, 0.45, 0.25]), 2, "size", m.line, path)
        spec = {"name": str(name), "team": str(len(robots)), "size": max(size)}
        robot = read_config(RobotSpec, spec, where=f"line {m.line}: position", source=path)
        robots.append(replace(robot, start=_pose(m, path)))
        lidar = lidar or _lidar(m, path)
    if not robots:
        raise ScenarioError("no position models (robots)", path=path)
    interval = _numbers(
        root.props.get("interval_sim", DEFAULT_INTERVAL_MS), 1, "interval_sim", 1, path
    )[0]
    if not MIN_DT * 1000.0 <= interval <= MAX_DT * 1000.0:
        raise ScenarioError(
            f"interval_sim must be {MIN_DT * 1000:g} to {MAX_DT * 1000:g} ms, got {interval:g}",
            path=path,
        )
    scenario = Scenario(
        map_path=path.parent / bitmap,
        robots=tuple(robots),
        duration=DEFAULT_DURATION_S,
        dt=interval / 1000.0,
        seed=seed,
        source=path,
        floorplan=Floorplan(sx, sy, _pose(plan, path)),
    )
    if lidar is not None:
        scenario = replace(scenario, lidar=lidar)
    if odometry is not None:
        scenario = replace(scenario, odometry=odometry)
    check_size(scenario)
    return scenario
