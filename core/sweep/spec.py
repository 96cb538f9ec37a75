"""Sweep specifications: the YAML schema of a parameter study, read and checked, and the
cells it expands to.

A specification has up to two studies (docs/sweep.md gives the full schema):

- ``merge``: the paper's Fig. 3 / equation 5 study of the merge. Map pairs come from
  files (``a``/``b``, an optional true ``truth`` transform), from a finished simulation run
  (``run``: its first two SLAM maps, the truth from the log's start poses), or from a
  scenario simulated once at several exploration stages (``scenario`` + ``stages`` in
  simulated seconds). The grid is N (``hypotheses``, a list or ``"1..21"``), epsilon
  (degrees, or ``"theta_r/K"``: a fraction of the bin) and theta_r (``theta_res``, degrees).
- ``simulate``: a grid over scenario fields (``robots``: the first K robots of the base
  scenario; ``map``; ``seed``; ``duration``; any other key is a dotted path into the
  scenario mapping, e.g. ``team_map.coordination``), each cell one headless run whose
  metrics.json becomes a row. Named ``cases`` set several scenario keys together (a
  battle match-up: both teams' controllers and who shares maps); the grid key ``case``
  runs them (every case when the grid does not name it), and a case's ``sides`` name the
  side each team plays, so the summary can count wins per side (a tournament).

Every key is checked by the project's configuration reader, so a typo reads like a
scenario's: ``sweep.yaml: merge.grid.hypotheses_max: unknown key (did you mean
'hypotheses'?) ...``. Paths are relative to the specification's folder.

>>> s = parse({"merge": {"pairs": [{"name": "p", "a": "a.yaml", "b": "b.yaml"}],
...            "grid": {"hypotheses": "1..3", "epsilon": [0, "theta_r/2"]}}}, base=Path("/x"))
>>> [(c.params["hypotheses"], c.params["epsilon_deg"]) for c in merge_cells(s, [("p", "final")])]
[(1, 0.0), (1, 0.5), (2, 0.0), (2, 0.5), (3, 0.0), (3, 0.5)]
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from collabslam.errors import CollabslamError, SweepError
from collabslam.geometry import Pose2D
from collabslam.io.config import read_config
from collabslam.io.textio import load_yaml

#: Keys of a simulation grid that are not dotted scenario paths.
SIM_SPECIAL = ("robots", "map", "case")
_RANGE = re.compile(r"^\s*(\d+)\s*\.\.\s*(\d+)\s*$")
_FRACTION = re.compile(r"^\s*theta_r\s*/\s*(\d+(?:\.\d+)?)\s*$")


@dataclass(frozen=True, slots=True)
class PairSpec:
    """Where one map pair of the merge study comes from (exactly one of: ``a`` and ``b``;
    ``run``; ``scenario``)."""

    name: str
    a: str | None = None
    b: str | None = None
    #: the true T_ab (b's map frame into a's), when known
    truth: Pose2D | None = None
    #: a finished simulation run folder: its robots' SLAM maps, truth from the log
    run: str | None = None
    #: a scenario simulated once; its robots' SLAM maps taken at ``stages`` seconds
    scenario: str | None = None
    stages: tuple[float, ...] = ()
    #: the two robots (default: the first two of the run or scenario)
    robots: tuple[str, str] | None = None
    seed: int | None = field(default=None, metadata={"ge": 0})


@dataclass(frozen=True, slots=True)
class MergeGrid:
    """The merge study's grid: N, epsilon and theta_r (each a list)."""

    hypotheses: Any = "1..15"
    epsilon: tuple[Any, ...] = (0.0,)
    theta_res: tuple[float, ...] = (1.0,)


@dataclass(frozen=True, slots=True)
class MergeStudy:
    pairs: tuple[Mapping[str, Any], ...] = ()
    grid: MergeGrid = field(default_factory=MergeGrid)


