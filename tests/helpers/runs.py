"""A small synthetic run (a log.jsonl with its maps) written in code, for the render tests.

A 10 x 6 m box room (0.05 m cells, origin (-1, -1)), two robots driving straight along x at
0.5 m/s for ``duration`` seconds: ``a`` (team ``blue``) from (1, 1) heading east, ``b``
(team ``red``) from (8, 3) heading west. Scans are exact ranges to the box's walls (a
360-beam ring, 5 m range, ``null`` beyond it). ``b`` detects ``a`` every second. With
``collab``, both robots are in team ``blue`` and the collaborative-exploration fields are
logged too: from ``merge_t`` on, both robots log a ``team_pose`` in team frame = a's start
frame, a ``merge`` event at
``merge_t``, a goal, a path that changes twice, and battle-mode ``shot`` / ``hit`` / ``health``
records.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from collabslam.geometry import Pose2D, compose, invert
from collabslam.grid import OccupancyGrid
from collabslam.io import log as runlog
from collabslam.io import mapio
from tests.helpers.rays import box_ranges

RES = 0.05
ORIGIN = (-1.0, -1.0)
ROOM = (0.0, 0.0, 10.0, 6.0)  # the free box (xmin, ymin, xmax, ymax); walls one cell outside
BEAMS = 360
MAX_RANGE = 5.0
DT = 0.1
STARTS = {"a": (1.0, 1.0, 0.0), "b": (8.0, 3.0, math.pi)}
TEAMS = {"a": "blue", "b": "red"}
SPEED = 0.5


def room_grid() -> OccupancyGrid:
    """The box room: free inside ROOM, a one-cell wall around it, unknown beyond."""
    w, h = int(round(12.0 / RES)), int(round(8.0 / RES))
    data = np.full((h, w), -1, np.int8)
    c0, r0 = int(round((ROOM[0] - ORIGIN[0]) / RES)), int(round((ROOM[1] - ORIGIN[1]) / RES))
    c1, r1 = int(round((ROOM[2] - ORIGIN[0]) / RES)), int(round((ROOM[3] - ORIGIN[1]) / RES))
    data[r0 - 1 : r1 + 1, c0 - 1 : c1 + 1] = 100
    data[r0:r1, c0:c1] = 0
    return OccupancyGrid(data, RES, Pose2D(*ORIGIN, 0.0))


def angles() -> np.ndarray:
    return -math.pi + (2 * math.pi / BEAMS) * np.arange(BEAMS)


def ranges_in_room(x: float, y: float, th: float) -> np.ndarray:
    """Exact distances from (x, y) to the room's walls along each beam; inf beyond range."""
    r = box_ranges(x, y, th + angles(), ROOM)
    return np.where(r <= MAX_RANGE, r, np.inf)


def true_pose(name: str, t: float) -> tuple[float, float, float]:
    x, y, th = STARTS[name]
    return (x + SPEED * t * math.cos(th), y + SPEED * t * math.sin(th), th)


def header(*, collab: bool = False) -> dict[str, Any]:
    """The log header (with ``collab`` both robots are in team ``blue``)."""
    return {
        "scenario": {"source": "synthetic"},
        "map": {
            "path": "room.yaml",
            "resolution": RES,
            "origin": [*ORIGIN, 0.0],
            "width": 240,
            "height": 160,
            "unknown_is_free": False,
        },  # fmt: skip
        "robots": [
            {
                "name": n,
                "team": "blue" if collab else TEAMS[n],
                "radius": 0.225,
                "detector": n == "b",
                "start": list(STARTS[n]),
            }
            for n in STARTS
        ],  # fmt: skip
        "lidar": {
            "beams": BEAMS,
            "fov_deg": 360.0,
            "max_range": MAX_RANGE,
            "rate_hz": 10.0,
            "range_std": 0.0,
            "mount_x": 0.0,
            "angle_min": -math.pi,
            "angle_increment": 2 * math.pi / BEAMS,
        },  # fmt: skip
        "dt": DT,
        "seed": 0,
    }


