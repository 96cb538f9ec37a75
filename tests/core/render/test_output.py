"""Staged outputs (no partial files, refusals before work) and video frame counts."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from collabslam.errors import OutputExistsError, RenderError
from collabslam.render import output
from collabslam.render.output import OutputKind


def frames(n: int, w: int = 64, h: int = 48) -> list[np.ndarray]:
    out = []
    for k in range(n):
        img = np.zeros((h, w, 3), np.uint8)
        img[:, : (k + 1) * w // n] = (255, 0, 0)  # a bar growing frame by frame
        out.append(img)
    return out


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_staged_renames_on_success_and_refuses_to_clobber(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "a.png"
    with output.staged(target) as tmp:
        assert tmp.name == "a.png" and tmp.parent.parent == target.parent
        tmp.write_bytes(b"one")
    assert target.read_bytes() == b"one" and leftovers(target.parent) == ["a.png"]
    with pytest.raises(OutputExistsError, match=r"a\.png: exists$"), output.staged(target):
        raise AssertionError("the body must not run")
    with output.staged(target, overwrite=True) as tmp:
        tmp.write_bytes(b"two")
    assert target.read_bytes() == b"two"


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_staged_leaves_nothing_on_failure(tmp_path: Path, error: BaseException) -> None:
    target = tmp_path / "a.mp4"
    target.write_bytes(b"old")
    with pytest.raises(type(error)), output.staged(target, overwrite=True) as tmp:
        tmp.write_bytes(b"half")
        raise error
    assert target.read_bytes() == b"old" and leftovers(tmp_path) == ["a.mp4"]


def test_staged_unwritable_and_folder_targets(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with (
        pytest.raises(RenderError, match="cannot write here"),
        output.staged(tmp_path / "file" / "a.png"),
    ):
        pass
    with pytest.raises(RenderError, match="is a folder"), output.staged(tmp_path):
        pass
    with pytest.raises(RenderError, match="nothing was written"), output.staged(tmp_path / "b.png"):
        pass
    assert leftovers(tmp_path) == ["file"]


@pytest.mark.parametrize("kind", [OutputKind.MP4, OutputKind.GIF])
def test_video_has_every_frame(tmp_path: Path, kind: OutputKind) -> None:
    path = tmp_path / f"v.{kind.value}"
    calls: list[tuple[int, int]] = []
    done = output.write_video(
        iter(frames(12)), path, kind, fps=5.0, count=12, progress=lambda d, n: calls.append((d, n))
    )
    assert done.frames == 12 and (done.width, done.height) == (64, 48)
    assert output.video_frame_count(path) == 12 and calls[-1] == (12, 12)
    cap = cv2.VideoCapture(str(path))
    cap.set(cv2.CAP_PROP_POS_FRAMES, 11)
    ok, last = cap.read()
    cap.release()
    assert ok and last.shape == (48, 64, 3)
    # the last frame is the full bar, in red (BGR on disk): the colours went the right way
    assert last[:, :, 2].mean() > 200 and last[:, :, 0].mean() < 60


def test_gif_frame_durations(tmp_path: Path) -> None:
    path = tmp_path / "v.gif"
    output.write_video(iter(frames(4)), path, OutputKind.GIF, fps=4.0, count=4)
    ok, anim = cv2.imreadanimation(str(path))
    assert ok and len(anim.frames) == 4 and list(anim.durations) == [250] * 4


def test_frame_count_mismatch_and_sizes_are_errors(tmp_path: Path) -> None:
    with pytest.raises(RenderError, match="holds 3"):
        output.write_video(iter(frames(3)), tmp_path / "v.mp4", OutputKind.MP4, fps=5, count=4)
    mixed = [*frames(2), frames(1, w=32)[0]]
    with pytest.raises(RenderError, match="another size"):
        output.write_video(iter(mixed), tmp_path / "w.mp4", OutputKind.MP4, fps=5, count=3)
    with pytest.raises(RenderError, match="even width"):
        output.check_video_size(OutputKind.MP4, 641, 480, 10)
    with pytest.raises(RenderError, match="GB of memory"):
        output.check_video_size(OutputKind.GIF, 1920, 1080, 2000)
    output.check_video_size(OutputKind.GIF, 640, 360, 600)


def test_output_kind_by_extension() -> None:
    assert OutputKind.of(Path("a/run.MP4")) is OutputKind.MP4
    mcap, gif = OutputKind.of(Path("run.mcap")), OutputKind.of(Path("x.gif"))
    assert mcap is not None and mcap.is_bag and gif is not None and gif.is_video
    assert OutputKind.of(Path("run.avi")) is None
