from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.nav import astar
from collabslam.nav.costmap import Costmap, CostmapConfig, build
from collabslam.nav.frontier import (
    Blacklist,
    FrontierConfig,
    find_unexplored,
    frontier_cells,
    near_regions,
    regions,
    still_useful,
)

RES = 0.05


def corridor_world() -> OccupancyGrid:
    """A 4 x 2 m known room; unknown beyond two openings: a long one at the right end
    (1.5 m) and a short one at the left end (0.6 m)."""
    data = np.full((60, 140), -1, np.int8)
    data[10:50, 10:130] = 0
    data[9, 10:130] = data[50, 10:130] = 100
    data[9:51, 9] = data[9:51, 130] = 100
    data[15:45, 130] = 0  # 1.5 m opening on the right
    data[24:36, 9] = 0  # 0.6 m opening on the left
    return OccupancyGrid(data, RES, Pose2D())


def test_frontier_cells_are_free_with_unknown_neighbour() -> None:
    g = corridor_world()
    f = frontier_cells(g)
    assert f[20, 130] and f[30, 9]
    assert not f[30, 60] and not f[9, 60]  # interior free, wall
    assert f.sum() == 30 + 12


def test_near_small_frontier_loses_to_large_when_close_and_wins_when_far() -> None:
    g = corridor_world()
    cm = build(g, CostmapConfig(inflation_radius_m=0.0))
    near = FrontierConfig(min_size_m=0.3, min_travel_m=0.0)
    near_left = find_unexplored(g, Pose2D(1.0, 1.5), costmap=cm, config=near)
    assert len(near_left) == 2
    best = near_left[0]
    assert best.centroid[0] == pytest.approx(0.475, abs=0.03)  # small one, next to the robot
    assert best.size_m == pytest.approx(0.6)
    assert best.utility > near_left[1].utility
    # size matters: weighting size heavily picks the long opening from the same place
    heavy = find_unexplored(
        g,
        Pose2D(1.0, 1.5),
        costmap=cm,
        config=FrontierConfig(size_weight=10.0, min_size_m=0.3, min_travel_m=0.0),
    )
    assert heavy[0].size_m == pytest.approx(1.5)
    # goals are where the robot fits and lie near their frontier
    for f in near_left:
        assert cm.traversable[f.goal_cell]
        assert abs(f.goal[0] - f.centroid[0]) < 0.225 + 0.35 + 0.1


def test_min_travel_skips_goals_next_to_the_robot() -> None:
    g = corridor_world()
    cm = build(g, CostmapConfig(inflation_radius_m=0.0))
    found = find_unexplored(g, Pose2D(1.0, 1.5), costmap=cm)  # default min_travel_m 1.0
    assert [f.size_m for f in found] == [pytest.approx(1.5)]
    assert all(f.travel_m >= 1.0 for f in found)


def test_min_size_drops_small_regions_and_blacklist_skips_goals() -> None:
    g = corridor_world()
    cm = build(g, CostmapConfig(inflation_radius_m=0.0))
    near = FrontierConfig(min_size_m=0.3, min_travel_m=0.0)
    big_only = find_unexplored(
        g, Pose2D(1.0, 1.5), costmap=cm, config=FrontierConfig(min_size_m=1.0, min_travel_m=0.0)
    )
    assert [f.size_m for f in big_only] == [pytest.approx(1.5)]
    bl = Blacklist()
    first = find_unexplored(g, Pose2D(1.0, 1.5), costmap=cm, config=near)[0]
    bl.add(first.goal, t=10.0)
    after = find_unexplored(g, Pose2D(1.0, 1.5), costmap=cm, blacklist=bl, config=near)
    assert all(math.dist(f.goal, first.goal) > 0.5 for f in after)
    bl.expire(t=100.0, ttl=60.0)
    assert len(bl) == 0
    again = find_unexplored(g, Pose2D(1.0, 1.5), costmap=cm, blacklist=bl, config=near)
    assert again[0].goal == first.goal