@dataclass(frozen=True, slots=True)
class CaseSpec:
    """A named set of scenario values applied together (``simulate.cases.<name>``)."""

    #: dotted scenario keys and their values
    set: Mapping[str, Any] = field(default_factory=dict)
    #: battle mode: the side (a label) each team of the game plays in this case
    sides: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class SimStudy:
    scenario: str = ""
    #: simulated seconds of every run (a ``duration`` grid key overrides it)
    duration: float | None = field(default=None, metadata={"gt": 0.0})
    grid: Mapping[str, Any] = field(default_factory=dict)
    #: named sets of scenario values, run by the grid key ``case``
    cases: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class SpecFile:
    """The top level of a sweep YAML as written."""

    name: str = "sweep"
    #: seed of the simulation cells when ``seed`` is not a grid key (+ repeat), and of
    #: scenario pairs without their own; default: the scenario's seed
    seed: int | None = field(default=None, metadata={"ge": 0})
    #: repeats of every cell: timing repeats (merge, equation 5), seeds (simulate, when
    #: ``seed`` is not a grid key: seed + repeat)
    repeats: int = field(default=1, metadata={"ge": 1})
    merge: MergeStudy | None = None
    simulate: SimStudy | None = None


@dataclass(frozen=True, slots=True)
class Epsilon:
    """An epsilon value in degrees and how it was written (``"theta_r/2"`` or ``"0.5"``)."""

    deg: float
    label: str


@dataclass(frozen=True, slots=True)
class Spec:
    """A checked sweep specification (paths absolute or cwd-relative)."""

    name: str
    seed: int | None
    repeats: int
    pairs: tuple[PairSpec, ...]
    hypotheses: tuple[int, ...]
    #: epsilon per theta_r: (written form, fraction of theta_r or None for degrees)
    epsilon: tuple[tuple[str, float | None, float], ...]
    theta_res: tuple[float, ...]
    sim_scenario: Path | None
    sim_duration: float | None
    sim_grid: tuple[tuple[str, tuple[Any, ...]], ...]
    source: Path | None = None
    base: Path = Path(".")
    #: the simulation study's named cases (grid key ``case``)
    sim_cases: Mapping[str, CaseSpec] = field(default_factory=dict)

    @property
    def has_merge(self) -> bool:
        return bool(self.pairs)

    @property
    def has_simulate(self) -> bool:
        return self.sim_scenario is not None

    def epsilons(self, theta_res: float) -> list[Epsilon]:
        """The epsilon values (degrees) at bin width ``theta_res``."""
        out = []
        for label, frac, deg in self.epsilon:
            out.append(Epsilon(theta_res / frac if frac is not None else deg, label))
        return out

    def to_json(self) -> dict[str, Any]:
        """A canonical form: two specifications with equal JSON run the same cells."""
        return {
            "name": self.name,
            "seed": self.seed,
            "repeats": self.repeats,
            "pairs": [pair_json(p) for p in self.pairs],
            "hypotheses": list(self.hypotheses),
            "epsilon": [label for label, _, _ in self.epsilon],
            "theta_res": list(self.theta_res),
            "simulate": None
            if self.sim_scenario is None
            else {
                "scenario": str(self.sim_scenario),
                "duration": self.sim_duration,
                "grid": {k: list(v) for k, v in self.sim_grid},
                **(
                    {
                        "cases": {
                            n: {"set": dict(c.set), "sides": dict(c.sides)}
                            for n, c in self.sim_cases.items()
                        }
                    }
                    if self.sim_cases
                    else {}
                ),
            },
        }


def pair_json(p: PairSpec) -> dict[str, Any]:
    """A pair source in canonical form (what its stored maps were made from)."""
    return {
        "name": p.name,
        "a": p.a,
        "b": p.b,
        "truth": None if p.truth is None else p.truth.to_json(),
        "run": p.run,
        "scenario": p.scenario,
        "stages": list(p.stages),
        "robots": None if p.robots is None else list(p.robots),
        "seed": p.seed,
    }


