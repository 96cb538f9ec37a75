"""A 2D pose graph (SE(2) nodes, relative-pose edges with information matrices), optimised
by sparse Gauss-Newton / Levenberg-Marquardt.

References
----------
- G. Grisetti, R. Kümmerle, C. Stachniss, W. Burgard, "A Tutorial on Graph-Based SLAM",
  IEEE Intelligent Transportation Systems Magazine 2(4), 2010: the error of an edge
  ``e_ij = t2v(Z_ij^-1 (X_i^-1 X_j))``, its Jacobians, and the normal equations
  ``H dx = -b`` with ``H = sum J^T Omega J`` (sparse: one 3 x 3 block per node pair).
- K. Konolige et al., "Efficient Sparse Pose Adjustment for 2D Mapping" (Karto SPA),
  IROS 2010: the same system solved with a sparse direct solver, the first node fixed.

The solver is ``scipy.sparse.linalg.spsolve`` (SuperLU), imported when the first
optimisation runs, so code that never closes a loop does not pay scipy's import time.
Poses are (x m, y m, theta rad); an edge ``(i, j, z, omega)`` says "node j seen from node i
is at z", with ``omega`` the (3, 3) information matrix of z in node i's frame
(x, y, theta order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class OptimiseResult:
    """What :meth:`PoseGraph.optimise` did: iterations run, total chi^2 before and after."""

    iterations: int
    chi2_before: float
    chi2_after: float


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def edge_errors(
    poses: FloatArray, i: IntArray, j: IntArray, z: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Errors and Jacobians of relative-pose edges.

    poses : (N, 3); i, j : (E,) node indices; z : (E, 3) measurements.
    Returns e (E, 3), A = de/dx_i (E, 3, 3), B = de/dx_j (E, 3, 3).
    """
    xi, xj = poses[i], poses[j]
    ci, si = np.cos(xi[:, 2]), np.sin(xi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = xj[:, 0] - xi[:, 0], xj[:, 1] - xi[:, 1]
    # R_i^T (t_j - t_i)
    lx, ly = ci * dx + si * dy, -si * dx + ci * dy
    ux, uy = lx - z[:, 0], ly - z[:, 1]
    e = np.empty((len(i), 3))
    e[:, 0] = cz * ux + sz * uy
    e[:, 1] = -sz * ux + cz * uy
    e[:, 2] = _wrap(xj[:, 2] - xi[:, 2] - z[:, 2])
    # M = R_z^T R_i^T (2 x 2); dR_i^T/dtheta (t_j - t_i) = (ly, -lx)
    m00, m01 = cz * ci - sz * si, cz * si + sz * ci
    m10, m11 = -sz * ci - cz * si, -sz * si + cz * ci
    a = np.zeros((len(i), 3, 3))
    b = np.zeros((len(i), 3, 3))
    a[:, 0, 0], a[:, 0, 1] = -m00, -m01
    a[:, 1, 0], a[:, 1, 1] = -m10, -m11
    a[:, 0, 2] = cz * ly - sz * lx
    a[:, 1, 2] = -sz * ly - cz * lx
    a[:, 2, 2] = -1.0
    b[:, 0, 0], b[:, 0, 1] = m00, m01
    b[:, 1, 0], b[:, 1, 1] = m10, m11
    b[:, 2, 2] = 1.0
    return e, a, b


class PoseGraph:
    """Nodes (poses) and relative-pose edges; node 0 is held fixed when optimising.

    >>> g = PoseGraph()
    >>> for x in (0.0, 1.0, 2.0):
    ...     _ = g.add_node(np.array([x, 0.0, 0.0]))
    >>> info = np.eye(3)
    >>> g.add_edge(0, 1, np.array([1.0, 0.0, 0.0]), info)
    0
    >>> g.add_edge(1, 2, np.array([1.0, 0.0, 0.0]), info)
    1
    >>> round(g.chi2(), 6)
    0.0
    """

    def __init__(self) -> None:
        self._poses = np.zeros((0, 3))
        self._n = 0
        self._ei: list[int] = []
        self._ej: list[int] = []
        self._z: list[FloatArray] = []
        self._omega: list[FloatArray] = []

    # -- building ------------------------------------------------------------------------
    @property
    def poses(self) -> FloatArray:
        """(N, 3) node poses (a view: do not modify; use :meth:`set_poses`)."""
        return self._poses[: self._n]

    @property
    def n_nodes(self) -> int:
        return self._n

    @property
    def n_edges(self) -> int:
        return len(self._ei)

    def add_node(self, pose: FloatArray) -> int:
        """Append a node at ``pose`` (3,); returns its index."""
        if self._n == len(self._poses):
            grown = np.zeros((max(64, 2 * len(self._poses)), 3))
            grown[: self._n] = self._poses[: self._n]
            self._poses = grown
        self._poses[self._n] = np.asarray(pose, dtype=np.float64)
        self._n += 1
        return self._n - 1

    def set_poses(self, poses: FloatArray) -> None:
        """Replace every node pose ((N, 3), N = :attr:`n_nodes`)."""
        p = np.asarray(poses, dtype=np.float64)
        if p.shape != (self._n, 3):
            raise ValueError(f"expected ({self._n}, 3) poses, got {p.shape}")
        self._poses[: self._n] = p

    def add_edge(self, i: int, j: int, z: FloatArray, omega: FloatArray) -> int:
        """Add the measurement "node j seen from node i is at z" with information ``omega``.

        z : (3,) x, y, theta in node i's frame; omega : (3, 3) symmetric positive
        semi-definite. Returns the edge's index.
        """
        if not (0 <= i < self._n and 0 <= j < self._n) or i == j:
            raise ValueError(f"bad edge {i} -> {j} for {self._n} nodes")
        om = np.asarray(omega, dtype=np.float64).reshape(3, 3)
        if not np.all(np.isfinite(om)):
            raise ValueError("edge information must be finite")
        self._ei.append(i)
        self._ej.append(j)
        self._z.append(np.asarray(z, dtype=np.float64).reshape(3))
        self._omega.append(0.5 * (om + om.T))
        return len(self._ei) - 1

    def remove_last_edge(self) -> None:
        """Drop the most recently added edge (a rejected loop closure)."""
        for store in (self._ei, self._ej, self._z, self._omega):
            store.pop()

    # -- evaluation ----------------------------------------------------------------------
    def _arrays(self) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
        return (
            np.array(self._ei, dtype=np.int64),
            np.array(self._ej, dtype=np.int64),
            np.array(self._z).reshape(-1, 3),
            np.array(self._omega).reshape(-1, 3, 3),
        )

    def edge_chi2(self, poses: FloatArray | None = None) -> FloatArray:
        """(E,) ``e^T Omega e`` of every edge at ``poses`` (default: the current poses)."""
        if not self._ei:
            return np.zeros(0)
        i, j, z, om = self._arrays()
        e, _, _ = edge_errors(self.poses if poses is None else poses, i, j, z)
        return np.asarray(np.einsum("ea,eab,eb->e", e, om, e), dtype=np.float64)

    def chi2(self) -> float:
        """Sum of :meth:`edge_chi2`."""
        return float(self.edge_chi2().sum())

    # -- optimisation --------------------------------------------------------------------
    def optimise(
        self, *, iterations: int = 20, tolerance: float = 1e-6, damping: float = 1e-6
    ) -> OptimiseResult:
        """Minimise the total chi^2 over all poses but node 0's (Levenberg-Marquardt).

        Each iteration builds the sparse normal equations, solves them with SuperLU, and
        keeps the step if chi^2 drops (else raises the damping tenfold and retries).
        Stops when the largest step is below ``tolerance`` (metres / radians).
        """
        from scipy.sparse import coo_matrix, diags
        from scipy.sparse.linalg import spsolve

        n = self._n
        before = self.chi2()
        if n < 2 or not self._ei:
            return OptimiseResult(0, before, before)
        i, j, z, om = self._arrays()
        poses = self.poses.copy()
        current = before
        lam = damping
        done = 0
        # block (row node, col node) index pattern of the 4 Hessian blocks of every edge
        blocks = ((i, i), (i, j), (j, i), (j, j))
        rr = np.arange(3).repeat(3)
        cc = np.tile(np.arange(3), 3)
        rows = np.concatenate([(3 * a)[:, None] + rr[None, :] for a, _ in blocks]).ravel()
        cols = np.concatenate([(3 * b)[:, None] + cc[None, :] for _, b in blocks]).ravel()
        for it in range(iterations):
            done = it + 1
            e, ja, jb = edge_errors(poses, i, j, z)
            oa, ob = np.einsum("eab,ebc->eac", om, ja), np.einsum("eab,ebc->eac", om, jb)
            h_ii = np.einsum("eba,ebc->eac", ja, oa)
            h_ij = np.einsum("eba,ebc->eac", ja, ob)
            h_jj = np.einsum("eba,ebc->eac", jb, ob)
            data = np.concatenate(
                [h_ii.reshape(-1, 9), h_ij.reshape(-1, 9),
                 h_ij.transpose(0, 2, 1).reshape(-1, 9), h_jj.reshape(-1, 9)]
            ).ravel()  # fmt: skip
            h = coo_matrix((data, (rows, cols)), shape=(3 * n, 3 * n)).tocsc()
            g = np.zeros(3 * n)
            oe = np.einsum("eab,eb->ea", om, e)
            np.add.at(g, (3 * i[:, None] + np.arange(3)).ravel(),
                      np.einsum("eba,eb->ea", ja, oe).ravel())  # fmt: skip
            np.add.at(g, (3 * j[:, None] + np.arange(3)).ravel(),
                      np.einsum("eba,eb->ea", jb, oe).ravel())  # fmt: skip
            free = h[3:, 3:]  # node 0 fixed
            diag = free.diagonal()
            accepted = False
            for _attempt in range(6):
                system = free + diags(lam * np.maximum(diag, 1e-9) + 1e-12, format="csc")
                step = np.asarray(spsolve(system, -g[3:]), dtype=np.float64)
                if not np.all(np.isfinite(step)):
                    lam *= 10.0
                    continue
                trial = poses.copy()
                trial[1:] += step.reshape(-1, 3)
                trial[1:, 2] = _wrap(trial[1:, 2])
                chi = float(self.edge_chi2(trial).sum())
                if chi <= current + 1e-12:
                    poses, current = trial, chi
                    lam = max(lam * 0.1, 1e-12)
                    accepted = True
                    break
                lam *= 10.0
            if not accepted or float(np.abs(step).max()) < tolerance:
                break
        self._poses[:n] = poses
        return OptimiseResult(done, before, current)
