"""What a worker runs: one merge cell, one simulation cell, one scenario pair's stages.

Every task is a module-level function of picklable arguments that returns plain data (a
row mapping, or grids), so the same call runs in this process, in a process pool or on a
Dask worker, and gives the same result for the same arguments: the merge is
deterministic, and a simulation is deterministic for its scenario's seed. Only columns
named with ``time`` or ``wall`` (and the CPU time) measure the machine and differ between
runs. Nothing here writes into the results folder: simulation runs go to a temporary
folder on the worker, and the caller stores what comes back.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from collabslam.errors import MergeError, SweepError
from collabslam.geometry import Pose2D, relative, wrap_angle
from collabslam.grid import OccupancyGrid
from collabslam.sweep.spec import Cell, Spec


def worker_setup() -> None:
    """One thread per worker for OpenCV (the pool's workers are the parallelism)."""
    import cv2

    cv2.setNumThreads(1)


# ------------------------------------------------------------------------------------------
# merge cells
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True, eq=False)
class PairData:
    """The two maps of one (pair, stage) and, when known, the true ``T_ab``."""

    a: OccupancyGrid
    b: OccupancyGrid
    truth: Pose2D | None


def hypotheses_evaluated(n: int, epsilon_deg: float) -> int:
    """Rotation hypotheses the search evaluates for N peaks: each peak as psi and psi + pi,
    and psi +- epsilon as well when epsilon > 0 (2N or 6N; the paper's N or 3N iterations
    of Algorithm 2, each also tried half a turn round)."""
    return 2 * n * (3 if epsilon_deg > 0 else 1)


def run_merge_cell(cell: Cell, pair: PairData) -> dict[str, Any]:
    """Merge the pair with the cell's N, epsilon and theta_r; the row's measured columns.

    ``omega`` is the answer's acceptance index (equation 1), ``omega_best`` the highest
    omega among the evaluated candidates; ``time_s`` the merge's own time and
    ``time_per_hypothesis_s`` that over :func:`hypotheses_evaluated` (equation 5), and the
    same in process CPU time (``cpu_time_*``: what a loaded machine inflates least). With a
    truth: ``error_cells`` (RMS displacement of B's walls, the evaluation's metric),
    ``error_m``/``error_deg`` of the transform and ``success`` (error <= 3 cells). A pair
    that cannot be merged at all (a map with no known or no occupied cell) is a failed
    cell: omega 0, ``merge_error`` says why.
    """
    from collabslam.merge.evaluation import SUCCESS_CELLS, rms_error
    from collabslam.merge.pair import load_kernels, merge_pair
    from collabslam.merge.types import SearchConfig

    p = cell.params
    search = SearchConfig(
        hypotheses=int(p["hypotheses"]),
        epsilon_deg=float(p["epsilon_deg"]),
        theta_res_deg=float(p["theta_res_deg"]),
    )
    load_kernels()  # loading the compiled kernels is start-up, not the cell's CPU time
    evaluated = hypotheses_evaluated(search.hypotheses, search.epsilon_deg)
    cpu0 = time.process_time()
    try:
        res = merge_pair(pair.a, pair.b, search=search, labels=(f"{p['pair']} a", f"{p['pair']} b"))
    except MergeError as exc:  # e.g. a map still empty at an early stage: a failed cell
        row: dict[str, Any] = {
            "omega": 0.0,
            "omega_best": 0.0,
            "confident": False,
            "hypotheses_evaluated": evaluated,
            "merge_error": exc.message,
        }
        if pair.truth is not None:
            row["success"] = False
        return row
    cpu = time.process_time() - cpu0
    row = {
        "omega": round(res.acceptance, 6),
        "omega_best": round(max(h.acceptance for h in res.hypotheses), 6),
        "confident": res.confident,
        "hypotheses_evaluated": evaluated,
        "candidates": len(res.hypotheses),
        "x": round(res.transform.x, 6),
        "y": round(res.transform.y, 6),
        "theta": round(res.transform.theta, 6),
        "known_a": int((~pair.a.unknown).sum()),
        "known_b": int((~pair.b.unknown).sum()),
        "time_s": res.time_s,
        "time_per_hypothesis_s": res.time_s / evaluated,
        "cpu_time_s": cpu,
        "cpu_time_per_hypothesis_s": cpu / evaluated,
    }
    if pair.truth is not None:
        t = pair.truth
        err = rms_error(pair.b, res.transform, t)
        row.update(
            error_cells=round(err, 4),
            error_rms_m=round(err * pair.b.resolution, 4),
            error_m=round(math.hypot(res.transform.x - t.x, res.transform.y - t.y), 4),
            error_deg=round(abs(math.degrees(wrap_angle(res.transform.theta - t.theta))), 4),
            success=bool(err <= SUCCESS_CELLS),
        )
    return row


# ------------------------------------------------------------------------------------------
# scenario pairs: one simulation, SLAM maps at several stages
# ------------------------------------------------------------------------------------------
def stage_label(t: float) -> str:
    """``"t=120s"``: a stage's name in the table."""
    return f"t={t:g}s"


def true_transform(start_a: Pose2D, start_b: Pose2D) -> Pose2D:
    """T_ab between two robots' SLAM map frames (each its robot's start pose in the world):
    b's frame expressed in a's."""
    return relative(start_a, start_b)


