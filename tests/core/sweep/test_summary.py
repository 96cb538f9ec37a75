"""Summary aggregates and plots, on rows built here (incl. the collaboration metrics)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from collabslam.sweep import plots, summary
from collabslam.sweep import spec as sp
from collabslam.sweep.runner import sim_row
from collabslam.sweep.spec import Cell


def merge_rows() -> list[dict[str, Any]]:
    out = []
    for eps, curve in (("0", [0.6, 0.9, 0.85, 0.95]), ("theta_r/2", [0.7, 0.7, 0.96, 0.96])):
        for n, omega in enumerate(curve, start=1):
            for rep, t in enumerate((0.010, 0.014)):
                out.append(
                    {
                        "study": "merge",
                        "pair": "p",
                        "stage": "t=60s",
                        "theta_res_deg": 1.0,
                        "epsilon": eps,
                        "hypotheses": n,
                        "repeat": rep,
                        "hypotheses_evaluated": 2 * n * (3 if eps != "0" else 1),
                        "omega": omega - 0.01,
                        "omega_best": omega,
                        "time_per_hypothesis_s": t,
                        "success": omega > 0.9,
                        "error_cells": 1.0 if omega > 0.9 else 50.0,
                    }
                )
    return out


def test_merge_summary_is_a_running_maximum_with_equation_5_statistics() -> None:
    s = {r["epsilon"]: r for r in summary.merge_summary(merge_rows())}
    assert s["0"]["omega_so_far"] == [0.6, 0.9, 0.9, 0.95]
    assert s["0"]["n_flat"] == 4 and s["theta_r/2"]["n_flat"] == 3
    assert s["0"]["omega_at_n_max"] == pytest.approx(0.94)
    assert s["0"]["time_per_hypothesis_mean_s"] == pytest.approx(0.012)
    assert s["0"]["time_per_hypothesis_std_s"] == pytest.approx(0.002138, abs=1e-6)
    assert s["0"]["success_rate"] == pytest.approx(2 / 8) and s["0"]["cells"] == 8


def collab_metrics(robots: int, seed: int) -> dict[str, Any]:
    """metrics.json as the collaboration issue specifies it (coverage and team maps)."""
    t90 = 300.0 / robots + seed
    return {
        "format": "collabslam-metrics",
        "version": 1,
        "interrupted": False,
        "ticks": 100,
        "t_end": 400.0,
        "wall_s": 20.0,
        "cpu_s": 19.0,
        "real_time_factor": 20.0,
        "robots": {f"robot_{i}": {"distance_m": 10.0} for i in range(robots)},
        "coverage": {
            "blue": {
                "t90_s": t90,
                "t95_s": None,
                "final": 0.93,
                "curve": [[0.0, 0.0], [t90, 0.9], [400.0, 0.93]],
            }
        },
        "team_maps": {"blue": {"omega_truth": 0.97, "adopted": [{"robot": "robot_1", "t": 5.0}]}},
    }


def test_collaboration_metrics_flatten_into_columns_and_summarise() -> None:
    rows = [
        sim_row(
            Cell("simulate", {"robots": n, "team_map.coordination": c, "seed": s}, 0),
            s,
            n,
            {"metrics": collab_metrics(n, s)},
        )
        for n in (1, 2, 4)
        for c in (True, False)
        for s in (0, 1)
    ]
    r = rows[0]
    assert r["coverage.blue.t90_s"] == 300.0 and r["coverage.blue.t95_s"] is None
    assert r["team_maps.blue.omega_truth"] == 0.97 and r["cpu_time_s"] == 19.0
    assert r["version"] == 1 and r["package_version"] == "0.1.0"  # metrics' own, and ours
    assert r["series"]["coverage.blue.curve"][1] == [300.0, 0.9]
    assert summary.coverage_teams(r) == ["blue"]
    by = {
        (s["robots"], s["team_map.coordination"]): s
        for s in summary.sim_summary(rows, ["robots", "team_map.coordination", "seed"])
    }
    assert by[(2, True)]["runs"] == 2 and by[(2, True)]["t90_s_mean"] == pytest.approx(150.5)
    assert by[(4, False)]["t95_s_reached"] == 0 and by[(4, False)]["t95_s_mean"] is None
    assert by[(1, True)]["coverage_final_mean"] == pytest.approx(0.93)


@pytest.mark.slow
def test_plots_of_both_studies(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="matplotlib not installed (extra 'plots')")
    rows = merge_rows() + [
        sim_row(
            Cell("simulate", {"robots": n, "seed": s}, 0), s, n, {"metrics": collab_metrics(n, s)}
        )
        for n in (1, 2)
        for s in (0, 1)
    ]
    spec = sp.parse(
        {"simulate": {"scenario": "x.yaml", "grid": {"robots": [1, 2], "seed": [0, 1]}}},
        base=Path("."),
    )
    made, notes = plots.write_plots(tmp_path, rows, spec)
    assert notes == []
    bare, bare_notes = plots.write_plots(
        tmp_path / "bare",
        rows[:2]
        + [
            sim_row(
                Cell("simulate", {"robots": 1, "seed": 0}, 0),
                0,
                1,
                {"metrics": {"real_time_factor": 9.0, "wall_s": 1.0}},
            )
        ],
        spec,
    )
    assert {p.name for p in bare} == {
        "merge_omega.png",
        "merge_omega_hypotheses.png",
        "merge_runtime.png",
        "sim_real_time_factor.png",
    }
    assert bare_notes == ["no coverage in the runs' metrics.json: coverage plots skipped"]
    assert {p.name for p in made} == {
        "merge_omega.png",
        "merge_omega_hypotheses.png",
        "merge_runtime.png",
        "sim_coverage.png",
        "sim_t90.png",
        "sim_real_time_factor.png",
    }
    for p in made:
        assert p.stat().st_size > 5000 and p.read_bytes()[:4] == b"\x89PNG"
    assert not list(tmp_path.glob(".*.tmp"))


def test_battle_summary_adds_up_side_swapped_cases_and_keeps_maps_apart() -> None:
    def row(case: str, winner: str | None, t_end: float, mapname: str, **kw: object) -> dict:
        return {"study": "simulate", "case": case, "map": mapname, "game.winner": winner,
                "game.t_end": t_end, "game.teams_left.blue": 1, "game.teams_left.red": 0,
                **kw}  # fmt: skip

    sides = {"ab": {"blue": "maps", "red": "base"}, "ba": {"blue": "base", "red": "maps"}}
    rows = [
        row("ab", "blue", 100.0, "office"),
        row("ba", "red", 200.0, "office"),
        row("ba", "blue", 600.0, "office"),
        row("ab", None, 600.0, "rooms"),
        row("ab", "blue", 50.0, "rooms", interrupted=True),  # cut short: not a game
        row("plain", "red", 80.0, "rooms"),  # a case without sides: teams play as themselves
        {"study": "simulate", "case": "ab", "map": "office"},  # no game in this run
    ]
    out = {(b["map"], b["matchup"]): b for b in summary.battle_summary(
        rows, ["case", "map", "seed"], sides, limit=600.0)}  # fmt: skip
    office = out[("office", "maps vs base")]
    assert office["games"] == 3 and office["wins"] == {"maps": 2, "base": 1}
    assert office["draws"] == 0 and office["ended_before_limit"] == 2
    assert office["t_end_median"] == 200.0
    rooms = out[("rooms", "maps vs base")]
    assert rooms["games"] == 1 and rooms["draws"] == 1 and rooms["win_rate"] == 0.0
    plain = out[("rooms", "blue vs red")]
    assert plain["wins"] == {"blue": 0, "red": 1}
