"""Battle mode loss analysis: how every robot of a tournament was eliminated, from the
games' logs (``bench/battle_bench.py --logs DIR`` keeps them as ``DIR/<matchup>_<seed>``).

For every elimination (the victim V, eliminated by the killer K) it reads the log's
``shot``, ``detection``, ``tick`` (true poses) and ``merge`` records and gives:

- the **fight**: the robots of each side that fired or were fired at in the
  ``window_s`` (30 s) before the elimination, within 8 m of V: ``1v1``, ``2v1`` (V's side
  first), ...;
- who fired **first** between V and K (the first shot of the contiguous exchange: shots
  less than ``gap_s``, 12 s, apart) and at what range;
- **sighting**: when V's detections of K and K's of V (Algorithm 1) began before that
  first shot (the start of their run of detections, gaps under 2 s), so which robot saw
  the other first and how long from its first sighting to its first shot;
- whether V **faced** K (K within the gun's half view, 30 degrees, of V's true heading)
  when K first saw V, and V's heading error then;
- whether V's gun was **cooling** (V fired less than the cooldown before K's first shot);
- whether V's team was **merged** (V had an adopted team transform: a ``merge`` record
  with a ``new`` pose) at K's first shot;

and, per match-up, how many shots at the tactics+maps side's robots came while a teammate
of the target stood within 3 m, and in how many of those the teammate's line to the
shooter passed through the target (single file: the game's line of sight stops at any
robot, so the teammate could not shoot back).

Rows are grouped by the side of the victim; the summary counts the tactics+maps side's
losses (eliminations of its robots) against its kills. Run from the repository root::

    python bench/battle_losses.py DIR [--matchup baseline]
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import statistics
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from collabslam.io.log import read_records


@dataclass(frozen=True, slots=True)
class Elimination:
    game: str
    seed: int
    victim: str
    killer: str
    victim_side: str  # "A" (tactics+maps) or "B"
    t: float
    fight: str  # e.g. "1v1", "2v1" (victim's side first)
    first: str  # "victim", "killer" or "both" (the same tick): who fired first
    first_range: float
    first_shot_t: float
    killer_saw_t: float | None  # start of K's sighting of V
    victim_saw_t: float | None  # start of V's sighting of K
    killer_first_shot_t: float | None
    victim_first_shot_t: float | None
    victim_facing_deg: float | None  # V's heading error toward K when K first saw V
    killer_facing_deg: float | None  # K's heading error toward V when it first saw V
    victim_speed: float | None  # V's commanded speed when K first saw it, m/s
    victim_cooling: bool
    merged: bool
    lost: bool  # the victim's side lost the game (not a draw)


def _runs(times: list[float], before: float, gap: float = 2.0) -> float | None:
    """Start of the last run of ``times`` (gaps under ``gap``) that reaches ``before``
    (its last time within ``gap`` of it): when a sighting began."""
    ts = sorted(t for t in times if t <= before + 1e-9)
    if not ts or before - ts[-1] > gap:
        return None
    start = ts[-1]
    for t in reversed(ts[:-1]):
        if start - t > gap:
            break
        start = t
    return start


def _heading_error(pose: list[float], other: list[float]) -> float:
    a = math.atan2(other[1] - pose[1], other[0] - pose[0]) - pose[2]
    return abs(math.degrees(math.atan2(math.sin(a), math.cos(a))))


def analyse(
    run: Path, seed: int, window_s: float, gap_s: float, cooldown: float
) -> list[Elimination]:
    """Every elimination of one game (module docstring)."""
    shots: list[dict[str, Any]] = []
    seen: dict[tuple[str, str], list[float]] = {}
    poses: dict[float, dict[str, list[float]]] = {}
    speeds: dict[float, dict[str, float]] = {}
    merged_at: dict[str, float] = {}
    teams: dict[str, str] = {}
    for r in read_records(run / "log.jsonl"):
        kind = r["type"]
        if kind == "shot":
            shots.append(r)
        elif kind == "detection":
            seen.setdefault((r["detector"], r["target"]), []).append(float(r["t"]))
        elif kind == "tick":
            t_r = round(float(r["t"]), 3)
            poses[t_r] = {n: v["true"] for n, v in r["robots"].items()}
            speeds[t_r] = {n: float(v["cmd"][0]) for n, v in r["robots"].items()}
        elif kind == "merge" and r.get("new") is not None:
            merged_at.setdefault(r["robot"], float(r["t"]))
        elif kind == "health":
            teams[r["robot"]] = r["team"]
    metrics = json.loads((run / "metrics.json").read_text())["game"]
    winner = metrics["winner"]
    team_order = sorted(set(teams.values()))
    side_a = team_order[0] if seed % 2 == 0 else team_order[1]
    ticks = sorted(poses)

    def pose_at(t: float) -> dict[str, list[float]]:
        k = min(bisect.bisect_left(ticks, round(t, 3)), len(ticks) - 1)
        return poses[ticks[k]]

    out = []
    for e in metrics["eliminated"]:
        v, k, t = e["robot"], e["by"], float(e["t"])
        pair = [s for s in shots if {s["shooter"], s["target"]} == {v, k} and s["t"] <= t + 1e-9]
        # the contiguous exchange ending at the elimination
        start = len(pair) - 1
        while start > 0 and pair[start]["t"] - pair[start - 1]["t"] < gap_s:
            start -= 1
        first = pair[start]
        t0 = float(first["t"])
        near = pose_at(t)
        recent = [s for s in shots if t - window_s <= s["t"] <= t + 1e-9]
        involved = {s["shooter"] for s in recent} | {s["target"] for s in recent}
        involved = {
            n for n in involved if math.dist(near[n][:2], near[v][:2]) <= 8.0 or n in (v, k)
        }
        mine = sum(teams[n] == teams[v] for n in involved)
        theirs = sum(teams[n] != teams[v] for n in involved)
        k_saw = _runs(seen.get((k, v), []), t0)
        v_saw = _runs(seen.get((v, k), []), t0)
        kf = [float(s["t"]) for s in pair[start:] if s["shooter"] == k]
        vf = [float(s["t"]) for s in pair[start:] if s["shooter"] == v]
        facing = k_facing = speed = None
        if k_saw is not None:
            p = pose_at(k_saw)
            facing = _heading_error(p[v], p[k])
            k_facing = _heading_error(p[k], p[v])
            at = min(bisect.bisect_left(ticks, round(k_saw, 3)), len(ticks) - 1)
            speed = speeds[ticks[at]][v]
        k_first = kf[0] if kf else None
        cooling = k_first is not None and any(
            s["shooter"] == v and k_first - cooldown < s["t"] < k_first for s in shots
        )
        out.append(
            Elimination(
                game=run.name,
                seed=seed,
                victim=v,
                killer=k,
                victim_side="A" if teams[v] == side_a else "B",
                t=t,
                fight=f"{mine}v{theirs}",
                first=(
                    "both"
                    if any(s["t"] == t0 and s["shooter"] != first["shooter"] for s in pair)
                    else "victim"
                    if first["shooter"] == v
                    else "killer"
                ),
                first_range=float(first["range"]),
                first_shot_t=t0,
                killer_saw_t=k_saw,
                victim_saw_t=v_saw,
                killer_first_shot_t=k_first,
                victim_first_shot_t=vf[0] if vf else None,
                victim_facing_deg=facing,
                killer_facing_deg=k_facing,
                victim_speed=speed,
                victim_cooling=cooling,
                merged=v in merged_at and merged_at[v] <= t0,
                lost=winner is not None and winner != teams[v],
            )
        )
    return out


def single_file(run: Path, seed: int) -> tuple[int, int]:
    """Shots at the tactics+maps side's robots fired while a teammate of the target was in
    play within 3 m, and how many of them had the teammate's line to the shooter pass
    within 0.35 m of the target (the teammate's own shot blocked by the target: the pair
    stood in single file)."""
    poses: dict[float, dict[str, list[float]]] = {}
    shots: list[dict[str, Any]] = []
    teams: dict[str, str] = {}
    for r in read_records(run / "log.jsonl"):
        if r["type"] == "tick":
            poses[round(float(r["t"]), 3)] = {n: v["true"] for n, v in r["robots"].items()}
        elif r["type"] == "shot":
            shots.append(r)
        elif r["type"] == "health":
            teams[r["robot"]] = r["team"]
    game = json.loads((run / "metrics.json").read_text())["game"]
    out_at = {e["robot"]: float(e["t"]) for e in game["eliminated"]}
    order = sorted(set(teams.values()))
    side_a = order[0] if seed % 2 == 0 else order[1]
    near = lined = 0
    for shot in shots:
        target = shot["target"]
        p = poses.get(round(float(shot["t"]), 3))
        if teams[target] != side_a or p is None:
            continue
        mates = [
            n
            for n in p
            if teams.get(n) == side_a and n != target and out_at.get(n, math.inf) > shot["t"]
        ]
        if not mates or math.dist(p[mates[0]][:2], p[target][:2]) > 3.0:
            continue
        near += 1
        (mx, my), (tx, ty), (sx, sy) = p[mates[0]][:2], p[target][:2], p[shot["shooter"]][:2]
        vx, vy = sx - mx, sy - my
        length = math.hypot(vx, vy)
        along = ((tx - mx) * vx + (ty - my) * vy) / length
        if 0.0 < along < length and abs((tx - mx) * vy - (ty - my) * vx) / length < 0.35:
            lined += 1
    return near, lined


def _fmt(x: float | None, spec: str = ".1f") -> str:
    return "-" if x is None else format(x, spec)


def _facing(label: str, median_label: str, degrees: list[float | None]) -> None:
    """One line: the share of heading errors within 30 degrees and their median."""
    known = [f for f in degrees if f is not None]
    if known:
        within = sum(f <= 30.0 for f in known)
        print(
            f"  {label}: {_share(within, len(known))}, {median_label} "
            f"{statistics.median(known):.0f} deg"
        )


def _share(n: int, of: int) -> str:
    return f"{n}/{of}"


def report(rows: list[Elimination], title: str) -> None:
    print(f"\n{title}: {len(rows)} eliminations")
    if not rows:
        return
    n = len(rows)
    fights: dict[str, int] = {}
    for r in rows:
        fights[r.fight] = fights.get(r.fight, 0) + 1
    kinds = ", ".join(f"{k} {c}" for k, c in sorted(fights.items()))
    print(f"  fights (victim's side v killer's): {kinds}")
    first = sum(r.first == "killer" for r in rows)
    both = sum(r.first == "both" for r in rows)
    print(f"  killer fired first: {_share(first, n)}, both in the same tick: {both}")
    print(f"  first-shot range: median {statistics.median(r.first_range for r in rows):.2f} m")
    saw_first = sum(
        r.killer_saw_t is not None
        and (r.victim_saw_t is None or r.killer_saw_t < r.victim_saw_t - 1e-6)
        for r in rows
    )
    never = sum(r.victim_saw_t is None for r in rows)
    print(
        f"  killer saw the victim first: {_share(saw_first, n)} "
        f"(victim had not seen it at the killer's first shot: {never})"
    )
    _facing(
        "victim facing the killer (<= 30 deg) when first seen",
        "median heading error",
        [r.victim_facing_deg for r in rows],
    )
    _facing(
        "killer facing the victim (<= 30 deg) when it first saw it",
        "median",
        [r.killer_facing_deg for r in rows],
    )
    sp = [r.victim_speed for r in rows if r.victim_speed is not None]
    if sp:
        moving = sum(v > 0.05 for v in sp)
        print(f"  victim driving (> 0.05 m/s) when first seen: {_share(moving, len(sp))}")
    cooling = sum(r.victim_cooling for r in rows)
    print(f"  victim's gun cooling at the killer's first shot: {_share(cooling, n)}")
    k_delay = [
        r.killer_first_shot_t - r.killer_saw_t
        for r in rows
        if r.killer_first_shot_t is not None and r.killer_saw_t is not None
    ]
    v_delay = [
        r.victim_first_shot_t - r.victim_saw_t
        for r in rows
        if r.victim_first_shot_t is not None and r.victim_saw_t is not None
    ]
    if k_delay:
        print(f"  killer: sighting to first shot median {statistics.median(k_delay):.1f} s")
    if v_delay:
        print(
            f"  victim: sighting to first shot median {statistics.median(v_delay):.1f} s "
            f"({len(v_delay)} fired)"
        )
    merged = sum(r.merged for r in rows)
    print(f"  victim merged into its team map at the first shot: {_share(merged, n)}")
    print(
        "  game        victim  killer   t s  fight  first range  K saw  V saw "
        "K shot V shot V facing cool merged"
    )
    for r in rows:
        print(
            f"  {r.game:<12}{r.victim:<8}{r.killer:<8}{r.t:6.1f} {r.fight:>5} {r.first:>6} "
            f"{r.first_range:5.2f} {_fmt(r.killer_saw_t):>6} {_fmt(r.victim_saw_t):>6} "
            f"{_fmt(r.killer_first_shot_t):>6} {_fmt(r.victim_first_shot_t):>6} "
            f"{_fmt(r.victim_facing_deg, '.0f'):>8} {'y' if r.victim_cooling else 'n':>4} "
            f"{'y' if r.merged else 'n':>6}"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("logs", help="folder of run folders <matchup>_<seed>")
    ap.add_argument("--matchup", nargs="+", default=["baseline", "maps"])
    ap.add_argument("--window", type=float, default=30.0)
    ap.add_argument("--gap", type=float, default=12.0)
    ap.add_argument("--cooldown", type=float, default=5.0)
    args = ap.parse_args(argv)
    for m in args.matchup:
        rows: list[Elimination] = []
        runs = sorted(Path(args.logs).glob(f"{m}_*"), key=lambda p: int(p.name.split("_")[-1]))
        for run in runs:
            if (run / "metrics.json").exists():
                seed = int(run.name.split("_")[-1])
                rows += analyse(run, seed, args.window, args.gap, args.cooldown)
        near = lined = 0
        for run in runs:
            if (run / "metrics.json").exists():
                n, k = single_file(run, int(run.name.split("_")[-1]))
                near, lined = near + n, lined + k
        print(
            f"\n{m}: shots at tactics+maps robots with a teammate in play within 3 m: {near}; "
            f"the teammate's line to the shooter through the target (single file): {lined}"
        )
        a_lost = [r for r in rows if r.victim_side == "A"]
        b_lost = [r for r in rows if r.victim_side == "B"]
        report(a_lost, f"{m}: tactics+maps robots eliminated")
        report([r for r in a_lost if r.lost], f"{m}: ... in games tactics+maps lost")
        report(b_lost, f"{m}: opponent robots eliminated (tactics+maps kills)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
