"""Collaborative exploration benchmark: time to 90 % coverage for teams of 1, 2 and 4.

Rows (each over several seeds, on each map):

- ``1``: one robot (a one-robot team: same coverage measure);
- ``2``: two robots, team map shared, frontiers coordinated;
- ``2-alone``: two robots, no sharing (each on its own map; union coverage);
- ``2-nocoord``: two robots, team map shared, no frontier coordination;
- ``4``: four robots, shared and coordinated.

Every run uses the real simulator, SLAM, Algorithm 3 and the team map service
(``team_map`` section), the paper LIDAR (180 degrees, 5.6 m, 500 beams, 10 Hz) and
detection on. The robots start together near the most open cell of the largest region the
body can reach (at least 1 m apart, headings spread), as a team dropped off at one door
would; they see each other from the first second (the rendezvous-at-start case). A run
stops when the team's coverage (metrics.json ``coverage``, module
:mod:`collabslam.sim.coverage`) reaches 95 %, when exploration ends, or at ``--duration``.

Printed per row: time to 90 % (median and each seed), time to 95 %, speed-up over the
1-robot row, adopted transforms and their largest errors against the truth, the
confident-but-wrong count (error > 0.5 m or 5 degrees), the team map's omega against the
true map, the merge service's cost per call, and the real-time factor (simulated seconds
per wall-clock second, and per CPU second).

Usage (from the repository root)::

    nice python bench/collab_bench.py --maps seed_meeting stage_hospital_section \
        stage_simple_rooms --seeds 1 2
    python bench/collab_bench.py --smoke      # CI: one short run
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.nav import costmap
from collabslam.sim import loop as sim
from collabslam.sim import scenario as scn

MAPS = Path("../shared/maps")
ROWS = {
    "1": (1, {"enabled": True, "coordination": True}),
    "2": (2, {"enabled": True, "coordination": True}),
    "2-alone": (2, {"enabled": False}),
    "2-nocoord": (2, {"enabled": True, "coordination": False}),
    "4": (4, {"enabled": True, "coordination": True}),
}
DURATION = {"seed_meeting": 600.0, "stage_hospital_section": 1500.0, "stage_simple_rooms": 600.0}
#: Maps the collaborative exploration was developed on (faults were fixed on both); every
#: other map is held out (stage_simple_rooms: never run by this work before the table).
TUNED = ("seed_meeting", "stage_hospital_section")


def team_starts(grid: OccupancyGrid, n: int, radius: float = 0.25) -> list[Pose2D]:
    """n starts near the most open cell of the largest body-reachable region, >= 1 m apart."""
    cm = costmap.build(grid, costmap.CostmapConfig(robot_radius_m=radius, inflation_radius_m=0))
    _, lab, stats, _ = cv2.connectedComponentsWithStats(cm.traversable.astype(np.uint8), 8)
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    clear = np.where(lab == big, cm.clearance_m, -1.0)
    r0, c0 = divmod(int(np.argmax(clear)), grid.width)
    centre = grid.cell_to_world(np.array([[r0, c0]]))[0]
    rr, cc = np.nonzero(clear >= 0.45)
    xy = grid.cell_to_world(np.stack([rr, cc], axis=1))
    d = np.hypot(*(xy - centre).T)
    order = np.lexsort((-clear[rr, cc], np.round(d, 1)))
    chosen: list[np.ndarray] = []
    for k in order.tolist():
        p = xy[k]
        if all(math.dist(p, q) >= 1.0 for q in chosen):
            chosen.append(p)
        if len(chosen) == n:
            break
    return [
        Pose2D(float(p[0]), float(p[1]), 2.0 * math.pi * i / max(n, 1) - math.pi / 2)
        for i, p in enumerate(chosen)
    ]


def run_one(
    name: str, row: str, seed: int, duration: float, out: Path, interval: float
) -> dict[str, Any]:
    n, team_map = ROWS[row]
    yaml_path = (MAPS / f"{name}.yaml").resolve()
    grid = mapio.read(yaml_path)
    starts = team_starts(grid, n)
    data = {
        "map": str(yaml_path),
        "duration": duration,
        "seed": seed,
        "robots": [
            {"name": f"r{i}", "team": "a", "start": p.to_json()} for i, p in enumerate(starts)
        ],
        "odometry": {"scale_error": 0.01},
        "controller": {"type": "explore"},
        "slam": {"enabled": True},
        "scans_every": 1000,
        "team_map": {**team_map, "interval": interval},
    }
    scenario = scn.parse(data, base=Path("."))

    def stop(state: sim.TickState) -> bool:
        # the run's own coverage (the team map service samples it every 5 s)
        return state.coverage.get("a", 0.0) >= 0.95

    run_dir = out / f"{name}_{row}_s{seed}"
    result = sim.run(scenario, run_dir, overwrite=True, hooks=sim.SimHooks(stop=stop))
    m = json.loads((run_dir / "metrics.json").read_text())
    c = m["coverage"]["a"]
    tm = m["team_maps"].get("a", {})
    adopted = tm.get("adopted", [])
    return {
        "map": name,
        "row": row,
        "seed": seed,
        "t90": c["t90_s"],
        "t95": c["t95_s"],
        "final": c["final"],
        "t_end": m["t_end"],
        "end": m["exploration"]["end_reason"],
        "adopted": len(adopted),
        "max_err_m": max((a["error_m"] for a in adopted), default=None),
        "max_err_deg": max((a["error_deg"] for a in adopted), default=None),
        "wrong": sum(1 for a in adopted if a["wrong"]),
        "first_merge_s": min((a["t"] for a in adopted), default=None),
        "omega_truth": tm.get("omega_truth"),
        "planning_omega_truth": tm.get("planning_omega_truth"),
        "merged": len(tm.get("merged", [])),
        "merge_calls": m["team_map_service"]["merge_calls"],
        "merge_mean_s": m["team_map_service"]["merge_mean_s"],
        "merge_mean_cpu_s": m["team_map_service"]["merge_mean_cpu_s"],
        "masked_beams": m["team_map_service"]["masked_beams"],
        "rtf_wall": round(result.real_time_factor, 1),
        "rtf_cpu": round(m["t_end"] / m["cpu_s"], 1) if m["cpu_s"] > 0 else None,
    }


def _med(values: list[float | None], cap: float) -> float:
    """Median, counting a level never reached as the run's length (``cap``)."""
    return statistics.median([cap if v is None else v for v in values])