@dataclass(frozen=True, slots=True)
class Cell:
    """One point of a grid and one repeat: what a worker runs, and its row's key."""

    study: str  # "merge" or "simulate"
    params: Mapping[str, Any]
    repeat: int

    @property
    def key(self) -> str:
        """A stable id of the cell (a hash of study, parameters and repeat)."""
        text = json.dumps([self.study, dict(self.params), self.repeat], sort_keys=True)
        return f"{self.study}-{hashlib.sha1(text.encode()).hexdigest()[:12]}"


# ------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------
def load(path: str | Path) -> Spec:
    """Read a sweep YAML file (paths inside it are relative to its folder)."""
    path = Path(path)
    data = load_yaml(path, error=SweepError, what="sweep specification")
    return parse(data, base=path.parent, source=path)


def parse(data: Any, *, base: Path, source: Path | None = None) -> Spec:
    """Check a specification mapping (as loaded from YAML).

    Raises
    ------
    SweepError
        Naming ``source`` and the key: unknown keys, empty grids, bad values, a pair
        without (or with two) sources, a grid that names no study.
    """
    doc = read_config(SpecFile, data, source=source, error=SweepError)

    def fail(key: str, message: str) -> SweepError:
        return SweepError(message, path=source, key=key)

    if doc.merge is None and doc.simulate is None:
        raise fail("top level", "names no study (give a 'merge' or a 'simulate' section)")
    pairs: tuple[PairSpec, ...] = ()
    hyps: tuple[int, ...] = ()
    eps: tuple[tuple[str, float | None, float], ...] = ()
    theta_res: tuple[float, ...] = ()
    if doc.merge is not None:
        if not doc.merge.pairs:
            raise fail("merge.pairs", "must be a non-empty list of map pairs")
        pairs = tuple(
            _pair(item, f"merge.pairs[{i}]", base, source) for i, item in enumerate(doc.merge.pairs)
        )
        names = [p.name for p in pairs]
        for n in names:
            if names.count(n) > 1:
                raise fail("merge.pairs", f"pair name {n!r} is used twice")
        hyps = _hypotheses(doc.merge.grid.hypotheses, fail)
        eps = _epsilons(doc.merge.grid.epsilon, fail)
        theta_res = doc.merge.grid.theta_res
        if not theta_res:
            raise fail("merge.grid.theta_res", "must be a non-empty list")
        for t in theta_res:
            if not 0.05 <= t <= 10.0:
                raise fail("merge.grid.theta_res", f"must be in [0.05, 10] degrees, got {t:g}")
        for t in theta_res:
            for label, frac, deg in eps:
                value = t / frac if frac is not None else deg
                if not 0.0 <= value < 90.0:
                    raise fail("merge.grid.epsilon", f"{label} must be in [0, 90) degrees")
    sim_scenario: Path | None = None
    sim_grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    duration: float | None = None
    cases: dict[str, CaseSpec] = {}
    if doc.simulate is not None:
        if not doc.simulate.scenario:
            raise fail("simulate.scenario", "is required (the base scenario file)")
        sim_scenario = base / doc.simulate.scenario
        duration = doc.simulate.duration
        cases = _cases(doc.simulate.cases, source, fail)
        sim_grid = _sim_grid(doc.simulate.grid, base, fail, cases)
    return Spec(
        name=doc.name,
        seed=doc.seed,
        repeats=doc.repeats,
        pairs=pairs,
        hypotheses=hyps,
        epsilon=eps,
        theta_res=theta_res,
        sim_scenario=sim_scenario,
        sim_duration=duration,
        sim_grid=sim_grid,
        source=source,
        base=base,
        sim_cases=cases,
    )


