from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from collabslam.errors import CollabslamError, NoPathError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.nav import astar
from collabslam.nav.costmap import CostmapConfig, body_fits, build

SHARED = Path("../shared/maps")
SQRT2 = math.sqrt(2.0)


def random_cost(
    seed: int, shape: tuple[int, int] = (24, 30), p_block: float = 0.25, band: bool = True
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cost = (rng.random(shape) * 3.0 if band else np.zeros(shape)).astype(np.float32)
    cost[rng.random(shape) < p_block] = np.inf
    return cost


def scipy_dijkstra(cost: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Independent check: the same graph (8-connected, no corner cutting) in scipy."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    h, w = cost.shape
    ok = np.isfinite(cost)
    rows, cols, vals = [], [], []
    for r in range(h):
        for c in range(w):
            if not ok[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    nr, nc = r + dr, c + dc
                    if (dr, dc) == (0, 0) or not (0 <= nr < h and 0 <= nc < w) or not ok[nr, nc]:
                        continue
                    if dr and dc and not (ok[r, nc] and ok[nr, c]):
                        continue
                    rows.append(r * w + c)
                    cols.append(nr * w + nc)
                    vals.append(math.hypot(dr, dc) * (1.0 + float(cost[nr, nc])))
    graph = coo_matrix((vals, (rows, cols)), shape=(h * w, h * w)).tocsr()
    return dijkstra(graph, indices=start[0] * w + start[1]).reshape(h, w)


def free_cells(cost: np.ndarray) -> list[tuple[int, int]]:
    rr, cc = np.nonzero(np.isfinite(cost))
    return list(zip(rr.tolist(), cc.tolist(), strict=True))


def assert_valid_path(
    cost: np.ndarray, path: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> None:
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    assert np.all(np.isfinite(cost[path[:, 0], path[:, 1]]))
    steps = np.diff(path, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)
    for (r, c), (dr, dc) in zip(path[:-1].tolist(), steps.tolist(), strict=True):
        if dr and dc:  # no corner cutting
            assert np.isfinite(cost[r + dr, c]) and np.isfinite(cost[r, c + dc])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), band=st.booleans())
def test_fast_search_agrees_with_reference_and_scipy(seed: int, band: bool) -> None:
    cost = random_cost(seed, band=band)
    cells = free_cells(cost)
    if len(cells) < 2:
        return
    rng = np.random.default_rng(seed + 1)
    i, j = rng.choice(len(cells), 2, replace=False)
    start, goal = cells[i], cells[j]
    path, c_fast, _ = astar.search(cost, start, goal)
    ref_path, c_ref = astar.search_reference(cost, start, goal)
    best = scipy_dijkstra(cost, start)[goal]
    if not math.isfinite(best):
        assert len(path) == 0 and len(ref_path) == 0 and math.isinf(c_fast)
        return
    assert c_fast == pytest.approx(best, rel=1e-6)
    assert c_ref == pytest.approx(best, rel=1e-9)
    assert_valid_path(cost, path, start, goal)
    assert astar.step_costs(cost, path).sum() == pytest.approx(c_fast, rel=1e-9)


def test_distance_field_matches_scipy() -> None:
    cost = random_cost(7, (20, 20))
    start = free_cells(cost)[0]
    ours = astar.distance_field(cost, start)
    theirs = scipy_dijkstra(cost, start)
    np.testing.assert_allclose(ours, theirs, rtol=1e-9)


def test_reused_work_arrays_do_not_leak_between_searches() -> None:
    # The kernel keeps g/parent/stamps between calls of the same shape; a search after
    # others on different grids (and across a stamp wrap-around) must equal a fresh one.
    a, b = random_cost(3, (30, 30)), random_cost(4, (30, 30))
    start, goal = free_cells(a)[0], free_cells(a)[-1]
    first = astar.search(a, start, goal)
    astar.search(b, free_cells(b)[0], free_cells(b)[-1])
    field_b = astar.distance_field(b, free_cells(b)[0])
    assert np.isinf(field_b[~np.isfinite(b)]).all()
    ws = astar.workspace((30, 30))
    ws.gen = 2**32 - 3  # the next search wraps the stamps around
    for again in (astar.search(a, start, goal), astar.search(a, start, goal)):
        np.testing.assert_array_equal(again[0], first[0])
        assert again[1:] == first[1:]
    np.testing.assert_array_equal(astar.distance_field(b, free_cells(b)[0]), field_b)


def test_goal_ring_bound_is_known_and_keeps_search_optimal() -> None:
    # Rings of Chebyshev distance 0, 1, 2 around the goal cost at least 3, 2, 1 (one ring
    # cell of each is that cheap); ring 3 holds a free cell, so the bound stops there.
    cost = np.zeros((30, 30), np.float32)
    rr, cc = np.indices(cost.shape)
    ring = np.maximum(abs(rr - 15), abs(cc - 15))
    cost[ring <= 2] = (3.0 - ring[ring <= 2]) * 1.5
    cost[15, 15], cost[14, 16], cost[17, 13] = 3.0, 2.0, 1.0
    cost[ring == 3] = 0.7
    cost[18, 15] = 0.0
    cost[5, 5:25] = np.inf
    np.testing.assert_allclose(astar.goal_ring_bounds(cost, (15, 15)), [0.0, 3.0, 5.0, 6.0])
    rng = np.random.default_rng(0)
    for start in rng.integers(0, 30, (20, 2)):
        s = (int(start[0]), int(start[1]))
        if not np.isfinite(cost[s]):
            continue
        _, c, _ = astar.search(cost, s, (15, 15))
        assert c == pytest.approx(scipy_dijkstra(cost, s)[15, 15], rel=1e-6)


def test_empty_grid_cost_is_octile_distance() -> None:
    cost = np.zeros((50, 80), np.float32)
    path, c, _ = astar.search(cost, (3, 4), (40, 70))
    assert c == pytest.approx(37 * SQRT2 + (66 - 37))
    assert len(path) == 67


def test_no_corner_cutting_between_diagonal_blocks() -> None:
    cost = np.zeros((3, 3), np.float32)
    cost[0, 1] = cost[1, 0] = np.inf  # the only way from (0,0) would be the diagonal
    path, c, _ = astar.search(cost, (0, 0), (2, 2))
    assert len(path) == 0 and math.isinf(c)


def test_cost_band_pushes_the_path_away() -> None:
    cost = np.zeros((21, 21), np.float32)
    cost[:, 10] = 5.0
    cost[15:, 10] = 0.0  # cheap gap at the bottom
    path, _, _ = astar.search(cost, (10, 2), (10, 18))
    crossing = path[path[:, 1] == 10]
    assert np.all(crossing[:, 0] >= 15)


def test_segment_cost_and_shortcut() -> None:
    cost = np.zeros((30, 30), np.float32)
    cost[5:25, 15] = np.inf
    path, c, _ = astar.search(cost, (15, 2), (15, 28))
    short = astar.shortcut(cost, path)
    assert tuple(short[0]) == (15, 2) and tuple(short[-1]) == (15, 28)
    assert 2 < len(short) < len(path)
    seg = [
        astar.segment_cost(cost, tuple(a), tuple(b))
        for a, b in zip(short[:-1], short[1:], strict=True)
    ]
    assert all(math.isfinite(s) for s in seg)
    assert sum(seg) <= c + 1e-9
    assert math.isinf(astar.segment_cost(cost, (15, 2), (15, 28)))
    # a segment passing exactly through a corner between two blocked cells is blocked
    corner = np.zeros((4, 4), np.float32)
    corner[1, 2] = corner[2, 1] = np.inf
    assert math.isinf(astar.segment_cost(corner, (0, 0), (3, 3)))
    assert astar.segment_cost(np.zeros((4, 4), np.float32), (0, 0), (3, 3)) == pytest.approx(
        3 * SQRT2
    )


def room_grid() -> OccupancyGrid:
    data = np.zeros((40, 60), np.int8)
    data[:, 30] = 100
    data[30:34, 30] = 0  # a door
    return OccupancyGrid(data, 0.05, Pose2D(-1.0, -1.0, 0.0))


def test_plan_snaps_an_end_inside_a_wall_and_says_so() -> None:
    cm = build(room_grid(), CostmapConfig(robot_radius_m=0.05, inflation_radius_m=0.0))
    res = astar.plan(cm, (-0.5, -0.5), (0.525, -0.5))  # goal on the wall column
    assert not res.start.snapped and res.goal.snapped
    assert res.goal.distance_m <= 0.15
    assert res.goal.point[0] < 0.5 and res.length_m < 1.0  # nearest side, not via the door
    xy = res.path
    assert np.allclose(xy[0], res.start.point) and np.allclose(xy[-1], res.goal.point)


def test_plan_refuses_outside_and_unreachable() -> None:
    cm = build(room_grid(), CostmapConfig(robot_radius_m=0.05, inflation_radius_m=0.0))
    with pytest.raises(CollabslamError, match="start .* outside the map"):
        astar.plan(cm, (-5.0, 0.0), (0.0, 0.0))
    wide = build(room_grid(), CostmapConfig(robot_radius_m=0.15, inflation_radius_m=0.0))
    with pytest.raises(NoPathError, match="no path"):  # door 0.2 m wide, robot 0.3 m
        astar.plan(wide, (-0.5, 0.0), (1.0, 0.0))
    solid = OccupancyGrid(np.full((10, 10), 100, np.int8), 0.1)
    with pytest.raises(CollabslamError, match="no free cells"):
        astar.plan(build(solid), (0.5, 0.5), (0.2, 0.2))
    unknown = OccupancyGrid(np.full((10, 10), -1, np.int8), 0.1)
    with pytest.raises(CollabslamError, match="no free cells .*unknown cells block"):
        astar.plan(build(unknown), (0.5, 0.5), (0.2, 0.2))
    tiny = np.full((10, 10), 100, np.int8)
    tiny[4:6, 4:6] = 0  # free, but too small for the robot
    with pytest.raises(CollabslamError, match="no cell where the robot fits"):
        astar.plan(build(OccupancyGrid(tiny, 0.1)), (0.5, 0.5), (0.2, 0.2))


@pytest.mark.skipif(not SHARED.exists(), reason="../shared/maps is not present")
def test_real_map_path_keeps_body_free_and_is_near_shortest() -> None:
    from collabslam.io import mapio

    grid = mapio.read(SHARED / "seed_meeting.yaml")
    cm0 = build(grid, CostmapConfig(inflation_radius_m=0.0))
    start, goal = (1.0, 18.9), (19.9, 1.3)  # far ends of the building
    for cm in (cm0, build(grid)):
        for smooth in (False, True):
            res = astar.plan(cm, start, goal, smooth=smooth)
            dense = []
            for a, b in zip(res.cells[:-1], res.cells[1:], strict=True):
                n = int(np.abs(b - a).max()) * 4 + 1
                dense.append(np.rint(np.linspace(a, b, n)).astype(int))
            for r, c in np.unique(np.concatenate(dense), axis=0)[::7]:
                assert body_fits(grid, (int(r), int(c)), 0.225)
            assert np.all(cm.traversable[tuple(np.concatenate(dense).T)])
    best = astar.distance_field(cm0.cost, astar.snap(cm0, start).cell)
    shortest = best[astar.snap(cm0, goal).cell] * grid.resolution
    res = astar.plan(cm0, start, goal)
    assert res.length_m <= 1.1 * shortest
    assert res.length_m == pytest.approx(shortest, rel=1e-6)


def test_distance_at_is_the_field_at_those_cells() -> None:
    rng = np.random.default_rng(4)
    cost = rng.random((40, 50)).astype(np.float32)
    cost[rng.random(cost.shape) < 0.25] = np.inf
    r0, c0 = np.argwhere(np.isfinite(cost))[0]
    start = (int(r0), int(c0))
    field = astar.distance_field(cost, start)
    rr, cc = rng.integers(0, 40, 300), rng.integers(0, 50, 300)
    np.testing.assert_array_equal(astar.distance_at(cost, start, rr, cc), field[rr, cc])
    assert np.isinf(astar.distance_at(cost, start, rr, cc)).any()  # blocked cells included


@pytest.mark.parametrize("seed", range(6))
def test_distance_at_stops_once_its_cells_are_settled_with_the_fields_values(seed: int) -> None:
    """The Dijkstra behind distance_at stops when its last target cell is settled: it
    expands fewer cells for near targets, and the values are the whole field's, for
    unreachable and blocked targets, repeated targets, a blocked start and the start."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(5, 60)), int(rng.integers(5, 60))
    cost = rng.choice([0.0, 0.5, 2.0, np.inf], size=(h, w), p=[0.6, 0.15, 0.1, 0.15])
    cost = cost.astype(np.float32)
    start = (int(rng.integers(h)), int(rng.integers(w)))  # may be blocked
    field = astar.distance_field(cost, start)
    rr, cc = rng.integers(0, h, 40), rng.integers(0, w, 40)
    rr[:3], cc[:3] = start[0], start[1]
    rr[5], cc[5] = rr[6], cc[6]
    np.testing.assert_array_equal(astar.distance_at(cost, start, rr, cc), field[rr, cc])
    assert astar.distance_at(cost, start, rr[:0], cc[:0]).shape == (0,)


def test_distance_at_expands_only_up_to_its_farthest_target() -> None:
    cost = np.zeros((200, 200), np.float32)
    near = astar.distance_at(cost, (100, 100), np.array([100, 101]), np.array([101, 100]))
    assert near.tolist() == [1.0, 1.0]
    ws = astar.workspace(cost.shape)
    settled = int(np.count_nonzero(ws.stamp == ws.gen + 1))
    assert settled < 50  # the whole field would settle 40 000 cells
    astar.distance_field(cost, (100, 100))
    assert int(np.count_nonzero(ws.stamp == ws.gen + 1)) == 200 * 200
