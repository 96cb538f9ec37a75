"""Tests of collabslam.merge.pair and .hough: known answers, properties, bad input."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import MergeError
from collabslam.geometry import Pose2D, apply, compose
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.io.hints import Anchor
from collabslam.merge import hough
from collabslam.merge import pair as merge
from tests.helpers.maps import OFFICE, pair, partial_view

SHARED = Path("../shared/maps")


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def assert_close(b: OccupancyGrid, found: Pose2D, true: Pose2D, cells: float = 1.5) -> None:
    err = merge.rms_displacement(b, found, true) / b.resolution
    assert err <= cells, f"RMS error {err:.2f} cells: found {found}, true {true}"
    dtheta = math.remainder(found.theta - true.theta, 2 * math.pi)
    assert abs(math.degrees(dtheta)) <= 1.0


# -- Hough spectrum -------------------------------------------------------------------------
def test_spectrum_kernel_matches_reference() -> None:
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 80, (300, 2))
    angles = hough.spectrum_angles(math.radians(2.0))
    np.testing.assert_allclose(
        hough.hough_spectrum(pts, angles), hough.hough_spectrum_reference(pts, angles), rtol=1e-12
    )


def test_spectrum_of_a_line_peaks_at_its_normal() -> None:
    s = np.linspace(0, 100, 400)
    normal = math.radians(120.0)
    direction = normal + math.pi / 2
    pts = np.stack([5 + s * math.cos(direction), 7 + s * math.sin(direction)], axis=1)
    angles = hough.spectrum_angles(math.radians(1.0))
    hs = hough.hough_spectrum(pts, angles)
    assert math.degrees(angles[int(np.argmax(hs))]) == pytest.approx(120.0, abs=1.0)


def test_correlation_recovers_rotation_and_peaks_are_local_maxima() -> None:
    rng = np.random.default_rng(1)
    angles = hough.spectrum_angles(math.radians(1.0))
    # three walls at different angles, rotated by 37 degrees
    pts = []
    for ang, off in ((0.3, 0.0), (1.4, 20.0), (2.2, -10.0)):
        s = rng.uniform(0, 60, 200)
        pts.append(np.stack([off + s * math.cos(ang), s * math.sin(ang)], axis=1))
    p = np.concatenate(pts)
    psi = math.radians(37.0)
    c, si = math.cos(psi), math.sin(psi)
    q = p @ np.array([[c, si], [-si, c]]) + 13.0
    cc = hough.spectrum_correlation(
        hough.hough_spectrum(q, angles), hough.hough_spectrum(p, angles)
    )
    peaks = hough.rotation_peaks(cc, angles, 5)
    assert math.degrees(peaks[0]) == pytest.approx(37.0, abs=0.6)
    bins = np.round(peaks / (math.pi / angles.size)).astype(int)
    # no two hypotheses are neighbouring bins of one peak
    assert np.all(np.abs(np.diff(np.sort(bins))) > 1)


# -- kernels against references ----------------------------------------------------------------
def test_score_kernel_matches_reference(world: OccupancyGrid) -> None:
    prep = merge.prepare(world, world.resolution)
    lut = merge._refine_lut(prep)
    pts = prep.walls[::7]
    poses = np.array([[0.1, 40.0, 30.0], [-0.4, 200.0, 150.0], [2.0, -10.0, 5.0]])
    fast = merge._Lut.of(lut, pts, prep.centre).score(poses[:, 0], poses[:, 1], poses[:, 2])
    slow = merge.score_poses_reference(lut, pts, prep.centre, poses)
    np.testing.assert_allclose(fast, slow, rtol=1e-5)


def test_cross_counts_kernel_matches_reference(world: OccupancyGrid) -> None:
    a, b, _ = pair(world, 25.0)
    pa, pb = merge.prepare(a, 0.05), merge.prepare(b, 0.05)
    pts, cls, _ = merge._omega_points(pb)
    m = Pose2D(30.0, -12.0, 0.3)
    fast = merge._cross_counts(
        pa.cls,
        pa.dt,
        pts[:, 0],
        pts[:, 1],
        cls,
        math.cos(m.theta),
        math.sin(m.theta),
        m.x,
        m.y,
        merge.MATCH_DIST,
        merge.CLEAR_DIST,
    )
    np.testing.assert_array_equal(fast, merge.cross_counts_reference(pa.cls, pa.dt, pts, cls, m))


# -- known answers ------------------------------------------------------------------------------
@pytest.mark.parametrize("theta_deg", [30.0, -100.0, 178.0])
def test_recovers_rotation_and_shift(world: OccupancyGrid, theta_deg: float) -> None:
    a, b, true = pair(world, theta_deg)
    r = merge.merge_pair(a, b)
    assert r.confident, r.reasons
    assert_close(b, r.transform, true)
    assert r.acceptance > 0.95 and r.hypotheses[0].transform == r.transform


def test_different_resolutions(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 60.0, res_b=0.1)
    r = merge.merge_pair(a, b)
    assert r.confident, r.reasons
    assert_close(b, r.transform, true, cells=1.0)  # in cells of b (0.1 m)


def test_merge_with_itself_is_identity(world: OccupancyGrid) -> None:
    r = merge.merge_pair(world, world)
    assert r.confident and r.acceptance == pytest.approx(1.0)
    assert_close(world, r.transform, Pose2D(), cells=0.75)


def test_evaluate_transform_prefers_truth(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 30.0)
    good = merge.evaluate_transform(a, b, true)
    bad = merge.evaluate_transform(a, b, compose(true, Pose2D(1.0, 0.0, 0.0)))
    assert good.acceptance > 0.95 and good.wall_agreement > 0.9
    assert good.score > bad.score and bad.contradiction > good.contradiction


def test_hint_and_anchor_candidates_are_scored(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 45.0)
    near = compose(true, Pose2D(0.2, -0.15, math.radians(1.5)))
    r = merge.merge_pair(a, b, hints=[near])
    hint = [h for h in r.hypotheses if h.source is merge.HypothesisSource.HINT]
    assert hint, "the hint candidate must be among the hypotheses"
    assert_close(b, hint[0].transform, true)
    p_b = (14.0, 3.0)  # a point of B's frame, and where it is in A's
    p_a = tuple(apply(true, np.array([p_b]))[0])
    r = merge.merge_pair(a, b, anchors=[Anchor((p_a[0], p_a[1]), p_b)])
    anchored = [h for h in r.hypotheses if h.source is merge.HypothesisSource.ANCHOR]
    assert anchored
    assert_close(b, r.transform, true)


def test_coarse_working_resolution_for_huge_maps(
    world: OccupancyGrid, monkeypatch: pytest.MonkeyPatch
) -> None:
    a, b, true = pair(world, -30.0)
    monkeypatch.setattr(merge, "WORK_MAX_CELLS", 20_000)
    assert merge.working_resolution(a, b, max_cells=20_000) > 0.1
    r = merge.merge_pair(a, b)
    assert_close(b, r.transform, true, cells=4.0)


def test_huge_mostly_unknown_map_costs_only_its_known_area(world: OccupancyGrid) -> None:
    big = np.full((10_000, 10_000), -1, np.int8)
    big[5000 : 5000 + world.height, 3000 : 3000 + world.width] = world.data
    g = OccupancyGrid(big, 0.05, Pose2D(-150.0, -250.0, 0.0))
    assert merge.working_resolution(g, world) == 0.05
    r = merge.merge_pair(world, g)
    # cell (5000 + r, 3000 + c) of g is cell (r, c) of the world
    shift = Pose2D(-0.5 - (-150.0 + 3000 * 0.05), -0.5 - (-250.0 + 5000 * 0.05), 0.0)
    assert_close(g, r.transform, shift, cells=0.75)


# -- not confident / bad input ------------------------------------------------------------------
def test_disjoint_parts_are_not_confident(world: OccupancyGrid) -> None:
    a = partial_view(world, Pose2D(), (-1.0, 7.0), 0.05)
    b = partial_view(world, Pose2D(1.0, 2.0, 1.0), (13.0, 21.0), 0.05)
    r = merge.merge_pair(a, b)
    assert not r.confident and r.reasons


def test_maps_without_walls_or_knowledge_are_errors(world: OccupancyGrid) -> None:
    unknown = world.with_data(np.full(world.shape, -1, np.int8))
    free = world.with_data(np.zeros(world.shape, np.int8))
    with pytest.raises(MergeError, match="every cell is unknown"):
        merge.merge_pair(world, unknown)
    with pytest.raises(MergeError, match="no occupied cells"):
        merge.merge_pair(free, world, labels=("free.yaml", "b.yaml"))
    with pytest.raises(MergeError, match="hypotheses"):
        merge.merge_pair(world, world, hypotheses=0)


# -- n maps, fusion --------------------------------------------------------------------------
def test_three_maps_chain_into_the_first_frame(world: OccupancyGrid) -> None:
    a = partial_view(world, Pose2D(), (-1.0, 9.0), 0.05)
    f1, f2 = Pose2D(2.0, 1.0, 0.7), Pose2D(-3.0, 4.0, -2.0)
    b = partial_view(world, f1, (5.0, 15.0), 0.05)
    c = partial_view(world, f2, (11.0, 21.0), 0.05)
    r = merge.merge_maps([a, b, c], names=["a", "b", "c"])
    assert r.confident and r.grid is not None
    assert r.transforms[0] == Pose2D()
    assert_close(b, r.transforms[1] or Pose2D(), f1)
    assert_close(c, r.transforms[2] or Pose2D(), f2)
    # the fused map knows (nearly) everything the world knows
    known = np.count_nonzero(r.grid.data >= 0)
    assert known >= 0.97 * np.count_nonzero(world.data >= 0)
    doc = r.to_json()
    assert [t["name"] for t in doc["transforms"]] == ["a", "b", "c"]
    assert {"transform", "acceptance", "confident", "hypotheses", "time_s"} <= set(doc)


def test_fuse_known_beats_unknown_and_ties_go_to_occupied() -> None:
    d1 = np.array([[-1, 0, 100, 0]], np.int8)
    d2 = np.array([[0, -1, 0, 0]], np.int8)
    g1, g2 = OccupancyGrid(d1, 1.0), OccupancyGrid(d2, 1.0)
    fused = merge.fuse([g1, g2], [Pose2D(), Pose2D()])
    np.testing.assert_array_equal(fused.data, [[0, 0, 100, 0]])
    assert fused.origin == Pose2D()


def test_fuse_resamples_and_places_a_shifted_map() -> None:
    d = np.full((4, 4), -1, np.int8)
    d[1, 2] = 100
    a = OccupancyGrid(np.zeros((4, 4), np.int8), 1.0)
    b = OccupancyGrid(d, 1.0)
    fused = merge.fuse([a, b], [Pose2D(), Pose2D(2.0, 0.0, 0.0)])
    assert fused.shape == (4, 5)  # up to b's only known cell
    assert fused.data[1, 4] == 100 and np.count_nonzero(fused.data == 100) == 1


def test_overlay_is_a_png(world: OccupancyGrid) -> None:
    png = merge.overlay_png([world, world], [Pose2D(), Pose2D(0.5, 0.0, 0.0)])
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


# -- the real pair -------------------------------------------------------------------------
@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/maps is not available")
def test_real_warehouse_pair_merges_confidently() -> None:
    a = mapio.read(SHARED / "aws_warehouse_005.yaml")
    b = mapio.read(SHARED / "aws_warehouse_005_rotated.yaml")
    r = merge.merge_pair(a, b)
    assert r.confident, r.reasons
    assert math.degrees(r.transform.theta) == pytest.approx(87.4, abs=1.0)
    assert r.wall_agreement > 0.9 and r.acceptance > 0.98
    # a pose 3 cells off scores clearly worse than the answer
    off = merge.evaluate_transform(a, b, compose(r.transform, Pose2D(0.15, 0.0, 0.0)))
    assert off.score < r.score - 0.2


def test_inverse_score_and_pattern_search_match_references(world: OccupancyGrid) -> None:
    a, b, _ = pair(world, 25.0)
    pa, pb = merge.prepare(a, 0.05), merge.prepare(b, 0.05)
    lut_b = merge._refine_lut(pb)
    pts_a = pa.walls[::9]
    poses = np.array([[0.1, 40.0, 30.0], [-0.4, 200.0, 150.0], [2.0, -10.0, 5.0]])
    fast = merge._score_poses(
        lut_b,
        np.ascontiguousarray(pts_a[:, 0]),
        np.ascontiguousarray(pts_a[:, 1]),
        float(pb.centre[0]),
        float(pb.centre[1]),
        poses[:, 0],
        poses[:, 1],
        poses[:, 2],
        True,
    )
    slow = merge.score_poses_reference(lut_b, pts_a, pb.centre, poses, inverse=True)
    np.testing.assert_allclose(fast, slow, rtol=1e-5)
    lut = merge._Lut.of(merge._refine_lut(pa), pb.walls[::5], pb.centre, lut_b, pts_a)
    start = np.array([150.0, 120.0])
    got = merge._refine(lut, 0.4, start, step=4.0, dtheta=0.01)
    want = merge.refine_reference(lut, 0.4, start, step=4.0, dtheta=0.01)
    assert got[0] == pytest.approx(want[0]) and got[1] == pytest.approx(want[1])
    np.testing.assert_allclose(got[2], want[2])


def test_refinement_table_matches_reference(world: OccupancyGrid) -> None:
    prep = merge.prepare(world, world.resolution)
    np.testing.assert_array_equal(merge._refine_lut(prep), merge.refine_lut_reference(prep))


def test_rotation_sweep_undoes_a_one_degree_error(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 40.0)
    pa, pb = merge.prepare(a, 0.05), merge.prepare(b, 0.05)
    lut = merge._Lut.of(merge._refine_lut(pa), pb.walls, pb.centre, merge._refine_lut(pb), pa.walls)
    theta, t = merge._centre_form(merge.world_to_cells(true, pa, pb), pb.centre)
    omega_pts = merge._omega_points(pb)

    def quality(th: float, tt: np.ndarray) -> float:
        m = merge._cell_transform(th, tt, pb.centre)
        return merge.sweep_quality(merge.evaluate(pa, pb, m, omega_pts=omega_pts))

    off = theta + math.radians(1.3)
    start = merge._refit_translation(lut, off, t)
    assert quality(off, start) < quality(theta, t)
    th, tt = merge._rotation_sweep(lut, off, start, quality)
    assert abs(math.degrees(th - theta)) <= 0.25
    assert_close(b, merge.cells_to_world(merge._cell_transform(th, tt, pb.centre), pa, pb), true)


def _evidence(**kw: float) -> merge.Hypothesis:
    base: dict[str, float] = dict(
        acceptance=0.995,
        score=0.3,
        overlap=20_000,
        wall_agreement=0.98,
        contradiction=0.005,
        overlap_fraction=0.4,
    )
    base.update(kw)
    return merge.Hypothesis(transform=Pose2D(), **base)  # type: ignore[arg-type]


def test_confidence_tiers_trade_blur_for_leads() -> None:
    thr = merge.Thresholds()
    assert thr.reasons(_evidence(), 0.5, 0.1) == ()
    # blurred walls (a SLAM map): only with clear leads over every other alignment
    blurred = _evidence(acceptance=0.97, wall_agreement=0.87, contradiction=0.035)
    assert thr.reasons(blurred, 1.0, 0.3) == ()
    assert thr.reasons(blurred, 1.0, 0.03)  # a rival agrees almost as well
    assert thr.reasons(blurred, 0.2, 0.3)  # a rival scores almost as well
    assert thr.reasons(_evidence(contradiction=0.08), 1.0, 0.5)  # too much in either tier
    # crisp evidence needs only a small lead, but some
    assert thr.reasons(_evidence(), 0.5, 0.03) == ()
    assert thr.reasons(_evidence(), 0.5, 0.0)


def test_overlap_floor_is_relative_to_the_smaller_map_too() -> None:
    thr = merge.Thresholds()
    reasons = thr.reasons(_evidence(overlap=4100, overlap_fraction=0.03), 1.0, 0.5)
    assert len(reasons) == 1 and "of the smaller map" in reasons[0]
    assert thr.reasons(_evidence(overlap=4100, overlap_fraction=0.3), 1.0, 0.5) == ()


def test_a_clearly_better_agreeing_rival_overtakes_and_is_not_confident() -> None:
    # the wrong half-turn of a symmetric building: higher score (more overlap), but lower
    # omega x walls and more contradictions than the truth ranked second
    thr = merge.Thresholds()
    pts = np.array([[x, y] for x in range(0, 100, 10) for y in range(0, 100, 10)], float)
    half_turn = Pose2D(100.0, 100.0, math.pi)
    wrong = _evidence(score=0.45, wall_agreement=0.95, contradiction=0.03, overlap=24_000)
    truth = _evidence(score=0.18, wall_agreement=0.996, contradiction=0.0, overlap=8_000)
    ranked, cells = [wrong, truth], [Pose2D(), half_turn]
    merge._overtake_by_quality(ranked, cells, pts, thr)
    assert ranked[0] is truth and cells[0] == half_turn
    assert merge.score_margin(ranked, cells, pts) == 0.0
    assert thr.reasons(ranked[0], merge.score_margin(ranked, cells, pts), 0.05)
    # a rival whose overlap could not be confident, or that contradicts as much, does not
    for rival in (
        replace(truth, overlap=3_000),
        replace(truth, contradiction=0.03),
        replace(truth, wall_agreement=0.955),  # omega x walls lead below QUALITY_OVERTAKE
    ):
        ranked, cells = [wrong, rival], [Pose2D(), half_turn]
        merge._overtake_by_quality(ranked, cells, pts, thr)
        assert ranked[0] is wrong
    # nor does the same alignment (not clearly different)
    ranked, cells = [wrong, truth], [Pose2D(), Pose2D(0.5, 0.0, 0.0)]
    merge._overtake_by_quality(ranked, cells, pts, thr)
    assert ranked[0] is wrong


def test_a_tiny_overlap_never_outranks_one_that_could_be_confident() -> None:
    thr = merge.Thresholds()
    tiny = _evidence(score=0.08, overlap=150, overlap_fraction=0.004, acceptance=0.83)
    plausible = _evidence(score=0.06, overlap=12_000, overlap_fraction=0.3)
    also = _evidence(score=0.05, overlap=9_000, overlap_fraction=0.25)
    cells = [Pose2D(0.0, 0.0, 0.0), Pose2D(1.0, 0.0, 0.0), Pose2D(2.0, 0.0, 0.0)]
    ranked, ranked_cells = merge._rank([tiny, also, plausible], cells, thr)
    assert ranked == [plausible, also, tiny]
    assert ranked_cells == [cells[2], cells[1], cells[0]]
    # among ineligible ones, and among eligible ones, the score decides
    ranked, _ = merge._rank([tiny, replace(tiny, score=0.2)], cells[:2], thr)
    assert ranked[0].score == 0.2