def run_pair_stages(
    scenario: Any, stages: tuple[float, ...], robots: tuple[str, str] | None
) -> dict[str, Any]:
    """Simulate ``scenario`` (a :class:`collabslam.sim.scenario.Scenario` with SLAM on) up
    to the last stage and take the two robots' SLAM maps at every stage.

    Returns ``{"robots": (a, b), "truth": Pose2D, "stages": {label: (grid_a, grid_b)}}``.
    """
    from collabslam.sim import loop

    names = [r.name for r in scenario.robots]
    pick = robots or tuple(names[:2])
    if len(names) < 2:
        raise SweepError("needs a scenario with at least two robots", path=scenario.source)
    for n in pick:
        if n not in names:
            raise SweepError(
                f"robots: no robot named {n!r} (robots: {', '.join(names)})",
                path=scenario.source,
            )
    if not scenario.slam.enabled:
        raise SweepError("slam: must be enabled to take maps from a run", path=scenario.source)
    ia, ib = names.index(pick[0]), names.index(pick[1])
    last = max(stages)
    sc = replace(scenario, duration=float(last), slam=replace(scenario.slam, every=0.0))
    taken: dict[str, tuple[OccupancyGrid, OccupancyGrid]] = {}
    todo = sorted(stages)

    def on_tick(state: loop.TickState) -> None:
        while todo and state.t + 1e-9 >= todo[0]:
            sa, sb = state.slam[ia], state.slam[ib]
            assert sa is not None and sb is not None
            taken[stage_label(todo.pop(0))] = (sa.grid(), sb.grid())

    with tempfile.TemporaryDirectory(prefix="collabslam-sweep-") as tmp:
        result = loop.run(sc, Path(tmp), overwrite=True, hooks=loop.SimHooks(on_tick=on_tick))
        header = json.loads((Path(tmp) / loop.LOG_NAME).read_text().splitlines()[0])
    if result.interrupted:
        raise KeyboardInterrupt
    starts = {r["name"]: Pose2D(*r["start"]) for r in header["robots"]}
    return {
        "robots": pick,
        "truth": true_transform(starts[pick[0]], starts[pick[1]]),
        "stages": taken,
    }


# ------------------------------------------------------------------------------------------
# simulation cells
# ------------------------------------------------------------------------------------------
def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        if not isinstance(nxt, dict):
            raise SweepError(f"{key}: {part!r} is not a section of the scenario")
        node = nxt
    node[parts[-1]] = value


def cell_scenario(base: tuple[Path, dict[str, Any]], spec: Spec, cell: Cell) -> Any:
    """The scenario of a simulation cell: the base scenario's mapping with the cell's
    values set (``robots``: its first K robots; ``map``: a path; ``case``: the named
    case's values; other keys dotted into the mapping), the spec's duration, and the seed
    (the grid's, or the spec's or the scenario's plus the repeat); read by the scenario
    reader, so every value is checked."""
    from collabslam.sim import scenario as scen

    path, original = base
    data = copy.deepcopy(original)
    params = dict(cell.params)
    if spec.sim_duration is not None:
        data["duration"] = spec.sim_duration
    if "seed" not in params:
        seed0 = spec.seed if spec.seed is not None else int(data.get("seed", 0) or 0)
        data["seed"] = seed0 + cell.repeat
    for key, value in params.items():
        if key == "case":
            for dotted, v in spec.sim_cases[value].set.items():
                _set_dotted(data, dotted, copy.deepcopy(v))
        elif key == "robots":
            robots = data.get("robots") or []
            if not isinstance(robots, list) or value > len(robots):
                have = len(robots) if isinstance(robots, list) else 0
                raise SweepError(f"robots: {value} asked for, the scenario has {have}")
            data["robots"] = robots[:value]
            kept = {r.get("name", f"robot_{i}") for i, r in enumerate(data["robots"])}
            if isinstance(data.get("detectors"), list):
                data["detectors"] = [d for d in data["detectors"] if d in kept]
        else:
            _set_dotted(data, key, value)
    return scen.parse(data, base=path.parent, source=path)


def run_sim_cell(cell: Cell, scenario: Any) -> dict[str, Any]:
    """Run the cell's scenario headless (in a temporary folder) and return its
    metrics.json as a mapping (``metrics``) with the run's real-time factor."""
    from collabslam.sim import loop

    with tempfile.TemporaryDirectory(prefix="collabslam-sweep-") as tmp:
        result = loop.run(scenario, Path(tmp), overwrite=True)
        metrics = json.loads((Path(tmp) / loop.METRICS_NAME).read_text())
    if result.interrupted:
        raise KeyboardInterrupt
    return {"metrics": metrics}


# ------------------------------------------------------------------------------------------
# flattening
# ------------------------------------------------------------------------------------------
def flatten(obj: Mapping[str, Any], prefix: str = "") -> tuple[dict[str, Any], dict[str, Any]]:
    """A nested mapping as ``(scalars, series)``: dotted keys to numbers/strings/bools/None,
    and dotted keys to lists (curves, names), kept apart so the CSV stays flat."""
    scalars: dict[str, Any] = {}
    series: dict[str, Any] = {}
    for k, v in obj.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            s, q = flatten(v, key + ".")
            scalars.update(s)
            series.update(q)
        elif isinstance(v, list | tuple):
            series[key] = list(v)
        else:
            scalars[key] = v
    return scalars, series
