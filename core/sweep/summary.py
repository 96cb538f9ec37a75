"""Aggregates of a sweep's rows: what the summary table and ``--json`` show.

Merge study, per (pair, stage, theta_r, epsilon): omega at the largest N, the best omega
so far over N (the paper's Fig. 3 curve, a running maximum of ``omega_best`` over N in
increasing order) and the first N at which it reaches its final value within 0.005
(``n_flat``), the runtime per hypothesis (mean and standard deviation over every cell and
repeat: equation 5), and with a truth the success rate and median error.

Simulation study, per grid point without the seed (and repeat): runs, and for every
numeric column the mean and standard deviation over the seeds; the columns shown are the
time to 90 % / 95 % coverage (``coverage.<team>.t90_s``, the slowest team) when the runs
have them, the final coverage and the real-time factor.

>>> rows = [{"study": "merge", "pair": "p", "stage": "final", "theta_res_deg": 1.0,
...          "epsilon": "0", "hypotheses": n, "omega_best": o, "omega": o,
...          "time_per_hypothesis_s": 0.01} for n, o in [(1, 0.5), (2, 0.9), (3, 0.8)]]
>>> s = merge_summary(rows)[0]
>>> s["omega_so_far"], s["n_flat"], s["omega_at_n_max"]
([0.5, 0.9, 0.9], 2, 0.8)
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Sequence
from typing import Any

MERGE_KEYS = ("pair", "stage", "theta_res_deg", "epsilon")
FLAT_TOLERANCE = 0.005


def mean_std(values: Iterable[Any]) -> tuple[float | None, float | None]:
    xs = [float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    xs = [x for x in xs if math.isfinite(x)]
    if not xs:
        return None, None
    return statistics.fmean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0)


def merge_curves(
    rows: Sequence[dict[str, Any]],
) -> dict[tuple[Any, ...], dict[int, list[dict[str, Any]]]]:
    """Merge rows grouped by :data:`MERGE_KEYS`, then by N (the repeats of each cell)."""
    out: dict[tuple[Any, ...], dict[int, list[dict[str, Any]]]] = {}
    for r in rows:
        if r.get("study") != "merge":
            continue
        key = tuple(r[k] for k in MERGE_KEYS)
        out.setdefault(key, {}).setdefault(int(r["hypotheses"]), []).append(r)
    return out


def merge_summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One record per curve (module docstring)."""
    out = []
    for key, by_n in merge_curves(rows).items():
        ns = sorted(by_n)
        best = [max(float(r["omega_best"]) for r in by_n[n]) for n in ns]
        so_far = [max(best[: i + 1]) for i in range(len(best))]
        final = so_far[-1]
        n_flat = next(n for n, v in zip(ns, so_far, strict=True) if v >= final - FLAT_TOLERANCE)
        every = [r for n in ns for r in by_n[n]]
        t_mean, t_std = mean_std(r.get("time_per_hypothesis_s") for r in every)
        c_mean, c_std = mean_std(r.get("cpu_time_per_hypothesis_s") for r in every)
        rec: dict[str, Any] = dict(zip(MERGE_KEYS, key, strict=True))
        rec.update(
            n=ns,
            omega_so_far=[round(v, 6) for v in so_far],
            n_flat=n_flat,
            omega_at_n_max=round(statistics.fmean(float(r["omega"]) for r in by_n[ns[-1]]), 6),
            time_per_hypothesis_mean_s=t_mean,
            time_per_hypothesis_std_s=t_std,
            cpu_time_per_hypothesis_mean_s=c_mean,
            cpu_time_per_hypothesis_std_s=c_std,
            cells=len(every),
        )
        truth = [r for r in every if "success" in r]
        if truth:
            rec["success_rate"] = sum(bool(r["success"]) for r in truth) / len(truth)
            errs = [float(r["error_cells"]) for r in truth if "error_cells" in r]
            rec["error_cells_median"] = statistics.median(errs) if errs else None
        out.append(rec)
    return out


def coverage_teams(row: dict[str, Any]) -> list[str]:
    """Teams with a coverage record in a simulation row (``coverage.<team>.t90_s``)."""
    return sorted(
        {k.split(".")[1] for k in row if k.startswith("coverage.") and k.endswith(".t90_s")}
    )


def slowest(row: dict[str, Any], leaf: str) -> float | None:
    """The largest ``coverage.<team>.<leaf>`` of a row (None when a team did not reach it
    or the run has no coverage): the time the whole of every team got there."""
    teams = coverage_teams(row)
    if not teams:
        return None
    values = [row.get(f"coverage.{t}.{leaf}") for t in teams]
    if any(v is None for v in values):
        return None
    return max(float(v) for v in values if v is not None)


