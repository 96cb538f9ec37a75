"""Exact LIDAR ranges in an axis-aligned box room, for tests that build scans by hand."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def box_ranges(
    x: float, y: float, angles: NDArray[np.float64], box: tuple[float, float, float, float]
) -> NDArray[np.float64]:
    """Distance from (x, y) along each world-frame beam angle to the walls of ``box``
    (xmin, ymin, xmax, ymax), the robot inside; inf for a beam parallel to both axes' walls.
    """
    x0, y0, x1, y1 = box
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(c > 0, (x1 - x) / c, np.where(c < 0, (x0 - x) / c, np.inf))
        ty = np.where(s > 0, (y1 - y) / s, np.where(s < 0, (y0 - y) / s, np.inf))
    return np.asarray(np.minimum(tx, ty), dtype=np.float64)