def _pair(item: Any, where: str, base: Path, source: Path | None) -> PairSpec:
    p = read_config(PairSpec, item, where=where, source=source, error=SweepError)
    given = [k for k, v in (("a", p.a), ("run", p.run), ("scenario", p.scenario)) if v]
    if (p.a is None) != (p.b is None):
        raise SweepError("needs both 'a' and 'b' (two map files)", path=source, key=where)
    if len(given) != 1:
        raise SweepError(
            "needs exactly one source: 'a' and 'b' (map files), 'run' (a simulation run "
            f"folder) or 'scenario' (simulated at 'stages'); got {given or 'none'}",
            path=source,
            key=where,
        )
    if p.scenario is not None and not p.stages:
        raise SweepError("stages: must be a non-empty list of seconds", path=source, key=where)
    if p.scenario is None and p.stages:
        raise SweepError("stages: only a 'scenario' pair has stages", path=source, key=where)
    if any(s <= 0 for s in p.stages):
        raise SweepError("stages: every stage must be > 0 s", path=source, key=where)
    if p.truth is not None and p.a is None:
        raise SweepError(
            "truth: only a pair of map files takes a truth (runs know theirs)",
            path=source,
            key=where,
        )

    def rel(v: str | None) -> str | None:
        return None if v is None else str(base / v)

    return PairSpec(
        name=p.name,
        a=rel(p.a),
        b=rel(p.b),
        truth=p.truth,
        run=rel(p.run),
        scenario=rel(p.scenario),
        stages=tuple(sorted(set(p.stages))),
        robots=p.robots,
        seed=p.seed,
    )


def parse_int_list(value: Any) -> tuple[int, ...] | None:
    """``"1..21"``, ``"1,2,5"``, an int or a list of ints as a tuple; None if not one."""
    if isinstance(value, str):
        m = _RANGE.match(value)
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            return tuple(range(lo, hi + 1))
        try:
            return tuple(int(v) for v in value.split(",") if v.strip())
        except ValueError:
            return None
    if isinstance(value, int) and not isinstance(value, bool):
        return (value,)
    if isinstance(value, list | tuple) and all(
        isinstance(v, int) and not isinstance(v, bool) for v in value
    ):
        return tuple(value)
    return None


def _hypotheses(value: Any, fail: Any) -> tuple[int, ...]:
    out = parse_int_list(value)
    if out is None:
        raise fail(
            "merge.grid.hypotheses", f"must be a list of integers or 'LO..HI', got {value!r}"
        )
    if not out:
        raise fail("merge.grid.hypotheses", "is empty")
    if min(out) < 1:
        raise fail("merge.grid.hypotheses", f"every N must be >= 1, got {min(out)}")
    return tuple(sorted(set(out)))


