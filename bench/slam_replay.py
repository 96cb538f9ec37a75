"""Record one closed-loop simulator run, then replay its SLAM open loop to trace errors.

In the closed loop the SLAM steers the robot (exploration plans on its map), so any change
of a parameter changes the path and one run's end error is mostly chance. This script
records every SLAM input of one run of ``bench/slam_worlds.py`` (odometry, ranges) with the
simulator's truth at each scan, and replays the SLAM over the *same* inputs with other
settings: differences are then the SLAM's, not the path's. Printed per robot: end and
time-averaged position error against the truth (odometry's too), the heading error summed
over left turns / right turns / straight fused scans (a matcher that under-rotates shows
as a negative sum on left turns and a positive one on right turns), why loop candidates
were refused, and how far each accepted closure's measurement is from the truth.

``--perfect-odometry`` replays with the true poses as odometry: what the front end does
on its own (the odometry can then only help).

Run from the repository root (figures in docs/slam.md were taken this way)::

    nice python bench/slam_replay.py hall 1 --save /tmp/hall_1.npz       # record + replay
    nice python bench/slam_replay.py hall 1 --load /tmp/hall_1.npz --perfect-odometry \\
        --set fuse_odometry=false loop_closure=false
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import slam_worlds  # noqa: E402

from collabslam.geometry import Pose2D, relative  # noqa: E402
from collabslam.io import mapio  # noqa: E402
from collabslam.sim import scenario as scn  # noqa: E402
from collabslam.sim.loop import TickState  # noqa: E402
from collabslam.sim.worldgen import WorldKind, generate  # noqa: E402
from collabslam.slam.mapper import Slam, SlamConfig  # noqa: E402


def relative_all(origin: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(N, 3) ``relative(origin, pose)`` of every row."""
    c, s = math.cos(origin[2]), math.sin(origin[2])
    dx, dy = poses[:, 0] - origin[0], poses[:, 1] - origin[1]
    dt = np.remainder(poses[:, 2] - origin[2] + math.pi, 2 * math.pi) - math.pi
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, dt))


def record(kind: WorldKind, seed: int, duration: float) -> dict[str, np.ndarray]:
    """Run the world once (closed loop, default SLAM) and keep every robot's inputs."""
    truths: dict[int, dict[tuple[float, ...], np.ndarray]] = {}

    def on_tick(ts: TickState) -> None:
        for i in range(len(ts.names)):
            truths.setdefault(i, {})[tuple(ts.odom[i].as_array())] = ts.true[i].copy()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{kind.value}_{seed}.yaml"
        mapio.write(path, generate(kind, seed=seed, size_m=slam_worlds.SIZE_M.get(kind, 30.0)))
        out = slam_worlds.run_world(path, seed, duration, {}, on_tick=on_tick, record=True)
    data: dict[str, np.ndarray] = {}
    for i, timed in enumerate(out["slams"]):
        assert timed.inputs is not None and timed.angles is not None
        odom = np.array([o for o, _ in timed.inputs])
        data[f"odom{i}"] = odom
        data[f"ranges{i}"] = np.array([r for _, r in timed.inputs])
        data[f"truth{i}"] = np.array([truths[i][tuple(o)] for o in odom])
        data[f"closed_loop{i}"] = np.array(out["robots"][i]["slam_m"])
        data["angles"] = timed.angles
    base = scn.load(slam_worlds.DEFAULT_SCENARIO)
    data["max_range"] = np.array(base.lidar.max_range)
    data["mount_x"] = np.array(base.lidar.mount_x)
    return data


