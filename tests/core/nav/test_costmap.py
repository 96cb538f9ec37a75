from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.nav.costmap import (
    FOOTPRINT_TOL_CELLS,
    CostmapConfig,
    UnknownPolicy,
    body_fits,
    build,
    clearance,
)


def grid_of(data: np.ndarray, res: float = 0.05) -> OccupancyGrid:
    return OccupancyGrid(data.astype(np.int8), res, Pose2D())


def test_single_obstacle_lethal_disc_and_band_decay() -> None:
    data = np.zeros((61, 61), np.int8)
    data[20, 20] = 100
    cfg = CostmapConfig(
        robot_radius_m=0.25, inflation_radius_m=0.4, band_cost=4.0, cost_scaling=6.0
    )
    cm = build(grid_of(data, 0.05), cfg)
    # 0.25 m = 5 cells: cells at distance <= 5 cells are lethal, 6 cells is not.
    assert not np.isfinite(cm.cost[20, 25])
    assert np.isfinite(cm.cost[20, 26])
    assert cm.cost[20, 26] == pytest.approx(4.0 * math.exp(-6.0 * (0.30 - 0.25)), rel=1e-5)
    assert cm.cost[20, 26] > cm.cost[20, 28] > cm.cost[20, 30] > 0.0
    # beyond r + inflation (13 cells) the band is zero
    assert cm.cost[20, 33] > 0.0
    assert cm.cost[20, 34] == 0.0
    assert cm.cost[45, 45] == 0.0  # far from the obstacle and from the edge


def test_zero_inflation_has_no_band() -> None:
    data = np.zeros((30, 30), np.int8)
    data[15, 15] = 100
    cm = build(grid_of(data), CostmapConfig(inflation_radius_m=0.0))
    finite = cm.cost[np.isfinite(cm.cost)]
    assert finite.size > 0 and np.all(finite == 0.0)


def test_map_edge_counts_as_blocked() -> None:
    cm = build(grid_of(np.zeros((20, 20))), CostmapConfig(robot_radius_m=0.1))
    assert not cm.traversable[0, 10] and not cm.traversable[1, 10]
    assert cm.traversable[2, 10]


def test_unknown_forbidden_or_allowed_at_cost() -> None:
    data = np.zeros((30, 30), np.int8)
    data[:, 20:] = -1
    forbid = build(grid_of(data), CostmapConfig(robot_radius_m=0.1, inflation_radius_m=0.0))
    assert not forbid.traversable[15, 22] and not forbid.traversable[15, 18]
    allow = build(
        grid_of(data),
        CostmapConfig(
            robot_radius_m=0.1,
            inflation_radius_m=0.0,
            unknown=UnknownPolicy.ALLOW,
            unknown_cost=2.0,
        ),
    )
    assert allow.traversable[15, 22] and allow.cost[15, 22] == pytest.approx(2.0)
    assert allow.cost[15, 18] == 0.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), radius_cells=st.floats(0.0, 4.0))
@example(seed=0, radius_cells=0.99999)  # once disagreed: the two sides had different tolerances
@example(seed=0, radius_cells=1.0)
@example(seed=3, radius_cells=math.sqrt(2))
def test_lethal_cells_match_the_disc_footprint_reference(seed: int, radius_cells: float) -> None:
    # A float tie between the reach and a lattice distance sqrt(k) is decided by rounding
    # (float32 distance transform vs float64 reference); the rule is tested away from ties.
    reach = radius_cells + FOOTPRINT_TOL_CELLS
    assume(all(abs(math.sqrt(k) - reach) > 1e-6 for k in range(0, 33)))
    rng = np.random.default_rng(seed)
    data = np.where(rng.random((18, 22)) < 0.06, 100, 0).astype(np.int8)
    data[rng.random(data.shape) < 0.04] = -1
    g = grid_of(data, 0.1)
    cm = build(g, CostmapConfig(robot_radius_m=radius_cells * 0.1, inflation_radius_m=0.0))
    for r in range(g.height):
        for c in range(g.width):
            assert bool(cm.traversable[r, c]) == body_fits(g, (r, c), radius_cells * 0.1)


def test_clearance_is_euclidean() -> None:
    blocked = np.zeros((11, 11), bool)
    blocked[5, 5] = True
    d = clearance(blocked, 1.0)
    assert d[5, 8] == pytest.approx(3.0)
    assert d[8, 9] == pytest.approx(min(5.0, 11 - 9), abs=1e-4)  # edge nearer than obstacle
    assert d[7, 7] == pytest.approx(math.hypot(2, 2), abs=1e-4)


def test_bad_config_is_refused() -> None:
    with pytest.raises(CollabslamError, match="robot_radius_m"):
        CostmapConfig(robot_radius_m=-0.1)
    with pytest.raises(CollabslamError, match="inflation_radius_m"):
        CostmapConfig(inflation_radius_m=math.nan)
