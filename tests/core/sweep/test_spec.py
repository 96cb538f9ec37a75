"""Sweep specifications: reading, checking, the cells they expand to."""

from __future__ import annotations

from pathlib import Path

import pytest

from collabslam.errors import SweepError
from collabslam.sweep import spec as sp
from collabslam.sweep.spec import Cell

PAIR = {"name": "p", "a": "a.yaml", "b": "b.yaml"}


def _merge(grid: dict[str, object], **top: object) -> dict[str, object]:
    return {"merge": {"pairs": [PAIR], "grid": grid}, **top}


def test_merge_grid_expands_in_order_with_epsilon_as_a_fraction_of_the_bin() -> None:
    s = sp.parse(
        _merge(
            {"hypotheses": "2..3", "epsilon": [0, "theta_r/2"], "theta_res": [1.0, 2.0]}, repeats=2
        ),
        base=Path("/d"),
    )
    assert s.pairs[0].a == "/d/a.yaml" and s.hypotheses == (2, 3)
    cells = sp.merge_cells(s, [("p", "final")])
    assert len(cells) == 2 * 2 * 2 * 2  # theta_r x N x epsilon x repeat
    eps = {(c.params["theta_res_deg"], c.params["epsilon"]): c.params["epsilon_deg"] for c in cells}
    assert eps[(1.0, "theta_r/2")] == 0.5 and eps[(2.0, "theta_r/2")] == 1.0
    assert eps[(2.0, "0")] == 0.0
    assert [c.repeat for c in cells[:2]] == [0, 1]
    keys = [c.key for c in cells]
    assert len(set(keys)) == len(keys)


def test_cell_keys_are_stable_and_depend_on_every_part() -> None:
    c = Cell("merge", {"pair": "p", "hypotheses": 3}, 0)
    assert c.key == Cell("merge", {"hypotheses": 3, "pair": "p"}, 0).key
    assert c.key != Cell("merge", {"pair": "p", "hypotheses": 3}, 1).key
    assert c.key != Cell("merge", {"pair": "p", "hypotheses": 4}, 0).key
    assert c.key.startswith("merge-")


def test_hypotheses_accepts_lists_and_ranges() -> None:
    assert sp.parse(_merge({"hypotheses": [5, 1, 5]}), base=Path(".")).hypotheses == (1, 5)
    assert sp.parse(_merge({"hypotheses": 7}), base=Path(".")).hypotheses == (7,)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        (_merge({"hypothesis": "1..3"}), "merge.grid.hypothesis: unknown key (did you mean"),
        (_merge({"hypotheses": []}), "merge.grid.hypotheses: is empty"),
        (_merge({"hypotheses": "0..3"}), "every N must be >= 1"),
        (_merge({"hypotheses": "a..b"}), "merge.grid.hypotheses: must be a list of integers"),
        (_merge({"epsilon": []}), "merge.grid.epsilon: is empty"),
        (_merge({"epsilon": ["theta/2"]}), "not degrees or 'theta_r/K'"),
        (_merge({"epsilon": [95]}), "must be in [0, 90)"),
        (_merge({"theta_res": []}), "merge.grid.theta_res: must be a non-empty list"),
        (_merge({"theta_res": [20]}), "must be in [0.05, 10]"),
        ({"merge": {"pairs": []}}, "merge.pairs: must be a non-empty list"),
        ({"merge": {"pairs": [{"name": "p", "a": "x.yaml"}]}}, "needs both 'a' and 'b'"),
        (
            {"merge": {"pairs": [{**PAIR, "run": "r"}]}},
            "needs exactly one source",
        ),
        ({"merge": {"pairs": [{"name": "p", "scenario": "s.yaml"}]}}, "stages: must be"),
        ({"merge": {"pairs": [PAIR, PAIR]}}, "pair name 'p' is used twice"),
        ({}, "names no study"),
        ({"simulate": {"grid": {"robots": [1]}}}, "simulate.scenario: is required"),
        (
            {"simulate": {"scenario": "s.yaml", "grid": {"robots": []}}},
            "simulate.grid.robots: is empty",
        ),
        ({"simulate": {"scenario": "s.yaml", "grid": {"robots": [0]}}}, "integers >= 1"),
        ({"repeat": 2, "merge": {"pairs": [PAIR]}}, "repeat: unknown key (did you mean 'repeats'"),
    ],
)
def test_bad_specifications_say_which_key(data: dict[str, object], needle: str) -> None:
    with pytest.raises(SweepError) as err:
        sp.parse(data, base=Path("."), source=Path("s.yaml"))
    assert needle in str(err.value)
    assert str(err.value).startswith("s.yaml: ")


