"""Benchmark of ``collabslam render`` (issue 15): a 60 s run of 4 robots to MP4 at 10 fps.

The run is simulated first (scenarios/office_4robots.yaml with --duration 60; not timed),
or an existing run folder is given with --run. Timed: what ``collabslam render LOG -o
run.mp4`` does after its imports -- read the log and the maps, rebuild the four maps from
the logged scans, draw every frame, encode the MP4 and check its frame count. Then the
drawing alone is timed again (frames drawn and dropped) to split the total into reading,
drawing and encoding. Printed: seconds, frames per second, CPU seconds (the whole process,
and the drawing thread alone: on an idle machine the wall time approaches the latter, as
the encoder thread runs on the other core) and the load average. Target: <= 20 s (idle).

Run (figures in docs/render.md were taken this way)::

    nice python bench/render_speed.py               # 60 s, 4 robots, 1280x720, 10 fps
    nice python bench/render_speed.py --run runs/office4 --size 1920x1080
    nice python bench/render_speed.py --smoke       # 5 s of a run at 640x360 (CI)
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from collabslam.render import output, pipeline
from collabslam.render.output import OutputKind
from collabslam.render.run import read_run
from collabslam.render.scene import RenderOptions, RunScene, frame_times

TARGET_S = 20.0
ROOT = Path(__file__).resolve().parent.parent


def simulate(scenario: Path, duration: float, folder: Path) -> Path:
    from collabslam.sim import loop as sim
    from collabslam.sim import scenario as scenarios

    loaded = scenarios.load(scenario).with_overrides(duration=duration)
    start = time.perf_counter()
    sim.run(loaded, folder)
    print(f"simulated {scenario} for {duration:g} s in {time.perf_counter() - start:.1f} s")
    return folder / "log.jsonl"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenarios" / "office_4robots.yaml")
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds")
    parser.add_argument("--run", type=Path, help="an existing run folder (no simulation)")
    parser.add_argument("--fps", type=float, default=10.0)
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--format", choices=("mp4", "gif"), default="mp4")
    parser.add_argument("--smoke", action="store_true", help="5 s of a run at 640x360")
    args = parser.parse_args()
    if args.smoke:
        args.duration, args.size = 5.0, "640x360"
    width, height = (int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        log = args.run / "log.jsonl" if args.run else simulate(
            args.scenario, args.duration, Path(tmp) / "run"
        )  # fmt: skip
        options = RenderOptions(width=width, height=height)
        out = Path(tmp) / f"run.{args.format}"
        kind = OutputKind(args.format)

        cpu0, main0, start = time.process_time(), time.thread_time(), time.perf_counter()
        with output.staged(out) as staged:
            source = pipeline.open_source(log, options)
            read_s = time.perf_counter() - start
            done = pipeline.write(source, staged, kind, fps=args.fps)
        total_s = time.perf_counter() - start
        cpu_s, main_s = time.process_time() - cpu0, time.thread_time() - main0
        assert isinstance(done, output.Written)
        frames = done.frames
        size_mb = out.stat().st_size / 1e6

        run = read_run(log)
        scene = RunScene(run, options)
        times = frame_times(run.t_start, run.t_end, fps=args.fps, speed=1.0)
        start, draw0 = time.perf_counter(), time.thread_time()
        for t in times:
            scene.frame(float(t))
        draw_s, draw_cpu = time.perf_counter() - start, time.thread_time() - draw0
        n_scans = sum(int(sc.t.size) for sc in run.scans.values())
        scan0 = time.thread_time()
        RunScene(run, options)._advance(run.t_end)  # every scan into the maps, no drawing
        scan_cpu = time.thread_time() - scan0

    robots = len(run.robots)
    load = os.getloadavg()[0]
    print(
        f"{run.t_end - run.t_start:.0f} s of {robots} robots ({log}): {frames} frames at "
        f"{width}x{height}, {args.fps:g} fps -> {args.format.upper()} ({size_mb:.1f} MB)"
    )
    print(
        f"render: {total_s:.1f} s wall, {frames / total_s:.0f} frames/s; CPU {cpu_s:.1f} s, of "
        f"which the drawing thread {main_s:.1f} s (the MP4 encoder runs in a second thread)"
    )
    print(
        f"split: read {read_s:.1f} s; drawing alone {draw_s:.1f} s wall, {draw_cpu:.1f} s CPU "
        f"({1000 * draw_cpu / frames:.1f} ms/frame); encoding and checking the rest"
    )
    if n_scans:
        print(f"maps: {n_scans} scans of {run.lidar.angles.size} beams rebuilt in {scan_cpu:.2f} s "
              f"CPU ({1000 * scan_cpu / n_scans:.2f} ms per scan)")  # fmt: skip
    verdict = "met" if total_s <= TARGET_S else "NOT met"
    print(
        f"target <= {TARGET_S:g} s: {verdict} (load average {load:.1f} on {os.cpu_count()} cores)"
    )


if __name__ == "__main__":
    main()
