"""Battle mode tournament: team tactics with map sharing against the wander-and-shoot
baseline and against the same tactics without map sharing (and map sharing with and
without sharing enemy reports); and the game layer's cost.

For each seed and match-up, scenarios/battle_2v2.yaml (2 vs 2 in maps/office.yaml, seeded
random starts for the second robot of each team) is played with the team controllers
swapped in; on odd seeds the two sides swap teams (starts), so neither side keeps the
better corner. The table gives, per match-up, the games, wins of side A, wins of side B,
draws, A's win rate, the median game length and the shots and hits per game.

Sides: ``tactics+maps`` is the tactics team with the team map service on for it
(``team_map: {teams: [<its team>]}``: its robots' SLAM maps merged during the run, planning
on the team map, and the team frame in which enemy reports and positions are shared);
``tactics`` the same controller on each robot's own SLAM map (no team frame, so each robot
keeps its own reports); ``tactics+maps-reports`` the map-sharing team without sharing
enemy reports (or positions); ``baseline`` is ``wander_shoot``.

``--scenario`` plays another battle scenario (``scenarios/battle_2v2_rooms.yaml``: the
second map).

Cost: every call the loop makes into the game layer (``Game.step``, ``Game.view``,
``Game.result``) is timed (process CPU time) inside the runs, and given as a percentage of
the runs' whole CPU time: what the game adds to a simulation.

``--logs DIR`` keeps every game's run folder (``DIR/<matchup>_<seed>``: log.jsonl,
metrics.json), which ``bench/battle_losses.py DIR`` reads back (how each robot was
eliminated).

Experiments: ``--together M`` starts side A's other robots M metres behind its first (the
team together from the start); ``--params JSON`` gives side A's controller parameters
(e.g. ``'{"clear_line": true}'``).

Run from the repository root (20 seeds take a while on a shared machine)::

    nice python bench/battle_bench.py --seeds 20 --jobs 1
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from collabslam.geometry import Pose2D
from collabslam.sim import game as game_mod
from collabslam.sim import loop as sim
from collabslam.sim import scenario as scen
from collabslam.sim.plugins import PluginConfig

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "battle_2v2.yaml"

#: Side settings: (controller type, share enemy reports, share maps).
SIDES: dict[str, tuple[str, bool, bool]] = {
    "tactics+maps": ("tactics", True, True),
    "tactics": ("tactics", True, False),
    "tactics+maps-reports": ("tactics", False, True),
    "baseline": ("wander_shoot", True, False),
}
MATCHUPS = {
    "baseline": ("tactics+maps", "baseline"),
    "maps": ("tactics+maps", "tactics"),
    "reports": ("tactics+maps", "tactics+maps-reports"),
}


@dataclass(frozen=True, slots=True)
class Played:
    matchup: str
    seed: int
    winner: str | None  # "A", "B" or None
    t_end: float
    shots: int
    hits: int
    game_cpu_s: float
    cpu_s: float


def _scenario(
    base: scen.Scenario,
    a: str,
    b: str,
    seed: int,
    duration: float,
    together: float = 0.0,
    params: dict[str, Any] | None = None,
) -> scen.Scenario:
    assert base.game is not None
    teams = base.game_teams()
    first, second = (a, b) if seed % 2 == 0 else (b, a)
    settings = {}
    sharing = []
    robots = list(base.robots)
    for team, side in zip(teams, (first, second), strict=True):
        kind, reports, maps = SIDES[side]
        extra = (params or {}) if side == a else {}
        settings[team] = scen.TeamConfig(
            controller=PluginConfig(kind, params=extra), share_reports=reports
        )
        if maps:
            sharing.append(team)
        if together > 0.0 and side == a:  # an experiment: side A's robots start together
            mine = [k for k, r in enumerate(robots) if r.team == team]
            lead = robots[mine[0]].start
            assert lead is not None, "the first robot of a team needs a fixed start"
            for n, k in enumerate(mine[1:], start=1):
                back = Pose2D(
                    lead.x - n * together * math.cos(lead.theta),
                    lead.y - n * together * math.sin(lead.theta),
                    lead.theta,
                )
                robots[k] = replace(robots[k], start=back)
    return replace(
        base.with_overrides(seed=seed, duration=duration),
        robots=tuple(robots),
        game=replace(base.game, teams=settings),
        team_map=scen.TeamMapConfig(teams=tuple(sharing)) if sharing else None,
    )


_CLOCK = [0.0]  # CPU seconds spent in the game layer by the current game


def _timed(fn: Callable[..., Any], box: list[float]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        try:
            return fn(*args, **kwargs)
        finally:
            box[0] += time.process_time() - t0

    return wrapper


def play(
    matchup: str,
    seed: int,
    duration: float,
    path: str,
    logs: str | None = None,
    together: float = 0.0,
    params: str = "{}",
) -> Played:
    """One game (in a worker process): who won, how long, the game layer's CPU time; with
    ``logs``, the run's folder (log.jsonl, metrics.json) is kept in ``logs/<matchup>_<seed>``."""
    base = scen.load(path)
    a, b = MATCHUPS[matchup]
    s = _scenario(base, a, b, seed, duration, together, json.loads(params))
    box = _CLOCK
    box[0] = 0.0
    if not getattr(game_mod.Game, "_bench_timed", False):  # once per worker process
        for name in ("step", "view", "result"):
            setattr(game_mod.Game, name, _timed(getattr(game_mod.Game, name), box))
        game_mod.Game._bench_timed = True  # type: ignore[attr-defined]
    with tempfile.TemporaryDirectory() as tmp:
        out = tmp if logs is None else str(Path(logs) / f"{matchup}_{seed}")
        result = sim.run(s, out, overwrite=True)
    g = result.game
    assert g is not None
    teams = s.game_teams()
    side_a = teams[0] if seed % 2 == 0 else teams[1]
    winner = None if g.winner is None else ("A" if g.winner == side_a else "B")
    return Played(matchup, seed, winner, g.t_end, g.shots, g.hits, box[0], result.cpu_s)


