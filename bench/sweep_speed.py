"""Sweep throughput: cells per second of one merge grid on each executor.

The pair is bench/merge_speed.py's: two W x W maps of ../shared/maps/stage_autolab (B
rotated by 37 degrees and shifted), true transform known. The grid is N = 1..--n-max,
epsilon 0 and theta_r/2, theta_r 1 degree, --repeats repeats: 2 x n_max x repeats cells.
Each executor is started and warmed up first (the pool's processes and a LocalCluster's
workers load the compiled merge kernels, about a second each) on a 2-cell sweep; then the
grid runs into a fresh folder and its wall time gives cells/s. Start-up is printed apart.
The rows of every executor are compared (timing columns left out): they must be equal.

Usage (from the repo root; on a shared machine run with nice and expect noise)::

    nice python bench/sweep_speed.py                       # W 1000, N 1..10, 2 workers
    python bench/sweep_speed.py --smoke                    # CI: W 300, N 1..3, 1 repeat
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from merge_speed import make_pair  # noqa: E402

from collabslam.io import mapio  # noqa: E402
from collabslam.sweep import execute, runner  # noqa: E402
from collabslam.sweep import spec as sp  # noqa: E402

WORLD = Path("../shared/maps/stage_autolab.yaml")


def make_spec(folder: Path, size: int, n_max: int, repeats: int) -> sp.Spec:
    a, b, truth = make_pair(mapio.read(WORLD), size)
    mapio.write(folder / "a.yaml", a)
    mapio.write(folder / "b.yaml", b)
    data = {
        "repeats": repeats,
        "merge": {
            "pairs": [
                {
                    "name": f"autolab{size}",
                    "a": str(folder / "a.yaml"),
                    "b": str(folder / "b.yaml"),
                    "truth": truth.to_json(),
                }
            ],
            "grid": {"hypotheses": f"1..{n_max}", "epsilon": [0, "theta_r/2"]},
        },
    }
    return sp.parse(data, base=Path("."))


def untimed(rows: Any) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if "time" not in k and "wall" not in k} for r in rows]


def measure(name: str, make: Any, spec: sp.Spec, warm: sp.Spec, tmp: Path) -> dict[str, Any]:
    t0 = time.perf_counter()
    ex = make()
    runner.run_sweep(warm, tmp / f"{name}-warm", ex, plots=False)
    start = time.perf_counter() - t0
    t1 = time.perf_counter()
    res = runner.run_sweep(spec, tmp / name, ex, plots=False)
    wall = time.perf_counter() - t1
    ex.close()
    return {"name": name, "start": start, "wall": wall, "cells": res.ran, "rows": res.rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=1000)
    ap.add_argument("--n-max", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-dask", action="store_true", help="only the local pool")
    ap.add_argument("--smoke", action="store_true", help="CI size: W 300, N 1..3")
    args = ap.parse_args()
    if args.smoke:
        args.size, args.n_max, args.repeats = 300, 3, 1
    if not WORLD.exists():
        sys.exit(f"{WORLD} not present (the real maps live in ../shared)")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        spec = make_spec(tmp, args.size, args.n_max, args.repeats)
        warm = make_spec(tmp / "warm", args.size, 1, 1)
        runs = [
            measure("inline", execute.InlineExecutor, spec, warm, tmp),
            measure(
                f"pool-{args.workers}", lambda: execute.PoolExecutor(args.workers), spec, warm, tmp
            ),
        ]
        try:
            import distributed  # noqa: F401

            have_dask = True
        except ImportError:
            have_dask = False
        if have_dask and not args.no_dask:
            runs.append(
                measure(
                    f"dask-local-{args.workers}",
                    lambda: execute.DaskExecutor(local=args.workers),
                    spec,
                    warm,
                    tmp,
                )
            )
        elif not args.no_dask:
            print("dask-local: skipped, dask[distributed] is not installed")
    cells = runs[0]["cells"]
    print(
        f"sweep of {cells} merge cells, {args.size} x {args.size} maps, N 1..{args.n_max}, "
        f"epsilon 0 / theta_r/2, {args.repeats} repeat(s)"
    )
    print(f"{'executor':<16}{'start-up s':>12}{'grid s':>10}{'cells/s':>10}{'vs inline':>11}")
    base = runs[0]["cells"] / runs[0]["wall"]
    for r in runs:
        rate = r["cells"] / r["wall"]
        print(
            f"{r['name']:<16}{r['start']:>12.2f}{r['wall']:>10.2f}{rate:>10.2f}"
            f"{rate / base:>10.2f}x"
        )
    same = all(untimed(r["rows"]) == untimed(runs[0]["rows"]) for r in runs)
    print(f"rows equal across executors (timing columns left out): {same}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
