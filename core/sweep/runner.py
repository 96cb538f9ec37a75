"""Running a sweep: pairs, cells, the results folder, resuming and interruption.

The results folder ``OUT``:

- ``sweep.json``: the specification (canonical form) and the package version; a rerun
  with the same specification resumes, a different one is refused unless overwriting;
- ``pairs/<pair>/<stage>/a.yaml, b.yaml, truth.json``: the maps of scenario pairs, taken
  once from their simulation (``truth.json`` records the pair's source too: they are
  reused, also by another specification in the same folder, while it is unchanged);
- ``cells/<cell>.json``: one finished cell (all its repeats are separate cells), written
  atomically the moment it comes back from a worker, so Ctrl-C or a crash loses only the
  cells in flight and a rerun skips the finished ones;
- ``results.csv`` and ``results.jsonl``: the tidy table (one row per cell and repeat, in
  grid order, whatever order the cells finished in), rebuilt from ``cells/`` at the end
  and on interruption; ``*.png``: the plots (:mod:`collabslam.sweep.plots`).
"""

from __future__ import annotations

import csv
import io
import json
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from collabslam import __version__
from collabslam.errors import CollabslamError, OutputExistsError, SweepError
from collabslam.geometry import Pose2D
from collabslam.io import mapio
from collabslam.sweep import tasks
from collabslam.sweep.execute import Executor, Task
from collabslam.sweep.spec import (
    Cell,
    PairSpec,
    Spec,
    base_scenario,
    check_sim_cells,
    pair_json,
)
from collabslam.sweep.spec import merge_cells as _merge_cells
from collabslam.sweep.spec import sim_cells as _sim_cells

SPEC_NAME = "sweep.json"
CSV_NAME = "results.csv"
JSONL_NAME = "results.jsonl"
FILE_STAGE = "final"

#: progress(phase, done, total): phase "pairs" (simulations for scenario pairs), "cells"
Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, slots=True)
class SweepResult:
    """What :func:`run_sweep` did."""

    out_dir: Path
    rows: tuple[dict[str, Any], ...]
    total: int
    skipped: int
    ran: int
    interrupted: bool
    wall_s: float
    executor: str
    plots: tuple[Path, ...] = ()
    notes: tuple[str, ...] = ()

    @property
    def cells_per_s(self) -> float:
        return self.ran / self.wall_s if self.wall_s > 0 else 0.0


# ------------------------------------------------------------------------------------------
# the results folder
# ------------------------------------------------------------------------------------------
def _write_json(path: Path, obj: Any) -> None:
    mapio.write_bytes_atomic(path, (json.dumps(obj, indent=1, default=_jsonable) + "\n").encode())


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Pose2D):
        return obj.to_json()
    if hasattr(obj, "item"):  # numpy scalars
        return obj.item()
    raise TypeError(f"not JSON: {type(obj).__name__}")


def prepare_folder(out: Path, spec: Spec, *, overwrite: bool) -> None:
    """Create ``out`` (checking it is writable) and record the specification. A folder of
    the same specification is resumed; one of another is refused unless ``overwrite``,
    which clears the finished cells and pairs of either."""
    record = {"format": "collabslam-sweep", "version": 1, "spec": spec.to_json()}
    target = out / SPEC_NAME
    try:
        out.mkdir(parents=True, exist_ok=True)
        if target.exists():
            try:
                old = json.loads(target.read_text())
            except (OSError, ValueError):
                old = None
            same = isinstance(old, dict) and old.get("spec") == record["spec"]
            if not same and not overwrite:
                raise OutputExistsError(
                    "holds the results of another sweep specification", path=target
                )
        if overwrite:
            shutil.rmtree(out / "cells", ignore_errors=True)
        (out / "cells").mkdir(exist_ok=True)
        _write_json(target, {**record, "package_version": __version__})
    except PermissionError as exc:
        raise SweepError(f"cannot write the results folder ({exc.strerror})", path=out) from None
    except OSError as exc:
        if isinstance(exc, CollabslamError):
            raise
        raise SweepError(f"cannot write the results folder ({exc})", path=out) from None


def cell_path(out: Path, cell: Cell) -> Path:
    return out / "cells" / f"{cell.key}.json"


def _base_row(cell: Cell) -> dict[str, Any]:
    return {
        "study": cell.study,
        "cell": cell.key,
        "repeat": cell.repeat,
        "package_version": __version__,
        **dict(cell.params),
    }


def _timing_name(key: str) -> str:
    """Measured-time columns carry ``time`` or ``wall`` in their names (cpu_s ->
    cpu_time_s), so a comparison of two executors can leave exactly those out."""
    leaf = key.rsplit(".", 1)[-1]
    if leaf == "cpu_s":
        return key[: -len("cpu_s")] + "cpu_time_s"
    return key


