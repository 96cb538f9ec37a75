"""The one write path for every output file.

A command names all its outputs before it starts working (:func:`check_outputs`, or an
:class:`OutputSet`), so an output that exists (without ``overwrite``), is a directory, lies
under a regular file or in a folder it cannot write is refused at once, as one line, and no
work is wasted. Each file is then written to a temporary file in its own folder
(``.<name>.<random>.tmp``) and renamed into place, so no file is ever half-written; a set of
files that belong together (a map's YAML and image, a merged map and its overlay, a SLAM map
and its probabilities) is committed together: if any write or rename fails, the files
already renamed are put back as they were and the temporaries are deleted.

Every ``OSError`` of writing (read-only, a full disk, permission) becomes an
:class:`~collabslam.errors.OutputError` naming the file.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> with OutputSet([d / "a.txt", d / "b.txt"], overwrite=False) as out:
...     out.stage_bytes(d / "a.txt", b"a")
...     out.stage_bytes(d / "b.txt", b"b")
...     written = out.commit()
>>> sorted(p.name for p in d.iterdir())
['a.txt', 'b.txt']
>>> OutputSet([d / "a.txt"], overwrite=False)
Traceback (most recent call last):
...
collabslam.errors.OutputExistsError: ...a.txt: exists
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType

from collabslam.errors import OutputError, OutputExistsError
from collabslam.io.textio import printable


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_target(path: str | Path, *, overwrite: bool) -> Path:
    """Check that ``path`` can be written as a file (module docstring); returns it.

    Raises
    ------
    OutputExistsError
        It exists and ``overwrite`` is False.
    OutputError
        It is a directory, a folder on its way is a regular file, or its nearest existing
        folder is not writable.
    """
    target = Path(path)
    if "\0" in str(target):
        raise OutputError("output path contains a NUL byte", path=printable(target))
    if str(target) in ("", "."):
        raise OutputError("output path is empty", path=target)
    if target.is_dir():
        raise OutputError("is a directory, expected a file to write", path=target)
    if target.exists() and not overwrite:
        raise OutputExistsError("exists", path=target)
    folder = target.parent
    while not folder.exists() and not folder.is_symlink() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise OutputError(f"cannot create it: {folder} is not a folder", path=target)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write in folder {folder} (permission denied)", path=target)
    return target


def check_outputs(paths: Iterable[str | Path], *, overwrite: bool) -> list[Path]:
    """:func:`check_target` for each output of a command; the same file named twice is an
    error too."""
    seen: dict[Path, Path] = {}
    out = []
    for p in paths:
        target = check_target(p, overwrite=overwrite)
        key = target.resolve() if target.parent.exists() else target.absolute()
        if key in seen:
            raise OutputError(f"named twice as an output (also {seen[key]})", path=target)
        seen[key] = target
        out.append(target)
    return out


def _make_folder(target: Path) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create its folder ({_reason(exc)})", path=target) from None


def _temporary(target: Path) -> Path:
    _make_folder(target)
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError(f"cannot write ({_reason(exc)})", path=target) from None
    os.close(fd)
    tmp = Path(name)
    # mkstemp creates 0600; give the file the mode a plain open() would (0666 less umask).
    with contextlib.suppress(OSError):
        tmp.chmod(0o666 & ~_umask())
    return tmp


class OutputSet:
    """A command's output files, checked up front and committed all together.

    Use as a context manager: leaving the block without :meth:`commit` (an error, Ctrl-C)
    deletes every temporary file, so nothing of the set appears.
    """

    def __init__(self, targets: Iterable[str | Path], *, overwrite: bool) -> None:
        self.targets = check_outputs(targets, overwrite=overwrite)
        self.overwrite = overwrite
        self._staged: dict[Path, Path] = {}

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.discard()

    def _own(self, target: str | Path) -> Path:
        t = Path(target)
        if t not in self.targets:
            raise ValueError(f"{t} is not one of this set's outputs {self.targets}")
        return t

    @contextlib.contextmanager
    def staged_path(self, target: str | Path) -> Iterator[Path]:
        """A temporary path beside ``target`` for a writer that needs a file name; it is
        renamed onto ``target`` at :meth:`commit`. An ``OSError`` of the body becomes an
        :class:`OutputError` naming ``target``."""
        t = self._own(target)
        previous = self._staged.pop(t, None)
        if previous is not None:
            previous.unlink(missing_ok=True)
        tmp = _temporary(t)
        try:
            yield tmp
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise OutputError(f"cannot write ({_reason(exc)})", path=t) from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        self._staged[t] = tmp

    def stage_bytes(self, target: str | Path, payload: bytes) -> None:
        """Write ``payload`` to a temporary file for ``target``."""
        with self.staged_path(target) as tmp:
            tmp.write_bytes(payload)

    def commit(self) -> list[Path]:
        """Rename every staged file onto its target, in staging order; returns them.

        If a rename fails, the targets already replaced get their old contents back (or are
        removed if they did not exist) and :class:`OutputError` is raised.
        """
        done: list[tuple[Path, Path | None]] = []
        try:
            for target, tmp in self._staged.items():
                backup = self._backup(target)
                try:
                    os.replace(tmp, target)
                except OSError:
                    if backup is not None:
                        backup.unlink(missing_ok=True)
                    raise
                done.append((target, backup))
        except OSError as exc:
            failed = next(t for t in self._staged if t not in {d for d, _ in done})
            for target, backup in reversed(done):
                with contextlib.suppress(OSError):
                    if backup is not None:
                        os.replace(backup, target)
                    else:
                        target.unlink()
            self.discard()
            raise OutputError(f"cannot write ({_reason(exc)})", path=failed) from None
        for _, backup in done:
            if backup is not None:
                backup.unlink(missing_ok=True)
        committed = [t for t, _ in done]
        self._staged.clear()
        return committed

    @staticmethod
    def _backup(target: Path) -> Path | None:
        """A hard link (or copy) of an existing target, to restore it on a failed commit."""
        if not target.exists():
            return None
        backup = target.with_name(f".{target.name}.{os.getpid()}.bak")
        backup.unlink(missing_ok=True)
        try:
            os.link(target, backup)
        except OSError:
            shutil.copy2(target, backup)
        return backup

    def discard(self) -> None:
        """Delete every staged temporary file (the targets are untouched)."""
        for tmp in self._staged.values():
            tmp.unlink(missing_ok=True)
        self._staged.clear()


def write_bytes(target: str | Path, payload: bytes, *, overwrite: bool = True) -> Path:
    """Write one file through a temporary file and a rename (checked as above)."""
    with OutputSet([target], overwrite=overwrite) as out:
        out.stage_bytes(target, payload)
        return out.commit()[0]


def remove_stale(paths: Iterable[Path]) -> None:
    """Delete files of an earlier run that the new outputs do not replace (so a run folder
    never mixes two runs); a file that cannot be deleted is an :class:`OutputError`."""
    for p in paths:
        try:
            p.unlink(missing_ok=True)
        except OSError as exc:
            raise OutputError(
                f"cannot remove this output of an earlier run ({_reason(exc)})", path=p
            ) from None