def parse_epsilon(value: Any) -> tuple[str, float | None, float] | None:
    """``0``, ``0.5`` (degrees) or ``"theta_r/2"`` as (label, fraction, degrees)."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return (f"{float(value):g}", None, float(value))
    if isinstance(value, str):
        m = _FRACTION.match(value)
        if m:
            k = float(m.group(1))
            return None if k <= 0 else (f"theta_r/{m.group(1)}", k, math.nan)
        try:
            deg = float(value)
        except ValueError:
            return None
        return (f"{deg:g}", None, deg)
    return None


def _epsilons(values: Sequence[Any], fail: Any) -> tuple[tuple[str, float | None, float], ...]:
    if not values:
        raise fail("merge.grid.epsilon", "is empty")
    out = []
    for v in values:
        e = parse_epsilon(v)
        if e is None:
            raise fail(
                "merge.grid.epsilon",
                f"{v!r} is not degrees or 'theta_r/K' (K > 0)",
            )
        if e not in out:
            out.append(e)
    return tuple(out)


def _cases(data: Mapping[str, Any], source: Path | None, fail: Any) -> dict[str, CaseSpec]:
    """The named cases, each read by the configuration reader."""
    out: dict[str, CaseSpec] = {}
    for name, item in data.items():
        where = f"simulate.cases.{name}"
        if not isinstance(name, str) or not name:
            raise fail("simulate.cases", f"case names must be non-empty strings, got {name!r}")
        case = read_config(CaseSpec, item, where=where, source=source, error=SweepError)
        for key in case.set:
            if not isinstance(key, str) or not key or key.startswith(".") or key.endswith("."):
                raise fail(f"{where}.set", f"{key!r} must be a scenario key (dotted if nested)")
            if key.split(".")[0] in ("robots", "seed"):
                raise fail(f"{where}.set", f"{key!r}: robots and seed are grid keys, not case keys")
        for team, label in case.sides.items():
            if not isinstance(label, str) or not label:
                raise fail(f"{where}.sides.{team}", f"must be a side's name, got {label!r}")
        out[name] = case
    return out


def _sim_grid(
    grid: Mapping[str, Any], base: Path, fail: Any, cases: Mapping[str, CaseSpec] | None = None
) -> tuple[tuple[str, tuple[Any, ...]], ...]:
    cases = cases or {}
    if cases and "case" not in grid:
        grid = {"case": list(cases), **grid}  # every case, first
    out = []
    for key, values in grid.items():
        where = f"simulate.grid.{key}"
        if not isinstance(key, str) or not key or key.startswith(".") or key.endswith("."):
            raise fail(where, "must be a scenario key (dotted for a nested one)")
        if not isinstance(values, list | tuple):
            values = [values]
        if not values:
            raise fail(where, "is empty")
        if key == "robots":
            for v in values:
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise fail(where, f"robot counts must be integers >= 1, got {v!r}")
        if key == "map":
            for v in values:
                if not isinstance(v, str):
                    raise fail(where, f"maps must be file paths, got {v!r}")
            values = [str(base / v) for v in values]
        if key == "case":
            for v in values:
                if v not in cases:
                    known = ", ".join(cases) or "none defined in simulate.cases"
                    raise fail(where, f"unknown case {v!r}; cases: {known}")
        out.append((key, tuple(values)))
    return tuple(out)


# ------------------------------------------------------------------------------------------
# cells
# ------------------------------------------------------------------------------------------
def merge_cells(spec: Spec, stages: Sequence[tuple[str, str]]) -> list[Cell]:
    """Every merge cell: (pair, stage) x theta_r x N x epsilon x repeat, in that order."""
    out = []
    for (pair, stage), t, n in itertools.product(stages, spec.theta_res, spec.hypotheses):
        for e in spec.epsilons(t):
            for r in range(spec.repeats):
                params = {
                    "pair": pair,
                    "stage": stage,
                    "theta_res_deg": t,
                    "hypotheses": n,
                    "epsilon": e.label,
                    "epsilon_deg": round(e.deg, 9),
                }
                out.append(Cell("merge", params, r))
    return out


def sim_cells(spec: Spec) -> list[Cell]:
    """Every simulation cell: the grid's product x repeat (seed + repeat when ``seed`` is
    not a grid key)."""
    keys = [k for k, _ in spec.sim_grid]
    out = []
    for values in itertools.product(*(v for _, v in spec.sim_grid)):
        for r in range(spec.repeats):
            params = dict(zip(keys, values, strict=True))
            out.append(Cell("simulate", params, r))
    return out


def check_sim_cells(spec: Spec, cells: Sequence[Cell]) -> None:
    """Build every cell's scenario once, so a bad grid value fails before any run."""
    from collabslam.sweep.tasks import cell_scenario

    base = base_scenario(spec)
    for c in cells:
        try:
            cell_scenario(base, spec, c)
        except CollabslamError as exc:
            text = ", ".join(f"{k}={v}" for k, v in c.params.items())
            raise SweepError(f"cell {text}: {exc}", path=spec.source, key="simulate.grid") from None


def base_scenario(spec: Spec) -> tuple[Path, dict[str, Any]]:
    """The simulation study's base scenario file and its mapping."""
    from collabslam.errors import ScenarioError

    assert spec.sim_scenario is not None
    data = load_yaml(spec.sim_scenario, error=ScenarioError, what="scenario file")
    if not isinstance(data, dict):
        raise SweepError("must be a mapping", path=spec.sim_scenario)
    return spec.sim_scenario, data