def sim_row(cell: Cell, scenario_seed: int, n_robots: int, out: dict[str, Any]) -> dict[str, Any]:
    """A simulation cell's row: parameters, then metrics.json flattened (lists apart)."""
    scalars, series = tasks.flatten(out["metrics"])
    row = _base_row(cell)
    row["seed"] = scenario_seed
    row["robot_count"] = n_robots
    for k, v in scalars.items():
        name = _timing_name(k)
        row[name if name not in row else f"metrics.{name}"] = v
    row["series"] = series
    return row


# ------------------------------------------------------------------------------------------
# pairs
# ------------------------------------------------------------------------------------------
def _read_pair_files(p: PairSpec) -> tasks.PairData:
    assert p.a is not None and p.b is not None
    return tasks.PairData(mapio.read(p.a), mapio.read(p.b), p.truth)


def _read_run(p: PairSpec) -> tasks.PairData:
    from collabslam.io import log as runlog
    from collabslam.sim import loop

    assert p.run is not None
    run = Path(p.run)
    header = runlog.read_header(run / loop.LOG_NAME)
    robots = [r["name"] for r in header["robots"]]
    pick = p.robots or tuple(robots[:2])
    if len(pick) < 2:
        raise SweepError("the run has fewer than two robots", path=run)
    starts = {r["name"]: Pose2D(*r["start"]) for r in header["robots"]}
    for n in pick:
        if n not in starts:
            raise SweepError(f"no robot named {n!r} (robots: {', '.join(robots)})", path=run)
    a, b = (mapio.read(run / f"{n}.yaml") for n in pick)
    return tasks.PairData(a, b, tasks.true_transform(starts[pick[0]], starts[pick[1]]))


def _stage_dir(out: Path, pair: str, stage: str) -> Path:
    return out / "pairs" / pair / stage


