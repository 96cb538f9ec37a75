"""The optimised matching and normals kernels give bit-for-bit the results of their plain versions.

``_match_kernel`` and ``_refine_kernel`` hoist per-point work out of their candidate loops
(round 7). The plain versions below are the kernels as they were before, compiled the same
way (numba, no fast-math), so any difference in a candidate's sum, its order or a tie shows.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from collabslam.slam.mapper import _match_kernel, _refine_kernel, lookup_tables, surface_normals


@numba.njit(nogil=True)
def _match_plain(fine, coarse, points, prior, n_theta, theta_step, n_xy, k, inv_2sxy2, inv_2st2):  # type: ignore[no-untyped-def]  # noqa: E501
    h, w = fine.shape
    n = points.shape[0]
    n_t = 2 * n_theta + 1
    cu = np.empty((n_t, n), np.int64)
    cv = np.empty((n_t, n), np.int64)
    for jj in range(n_t):
        th = prior[2] + (jj - n_theta) * theta_step
        ct = math.cos(th)
        st = math.sin(th)
        for p in range(n):
            cu[jj, p] = int(math.floor(prior[0] + ct * points[p, 0] - st * points[p, 1]))
            cv[jj, p] = int(math.floor(prior[1] + st * points[p, 0] + ct * points[p, 1]))
    n_b = (2 * n_xy) // k + 1
    n_cand = n_t * n_b * n_b
    bounds = np.empty(n_cand, np.float64)
    for jj in range(n_t):
        dth = (jj - n_theta) * theta_step
        prior_t = dth * dth * inv_2st2
        for bi in range(n_b):
            i0 = -n_xy + bi * k
            i_near = 0 if i0 <= 0 <= i0 + k - 1 else min(abs(i0), abs(i0 + k - 1))
            for bl in range(n_b):
                l0 = -n_xy + bl * k
                l_near = 0 if l0 <= 0 <= l0 + k - 1 else min(abs(l0), abs(l0 + k - 1))
                s = 0.0
                for p in range(n):
                    r = max(cv[jj, p] + l0, 0) if cv[jj, p] + l0 > -k else -1
                    c = max(cu[jj, p] + i0, 0) if cu[jj, p] + i0 > -k else -1
                    if 0 <= r < h and 0 <= c < w:
                        s += coarse[r, c]
                factor = math.exp(-(i_near * i_near + l_near * l_near) * inv_2sxy2 - prior_t)
                bounds[(jj * n_b + bi) * n_b + bl] = s / n * factor
    order = np.argsort(-bounds)
    best = -1.0
    best_mean = 0.0
    best_j, best_i, best_l = 0, 0, 0
    for o in range(n_cand):
        idx = order[o]
        if bounds[idx] <= best:
            break
        jj = idx // (n_b * n_b)
        bi = (idx // n_b) % n_b
        bl = idx % n_b
        dth = (jj - n_theta) * theta_step
        prior_t = dth * dth * inv_2st2
        for i in range(-n_xy + bi * k, min(-n_xy + bi * k + k, n_xy + 1)):
            for l in range(-n_xy + bl * k, min(-n_xy + bl * k + k, n_xy + 1)):  # noqa: E741
                s = 0.0
                for p in range(n):
                    r = cv[jj, p] + l
                    c = cu[jj, p] + i
                    if 0 <= r < h and 0 <= c < w:
                        s += fine[r, c]
                mean = s / n
                score = mean * math.exp(-(i * i + l * l) * inv_2sxy2 - prior_t)
                if score > best:
                    best = score
                    best_mean = mean
                    best_j, best_i, best_l = jj - n_theta, i, l
    return best_j, best_i, best_l, best, best_mean


@numba.njit(nogil=True)
def _refine_plain(fine, points, pose, prior, step_xy, step_theta, levels, inv_2sxy2, inv_2st2):  # type: ignore[no-untyped-def]  # noqa: E501
    h, w = fine.shape
    n = points.shape[0]
    x = pose[0]
    y = pose[1]
    t = pose[2]
    best_mean = 0.0
    for _level in range(levels):
        best = -1.0
        bx, by, bt = x, y, t
        for dt in (-step_theta, 0.0, step_theta):
            th = t + dt
            ct = math.cos(th)
            st = math.sin(th)
            for dx in (-step_xy, 0.0, step_xy):
                for dy in (-step_xy, 0.0, step_xy):
                    s = 0.0
                    for p in range(n):
                        u = x + dx + ct * points[p, 0] - st * points[p, 1] - 0.5
                        v = y + dy + st * points[p, 0] + ct * points[p, 1] - 0.5
                        c0 = int(math.floor(u))
                        r0 = int(math.floor(v))
                        if 0 <= r0 < h - 1 and 0 <= c0 < w - 1:
                            fu = u - c0
                            fv = v - r0
                            s += (
                                (1 - fu) * (1 - fv) * fine[r0, c0]
                                + fu * (1 - fv) * fine[r0, c0 + 1]
                                + (1 - fu) * fv * fine[r0 + 1, c0]
                                + fu * fv * fine[r0 + 1, c0 + 1]
                            )
                    mean = s / n
                    ex = x + dx - prior[0]
                    ey = y + dy - prior[1]
                    et = th - prior[2]
                    score = mean * math.exp(-(ex * ex + ey * ey) * inv_2sxy2 - et * et * inv_2st2)
                    if score > best:
                        best = score
                        best_mean = mean
                        bx, by, bt = x + dx, y + dy, th
        x, y, t = bx, by, bt
        step_xy *= 0.5
        step_theta *= 0.5
    return x, y, t, best_mean


def _case(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Random walls (some touching the table's edges), a scan-like point set and a prior
    near, or partly off, the table."""
    rng = np.random.default_rng(seed)
    h, w = rng.integers(40, 120, size=2)
    occ = rng.random((h, w)) < 0.03
    occ[rng.integers(0, h), :] = True
    occ[:, rng.integers(0, w)] = True
    fine, coarse = lookup_tables(occ, 0.05, 0.05, 4)
    n = int(rng.integers(1, 300))
    ang = rng.uniform(-math.pi, math.pi, n)
    dist = rng.uniform(0.5, 60.0, n)
    pts = np.ascontiguousarray(np.column_stack((dist * np.cos(ang), dist * np.sin(ang))))
    prior = np.array([rng.uniform(-5, w + 5), rng.uniform(-5, h + 5), rng.uniform(-4, 4)])
    return fine, coarse, pts, prior


