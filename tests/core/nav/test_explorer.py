from __future__ import annotations

import math

import numpy as np
import pytest

from collabslam.errors import CollabslamError
from collabslam.geometry import Pose2D
from collabslam.nav.explorer import ExplorerConfig, ExplorerMode, LocalExplorer, summarise
from collabslam.robot import Observation
from tests.helpers.nav import ANGLES, MAX_RANGE, Obs, longest_stay, rooms_world, run


def corridor_scan(half_width: float, wall_ahead: float | None = None) -> np.ndarray:
    """Ranges in a straight corridor of the given half-width (robot on its axis)."""
    with np.errstate(divide="ignore"):
        side = np.abs(half_width / np.sin(ANGLES))
    r = side.copy()
    if wall_ahead is not None:
        front = wall_ahead / np.maximum(np.cos(ANGLES), 1e-12)
        r = np.minimum(r, front)
    return np.where(r <= MAX_RANGE, r, np.inf)


def obs(t: float, ranges: np.ndarray, pose: Pose2D = Pose2D()) -> Observation:
    return Obs(t, ranges, ANGLES, t, MAX_RANGE, pose)


def test_summary_of_a_corridor() -> None:
    s = summarise(corridor_scan(0.6), ANGLES, MAX_RANGE, ExplorerConfig())
    assert s.ahead_m == MAX_RANGE
    assert s.left_m == pytest.approx(0.6, abs=1e-6) and s.right_m == pytest.approx(0.6, abs=1e-6)
    s = summarise(corridor_scan(0.6, wall_ahead=1.0), ANGLES, MAX_RANGE, ExplorerConfig())
    assert s.ahead_m == pytest.approx(1.0, abs=1e-6)


def test_summary_with_kept_cos_sin_equals_a_fresh_one() -> None:
    # summarise keeps cos / sin of the last angle array: another array (here the same
    # values shifted, then a copy of the first) must give what a fresh computation gives.
    cfg = ExplorerConfig()
    scan = corridor_scan(0.6, wall_ahead=2.0)
    first = summarise(scan, ANGLES, MAX_RANGE, cfg)
    shifted = summarise(scan, ANGLES + 0.2, MAX_RANGE, cfg)
    assert shifted != first
    assert summarise(scan, ANGLES.copy(), MAX_RANGE, cfg) == first
    assert summarise(scan, ANGLES, MAX_RANGE, cfg) == first
    r = np.minimum(np.where(np.isfinite(scan), scan, MAX_RANGE), MAX_RANGE)
    x, y = r * np.cos(ANGLES + 0.2), r * np.sin(ANGLES + 0.2)
    inside = (
        np.isfinite(scan)
        & (scan < MAX_RANGE)
        & (x > 0)
        & (np.abs(y) <= cfg.radius + cfg.side_margin_m)
    )
    assert shifted.ahead_m == float(x[inside].min())


def test_drives_down_a_corridor_and_centres() -> None:
    ex = LocalExplorer(rng=np.random.default_rng(0))
    v, w = ex.command(obs(0.0, corridor_scan(0.6)))
    assert v == pytest.approx(0.4) and abs(w) < 0.05
    # nearer the right wall: steer left (positive omega)
    shifted = corridor_scan(0.6)
    a = ANGLES
    with np.errstate(divide="ignore"):
        right = np.where(a < 0, np.abs(0.4 / np.sin(a)), np.inf)
        left = np.where(a > 0, np.abs(0.8 / np.sin(a)), np.inf)
    shifted = np.minimum(right, left)
    shifted[shifted > MAX_RANGE] = np.inf
    v, w = ex.command(obs(0.1, shifted))
    assert v > 0 and w > 0


def test_wall_ahead_turns_toward_the_roomier_side_and_commits() -> None:
    ex = LocalExplorer(rng=np.random.default_rng(0))
    r = corridor_scan(3.0, wall_ahead=0.4)
    r[ANGLES < -0.3] = np.minimum(r[ANGLES < -0.3], 0.5)  # cluttered right side
    v, w = ex.command(obs(0.0, r))
    assert v == 0.0 and w > 0 and ex.mode is ExplorerMode.TURN
    # even if the right now looks roomier, the turn keeps its direction until clear
    r2 = corridor_scan(3.0, wall_ahead=0.5)
    v, w = ex.command(obs(0.1, r2))
    assert v == 0.0 and w > 0
    v, w = ex.command(obs(0.2, corridor_scan(3.0)))
    assert v > 0 and ex.mode is ExplorerMode.FORWARD


def test_not_moving_triggers_back_up_then_turn_then_the_other_way() -> None:
    cfg = ExplorerConfig()
    ex = LocalExplorer(cfg, rng=np.random.default_rng(0))
    clear = corridor_scan(3.0)
    t, cmds = 0.0, []
    while t < 3 * (cfg.stuck_window_s + cfg.backup_s + cfg.unstick_turn_s) + 1:
        cmds.append((t, *ex.command(obs(t, clear, Pose2D()))))  # odometry never changes
        t = round(t + 0.1, 6)
    backs = [c for c in cmds if c[1] < 0]
    assert backs and backs[0][0] == pytest.approx(cfg.stuck_window_s, abs=0.11)
    turns = [np.sign(c[2]) for c in cmds if c[1] == 0.0 and c[2] != 0.0]
    assert len(set(turns)) == 2  # the second attempt turns the other way
    assert ex.recoveries >= 2


@pytest.mark.parametrize(
    "start",
    [
        Pose2D(1.0, 1.5, 0.0),
        Pose2D(6.5, 0.5, 0.0),
        Pose2D(7.5, 0.5, 0.0),
        Pose2D(2.0, 4.5, math.pi / 2),
    ],
)
def test_never_stuck_in_rooms_corridor_and_cubby(start: Pose2D) -> None:
    ex = LocalExplorer(rng=np.random.default_rng(3))
    track, _ = run(rooms_world(), ex, start, 150.0)
    assert longest_stay(track, 0.1) < 30.0
    travelled = np.hypot(*np.diff(track[:, :2], axis=0).T).sum()
    assert travelled > 15.0


def test_config_checks() -> None:
    with pytest.raises(CollabslamError, match="stop_m"):
        ExplorerConfig(stop_m=1.0, clear_m=0.8)
    with pytest.raises(CollabslamError, match="speed"):
        ExplorerConfig(speed=-1.0)