def _load_stage(d: Path, p: PairSpec) -> tasks.PairData | None:
    """A stored stage of pair ``p``, or None if missing or made from another source."""
    try:
        record = json.loads((d / "truth.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("pair") != pair_json(p):
        return None
    truth = Pose2D(record["x"], record["y"], record["theta"])
    return tasks.PairData(mapio.read(d / "a.yaml"), mapio.read(d / "b.yaml"), truth)


def _save_stage(d: Path, data: tasks.PairData, p: PairSpec) -> None:
    mapio.write(d / "a.yaml", data.a)
    mapio.write(d / "b.yaml", data.b)
    assert data.truth is not None
    # last: marks the stage complete, with the source it was made from
    _write_json(d / "truth.json", {**data.truth.to_json(), "pair": pair_json(p)})


def _pair_scenario(p: PairSpec, spec: Spec) -> Any:
    from collabslam.sim import scenario as scen

    assert p.scenario is not None
    sc = scen.load(p.scenario)
    seed = p.seed if p.seed is not None else spec.seed
    return sc.with_overrides(seed=seed) if seed is not None else sc


def load_pairs(
    spec: Spec, out: Path, executor: Executor, progress: Progress | None
) -> dict[tuple[str, str], tasks.PairData]:
    """Every (pair, stage) of the merge study: files read here, scenario stages taken from
    ``out/pairs`` or simulated now (one task per scenario pair, through ``executor``)."""
    pairs: dict[tuple[str, str], tasks.PairData] = {}
    todo: list[tuple[PairSpec, Any]] = []
    for p in spec.pairs:
        if p.a is not None:
            pairs[(p.name, FILE_STAGE)] = _read_pair_files(p)
        elif p.run is not None:
            pairs[(p.name, FILE_STAGE)] = _read_run(p)
        else:
            labels = [tasks.stage_label(s) for s in p.stages]
            stored = {s: _load_stage(_stage_dir(out, p.name, s), p) for s in labels}
            if all(v is not None for v in stored.values()):
                for label, data in stored.items():
                    assert data is not None
                    pairs[(p.name, label)] = data
            else:
                todo.append((p, _pair_scenario(p, spec)))
    if todo:
        jobs: list[Task] = [(tasks.run_pair_stages, (sc, p.stages, p.robots)) for p, sc in todo]
        if progress:
            progress("pairs", 0, len(jobs))
        for done, (i, res) in enumerate(executor.run(jobs), start=1):
            p = todo[i][0]
            for label, (a, b) in res["stages"].items():
                data = tasks.PairData(a, b, res["truth"])
                _save_stage(_stage_dir(out, p.name, label), data, p)
                pairs[(p.name, label)] = data
            if progress:
                progress("pairs", done, len(jobs))
    # grid order: pairs as listed, stages in time order
    order = []
    for p in spec.pairs:
        labels = [FILE_STAGE] if p.scenario is None else [tasks.stage_label(s) for s in p.stages]
        order += [(p.name, s) for s in labels]
    return {k: pairs[k] for k in order}


# ------------------------------------------------------------------------------------------
# the sweep
# ------------------------------------------------------------------------------------------
def plan_cells(spec: Spec, stages: Sequence[tuple[str, str]]) -> list[Cell]:
    """Every cell of the specification, in grid order (merge first)."""
    out = _merge_cells(spec, stages) if spec.has_merge else []
    if spec.has_simulate:
        out += _sim_cells(spec)
    return out


def run_sweep(
    spec: Spec,
    out_dir: str | Path,
    executor: Executor,
    *,
    overwrite: bool = False,
    progress: Progress | None = None,
    plots: bool = True,
) -> SweepResult:
    """Run every unfinished cell of ``spec`` on ``executor``; write the results folder
    (module docstring) and return the rows.

    Ctrl-C (KeyboardInterrupt) stops at once: finished cells are kept, the tables are
    written from them, and the result says ``interrupted``; a rerun resumes.

    Raises
    ------
    SweepError, OutputExistsError
        An unwritable folder, a folder of another sweep, a bad grid value (every simulation
        cell's scenario is built before anything runs).
    """
    out = Path(out_dir)
    start = time.perf_counter()
    sim_cells = _sim_cells(spec) if spec.has_simulate else []
    if sim_cells:
        check_sim_cells(spec, sim_cells)
    prepare_folder(out, spec, overwrite=overwrite)
    interrupted = False
    ran = 0
    cells: list[Cell] = []
    skipped = 0
    try:
        pairs = load_pairs(spec, out, executor, progress) if spec.has_merge else {}
        cells = plan_cells(spec, list(pairs))
        todo = [c for c in cells if not cell_path(out, c).exists()]
        skipped = len(cells) - len(todo)
        jobs: list[Task] = []
        base = base_scenario(spec) if spec.has_simulate else None
        meta: list[tuple[int, int]] = []
        for c in todo:
            if c.study == "merge":
                data = pairs[(str(c.params["pair"]), str(c.params["stage"]))]
                jobs.append((tasks.run_merge_cell, (c, data)))
                meta.append((0, 0))
            else:
                assert base is not None
                sc = tasks.cell_scenario(base, spec, c)
                jobs.append((tasks.run_sim_cell, (c, sc)))
                meta.append((sc.seed, len(sc.robots)))
        if progress:
            progress("cells", skipped, len(cells))
        for i, res in executor.run(jobs):
            c = todo[i]
            if c.study == "merge":
                data = pairs[(str(c.params["pair"]), str(c.params["stage"]))]
                row = {**_base_row(c), "truth_known": data.truth is not None, **res}
            else:
                row = sim_row(c, meta[i][0], meta[i][1], res)
            _write_json(cell_path(out, c), row)
            ran += 1
            if progress:
                progress("cells", skipped + ran, len(cells))
    except KeyboardInterrupt:
        interrupted = True
        executor.close()  # stop the cells in flight (the caller closes it otherwise)
    rows = collect_rows(out, cells)
    write_tables(out, rows)
    made: tuple[Path, ...] = ()
    notes: list[str] = []
    if plots and rows:
        from collabslam.sweep import plots as plotting

        made, more = plotting.write_plots(out, rows, spec)
        notes += more
    return SweepResult(
        out_dir=out,
        rows=tuple(rows),
        total=len(cells),
        skipped=skipped,
        ran=ran,
        interrupted=interrupted,
        wall_s=time.perf_counter() - start,
        executor=executor.name,
        plots=made,
        notes=tuple(notes),
    )


def collect_rows(out: Path, cells: Sequence[Cell]) -> list[dict[str, Any]]:
    """The finished cells' rows, in grid order."""
    rows = []
    for c in cells:
        p = cell_path(out, c)
        if p.exists():
            try:
                rows.append(json.loads(p.read_text()))
            except ValueError:
                continue  # cannot happen with atomic writes; a hand-edited file is redone
    return rows


def columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Every column of the rows (first seen first), without the list-valued ``series``."""
    seen: dict[str, None] = {}
    for r in rows:
        for k in r:
            if k != "series":
                seen.setdefault(k, None)
    return list(seen)


def write_tables(out: Path, rows: Sequence[dict[str, Any]]) -> None:
    """results.csv (flat columns) and results.jsonl (the same rows with ``series``)."""
    cols = columns(rows)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    mapio.write_bytes_atomic(out / CSV_NAME, buf.getvalue().encode())
    lines = "".join(json.dumps(r, sort_keys=False) + "\n" for r in rows)
    mapio.write_bytes_atomic(out / JSONL_NAME, lines.encode())