def write_run(
    folder: Path,
    *,
    duration: float = 4.0,
    collab: bool = False,
    merge_t: float = 2.0,
    scans: bool = True,
    summary: bool = True,
    odom_drift: float = 0.0,
) -> Path:
    """Write the run into ``folder`` (log.jsonl, room.yaml, the robots' final maps); returns
    the log's path. ``odom_drift``: metres of odometry/SLAM error added per metre along y."""
    folder.mkdir(parents=True, exist_ok=True)
    mapio.write(folder / "room.yaml", room_grid())
    path = folder / "log.jsonl"
    steps = int(round(duration / DT))
    with runlog.LogWriter(path, header(collab=collab)) as log:
        for step in range(steps + 1):
            t = round(step * DT, 6)
            robots: dict[str, Any] = {}
            for n in STARTS:
                true = true_pose(n, t)
                own = compose(invert(Pose2D(*STARTS[n])), Pose2D(*true))
                own = Pose2D(own.x, own.y + odom_drift * SPEED * t, own.theta)
                r: dict[str, Any] = {
                    "true": runlog.pose_list(*true),
                    "odom": runlog.pose_list(own.x, own.y, own.theta),
                    "slam": runlog.pose_list(own.x, own.y, own.theta),
                    "cmd": [SPEED, 0.0],
                    "contact": False,
                }
                if collab:
                    team_frame = Pose2D(*STARTS["a"])
                    in_team = compose(invert(team_frame), Pose2D(*true))
                    r["team_pose"] = (
                        runlog.pose_list(in_team.x, in_team.y, in_team.theta)
                        if t >= merge_t else None
                    )  # fmt: skip
                    r["goal"] = [5.0, 1.0] if t >= merge_t else None
                    if step == 0:
                        r["path"] = [[0.0, 0.0], [1.0, 0.0]]
                    elif abs(t - merge_t) < 1e-9:
                        r["path"] = [[in_team.x, in_team.y], [5.0, 1.0]]
                robots[n] = r
            block: list[dict[str, Any]] = [{"type": "tick", "t": t, "step": step, "robots": robots}]
            if scans:
                for n in STARTS:
                    mm = runlog.ranges_list(ranges_in_room(*true_pose(n, t)))
                    block.append({"type": "scan", "t": t, "robot": n, "ranges_mm": mm})
            if step % 10 == 5:
                a, b = true_pose("a", t), true_pose("b", t)
                dx, dy = a[0] - b[0], a[1] - b[1]
                block.append({
                    "type": "detection", "t": t, "detector": "b", "target": "a",
                    "range": math.hypot(dx, dy), "bearing": math.atan2(dy, dx) - b[2],
                    "detector_pose": {"x": 0.0, "y": 0.0, "theta": 0.0},
                    "target_pose": {"x": 0.0, "y": 0.0, "theta": 0.0},
                })  # fmt: skip
            if collab and abs(t - merge_t) < 1e-9:
                block.append({
                    "type": "merge", "t": t, "team": "blue", "robot": "b", "pair": ["a", "b"],
                    "old": None, "new": {"x": 7.0, "y": 2.0, "theta": math.pi}, "omega": 0.97,
                    "source": "rendezvous", "reason": "",
                })  # fmt: skip
                block.append({"type": "shot", "t": t, "shooter": "a", "target": "b",
                              "range": 3.0, "p_hit": 0.6, "hit": True})  # fmt: skip
                block.append({"type": "hit", "t": t, "shooter": "a", "target": "b",
                              "damage": 25.0, "health": 75.0})  # fmt: skip
                block.append({"type": "health", "t": t, "robot": "b", "team": "blue",
                              "health": 75.0, "eliminated": False})  # fmt: skip
            if collab and step == 0:
                for n in STARTS:
                    block.append({"type": "health", "t": t, "robot": n, "team": "blue",
                                  "health": 100.0, "eliminated": False})  # fmt: skip
            log.write_block(block)
        if summary:
            log.write_block([{"type": "summary", "t": round(steps * DT, 6), "ticks": steps,
                              "interrupted": False, "detections": 0}])  # fmt: skip
    return path


def lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True)


def set_version(path: Path, version: int) -> None:
    data = lines(path)
    head = json.loads(data[0])
    head["version"] = version
    path.write_bytes((json.dumps(head) + "\n").encode() + b"".join(data[1:]))
