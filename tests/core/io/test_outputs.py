"""The one write path: outputs checked up front, sets committed or rolled back together."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from collabslam.errors import OutputError, OutputExistsError
from collabslam.geometry import Pose2D
from collabslam.grid import OccupancyGrid
from collabslam.io import mapio, outputs


def test_check_target_names_each_problem(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    (tmp_path / "dir").mkdir()
    with pytest.raises(OutputError, match="not a folder"):
        outputs.check_target(tmp_path / "file" / "a" / "b.txt", overwrite=True)
    with pytest.raises(OutputError, match="is a directory"):
        outputs.check_target(tmp_path / "dir", overwrite=True)
    with pytest.raises(OutputExistsError, match="exists"):
        outputs.check_target(tmp_path / "file", overwrite=False)
    with pytest.raises(OutputError, match="NUL byte"):
        outputs.check_target(tmp_path / "a\0b", overwrite=True)
    assert outputs.check_target(tmp_path / "new" / "deep" / "x.txt", overwrite=False)
    with pytest.raises(OutputError, match="named twice"):
        outputs.check_outputs([tmp_path / "x", tmp_path / "." / "x"], overwrite=True)


def test_a_failed_rename_puts_back_what_was_already_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_bytes(b"old a")
    real = os.replace

    def replace(src: str | Path, dst: str | Path) -> None:
        if Path(dst) == b:
            raise OSError(28, "No space left on device")
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with outputs.OutputSet([a, b], overwrite=True) as out:
        out.stage_bytes(a, b"new a")
        out.stage_bytes(b, b"new b")
        with pytest.raises(OutputError, match=r"b\.txt: cannot write \(No space left"):
            out.commit()
    assert a.read_bytes() == b"old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]  # no temporaries


def test_leaving_the_block_without_commit_leaves_nothing(tmp_path: Path) -> None:
    with (
        pytest.raises(KeyboardInterrupt),
        outputs.OutputSet([tmp_path / "a"], overwrite=False) as out,
    ):
        out.stage_bytes(tmp_path / "a", b"x")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_a_failed_yaml_leaves_no_orphan_image(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    grid = OccupancyGrid(np.zeros((3, 4), np.int8), 0.1, Pose2D())
    real = Path.write_bytes

    def write_bytes(self: Path, data: bytes) -> int:
        if data.startswith(b"image:"):
            raise OSError(30, "Read-only file system")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", write_bytes)
    with pytest.raises(OutputError, match=r"m\.yaml: cannot write \(Read-only file system\)"):
        mapio.write(tmp_path / "m.yaml", grid)
    assert list(tmp_path.iterdir()) == []


def test_written_files_get_the_umask_mode(tmp_path: Path) -> None:
    path = outputs.write_bytes(tmp_path / "x.bin", b"1")
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