def test_still_useful_while_a_frontier_is_in_reach() -> None:
    g = corridor_world()
    cm = build(g, CostmapConfig(inflation_radius_m=0.0))
    goal = find_unexplored(g, Pose2D(1.0, 1.5), costmap=cm)[0].goal
    assert still_useful(g, cm, goal)
    data = g.data.copy()
    data[data == -1] = 100  # everything beyond is now known (walls): nothing left to see
    assert not still_useful(g.with_data(data), cm, goal)
    assert not still_useful(g, cm, (3.0, 1.5))  # the middle of the room sees no frontier


def test_unreachable_and_explored_maps_have_no_frontier() -> None:
    g = corridor_world()
    data = g.data.copy()
    data[10:50, 100] = 100  # wall the right opening off
    data[24:36, 9] = 100
    walled = g.with_data(data)
    found = find_unexplored(walled, Pose2D(1.0, 1.5))
    assert found == ()
    closed = np.zeros((40, 40), np.int8)
    closed[0, :] = closed[-1, :] = closed[:, 0] = closed[:, -1] = 100
    assert find_unexplored(OccupancyGrid(closed, RES), Pose2D(1.0, 1.0)) == ()


def test_pose_outside_the_map_is_refused() -> None:
    with pytest.raises(CollabslamError, match="robot pose"):
        find_unexplored(corridor_world(), Pose2D(-3.0, 1.0))


def _reference_frontiers(
    grid: OccupancyGrid, pose: Pose2D, cm: Costmap, blacklist: Blacklist | None
) -> list[tuple[tuple[int, int], int, float, tuple[float, float]]]:
    """find_unexplored written on whole-grid label arrays (the code before it worked on the
    frontier and approach cells only): (goal cell, cells, travel, centroid) best first."""
    cfg = FrontierConfig()
    start = astar.snap(cm, (pose.x, pose.y), max_snap_m=cfg.max_snap_m)
    front = frontier_cells(grid)
    n, comp_mat = cv2.connectedComponents(front.astype(np.uint8), connectivity=8)
    comp = np.asarray(comp_mat, np.int64)
    sizes = np.bincount(comp.ravel(), minlength=n)
    keep = sizes * grid.resolution >= cfg.min_size_m
    keep[0] = False
    kept = front & keep[comp]
    dist, lab_mat = cv2.distanceTransformWithLabels(
        (~kept).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL
    )
    lab = np.asarray(lab_mat, np.int64)
    lut = np.zeros(int(lab.max()) + 1, np.int64)
    lut[lab[kept]] = comp[kept]
    region = lut[lab]
    travel = astar.distance_field(cm.cost, start.cell) * grid.resolution
    reach = (cm.config.robot_radius_m + cfg.approach_m) / grid.resolution
    approach = (dist <= reach) & np.isfinite(travel) & (travel >= cfg.min_travel_m)
    if blacklist is not None:
        approach &= ~blacklist.mask(grid, cfg.blacklist_radius_m)
    out = []
    for rid in np.unique(region[approach]).tolist():
        rr, cc = np.nonzero(approach & (region == rid))
        k = int(np.lexsort((rr * grid.width + cc, travel[rr, cc]))[0])
        fr, fc = np.nonzero(kept & (comp == rid))
        centroid = grid.cell_to_world(np.array([[fr.mean(), fc.mean()]]))[0]
        goal = (int(rr[k]), int(cc[k]))
        utility = sizes[rid] * grid.resolution - float(travel[goal])
        out.append((utility, goal, int(sizes[rid]), float(travel[goal]), tuple(centroid)))
    out.sort(key=lambda f: -f[0])
    return [f[1:] for f in out]


def _seen_rooms(
    rng: np.random.Generator, shape: tuple[int, int], rooms: int, origin: Pose2D
) -> OccupancyGrid:
    """An unknown grid with ``rooms`` random free rectangles and 1 % random wall cells."""
    h, w = shape
    data = np.full(shape, -1, np.int8)
    for _ in range(rooms):
        r, c = rng.integers(5, h - 20), rng.integers(5, w - 20)
        data[r : r + rng.integers(8, 20), c : c + rng.integers(8, 25)] = 0
    data[rng.random(data.shape) < 0.01] = 100
    return OccupancyGrid(data, 0.05, origin)


