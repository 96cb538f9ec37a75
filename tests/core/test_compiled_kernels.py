"""The kernels compiled at install (core/nav/_astar.c, core/merge/_kernels.c): they are real
extension modules, refuse bad buffers with an exception instead of reading out of bounds,
and the merge's evidence counts kernel agrees with the slow reference (the other kernels
are compared with their references in tests/core/nav and tests/core/merge)."""

from __future__ import annotations

import importlib.machinery
import math

import numpy as np
import pytest

from collabslam.geometry import Pose2D
from collabslam.merge import _kernels
from collabslam.merge import evidence as me
from collabslam.nav import _astar


@pytest.mark.parametrize("module", [_astar, _kernels], ids=["astar", "merge"])
def test_kernels_are_compiled_extensions(module: object) -> None:
    path = str(getattr(module, "__file__", ""))
    assert path.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)), path


def test_astar_refuses_wrong_dtypes_and_sizes() -> None:
    padded = np.full((5, 5), np.inf, np.float32)
    padded[1:-1, 1:-1] = 0.0
    n = padded.size
    g, parent, stamp = np.empty(n), np.empty(n, np.int32), np.zeros(n, np.uint32)
    assert _astar.search(padded, 6, 18, True, g, parent, stamp, 1) > 0
    with pytest.raises(TypeError):  # float64 costs
        _astar.search(padded.astype(np.float64), 6, 18, True, g, parent, stamp, 1)
    with pytest.raises(ValueError):  # work arrays of another size
        _astar.search(padded, 6, 18, True, g[:-1], parent, stamp, 1)
    with pytest.raises(ValueError):  # start outside the grid
        _astar.search(padded, n + 3, 18, True, g, parent, stamp, 1)
    with pytest.raises(IndexError):
        _astar.segment_cost(padded, 0, 0, 9, 9)
    with pytest.raises(ValueError):  # a parent cycle must not loop forever
        _astar.chain(np.array([1, 0], np.int32), 0)


def test_merge_kernels_refuse_mismatched_arrays() -> None:
    lut = np.zeros((4, 4), np.int8)
    pts = np.zeros(3)
    out = np.empty(2)
    with pytest.raises(ValueError):
        _kernels.score_poses(lut, pts, pts[:2], 0.0, 0.0, out, out, out, False, out)
    with pytest.raises(TypeError):  # int16 table
        _kernels.score_poses(lut.astype(np.int16), pts, pts, 0.0, 0.0, out, out, out, False, out)
    with pytest.raises(ValueError):  # a point beyond rmax would index past the histogram
        _kernels.spectrum(np.array([10.0]), np.array([0.0]), np.zeros(3), 1.0, np.empty(3))


def test_compiled_cross_counts_match_reference() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        h, w = (int(v) for v in rng.integers(5, 60, 2))
        cls = rng.integers(0, 3, (h, w)).astype(np.uint8)
        dt = (rng.random((h, w)) * 6).astype(np.float32)
        pts = np.stack([rng.uniform(-5, w + 5, 400), rng.uniform(-5, h + 5, 400)], axis=1)
        cls_pts = rng.integers(0, 3, 400).astype(np.uint8)
        theta, tx, ty = rng.uniform(-3, 3), rng.uniform(-4, 4), rng.uniform(-4, 4)
        fast = _kernels.cross_counts(
            cls, dt, pts[:, 0].copy(), pts[:, 1].copy(), cls_pts,
            math.cos(theta), math.sin(theta), tx, ty, 1.5, 3.0,
        )  # fmt: skip
        ref = me.cross_counts_reference(
            cls, dt, pts, cls_pts, Pose2D(tx, ty, theta), match=1.5, clear=3.0
        )
        assert list(fast) == [int(v) for v in ref]