def cost_ab(path: str, duration: float, seed: int) -> tuple[float, float]:
    """CPU seconds of the same run without and with a game: every robot on Algorithm 3 and
    a game whose hits take almost nothing (nobody is eliminated), so both runs drive the
    same (the game draws from its own stream) and differ only by the game layer."""
    base = scen.load(path).with_overrides(seed=seed, duration=duration)
    assert base.game is not None
    plain = replace(base, game=None)
    played = replace(base, game=replace(base.game, damage=1e-6, teams=None))
    out = []
    for s in (plain, played):
        with tempfile.TemporaryDirectory() as tmp:
            out.append(sim.run(s, tmp, overwrite=True).cpu_s)
    return out[0], out[1]


def table(games: list[Played]) -> str:
    rows = [
        "| match-up (A vs B) | games | A wins | B wins | draws | A win rate | "
        "median t_end s | shots/game | hits/game |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for m, (a, b) in MATCHUPS.items():
        gs = [g for g in games if g.matchup == m]
        if not gs:
            continue
        wa = sum(g.winner == "A" for g in gs)
        wb = sum(g.winner == "B" for g in gs)
        rows.append(
            f"| {a} vs {b} | {len(gs)} | {wa} | {wb} | {len(gs) - wa - wb} | "
            f"{wa / len(gs):.0%} | {statistics.median(g.t_end for g in gs):.0f} | "
            f"{statistics.mean(g.shots for g in gs):.1f} | "
            f"{statistics.mean(g.hits for g in gs):.1f} |"
        )
    return "\n".join(rows)


def summarise(games: list[Played], duration: float) -> None:
    print(table(games))
    within = sum(g.t_end < duration - 1e-6 for g in games)
    print(f"games ended before the {duration:g} s limit: {within}/{len(games)}")
    cpu = sum(g.cpu_s for g in games)
    game_cpu = sum(g.game_cpu_s for g in games)
    print(
        f"game layer: {game_cpu:.2f} s of {cpu:.1f} s run CPU time "
        f"({100 * game_cpu / cpu:.2f} % of the simulation)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed0", type=int, default=0, help="first seed")
    ap.add_argument("--duration", type=float, default=600.0, help="time limit, s")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--matchups", nargs="+", default=list(MATCHUPS), choices=list(MATCHUPS))
    ap.add_argument("--scenario", default=str(SCENARIO))
    ap.add_argument("--json", help="also write every game to this JSON file")
    ap.add_argument("--logs", help="keep every game's run folder under this folder")
    ap.add_argument(
        "--together",
        type=float,
        default=0.0,
        help="experiment: side A's other robots start this many metres behind its first",
    )
    ap.add_argument(
        "--params", default="{}", help="side A's controller params, JSON (an experiment)"
    )
    ap.add_argument(
        "--cost", type=float, default=0.0, help="also time S s without / with a game (A/B)"
    )
    args = ap.parse_args(argv)
    jobs = [  # seed by seed, so a run cut short has every match-up on the same seeds
        (m, seed, args.duration, args.scenario, args.logs, args.together, args.params)
        for seed in range(args.seed0, args.seed0 + args.seeds)
        for m in args.matchups
    ]
    games: list[Played] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for g in pool.map(play, *zip(*jobs, strict=True)) if jobs else ():
            games.append(g)
            print(
                f"{g.matchup} seed {g.seed}: winner {g.winner or 'draw'} at {g.t_end:g} s, "
                f"{g.shots} shots, {g.hits} hits",
                file=sys.stderr,
                flush=True,
            )
    if games:
        summarise(games, args.duration)
    if args.cost > 0:
        cost_ab(args.scenario, 1.0, args.seed0)  # warm numba's caches
        plain, played = cost_ab(args.scenario, args.cost, args.seed0)
        print(
            f"A/B, {args.cost:g} s, all robots exploring: {plain:.2f} s CPU without a game, "
            f"{played:.2f} s with ({100 * (played - plain) / plain:+.1f} %)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(g) for g in games], indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