@pytest.mark.parametrize("seed", range(40))
def test_match_kernel_equals_the_plain_version(seed: int) -> None:
    fine, coarse, pts, prior = _case(seed)
    rng = np.random.default_rng(1000 + seed)
    n_theta, n_xy = int(rng.integers(0, 12)), int(rng.integers(0, 9))
    k = int(rng.choice([1, 2, 4]))
    table = coarse if k == 4 else fine
    args = (fine, table, pts, prior, n_theta, 0.01, n_xy, k, 0.02, 0.5)
    assert _match_kernel(*args) == _match_plain(*args)


@pytest.mark.parametrize("seed", range(40))
def test_refine_kernel_equals_the_plain_version(seed: int) -> None:
    fine, _, pts, prior = _case(seed)
    rng = np.random.default_rng(2000 + seed)
    start = prior + rng.uniform(-2, 2, 3)
    levels = int(rng.integers(1, 5))
    args = (fine, pts, start, prior, 0.5, 0.005, levels, 0.02, 0.5)
    assert _refine_kernel(*args) == _refine_plain(*args)


def _normals_plain(points: np.ndarray, sensor: np.ndarray, max_gap: float) -> np.ndarray:
    """surface_normals as it was written on whole arrays (before the per-return kernel)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    back = np.asarray(sensor, dtype=np.float64).reshape(1, 2) - p
    back /= np.maximum(np.hypot(back[:, 0], back[:, 1]), 1e-12)[:, None]
    if p.shape[0] < 3:
        return back
    nxt = np.vstack((p[1:], p[-1:]))
    prv = np.vstack((p[:1], p[:-1]))
    gap_n = np.hypot(*(nxt - p).T)
    gap_p = np.hypot(*(p - prv).T)
    near_n = gap_n <= max_gap
    near_p = gap_p <= max_gap
    tangent = np.where(near_n[:, None], nxt, p) - np.where(near_p[:, None], prv, p)
    length = np.hypot(tangent[:, 0], tangent[:, 1])
    ok = (near_n | near_p) & (length > 1e-9)
    normal = np.column_stack((-tangent[:, 1], tangent[:, 0])) / np.maximum(length, 1e-12)[:, None]
    flip = np.einsum("ij,ij->i", normal, back) < 0
    normal[flip] *= -1.0
    return np.asarray(np.where(ok[:, None], normal, back))


@pytest.mark.parametrize("seed", range(30))
def test_surface_normals_equal_the_array_version(seed: int) -> None:
    rng = np.random.default_rng(3000 + seed)
    n = int(rng.integers(0, 400))
    ang = np.sort(rng.uniform(-math.pi, math.pi, n))
    dist = rng.uniform(0.1, 6.0, n)
    if n > 10:  # a run of exact repeats (zero tangents) and a straight wall
        dist[3:6] = dist[3]
        ang[3:6] = ang[3]
    pts = np.column_stack((dist * np.cos(ang), dist * np.sin(ang)))
    sensor = rng.uniform(-0.2, 0.2, 2)
    if seed == 0:
        pts[:2] = sensor  # a return on the sensor itself
    gap = float(rng.uniform(0.01, 0.5))
    ours = surface_normals(pts, sensor, max_gap=gap)
    assert ours.shape == (n, 2)
    assert np.array_equal(ours, _normals_plain(pts, sensor, gap))
