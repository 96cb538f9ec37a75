"""Simulation speed: real-time factor of physics + sensing for 2, 4, 8, 16 robots.

Target (issue 4): 2 robots, 360-beam LIDAR at 10 Hz on ../shared/maps/seed_meeting, at least
200x real time for the physics + sensing alone (no mapping). Two figures per robot count:

- ``core``: the simulator's own per-tick work, timed piece by piece on the real objects
  (pymunk step with drive limits, odometry, LIDAR walls + robots + noise, Algorithm 1);
- ``run``: the whole ``sim.run`` loop (adds the wander controllers, tick records and the
  JSON Lines log; scans are not logged, ``--scans`` logs every scan too).

Both are given in CPU time (``time.process_time``: what the simulation itself costs, not
counting time the process waits for a core on a shared machine) and, for ``run``, also in
wall-clock time (what ``simulate`` reports).

Run from the repository root (keep it short on a shared machine)::

    nice python bench/sim_speed.py --duration 60
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from collabslam.sim import loop as sim
from collabslam.sim import scenario
from collabslam.sim.detect import detect_step

MAP = Path("../shared/maps/seed_meeting.yaml")


def make(n: int, duration: float, scans_every: int) -> scenario.Scenario:
    # Two fixed starts in the big room (the paper's), the others seeded random free starts.
    robots: list[dict[str, object]] = [
        {"name": "robot_0", "start": [15.05, 15.05, 0.0]},
        {"name": "robot_1", "start": [18.05, 15.05, math.pi]},
    ][:n]
    robots += [{"name": f"robot_{i}", "start": "random"} for i in range(len(robots), n)]
    data = {
        "map": str(MAP.resolve()),
        "duration": duration,
        "seed": 1,
        "robots": robots,
        "lidar": {"beams": 360, "fov_deg": 360.0, "max_range": 5.6, "rate_hz": 10.0},
        "scans_every": scans_every,
    }
    return scenario.parse(data, base=Path("."))


def core_breakdown(s: scenario.Scenario) -> dict[str, float]:
    """Seconds per simulated second for each part of a tick (no controller, no log)."""
    state = sim.RunState(s, sim.SimHooks())
    rng = np.random.default_rng(0)
    parts = dict.fromkeys(("physics", "odometry", "lidar", "detect"), 0.0)
    n = len(state.names)
    commands = [(0.4, 0.3)] * n
    for step in range(1, s.ticks + 1):
        t0 = time.process_time()
        before = [r.pose for r in state.world.robots]
        state.world.step(commands, s.dt)
        poses = state.world.poses()
        t1 = time.process_time()
        for i, odom in enumerate(state.odoms):
            odom.update(before[i], state.world.robots[i].pose)
        t2 = time.process_time()
        truth = state.lidar.true_ranges(poses, state.radii)
        scan = state.lidar.measure(truth, rng)
        t3 = time.process_time()
        own = [o.pose for o in state.odoms]
        detect_step(
            step * s.dt,
            state.names,
            poses,
            scan,
            state.lidar.angles,
            poses[:, :2],
            state.radii,
            state.detectors,
            own,
            state.detector,
            rng,
        )
        t4 = time.process_time()
        parts["physics"] += t1 - t0
        parts["odometry"] += t2 - t1
        parts["lidar"] += t3 - t2
        parts["detect"] += t4 - t3
        if step % 50 == 0:  # turn now and then so robots do not sit against a wall
            commands = [(0.4, float(rng.uniform(-1, 1))) for _ in range(n)]
    return {k: v / s.duration for k, v in parts.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--robots", default="2,4,8,16")
    parser.add_argument("--scans", action="store_true", help="log every scan in 'run'")
    args = parser.parse_args()
    if not MAP.exists():
        print(f"{MAP} not found (run from the repository root)", file=sys.stderr)
        return 1
    counts = [int(c) for c in args.robots.split(",")]
    sim.run(make(2, 1.0, 1), tempfile.mkdtemp(), overwrite=True)  # compile numba kernels
    print(
        f"seed_meeting, 360 beams at 10 Hz, dt 0.1 s, {args.duration:g} s simulated; "
        "real-time factors (x) and CPU ms per tick"
    )
    print(
        f"{'robots':>6} {'core cpu':>9} {'run cpu':>8} {'run wall':>9} {'ms/tick':>8}  "
        "core split: physics / odometry / lidar / detect (%)"
    )
    for n in counts:
        s = make(n, args.duration, 1 if args.scans else 10**9)
        parts = core_breakdown(s)
        core = sum(parts.values())
        with tempfile.TemporaryDirectory() as tmp:
            result = sim.run(s, Path(tmp) / "run")
        split = " / ".join(f"{100 * parts[k] / core:.0f}" for k in parts)
        print(
            f"{n:>6} {1 / core:>9.0f} {result.t_end / result.cpu_s:>8.0f} "
            f"{result.real_time_factor:>9.0f} {1000 * result.cpu_s / result.ticks:>8.3f}  "
            f"{split}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