def sim_groups(
    rows: Sequence[dict[str, Any]], grid_keys: Sequence[str]
) -> dict[tuple[Any, ...], list[dict[str, Any]]]:
    """Simulation rows grouped by the grid keys other than ``seed``."""
    keys = [k for k in grid_keys if k != "seed"]
    out: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("study") == "simulate":
            out.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return out


def sim_summary(rows: Sequence[dict[str, Any]], grid_keys: Sequence[str]) -> list[dict[str, Any]]:
    """One record per grid point without the seed (module docstring)."""
    keys = [k for k in grid_keys if k != "seed"]
    out = []
    for key, group in sim_groups(rows, grid_keys).items():
        rec: dict[str, Any] = dict(zip(keys, key, strict=True))
        rec["runs"] = len(group)
        for leaf in ("t90_s", "t95_s"):
            vals = [slowest(r, leaf) for r in group]
            m, s = mean_std(v for v in vals if v is not None)
            rec[f"{leaf}_mean"], rec[f"{leaf}_std"] = m, s
            rec[f"{leaf}_reached"] = sum(v is not None for v in vals)
        finals = []
        for r in group:
            teams = coverage_teams(r)
            if teams:
                finals.append(min(float(r.get(f"coverage.{t}.final") or 0.0) for t in teams))
        rec["coverage_final_mean"] = mean_std(finals)[0]
        rec["real_time_factor_mean"] = mean_std(r.get("real_time_factor") for r in group)[0]
        rec["has_coverage"] = any(coverage_teams(r) for r in group)
        out.append(rec)
    return out


def battle_summary(
    rows: Sequence[dict[str, Any]],
    grid_keys: Sequence[str],
    sides: dict[str, dict[str, str]],
    *,
    limit: float | None = None,
) -> list[dict[str, Any]]:
    """A tournament's table: battle-mode rows (``game.winner`` in the row) grouped by
    match-up, the side labels of the row's case (``sides[case]``: team to side; a team
    without one plays as itself) in the case's order, and by the grid keys other than
    ``seed`` and ``case``, so the two cases of one match-up with the sides swapped add
    up. Per group: games, wins per side (in the match-up's order), draws, the first
    side's win rate, the median game length and the games that ended before the time
    limit (the row's ``duration`` when it is a grid key, else ``limit``; ``interrupted``
    runs are left out).

    >>> rows = [{"study": "simulate", "case": c, "game.winner": w, "game.t_end": t,
    ...          "game.teams_left.blue": 0, "game.teams_left.red": 1}
    ...         for c, w, t in [("ab", "blue", 100.0), ("ba", "red", 300.0), ("ba", None, 600.0)]]
    >>> sides = {"ab": {"blue": "A", "red": "B"}, "ba": {"blue": "B", "red": "A"}}
    >>> s = battle_summary(rows, ["case", "seed"], sides, limit=600.0)[0]
    >>> s["matchup"], s["games"], s["wins"], s["draws"], s["t_end_median"]
    ('A vs B', 3, {'A': 2, 'B': 0}, 1, 300.0)
    >>> round(s["win_rate"], 3), s["ended_before_limit"]
    (0.667, 2)
    """
    keys = [k for k in grid_keys if k not in ("seed", "case")]
    groups: dict[tuple[Any, ...], list[tuple[dict[str, str], dict[str, Any]]]] = {}
    order: dict[tuple[Any, ...], list[str]] = {}
    for r in rows:
        if r.get("study") != "simulate" or "game.t_end" not in r or r.get("interrupted"):
            continue
        case_sides = sides.get(str(r.get("case")), {})
        teams = sorted(k[len("game.teams_left.") :] for k in r if k.startswith("game.teams_left."))
        label = {t: case_sides.get(t, t) for t in teams}
        labels = [case_sides[t] for t in case_sides if t in label] + [
            label[t] for t in teams if t not in case_sides
        ]
        key = (*(r.get(k) for k in keys), tuple(sorted(labels)))
        order.setdefault(key, labels)
        groups.setdefault(key, []).append((label, r))
    out = []
    for key, group in groups.items():
        labels = order[key]
        wins = dict.fromkeys(labels, 0)
        draws = 0
        ends: list[float] = []
        within = 0
        for label, r in group:
            winner = r.get("game.winner")
            if winner is None:
                draws += 1
            else:
                wins[label.get(winner, winner)] = wins.get(label.get(winner, winner), 0) + 1
            t_end = float(r["game.t_end"])
            ends.append(t_end)
            end = r.get("duration", limit)
            within += end is None or t_end < float(end) - 1e-6
        rec: dict[str, Any] = dict(zip(keys, key[:-1], strict=True))
        rec.update(
            matchup=" vs ".join(labels),
            games=len(group),
            wins=wins,
            draws=draws,
            win_rate=wins[labels[0]] / len(group) if labels else None,
            t_end_median=statistics.median(ends),
            ended_before_limit=within,
        )
        out.append(rec)
    return out
