"""Writing pictures, videos and bags: the output kind from the file name, staged writes.

Every output is written inside a new temporary folder beside the target (same file
system), under the target's own name (so OpenCV and the bag writers see the right
extension), and renamed onto the target only when complete. Anything else -- an error, a
failed check, Ctrl-C -- removes the temporary folder, so no partial file is ever left
under the target's name. An existing target is refused before any work unless
``overwrite``; an unwritable folder is reported at the same time.

Videos: MP4 with OpenCV's ``VideoWriter`` (``mp4v``, MPEG-4 part 2), GIF with OpenCV's
animation encoder (all frames held in memory: :data:`GIF_MAX_BYTES` bounds it). After
writing, the file is opened again with ``cv2.VideoCapture`` and its frame count checked.
"""

from __future__ import annotations

import enum
import os
import queue
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from collabslam.errors import OutputExistsError, RenderError
from collabslam.render.draw import Image, encode_png

#: Progress callback: (frames done, frames in all).
Progress = Callable[[int, int], None]

#: GIF frames are kept in memory until the end (OpenCV's encoder takes them all at once).
GIF_MAX_BYTES = 1_500_000_000


class OutputKind(str, enum.Enum):
    """What ``-o`` writes, chosen by the file's extension."""

    PNG = "png"
    GIF = "gif"
    MP4 = "mp4"
    MCAP = "mcap"
    BAG = "bag"

    @staticmethod
    def of(path: Path) -> OutputKind | None:
        try:
            return OutputKind(path.suffix.lower().lstrip("."))
        except ValueError:
            return None

    @property
    def is_video(self) -> bool:
        return self in (OutputKind.GIF, OutputKind.MP4)

    @property
    def is_bag(self) -> bool:
        return self in (OutputKind.MCAP, OutputKind.BAG)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def staged(target: str | Path, *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a path named like ``target`` inside a fresh temporary folder beside it; on a
    clean exit move what was written there onto ``target``.

    Raises
    ------
    OutputExistsError
        ``target`` exists and ``overwrite`` is False (checked first).
    RenderError
        The folder cannot be created or written to, ``target`` is a folder, or the body
        wrote nothing.
    """
    target = Path(target)
    if target.is_dir():
        raise RenderError("is a folder; give a file name", path=target)
    if target.exists() and not overwrite:
        raise OutputExistsError("exists", path=target)  # the CLI adds the flag
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    except OSError as exc:
        raise RenderError(f"cannot write here ({exc.strerror})", path=target) from None
    try:
        tmp = folder / target.name
        yield tmp
        if not tmp.exists():
            raise RenderError("nothing was written", path=target)
        if tmp.is_file():
            tmp.chmod(0o666 & ~_umask())
        try:
            os.replace(tmp, target)
        except OSError as exc:
            raise RenderError(f"cannot write here ({exc.strerror})", path=target) from None
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@dataclass(frozen=True, slots=True)
class Written:
    """What a writer produced: frames, the frame size and the seconds it took."""

    frames: int
    width: int
    height: int
    seconds: float


def write_png(img: Image, path: Path) -> Written:
    """One frame as PNG."""
    start = time.perf_counter()
    try:
        path.write_bytes(encode_png(img))
    except OSError as exc:
        raise RenderError(f"cannot write ({exc.strerror})", path=path) from None
    return Written(1, img.shape[1], img.shape[0], time.perf_counter() - start)


def check_video_size(kind: OutputKind, width: int, height: int, frames: int) -> None:
    """Refuse, before any work, a video the writers cannot make.

    Raises
    ------
    RenderError
        An MP4 with an odd width or height (MPEG-4 needs even sizes), or a GIF whose frames
        would not fit in :data:`GIF_MAX_BYTES` of memory.
    """
    if kind is OutputKind.MP4 and (width % 2 or height % 2):
        raise RenderError(f"MP4 frames need an even width and height, got {width}x{height}")
    if kind is OutputKind.GIF and frames * width * height * 3 > GIF_MAX_BYTES:
        need = frames * width * height * 3 / 1e9
        raise RenderError(
            f"a GIF of {frames} frames at {width}x{height} needs {need:.1f} GB of memory "
            f"(limit {GIF_MAX_BYTES / 1e9:.1f} GB): lower --fps or --size, raise --speed, "
            "or write .mp4"
        )


def write_video(
    frames: Iterable[Image],
    path: Path,
    kind: OutputKind,
    *,
    fps: float,
    count: int,
    progress: Progress | None = None,
) -> Written:
    """Write ``count`` frames (RGB, all one size) as MP4 or GIF at ``fps``, then open the
    file again and check its frame count.

    Raises
    ------
    RenderError
        The writer cannot be opened, a frame has another size, or the file read back does
        not hold ``count`` frames.
    """
    start = time.perf_counter()
    if kind is OutputKind.MP4:
        size = _write_mp4(frames, path, fps=fps, count=count, progress=progress)
    elif kind is OutputKind.GIF:
        size = _write_gif(frames, path, fps=fps, count=count, progress=progress)
    else:
        raise RenderError(f"{kind.value} is not a video format", path=path)
    found = video_frame_count(path)
    if found != count:
        raise RenderError(f"wrote {count} frames but the file holds {found}", path=path)
    return Written(count, size[0], size[1], time.perf_counter() - start)


def video_frame_count(path: Path) -> int:
    """Frames in a video file, as OpenCV's reader sees them (-1 if it cannot open it)."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return -1
        return int(round(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
    finally:
        cap.release()


class _Encoder:
    """An ``mp4v`` VideoWriter fed by a thread, so that encoding one frame overlaps drawing
    the next (OpenCV releases the GIL; on two cores this takes the encoder's 5-6 ms per
    720p frame off the drawing loop). The queue is short: at most a few frames in memory."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        self.writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
        if not self.writer.isOpened():
            raise RenderError("OpenCV cannot open an mp4v video writer", path=path)
        self.queue: queue.Queue[Image | None] = queue.Queue(maxsize=4)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="mp4-encoder", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while (img := self.queue.get()) is not None:
            if self.error is None:
                try:
                    self.writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                except BaseException as exc:  # handed to the drawing thread
                    self.error = exc

    def write(self, img: Image) -> None:
        if self.error is not None:
            raise self.error
        self.queue.put(img)

    def close(self) -> None:
        """Finish the queued frames (the sentinel goes last), then release the file."""
        self.queue.put(None)
        self.thread.join()
        self.writer.release()
        if self.error is not None:
            raise self.error


def _write_mp4(
    frames: Iterable[Image], path: Path, *, fps: float, count: int, progress: Progress | None
) -> tuple[int, int]:
    encoder: _Encoder | None = None
    size = (0, 0)
    done = 0
    try:
        for img in frames:
            if encoder is None:
                size = (img.shape[1], img.shape[0])
                encoder = _Encoder(path, fps, size)
            if (img.shape[1], img.shape[0]) != size:
                raise RenderError(f"frame {done} has another size than the first", path=path)
            encoder.write(img)
            done += 1
            if progress is not None:
                progress(done, count)
    finally:
        if encoder is not None:
            encoder.close()
    if done == 0:
        raise RenderError("no frames to write", path=path)
    return size


def _write_gif(
    frames: Iterable[Image], path: Path, *, fps: float, count: int, progress: Progress | None
) -> tuple[int, int]:
    anim = cv2.Animation()
    kept = []
    for done, img in enumerate(frames, start=1):
        kept.append(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        if progress is not None:
            progress(done, count)
    if not kept:
        raise RenderError("no frames to write", path=path)
    anim.frames = kept
    anim.durations = [int(round(1000.0 / fps))] * len(kept)
    anim.loop_count = 0
    if not cv2.imwriteanimation(str(path), anim):
        raise RenderError("OpenCV could not encode the GIF", path=path)
    return (kept[0].shape[1], kept[0].shape[0])


def frames_of(render: Callable[[float], Image], times: np.ndarray) -> Iterator[Image]:
    """Frames ``render(t)`` for each time, lazily."""
    for t in times:
        yield render(float(t))
