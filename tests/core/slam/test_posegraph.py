"""Pose graph: Jacobians, a synthetic loop with a known answer, edge bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.slam.posegraph import PoseGraph, edge_errors


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1],
                     math.remainder(b[2] - a[2], 2 * math.pi)])  # fmt: skip


def _square(n_side: int = 8) -> np.ndarray:
    """Poses around a 4 x n_side square, 1 m apart, turning 90 degrees at the corners."""
    poses = [np.zeros(3)]
    for k in range(1, 4 * n_side):
        p = poses[-1].copy()
        p[0] += math.cos(p[2])
        p[1] += math.sin(p[2])
        if k % n_side == 0:
            p[2] = math.remainder(p[2] + math.pi / 2, 2 * math.pi)
        poses.append(p)
    return np.array(poses)


def test_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(4)
    for _ in range(5):
        p = rng.normal(size=(2, 3))
        z = rng.normal(size=(1, 3))
        i, j = np.array([0]), np.array([1])
        e, a, b = edge_errors(p, i, j, z)
        for axis in range(3):
            for node, jac in ((0, a), (1, b)):
                q = p.copy()
                q[node, axis] += 1e-6
                e2, _, _ = edge_errors(q, i, j, z)
                np.testing.assert_allclose((e2 - e)[0] / 1e-6, jac[0][:, axis], atol=1e-5)


def test_a_drifted_loop_with_exact_edges_optimises_back_to_the_truth() -> None:
    truth = _square()
    n = len(truth)
    graph = PoseGraph()
    # initial guess: dead reckoning with a heading bias of 0.03 rad per step
    guess = [truth[0]]
    for k in range(1, n):
        z = _rel(truth[k - 1], truth[k]) + np.array([0.0, 0.0, 0.03])
        c, s = math.cos(guess[-1][2]), math.sin(guess[-1][2])
        prev = guess[-1]
        guess.append(np.array([prev[0] + c * z[0] - s * z[1], prev[1] + s * z[0] + c * z[1],
                               prev[2] + z[2]]))  # fmt: skip
    for p in guess:
        graph.add_node(p)
    info = np.diag([100.0, 100.0, 400.0])
    for k in range(1, n):
        graph.add_edge(k - 1, k, _rel(truth[k - 1], truth[k]), info)
    graph.add_edge(n - 1, 0, _rel(truth[n - 1], truth[0]), info)  # the loop closure
    assert np.abs(graph.poses[:, :2] - truth[:, :2]).max() > 2.0
    result = graph.optimise()
    assert result.chi2_after < 1e-8 < result.chi2_before
    np.testing.assert_allclose(graph.poses[:, :2], truth[:, :2], atol=1e-5)
    ang = np.remainder(graph.poses[:, 2] - truth[:, 2] + math.pi, 2 * math.pi) - math.pi
    assert np.abs(ang).max() < 1e-6


def test_a_weak_edge_yields_to_strong_ones() -> None:
    # three nodes on a line; two strong edges say 1 m each, a weak one says 0 -> 2 is 2.3 m
    graph = PoseGraph()
    for x in (0.0, 1.0, 2.0):
        graph.add_node(np.array([x, 0.0, 0.0]))
    strong, weak = np.eye(3) * 1e4, np.eye(3) * 1.0
    graph.add_edge(0, 1, np.array([1.0, 0.0, 0.0]), strong)
    graph.add_edge(1, 2, np.array([1.0, 0.0, 0.0]), strong)
    graph.add_edge(0, 2, np.array([2.3, 0.0, 0.0]), weak)
    graph.optimise()
    # least squares: the 0.3 m disagreement splits by information, 1e4 : 1e4 : 1
    assert graph.poses[2, 0] == pytest.approx(2.0 + 0.3 * 2 / (2 + 1e4), abs=1e-6)
    assert graph.edge_chi2()[2] > graph.edge_chi2()[0]


def test_edges_are_checked_and_the_last_one_can_be_removed() -> None:
    graph = PoseGraph()
    graph.add_node(np.zeros(3))
    graph.add_node(np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="bad edge"):
        graph.add_edge(0, 0, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="finite"):
        graph.add_edge(0, 1, np.zeros(3), np.full((3, 3), np.nan))
    graph.add_edge(0, 1, np.array([1.0, 0.0, 0.0]), np.eye(3))
    graph.add_edge(0, 1, np.array([2.0, 0.0, 0.0]), np.eye(3))
    assert graph.chi2() == pytest.approx(1.0)
    graph.remove_last_edge()
    assert graph.n_edges == 1 and graph.chi2() == pytest.approx(0.0)
    with pytest.raises(ValueError, match="poses"):
        graph.set_poses(np.zeros((3, 3)))
