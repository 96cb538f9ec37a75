"""Tests of collabslam.merge.candidates: the coarse block rasters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.merge import candidates as mc
from collabslam.merge.types import C_FREE, C_OCC


@pytest.mark.parametrize("f", [1, 2, 3, 7, 10, 16, 49, 64])
def test_block_mean_by_strips_is_the_whole_image_resize(f: int) -> None:
    """The strip-by-strip block mean equals one INTER_AREA resize of the padded image to
    the last bit, for shapes that are and are not multiples of the block size (f = 49 is
    one where OpenCV's result is not count / f^2 in float32, so the strips must really
    run the same resize)."""
    rng = np.random.default_rng(f)
    for h, w in [(f * 12, f * 9), (f * 23 + 5, f * 7 + 1), (f, f), (3 * f - 1, 40 * f + 3)]:
        cls = rng.integers(0, 3, (h, w)).astype(np.uint8)
        for value in (C_FREE, C_OCC):
            got = mc._block_mean(cls, f, value)
            want = mc._block_mean_reference(cls, f, value)
            assert got.shape == (math.ceil(h / f), math.ceil(w / f))
            assert got.dtype == np.float32
            np.testing.assert_array_equal(got, want)


def test_block_mean_counts_the_fraction_of_a_class() -> None:
    cls = np.zeros((4, 6), np.uint8)
    cls[:2, :3] = C_FREE
    cls[0, 0] = C_OCC
    cls[3, 5] = C_OCC
    free = mc._block_mean(cls, 3, C_FREE)
    occ = mc._block_mean(cls, 3, C_OCC)
    np.testing.assert_allclose(free, [[5 / 9, 0.0], [0.0, 0.0]], rtol=1e-6)
    np.testing.assert_allclose(occ, [[1 / 9, 0.0], [0.0, 1 / 9]], rtol=1e-6)
    wall, free_frac = mc._blocks(cls, 3)
    np.testing.assert_array_equal(wall, [[1.0, 0.0], [0.0, 1.0]])
    np.testing.assert_array_equal(free_frac, free)