def table(results: list[dict[str, Any]]) -> None:
    maps = list(dict.fromkeys(r["map"] for r in results))
    print(
        "\nmap | row | t90 median (seeds) | t95 median | speed-up vs 1 | adopted | "
        "max error m / deg | wrong | omega truth | merge s/call wall / cpu | x real time wall / cpu"
    )
    for name in maps:
        if name not in TUNED:
            print(f"(held out: {name})")
        rows = [r for r in results if r["map"] == name]
        base = None
        for row in ROWS:
            rs = [r for r in rows if r["row"] == row]
            if not rs:
                continue
            cap = max(r["t_end"] for r in rs)
            t90 = _med([r["t90"] for r in rs], cap)
            t95 = _med([r["t95"] for r in rs], cap)
            if row == "1":
                base = t90
            each = " / ".join("-" if r["t90"] is None else f"{r['t90']:g}" for r in rs)
            errs_m = [r["max_err_m"] for r in rs if r["max_err_m"] is not None]
            errs_d = [r["max_err_deg"] for r in rs if r["max_err_deg"] is not None]
            oms = [r["omega_truth"] for r in rs if r["omega_truth"] is not None]
            calls = [r["merge_mean_s"] for r in rs if r["merge_calls"]]
            calls_cpu = [r["merge_mean_cpu_s"] for r in rs if r["merge_calls"]]
            print(
                f"{name} | {row} | {t90:g} s ({each}) | {t95:g} s | "
                f"{'-' if base is None else f'{base / t90:.2f}x'} | "
                f"{sum(r['adopted'] for r in rs)} | "
                f"{max(errs_m, default=math.nan):.3f} / {max(errs_d, default=math.nan):.2f} | "
                f"{sum(r['wrong'] for r in rs)} | "
                f"{min(oms, default=float('nan')):.3f} | "
                f"{statistics.mean(calls) if calls else float('nan'):.3f} / "
                f"{statistics.mean(calls_cpu) if calls_cpu else float('nan'):.3f} | "
                f"{statistics.median(r['rtf_wall'] for r in rs):.0f} / "
                f"{statistics.median(r['rtf_cpu'] or 0 for r in rs):.0f}"
            )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--maps",
        nargs="*",
        default=["seed_meeting", "stage_hospital_section", "stage_simple_rooms"],
    )
    ap.add_argument("--rows", nargs="*", default=list(ROWS), choices=list(ROWS))
    ap.add_argument("--seeds", nargs="*", type=int, default=[1, 2, 3])
    ap.add_argument("--duration", type=float, default=None, help="seconds (default per map)")
    ap.add_argument("--interval", type=float, default=5.0, help="team_map.interval")
    ap.add_argument("--out", type=Path, default=Path("/tmp/collabslam_collab_bench"))
    ap.add_argument("--json", type=Path, default=None, help="also write all results here")
    ap.add_argument("--smoke", action="store_true", help="one short 2-robot run (CI)")
    args = ap.parse_args()
    if not MAPS.exists():
        print("../shared/maps is not present", file=sys.stderr)
        return 1
    if args.smoke:
        args.maps, args.rows, args.seeds, args.duration = ["seed_meeting"], ["2"], [1], 30.0
    results = []
    for name in args.maps:
        for row in args.rows:
            for seed in args.seeds:
                duration = args.duration or DURATION.get(name, 900.0)
                res = run_one(name, row, seed, duration, args.out, args.interval)
                results.append(res)
                print(json.dumps(res), flush=True)
    table(results)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