def replay(data: dict[str, np.ndarray], i: int, params: dict[str, Any], perfect: bool) -> None:
    truth = relative_all(data[f"truth{i}"][0], data[f"truth{i}"])
    odom_in = data[f"truth{i}"] if perfect else data[f"odom{i}"]
    odom = relative_all(odom_in[0], odom_in)
    cfg = SlamConfig(laser_pose=Pose2D(float(data["mount_x"]), 0.0, 0.0), **params)
    slam = Slam(cfg)
    angles, max_range = data["angles"], float(data["max_range"])
    online = np.zeros_like(truth)
    first_update: dict[int, int] = {}  # node -> the update that made it
    for k in range(len(odom)):
        nodes = slam.stats.nodes
        pose = slam.update(Pose2D(*odom_in[k]), data[f"ranges{i}"][k], angles, max_range=max_range)
        online[k] = pose.as_array()
        if slam.stats.nodes > nodes:
            first_update[nodes] = k
    err = np.hypot(*(online[:, :2] - truth[:, :2]).T)
    oerr = np.hypot(*(odom[:, :2] - truth[:, :2]).T)
    print(
        f"r{i}: SLAM end {err[-1]:.3f} m (closed loop {float(data[f'closed_loop{i}']):.3f}), "
        f"time-averaged {err.mean():.3f} m; odometry end {oerr[-1]:.3f}, averaged "
        f"{oerr.mean():.3f} m"
    )
    # heading error of every fused step (node k-1 -> k) against the truth, by turn sign
    nodes = slam.node_poses
    upd = np.array([first_update[k] for k in range(len(nodes))])
    step_est = np.array(
        [relative(Pose2D(*nodes[k - 1]), Pose2D(*nodes[k])).theta for k in range(1, len(nodes))]
    )
    step_true = np.array(
        [
            relative(Pose2D(*truth[upd[k - 1]]), Pose2D(*truth[upd[k]])).theta
            for k in range(1, len(nodes))
        ]
    )
    step_err = np.degrees(np.remainder(step_est - step_true + math.pi, 2 * math.pi) - math.pi)
    for name, sel in (
        ("left turns", step_true > 0.05),
        ("right turns", step_true < -0.05),
        ("straight", np.abs(step_true) <= 0.05),
    ):
        print(
            f"    {name:11s} {int(sel.sum()):4d} fused steps, turned "
            f"{np.degrees(step_true[sel]).sum():8.1f} deg, heading error sum "
            f"{step_err[sel].sum():7.2f} deg"
        )
    st = slam.stats
    print(
        f"    loops {st.loop_closures}/{st.loop_attempts}, refused candidates "
        f"{slam.loop_rejections}, matched {st.matched}, degenerate {st.degenerate}, "
        f"skipped {st.skipped}, gated {st.gated}"
    )
    graph = slam._graph  # the loop edges' measurements against the truth
    wrong = []
    for a, b, z in zip(graph._ei, graph._ej, graph._z, strict=True):
        if b - a != 1:
            t = relative(Pose2D(*truth[upd[a]]), Pose2D(*truth[upd[b]]))
            wrong.append(math.hypot(z[0] - t.x, z[1] - t.y))
    if wrong:
        w = np.array(wrong)
        print(
            f"    accepted closures {len(w)}: measurement vs truth median {np.median(w):.3f} m, "
            f"max {w.max():.3f} m, {int(np.count_nonzero(w > 0.05))} off by > 0.05 m"
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=[k.value for k in WorldKind])
    ap.add_argument("seed", type=int)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--save", type=Path, default=None, help="write the recording (.npz)")
    ap.add_argument("--load", type=Path, default=None, help="replay this recording")
    ap.add_argument("--perfect-odometry", action="store_true")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    args = ap.parse_args()
    if not slam_worlds.DEFAULT_SCENARIO.exists():
        print("run from the repository root", file=sys.stderr)
        return 1
    params: dict[str, Any] = {}
    for item in args.set:
        key, _, value = item.partition("=")
        params[key] = yaml.safe_load(value)
    if args.load is not None:
        with np.load(args.load) as f:
            data = {k: f[k] for k in f.files}
    else:
        data = record(WorldKind(args.kind), args.seed, args.duration)
        if args.save is not None:
            np.savez_compressed(args.save, **data)
    for i in range(sum(1 for k in data if k.startswith("odom"))):
        replay(data, i, params, args.perfect_odometry)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