def _starts_and_blacklists(
    rng: np.random.Generator, grid: OccupancyGrid, cm: Costmap, starts: int, banned: int
) -> list[tuple[Pose2D, Blacklist]]:
    """Random robot poses on traversable cells, each with a blacklist of ``banned`` random
    traversable places."""
    free = np.argwhere(cm.traversable)
    out = []
    for k in rng.choice(len(free), starts):
        x, y = grid.cell_to_world(free[k : k + 1])[0]
        bl = Blacklist(
            [tuple(grid.cell_to_world(free[j : j + 1])[0]) for j in rng.choice(len(free), banned)]
        )
        out.append((Pose2D(float(x), float(y), 0.0), bl))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_find_unexplored_matches_the_whole_grid_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = _seen_rooms(rng, (90, 120), 12, Pose2D())
    cm = build(grid, CostmapConfig(robot_radius_m=0.15))
    for pose, bl in _starts_and_blacklists(rng, grid, cm, 4, 2):
        for blacklist in (None, bl):
            ours = find_unexplored(grid, pose, costmap=cm, blacklist=blacklist)
            ref = _reference_frontiers(grid, pose, cm, blacklist)
            assert len(ours) == len(ref) > 0
            for f, (goal, cells, travel, centroid) in zip(ours, ref, strict=True):
                assert f.goal_cell == goal and f.cells == cells
                assert f.travel_m == pytest.approx(travel, abs=1e-12)
                assert f.centroid == pytest.approx(centroid, abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_shared_regions_give_every_robot_the_same_frontiers(seed: int) -> None:
    """A team finds the frontier regions of a map version once (:func:`regions`) and each
    teammate adds its own travel costs: the same frontiers, goals and utilities as each
    robot's own full search, with and without a blacklist."""
    rng = np.random.default_rng(10 + seed)
    grid = _seen_rooms(rng, (80, 110), 10, Pose2D(0.3, -0.2, 0.0))
    cm = build(grid, CostmapConfig(robot_radius_m=0.15))
    shared = regions(grid, cm)
    found_any = False
    for pose, bl in _starts_and_blacklists(rng, grid, cm, 5, 3):
        for blacklist in (None, bl):
            own = find_unexplored(grid, pose, costmap=cm, blacklist=blacklist)
            team = find_unexplored(grid, pose, costmap=cm, blacklist=blacklist, shared=shared)
            assert team == own
            found_any = found_any or bool(own)
    assert found_any
    explored = grid.with_data(np.where(grid.data < 0, 100, grid.data).astype(np.int8))
    assert regions(explored, build(explored, CostmapConfig(robot_radius_m=0.15))).rr.size == 0


@pytest.mark.parametrize("seed", range(30))
def test_near_regions_on_a_window_equal_the_whole_grid_transform(seed: int) -> None:
    """The windowed distance transform gives the whole grid's near cells and regions."""
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(20, 160, size=2))
    kept = np.zeros((h, w), bool)
    for _ in range(int(rng.integers(1, 6))):  # a few frontier blobs, some on the edges
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        kept[r : r + int(rng.integers(1, 12)), c : c + int(rng.integers(1, 3))] = True
    kept &= rng.random((h, w)) < 0.8
    if not kept.any():
        kept[0, 0] = True
    n, comp_mat = cv2.connectedComponents(kept.astype(np.uint8), connectivity=8)
    fr, fc = np.nonzero(kept)
    fcomp = np.asarray(comp_mat, np.int64)[fr, fc]
    reach = float(rng.uniform(0.5, 20.0))
    dist, lab_mat = cv2.distanceTransformWithLabels(
        (~kept).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_5, labelType=cv2.DIST_LABEL_PIXEL
    )
    lab = np.asarray(lab_mat, np.int64)
    lut = np.zeros(int(lab.max()) + 1, np.int64)
    lut[lab[fr, fc]] = fcomp
    want_r, want_c = np.nonzero(dist <= reach)
    rr, cc, reg = near_regions((h, w), fr, fc, fcomp, reach)
    assert np.array_equal(rr, want_r) and np.array_equal(cc, want_c)
    assert np.array_equal(reg, lut[lab[want_r, want_c]])
    assert n > 1 and rr.size >= fr.size
