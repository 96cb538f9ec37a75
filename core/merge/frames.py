"""Frames of the merge search: cell-frame transforms of prepared maps and world ``T_ab``.

The search works in cells of the working resolution, B's points rotated about B's wall
centre ``c``: the *centre form* ``(theta, t)`` is ``p_a = R(theta)(p_b - c) + t``. A plain
cell-frame transform ``m`` (a :class:`~collabslam.geometry.Pose2D` in cells) is
``p_a = R(m.theta) p_b + (m.x, m.y)``; the world ``T_ab`` (metres) goes through both maps'
origins: ``T_ab = O_a * (m scaled to metres) * O_b^-1``.
"""

from __future__ import annotations

import math

import numpy as np

from collabslam.geometry import Pose2D, compose, invert
from collabslam.merge.prepare import Prepared
from collabslam.merge.types import FloatArray


def apply_cells(m: Pose2D, pts: FloatArray) -> FloatArray:
    """Apply a cell-frame transform to (K, 2) (x, y) cell points."""
    c, s = math.cos(m.theta), math.sin(m.theta)
    return np.stack(
        [c * pts[:, 0] - s * pts[:, 1] + m.x, s * pts[:, 0] + c * pts[:, 1] + m.y], axis=1
    )


def cell_transform(theta: float, t: FloatArray, centre: FloatArray) -> Pose2D:
    """``p_a = R(theta)(p_b - centre) + t`` as a plain cell-frame transform."""
    c, s = math.cos(theta), math.sin(theta)
    return Pose2D(
        float(t[0] - (c * centre[0] - s * centre[1])),
        float(t[1] - (s * centre[0] + c * centre[1])),
        float(theta),
    )


def centre_form(m: Pose2D, centre: FloatArray) -> tuple[float, FloatArray]:
    """(theta, t) with ``p_a = R(theta)(p_b - centre) + t`` for a cell-frame transform."""
    c, s = math.cos(m.theta), math.sin(m.theta)
    t = np.array([m.x + c * centre[0] - s * centre[1], m.y + s * centre[0] + c * centre[1]])
    return m.theta, t


def cells_to_world(m: Pose2D, pa: Prepared, pb: Prepared) -> Pose2D:
    """World ``T_ab`` from a cell-frame transform (both maps at ``pa.res``)."""
    g = Pose2D(m.x * pa.res, m.y * pa.res, m.theta)
    return compose(compose(pa.origin, g), invert(pb.origin))


def world_to_cells(t_ab: Pose2D, pa: Prepared, pb: Prepared) -> Pose2D:
    """Inverse of :func:`cells_to_world`."""
    g = compose(compose(invert(pa.origin), t_ab), pb.origin)
    return Pose2D(g.x / pa.res, g.y / pa.res, g.theta)


def point_to_cells(p: tuple[float, float], prep: Prepared) -> tuple[float, float]:
    """Continuous cell coordinates (x, y) of a map-frame point in a prepared map."""
    q = compose(invert(prep.origin), Pose2D(p[0], p[1], 0.0))
    return (q.x / prep.res, q.y / prep.res)