def test_simulation_cells_check_every_scenario_value_before_running() -> None:
    base = {"simulate": {"scenario": "scenarios/office_4robots.yaml"}}
    ok = sp.parse(
        {**base, "simulate": {**base["simulate"], "grid": {"robots": [1, 2], "lidar.beams": [90]}}},
        base=Path("."),
    )
    cells = sp.sim_cells(ok)
    assert len(cells) == 2
    sp.check_sim_cells(ok, cells)
    bad = sp.parse(
        {**base, "simulate": {**base["simulate"], "grid": {"lidar.beamz": [90]}}},
        base=Path("."),
        source=Path("sweep.yaml"),
    )
    with pytest.raises(
        SweepError,
        match=r"sweep.yaml: simulate.grid: cell lidar.beamz=90: .*"
        r"lidar.beamz: unknown key \(did you mean 'beams'",
    ):
        sp.check_sim_cells(bad, sp.sim_cells(bad))
    many = sp.parse(
        {**base, "simulate": {**base["simulate"], "grid": {"robots": [5]}}}, base=Path(".")
    )
    with pytest.raises(SweepError, match="robots: 5 asked for, the scenario has 4"):
        sp.check_sim_cells(many, sp.sim_cells(many))


def test_load_reads_paths_relative_to_the_file(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("merge:\n  pairs: [{name: p, a: m/a.yaml, b: m/b.yaml}]\n")
    assert sp.load(f).pairs[0].b == str(tmp_path / "m/b.yaml")
    with pytest.raises(SweepError, match="missing.yaml"):
        sp.load(tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    "name", ["sweep_smoke.yaml", "sweep_fig3.yaml", "sweep_collab.yaml", "sweep_battle.yaml"]
)
def test_shipped_sweeps_load_and_name_existing_scenarios(name: str) -> None:
    s = sp.load(Path("scenarios") / name)
    for p in s.pairs:
        assert p.scenario is not None and Path(p.scenario).exists() and p.stages
    if s.sim_scenario is not None:
        assert s.sim_scenario.exists()
    if name == "sweep_smoke.yaml":
        assert s.has_merge and s.has_simulate
        sp.check_sim_cells(s, sp.sim_cells(s))
    if name == "sweep_fig3.yaml":
        assert s.hypotheses == tuple(range(1, 22)) and len(s.epsilon) == 3
        assert [p.stages for p in s.pairs] == [(120.0, 240.0, 420.0)]


def _battle(grid: dict[str, object] | None = None) -> sp.Spec:
    cases = {
        "ab": {
            "set": {
                "game.teams.red.controller": {"type": "wander_shoot"},
                "team_map": {"teams": ["blue"]},
            },
            "sides": {"blue": "tactics+maps", "red": "baseline"},
        },
        "ba": {
            "set": {"game.teams.blue.controller": {"type": "wander_shoot"}, "team_map": None},
            "sides": {"blue": "baseline", "red": "tactics"},
        },
    }
    sim: dict[str, object] = {"scenario": "scenarios/battle_2v2.yaml", "cases": cases}
    if grid is not None:
        sim["grid"] = grid
    return sp.parse({"simulate": sim}, base=Path("."), source=Path("s.yaml"))


def test_cases_set_several_scenario_keys_together_and_run_every_case_by_default() -> None:
    from collabslam.sweep.tasks import cell_scenario

    s = _battle({"seed": [3]})
    cells = sp.sim_cells(s)
    assert [c.params for c in cells] == [{"case": "ab", "seed": 3}, {"case": "ba", "seed": 3}]
    base = sp.base_scenario(s)
    ab, ba = (cell_scenario(base, s, c) for c in cells)
    assert ab.team_map is not None and ab.team_map.teams == ("blue",)
    assert ab.controller_for("red").type == "wander_shoot"
    assert ab.controller_for("blue").type == "tactics"  # the base scenario's, kept
    assert ba.team_map is None and ba.controller_for("blue").type == "wander_shoot"
    assert s.to_json()["simulate"]["cases"]["ab"]["sides"] == {
        "blue": "tactics+maps",
        "red": "baseline",
    }
    assert [c.params["case"] for c in sp.sim_cells(_battle({"case": ["ba"]}))] == ["ba"]


def test_bad_cases_say_which_key() -> None:
    with pytest.raises(
        SweepError, match=r"s.yaml: simulate.grid.case: unknown case 'ac'; cases: ab, ba"
    ):
        _battle({"case": ["ac"]})
    with pytest.raises(
        SweepError, match=r"simulate.cases.x.sets: unknown key \(did you mean 'set'"
    ):
        sp.parse(
            {"simulate": {"scenario": "a.yaml", "cases": {"x": {"sets": {}}}}},
            base=Path("."),
            source=Path("s.yaml"),
        )
    with pytest.raises(SweepError, match="robots and seed are grid keys"):
        sp.parse(
            {"simulate": {"scenario": "a.yaml", "cases": {"x": {"set": {"seed": 1}}}}},
            base=Path("."),
        )
