"""Type stub of the compiled merge kernels (core/merge/_kernels.c)."""

from typing import Any

def wall_lut(
    dt: Any, cls: Any, reach: float, clear: float, scale: float, penalty: int, out: Any, /
) -> None: ...
def score_poses(
    lut: Any,
    xs: Any,
    ys: Any,
    cx: float,
    cy: float,
    thetas: Any,
    txs: Any,
    tys: Any,
    inverse: bool,
    out: Any,
    /,
) -> None: ...
def pattern(
    lut: Any,
    xs: Any,
    ys: Any,
    cx: float,
    cy: float,
    lut_b: Any,
    xa: Any,
    ya: Any,
    lut_f: Any,
    xf: Any,
    yf: Any,
    theta: float,
    tx: float,
    ty: float,
    step: float,
    dtheta: float,
    min_step: float,
    moves: int,
    gt: Any,
    gx: Any,
    gy: Any,
    /,
) -> tuple[float, float, float, float]: ...
def spectrum(xs: Any, ys: Any, angles: Any, rmax: float, out: Any, /) -> None: ...
def normal_equations(
    dt: Any,
    cls: Any,
    xs: Any,
    ys: Any,
    theta: float,
    tx: float,
    ty: float,
    cx: float,
    cy: float,
    radius: float,
    inverse: bool,
    /,
) -> tuple[tuple[float, ...], tuple[float, float, float], int, float]: ...
def cross_counts(
    cls_a: Any,
    dt_a: Any,
    xs: Any,
    ys: Any,
    cls_pts: Any,
    c: float,
    s: float,
    tx: float,
    ty: float,
    match: float,
    clear: float,
    /,
) -> tuple[int, int, int, int, int, int]: ...
