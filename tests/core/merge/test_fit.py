"""The final least-squares fit of a merge (collabslam.merge.fit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.geometry import Pose2D, compose
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio
from collabslam.merge import evaluation as ev
from collabslam.merge import fit as merge_fit
from collabslam.merge.frames import cell_transform, cells_to_world, centre_form, world_to_cells
from collabslam.merge.prepare import Prepared, prepare
from tests.helpers.maps import OFFICE, pair


@pytest.fixture(scope="module")
def world() -> OccupancyGrid:
    return mapio.read(OFFICE)


def sides(pa: Prepared, pb: Prepared) -> tuple[merge_fit.FitSide, merge_fit.FitSide]:
    return (
        merge_fit.FitSide.of(pa.dt, pa.cls, pa.walls),
        merge_fit.FitSide.of(pb.dt, pb.cls, pb.walls),
    )


@pytest.mark.parametrize("inverse", [False, True])
def test_normal_equations_kernel_matches_reference(world: OccupancyGrid, inverse: bool) -> None:
    a, b, true = pair(world, 35.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    fa, fb = sides(pa, pb)
    theta, t = centre_form(world_to_cells(true, pa, pb), pb.centre)
    theta += math.radians(0.7)
    t = t + np.array([0.8, -0.6])
    field, pts = (fb, fa) if inverse else (fa, fb)
    side = merge_fit.FitSide(field.dt, field.cls, pts.xs, pts.ys)
    hh, g, n, sse = merge_fit.normal_equations(side, theta, t, pb.centre, 2.0, inverse)
    rh, rg, rn, rsse = merge_fit.normal_equations_reference(side, theta, t, pb.centre, 2.0, inverse)
    assert n == rn and n > 100
    assert sse == pytest.approx(rsse, rel=1e-9)
    # the reference differentiates numerically: points on a cell border may pick the other
    # side's slope, so compare the sums loosely
    np.testing.assert_allclose(g, rg, rtol=0.05, atol=0.05 * n)
    np.testing.assert_allclose(hh, rh, rtol=0.05, atol=0.05 * np.abs(rh).max())


@pytest.mark.parametrize("theta_deg", [0.0, 40.0, -120.0])
def test_fit_undoes_a_degree_and_two_cells(world: OccupancyGrid, theta_deg: float) -> None:
    a, b, true = pair(world, theta_deg)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    theta, t = centre_form(world_to_cells(true, pa, pb), pb.centre)
    start = (theta + math.radians(1.2), t + np.array([2.0, -1.5]))
    start_world = cells_to_world(cell_transform(*start, pb.centre), pa, pb)
    assert ev.rms_error(b, start_world, true) > 3.0  # a failure by the evaluation's measure
    fr = merge_fit.fit(*sides(pa, pb), pb.centre, *start)
    assert fr.kept and fr.inliers > 500
    found = cells_to_world(cell_transform(fr.theta, fr.t, pb.centre), pa, pb)
    # the views are nearest-neighbour resamplings of the world, so walls are jagged by a
    # cell: sub-cell, not exact
    assert ev.rms_error(b, found, true) < 0.6
    assert abs(math.degrees(math.remainder(fr.theta - theta, 2 * math.pi))) < 0.2


def test_fit_of_a_map_with_itself_stays_at_identity(world: OccupancyGrid) -> None:
    p = prepare(world, world.resolution)
    side = merge_fit.FitSide.of(p.dt, p.cls, p.walls)
    fr = merge_fit.fit(side, side, p.centre, math.radians(0.5), p.centre + np.array([1.0, 1.0]))
    assert fr.kept
    assert abs(fr.theta) < math.radians(0.01)
    np.testing.assert_allclose(fr.t, p.centre, atol=0.02)
    assert fr.rms < 0.05


def test_fit_gives_up_without_shared_walls(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 20.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    # 30 m away: no wall of either map lands near a wall of the other
    far = compose(Pose2D(30.0, 0.0, 0.0), true)
    theta, t = centre_form(world_to_cells(far, pa, pb), pb.centre)
    fr = merge_fit.fit(*sides(pa, pb), pb.centre, theta, t)
    assert not fr.kept and fr.theta == theta
    np.testing.assert_array_equal(fr.t, t)


def test_fit_that_wanders_off_is_discarded() -> None:
    # one wall in each map, B started 6 cells off: a wide radius pulls it onto A's wall,
    # which is further than MAX_MOVE_CELLS, so the fit is not a local correction
    data = np.zeros((40, 40), np.int8)
    data[20, 2:38] = 100
    p = prepare(OccupancyGrid(data, 0.05), 0.05)
    side = merge_fit.FitSide.of(p.dt, p.cls, p.walls)
    start = p.centre + np.array([0.0, 6.0])
    wide = merge_fit.fit(side, side, p.centre, 0.0, start, radii=(8.0,), iterations=10)
    assert not wide.kept
    np.testing.assert_array_equal(wide.t, start)
    near = merge_fit.fit(side, side, p.centre, 0.0, p.centre + np.array([0.0, 1.5]))
    assert near.kept and abs(near.t[1] - p.centre[1]) < 0.05


def test_fit_answer_is_the_world_transform_of_the_fit(world: OccupancyGrid) -> None:
    a, b, true = pair(world, 25.0)
    pa, pb = prepare(a, 0.05), prepare(b, 0.05)
    start = compose(true, Pose2D(0.05, -0.04, 0.01))
    fitted = merge_fit.fit_answer(pa, pb, world_to_cells(start, pa, pb))
    assert fitted is not None
    assert ev.rms_error(b, fitted, true) < ev.rms_error(b, start, true) / 2
    far = merge_fit.fit_answer(pa, pb, world_to_cells(compose(Pose2D(30.0, 0, 0), true), pa, pb))
    assert far is None
