"""``collabslam render`` in two calls: open a source (a run log or laser records) as a
scene, then write it to a picture, a video or a bag.

::

    source = open_source(Path("runs/demo/log.jsonl"), RenderOptions())
    with output.staged(Path("runs/demo/run.mp4")) as tmp:
        write(source, tmp, OutputKind.MP4, fps=10)
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from collabslam.errors import RenderError
from collabslam.geometry import Pose2D
from collabslam.io import mapio
from collabslam.render import export, output
from collabslam.render.output import OutputKind, Progress, Written
from collabslam.render.run import Run, read_run
from collabslam.render.scene import Overlay, RenderOptions, RunScene, ScanScene, frame_times
from collabslam.render.sources import SourceOptions, alignment, read_records, read_tum


@dataclass(frozen=True, slots=True)
class Source:
    """An opened source: the scene that draws it, its time span (s) and notes to print
    (automatic choices, an unfinished log, ...)."""

    path: Path
    scene: RunScene | ScanScene
    run: Run | None
    t_start: float
    t_end: float
    notes: tuple[str, ...] = field(default=())


def is_run_log(path: Path) -> bool:
    """A run log (``*.jsonl``) or a run folder (holding ``log.jsonl``)."""
    return path.suffix.lower() == ".jsonl" or (path.is_dir() and (path / "log.jsonl").exists())


def open_source(
    path: Path,
    options: RenderOptions,
    *,
    truth_map: Path | None = None,
    scan_options: SourceOptions | None = None,
    map_pose: Pose2D | None = None,
    trajectory: Path | None = None,
) -> Source:
    """Open a run log (``truth_map`` replaces the header's scenario map) or laser records
    (``truth_map`` drawn underneath, its frame at ``map_pose`` in the odometry frame;
    ``trajectory`` a TUM file drawn as a second trail). For laser records, the map and
    trajectory are placed by ``map_pose`` when given, else by aligning the trajectory's
    pose at the first scan with the odometry (:func:`~collabslam.render.sources.alignment`),
    else at the first scan's odometry pose (the frame ``collabslam slam`` writes maps in).

    Raises
    ------
    LogFormatError, BagError, MapFormatError, RenderError
        Unreadable inputs.
    """
    if is_run_log(path):
        if trajectory is not None or map_pose is not None:
            raise RenderError("a trajectory and a map pose apply to bags, not to run logs")
        run = read_run(path, truth=truth_map)
        scene = RunScene(run, options)
        notes = list(run.notes)
        return Source(path, scene, run, run.t_start, run.t_end, tuple(notes))
    loaded = read_records(path, scan_options or SourceOptions())
    records = loaded.records
    traj = read_tum(trajectory) if trajectory is not None else None
    place = map_pose
    if place is None:
        place = alignment(traj, records) if traj is not None else records.scans[0].odom
    overlay = Overlay(
        grid=mapio.read(truth_map) if truth_map is not None else None,
        grid_pose=place,
        trajectory=traj.placed(place) if traj is not None else None,
        label=f"trajectory {trajectory.name}" if trajectory is not None else "",
    )
    notes = list(loaded.chosen)
    dropped = getattr(records, "dropped", 0)
    if dropped:
        notes.append(f"{dropped} scans outside the odometry's time span were dropped")
    scans = ScanScene(records, options, overlay=overlay, name=path.name)
    return Source(path, scans, None, 0.0, scans.t_end, tuple(notes))


def time_span(
    source: Source, *, t_from: float | None = None, t_to: float | None = None
) -> tuple[float, float]:
    """The [from, to] seconds to draw, checked against the source's span."""
    a = source.t_start if t_from is None else t_from
    b = source.t_end if t_to is None else t_to
    span = f"{source.t_start:.1f} .. {source.t_end:.1f} s"
    if not (math.isfinite(a) and math.isfinite(b)):
        raise RenderError("--from and --to must be finite")
    if a < source.t_start - 1e-9 or a > source.t_end + 1e-9:
        raise RenderError(f"--from {a:g} s lies outside the source's time span ({span})")
    if b < a:
        raise RenderError(f"--to {b:g} s is before --from {a:g} s")
    return a, min(b, source.t_end)


def write(
    source: Source,
    path: Path,
    kind: OutputKind,
    *,
    at: float | None = None,
    fps: float = 10.0,
    speed: float = 1.0,
    t_from: float | None = None,
    t_to: float | None = None,
    export_options: export.ExportOptions | None = None,
    progress: Progress | None = None,
) -> Written | export.ExportSummary:
    """Write ``source`` to ``path`` as ``kind``: a PNG of the frame at ``at`` (default: the
    last), a GIF / MP4 of the frames from ``t_from`` to ``t_to`` every ``speed / fps``
    seconds, or (run logs only) a ROS 2 MCAP / ROS 1 bag.

    Raises
    ------
    RenderError
        A time outside the source, a video the writers cannot make, or a bag export of
        something that is not a run.
    """
    scene = source.scene
    if kind.is_bag:
        if source.run is None:
            raise RenderError(
                f"exporting to .{kind.value} needs a run log; {source.path} holds laser records"
            )
        return export.export_run(
            source.run, path, ros1=kind is OutputKind.BAG, options=export_options,
            progress=progress,
        )  # fmt: skip
    if kind is OutputKind.PNG:
        t = source.t_end if at is None else at
        if not (source.t_start - 1e-9 <= t <= source.t_end + 1e-9):
            raise RenderError(
                f"--time {t:g} s lies outside the source's time span "
                f"({source.t_start:.1f} .. {source.t_end:.1f} s)"
            )
        start = time.perf_counter()
        done = output.write_png(scene.frame(t), path)
        return dataclasses.replace(done, seconds=time.perf_counter() - start)
    a, b = time_span(source, t_from=t_from, t_to=t_to)
    times = frame_times(a, b, fps=fps, speed=speed)
    opts = scene.options
    output.check_video_size(kind, opts.width, opts.height, len(times))
    return output.write_video(
        output.frames_of(scene.frame, times), path, kind, fps=fps, count=len(times),
        progress=progress,
    )  # fmt: skip
