"""All-or-nothing file output: write to a temporary file in the target directory, then rename.

``os.replace`` within one directory is atomic on POSIX and Windows, so a reader (or a crash) never
sees a half-written file. :class:`StagedOutputs` extends that to a *set* of files (all outputs of one
stereo pair): every file is written to its temporary name first and the renames happen only once all
of them succeeded; on any error the temporaries are removed and no target is touched.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterator


def temp_path_for(path: str | os.PathLike) -> Path:
    """Create (empty) and return a unique hidden temporary file next to ``path``.

    The temporary name keeps ``path``'s suffix (``.x.1a2b.tmp.png``) so writers that look at the
    extension still pick the right format.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def _remove_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on error it is deleted."""
    tmp = temp_path_for(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


class StagedOutputs:
    """Stage several output files and publish them together (or not at all).

    Usage::

        with StagedOutputs() as out:
            write_pfm(out.stage("a_disp.pfm"), disp)
            write_png(out.stage("a_disp.png"), disp)
        # both files now exist; if anything raised, neither was created or changed

    ``written`` lists the published target paths after a successful exit.
    """

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []  # (temporary, target)
        self.written: list[Path] = []

    def stage(self, path: str | os.PathLike) -> Path:
        """Return a temporary path to write ``path``'s content to."""
        target = Path(path)
        tmp = temp_path_for(target)
        self._staged.append((tmp, target))
        return tmp

    def write_with(self, path: str | os.PathLike, writer: Callable[[Path], object]) -> None:
        """Call ``writer(tmp_path)`` for ``path``."""
        writer(self.stage(path))

    def discard(self) -> None:
        for tmp, _ in self._staged:
            _remove_quietly(tmp)
        self._staged.clear()

    def commit(self) -> list[Path]:
        try:
            for tmp, _ in self._staged:
                if not tmp.exists() or tmp.stat().st_size == 0:
                    raise OSError(f"output {tmp} was not written")
            for tmp, target in self._staged:
                os.replace(tmp, target)
                self.written.append(target)
        finally:
            self.discard()  # no-op for the renamed ones (already gone)
        return self.written

    def __enter__(self) -> "StagedOutputs":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
