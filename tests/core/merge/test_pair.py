"""Tests of collabslam.merge.pair.merge_pair: known answers, hints, thresholds, bad input."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, apply, compose
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.io.hints import Anchor
from collabslam.merge import evaluation as ev
from collabslam.merge import floorplans as fp
from collabslam.merge.evidence import evaluate_transform
from collabslam.merge.pair import merge_pair
from collabslam.merge.prepare import working_resolution
from collabslam.merge.types import HypothesisSource, SearchConfig, Thresholds
from tests.helpers.maps import OFFICE, pair, partial_view

SHARED = Path("../shared/maps")


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def assert_close(b: OccupancyGrid, found: Pose2D, true: Pose2D, cells: float = 1.5) -> None:
    err = ev.rms_error(b, found, true)
    assert err <= cells, f"RMS error {err:.2f} cells: found {found}, true {true}"
    dtheta = math.remainder(found.theta - true.theta, 2 * math.pi)
    assert abs(math.degrees(dtheta)) <= 1.0


@pytest.mark.parametrize("theta_deg", [30.0, -100.0, 178.0])
def test_recovers_rotation_and_shift(world: OccupancyGrid, theta_deg: float) -> None:
    a, b, true = pair(world, theta_deg)
    r = merge_pair(a, b)
    assert r.confident, r.reasons
    assert_close(b, r.transform, true)
    assert r.acceptance > 0.95 and r.hypotheses[0].transform == r.transform


def test_different_resolutions(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 60.0, res_b=0.1)
    r = merge_pair(a, b)
    assert r.confident, r.reasons
    assert_close(b, r.transform, true, cells=1.0)  # in cells of b (0.1 m)


def test_merge_with_itself_is_identity(world: OccupancyGrid) -> None:
    r = merge_pair(world, world)
    assert r.confident and r.acceptance == pytest.approx(1.0)
    assert_close(world, r.transform, Pose2D(), cells=0.75)


def test_reports_the_fitted_transform(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 40.0)
    r = merge_pair(a, b)
    assert r.confident
    assert ev.rms_error(b, r.transform, true) < 0.3  # the search alone: 0.64 cells
    assert r.hypotheses[0].transform == r.transform


def test_hint_and_anchor_candidates_are_scored(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 45.0)
    near = compose(true, Pose2D(0.2, -0.15, math.radians(1.5)))
    r = merge_pair(a, b, hints=[near])
    hint = [h for h in r.hypotheses if h.source is HypothesisSource.HINT]
    assert hint, "the hint candidate must be among the hypotheses"
    assert_close(b, hint[0].transform, true)
    p_b = (14.0, 3.0)  # a point of B's frame, and where it is in A's
    p_a = tuple(apply(true, np.array([p_b]))[0])
    r = merge_pair(a, b, anchors=[Anchor((p_a[0], p_a[1]), p_b)])
    anchored = [h for h in r.hypotheses if h.source is HypothesisSource.ANCHOR]
    assert anchored
    assert_close(b, r.transform, true)


def test_thresholds_given_are_the_thresholds_used(world: OccupancyGrid) -> None:
    # the override hazard: a caller's Thresholds must not be replaced by keyword defaults
    a, b, _ = pair(world, 30.0)
    default = merge_pair(a, b)
    assert default.confident
    strict = Thresholds(min_acceptance=0.9999, min_overlap=10**7)
    r = merge_pair(a, b, thresholds=strict)
    assert not r.confident
    assert any("< 10000000 cells" in x for x in r.reasons)
    assert any("< 1.000" in x and x.startswith("acceptance") for x in r.reasons)
    lenient = replace(strict, min_acceptance=0.5, min_overlap=100)
    again = merge_pair(a, b, thresholds=lenient)
    assert again.confident and again.transform == default.transform


def test_coarse_working_resolution_for_huge_maps(world: OccupancyGrid) -> None:
    a, b, true = pair(world, -30.0)
    assert working_resolution(a, b, max_cells=20_000) > 0.1
    r = merge_pair(a, b, search=SearchConfig(work_max_cells=20_000))
    assert_close(b, r.transform, true, cells=4.0)


def test_huge_mostly_unknown_map_costs_only_its_known_area(world: OccupancyGrid) -> None:
    big = np.full((10_000, 10_000), -1, np.int8)
    big[5000 : 5000 + world.height, 3000 : 3000 + world.width] = world.data
    g = OccupancyGrid(big, 0.05, Pose2D(-150.0, -250.0, 0.0))
    assert working_resolution(g, world, max_cells=SearchConfig().work_max_cells) == 0.05
    r = merge_pair(world, g)
    # cell (5000 + r, 3000 + c) of g is cell (r, c) of the world
    shift = Pose2D(-0.5 - (-150.0 + 3000 * 0.05), -0.5 - (-250.0 + 5000 * 0.05), 0.0)
    assert_close(g, r.transform, shift, cells=0.75)


def test_disjoint_parts_are_not_confident(world: OccupancyGrid) -> None:
    a = partial_view(world, Pose2D(), (-1.0, 7.0), 0.05)
    b = partial_view(world, Pose2D(1.0, 2.0, 1.0), (13.0, 21.0), 0.05)
    r = merge_pair(a, b)
    assert not r.confident and r.reasons


def test_maps_without_walls_or_knowledge_are_errors(world: OccupancyGrid) -> None:
    unknown = world.with_data(np.full(world.shape, -1, np.int8))
    free = world.with_data(np.zeros(world.shape, np.int8))
    with pytest.raises(MergeError, match="every cell is unknown"):
        merge_pair(world, unknown)
    with pytest.raises(MergeError, match=r"free\.yaml: the map has no occupied cells"):
        merge_pair(free, world, labels=("free.yaml", "b.yaml"))


@pytest.mark.parametrize(
    ("key", "value"), [("hypotheses", 0), ("epsilon_deg", 90.0), ("theta_res_deg", 20.0)]
)
def test_bad_search_options_are_errors(key: str, value: float) -> None:
    with pytest.raises(MergeError, match=key.split("_")[0]):
        SearchConfig(**{key: value})  # type: ignore[arg-type]


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/maps is not available")
def test_real_warehouse_pair_merges_confidently() -> None:
    a = mapio.read(SHARED / "aws_warehouse_005.yaml")
    b = mapio.read(SHARED / "aws_warehouse_005_rotated.yaml")
    r = merge_pair(a, b)
    assert r.confident, r.reasons
    assert math.degrees(r.transform.theta) == pytest.approx(87.4, abs=1.0)
    assert r.wall_agreement > 0.9 and r.acceptance > 0.98
    # a pose 3 cells off scores clearly worse than the answer
    off = evaluate_transform(a, b, compose(r.transform, Pose2D(0.15, 0.0, 0.0)))
    assert off.score < r.score - 0.2


def _plan_world(style: str, seed: int, folder: Path) -> OccupancyGrid:
    """A floor plan of bench/merge_wide.py's plans family (same seeds), written in its
    storage form and read back."""
    st = fp.Style(style)
    name = f"{style}_{seed}"
    plan = fp.make_plan(
        st, np.random.default_rng([2024, seed, list(fp.Style).index(st)]), name=name
    )
    img, meta = fp.render(plan, np.random.default_rng([2025, seed]))
    ext = "pgm" if plan.storage is fp.Storage.PGM else "png"
    cv2.imwrite(str(folder / f"{name}.{ext}"), img[..., ::-1] if img.ndim == 3 else img)
    meta["image"] = f"{name}.{ext}"
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(meta))
    return mapio.read(folder / f"{name}.yaml")


def test_second_search_finds_a_weak_coarse_peak(tmp_path: Path) -> None:
    # An open floor of round pillars at 31 % overlap (the tuning part of the widened
    # evaluation): the strongest coarse peaks lay all of B over A (thousands of pillar
    # walls matched, a third of them in A's clear free space, score < 0); the truth is the
    # 39th wall peak of its rotation. The second, wider search finds it, confidently.
    world = _plan_world("pillars", 1, tmp_path)
    case = ev.make_window_pair(
        world, overlap=0.3, rng=ev.case_rng(0, "plans/pillars_1/window", 0.3, 0), name="p"
    )
    once = merge_pair(case.a, case.b, search=SearchConfig(retry_peaks=0))
    assert ev.rms_error(case.b, once.transform, case.transform) > 50 and once.score < 0.1
    assert not once.confident
    twice = merge_pair(case.a, case.b)
    assert_close(case.b, twice.transform, case.transform)
    assert twice.confident and twice.score >= 0.1
    # the second search evaluated retry_candidates more hypotheses
    cfg = SearchConfig()
    assert len(twice.hypotheses) > cfg.hypotheses + cfg.extra_candidates


def test_second_search_tries_turned_rotations(tmp_path: Path) -> None:
    # A corridor-loop plan's LIDAR path pair at 30 % overlap (the tuning part of the
    # widened evaluation, round 8): the truth's rotation is 1.45 degrees from its spectrum
    # peak, so its coarse peak is 27 cells off at the peak's rotation and the pattern
    # search never reaches it; at the peak turned by 1 degree the second search finds it.
    world = _plan_world("loop", 0, tmp_path)
    rng = ev.case_rng(0, "plans/loop_0/path", 0.3, 0)
    case = ev.make_pair(world, overlap=0.3, rng=rng, name="loop_0")
    plain = merge_pair(case.a, case.b, search=SearchConfig(retry_epsilon_deg=0.0))
    assert ev.rms_error(case.b, plain.transform, case.transform) > 50
    turned = merge_pair(case.a, case.b)
    assert_close(case.b, turned.transform, case.transform)
    assert not plain.confident and not turned.confident  # a rival agrees as well (lead 0)
    cfg = SearchConfig()
    assert len(turned.hypotheses) > len(plain.hypotheses)
    assert len(turned.hypotheses) <= len(plain.hypotheses) + cfg.retry_turned


def test_second_search_only_when_not_confident(world: OccupancyGrid) -> None:
    # a confident first answer is kept as it is: the result equals the search without
    # the second pass (same transform, same hypotheses)
    a, b, true = pair(world, 40.0)
    default = merge_pair(a, b)
    assert default.confident
    assert_close(b, default.transform, true)
    off = merge_pair(a, b, search=SearchConfig(retry_peaks=0))
    assert default.transform == off.transform
    assert [h.to_json() for h in default.hypotheses] == [h.to_json() for h in off.hypotheses]


def test_a_narrow_lead_is_checked_against_polished_rivals() -> None:
    """A `stage_simple_rooms` window pair at 31 % overlap (the widened set's tuning part,
    seed 0): a wrong alignment 323 cells off, polished, led the truth left 2.6 cells off by
    0.062 in omega x walls and was confident. With the close rivals polished too, the truth
    is as good and the answer is declined."""
    path = SHARED / "stage_simple_rooms.yaml"
    if not path.exists():
        pytest.skip(f"{path} not present (the real maps live in ../shared)")
    world = mapio.read(path)
    rng = ev.case_rng(0, "public/stage_simple_rooms/window", 0.3, 0)
    case = ev.make_window_pair(world, overlap=0.3, rng=rng, name="stage_simple_rooms")
    unchecked = merge_pair(case.a, case.b, search=replace(SearchConfig(), rival_polish_lead=0.0))
    assert unchecked.confident  # the failure this guards against
    assert ev.rms_error(case.b, unchecked.transform, case.transform) > 100
    r = merge_pair(case.a, case.b)
    assert not r.confident
    assert r.quality_margin < 0.02
    assert any("omega x walls lead" in x for x in r.reasons)
