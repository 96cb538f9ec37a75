"""SE(2) poses and rigid transforms.

A :class:`Pose2D` ``(x, y, theta)`` is in metres and radians, ``theta`` counter-clockwise
from +x. The same type is used for transforms between frames: ``T_ab`` maps a point expressed
in frame B into frame A, ``p_A = R(theta) p_B + (x, y)`` (the transform convention of
docs/architecture.md). Composition follows the usual subscript rule: ``T_ac = compose(T_ab, T_bc)``.

>>> import numpy as np
>>> t = Pose2D(1.0, 0.0, np.pi / 2)
>>> np.round(apply(t, np.array([[1.0, 0.0]])), 6).tolist()
[[1.0, 1.0]]
>>> np.allclose(compose(t, invert(t)).as_array(), 0.0)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def wrap_angle(theta: float) -> float:
    """Wrap an angle in radians to [-pi, pi)."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True, slots=True)
class Pose2D:
    """A 2D pose or rigid transform: x, y in metres, theta in radians (CCW from +x)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def as_array(self) -> FloatArray:
        """``[x, y, theta]`` as a float64 array of shape (3,)."""
        return np.array([self.x, self.y, self.theta], dtype=np.float64)

    def as_matrix(self) -> FloatArray:
        """Homogeneous 3x3 matrix ``[[R, t], [0, 1]]``."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])

    @staticmethod
    def from_matrix(m: FloatArray) -> Pose2D:
        """Pose from a 3x3 homogeneous (or 2x3 affine) rigid matrix."""
        return Pose2D(float(m[0, 2]), float(m[1, 2]), math.atan2(float(m[1, 0]), float(m[0, 0])))

    def to_json(self) -> dict[str, float]:
        """``{"x", "y", "theta"}``, the transform contract of docs/architecture.md."""
        return {"x": float(self.x), "y": float(self.y), "theta": float(self.theta)}

    @staticmethod
    def from_json(obj: dict[str, float]) -> Pose2D:
        return Pose2D(float(obj["x"]), float(obj["y"]), float(obj["theta"]))


def compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """``a * b``: apply ``b`` first, then ``a`` (``T_ac = compose(T_ab, T_bc)``)."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose2D(
        a.x + c * b.x - s * b.y,
        a.y + s * b.x + c * b.y,
        wrap_angle(a.theta + b.theta),
    )


def invert(a: Pose2D) -> Pose2D:
    """The inverse transform: ``compose(a, invert(a))`` is the identity."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose2D(-(c * a.x + s * a.y), -(-s * a.x + c * a.y), wrap_angle(-a.theta))


def relative(a: Pose2D, b: Pose2D) -> Pose2D:
    """Pose of ``b`` expressed in the frame of ``a``: ``compose(invert(a), b)``.

    Written out (the same float operations in the same order as the two calls, without
    the intermediate :class:`Pose2D`: it is called several times per robot per tick)."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    ix, iy, it = -(c * a.x + s * a.y), -(-s * a.x + c * a.y), wrap_angle(-a.theta)
    c, s = math.cos(it), math.sin(it)
    return Pose2D(ix + c * b.x - s * b.y, iy + s * b.x + c * b.y, wrap_angle(it + b.theta))


def apply(t: Pose2D, points: FloatArray) -> FloatArray:
    """Apply ``t`` to points.

    Parameters
    ----------
    t : Pose2D
        Transform from the points' frame into the target frame.
    points : (N, 2) float array, metres.

    Returns
    -------
    (N, 2) float64 array, metres, in the target frame.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c, s = math.cos(t.theta), math.sin(t.theta)
    out = np.empty_like(pts)
    out[:, 0] = c * pts[:, 0] - s * pts[:, 1] + t.x
    out[:, 1] = s * pts[:, 0] + c * pts[:, 1] + t.y
    return out
