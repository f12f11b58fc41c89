"""All-or-nothing file output: write to a temporary file in the target directory, then rename.

``os.replace`` within one directory is atomic on POSIX and Windows, so a reader (or a crash) never
sees a half-written file. :func:`publish_together` extends that to a *set* of files (all outputs of
one stereo pair): every destination is checked first, then the temporaries are renamed one by one,
and if a rename fails the ones already published are rolled back (removed, or the file they replaced
put back). :class:`StagedOutputs` stages such a set and publishes it on success.

Temporary files are named ``.NAME.frsnet-tmp-PID-XXXX.EXT`` (hidden, so the readers skip them; the
suffix is kept so writers that look at the extension pick the right format) and get the permissions
of the umask, like any other file the user creates (``mkstemp`` alone gives 0600). They are removed
on any error, Ctrl-C or SIGTERM: by the writer's own clean-up, and what an interrupt caught between two
of its lines by :func:`remove_own_temps`, which the CLI calls as it stops. Those a SIGKILL leaves behind
are removed by :func:`clean_stale_temps` the next time a command writes into the same folder.
"""
from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
from pathlib import Path
from typing import Callable, Iterable, Iterator

TMP_MARK = ".frsnet-tmp-"
_TMP_RE = re.compile(r"^\..*" + re.escape(TMP_MARK) + r"(\d+)-")


def _umask_mode() -> int:
    """``0o666`` less the process umask (read without changing it for more than an instant)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def is_temp_name(name: str) -> bool:
    """Whether ``name`` is one of our temporary files."""
    return _TMP_RE.match(name) is not None


# Every temporary file this process created and has not yet renamed or removed, by process id: the CLI
# removes what is left of its own when a SIGTERM or Ctrl-C ends it (:func:`remove_own_temps`). A name is
# recorded *before* the file is created, so an interrupt at any point between creating a file and the
# caller's own clean-up (a ``try`` it had not yet entered) cannot leave a file nobody knows about.
_LIVE: dict[str, int] = {}


def _forget(path: str | os.PathLike) -> None:
    _LIVE.pop(os.fspath(path), None)


def remove_own_temps() -> list[Path]:
    """Remove every temporary file this process created and still holds; returns the ones removed.

    For the moment a process is being stopped (SIGTERM, Ctrl-C): whatever a writer had staged is
    abandoned. Entries inherited from a parent through ``fork`` are left alone (they are the parent's).
    """
    pid, removed = os.getpid(), []
    for name, owner in list(_LIVE.items()):
        if owner != pid:
            continue
        with contextlib.suppress(OSError):
            os.unlink(name)
            removed.append(Path(name))
        _forget(name)
    return removed


def temp_path_for(path: str | os.PathLike) -> Path:
    """Create (empty) and return a unique hidden temporary file next to ``path``.

    The name is ``.NAME.frsnet-tmp-PID-XXXX.EXT``; its mode follows the umask (0644 under 022).
    """
    path = Path(path)
    pid = os.getpid()
    for _ in range(1000):
        token = secrets.token_hex(4)  # 8 random hex digits, as unguessable as mkstemp's
        tmp = os.path.join(path.parent, f".{path.name}{TMP_MARK}{pid}-{token}{path.suffix}")
        _LIVE[tmp] = pid  # recorded first: see _LIVE
        try:
            fd = os.open(tmp, os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
        except OSError as exc:  # not created: the name is not ours to sweep
            _forget(tmp)
            if isinstance(exc, FileExistsError):
                continue
            raise
        os.close(fd)  # 0o666 less the umask, as for any file the user creates
        return Path(tmp)
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(path.parent))


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists but belongs to someone else
        return True
    return True


def clean_stale_temps(directory: str | os.PathLike) -> list[Path]:
    """Remove temporary files in ``directory`` left by killed frsnet processes; returns them.

    Only names of :func:`is_temp_name` whose process id no longer runs are touched, so a command
    writing into the same folder at the same time keeps its own.
    """
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for e in entries:
        m = _TMP_RE.match(e.name)
        if m and not _pid_alive(int(m.group(1))):
            with contextlib.suppress(OSError):
                if not e.is_dir(follow_symlinks=False):
                    os.unlink(e.path)
                    removed.append(Path(e.path))
    return removed


def _remove_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink()
    _forget(path)


def check_destination(final: str | os.PathLike) -> None:
    """``OSError`` naming ``final`` if a file cannot be published there (a folder, or parent not writable)."""
    final = Path(final)
    if final.is_dir():
        raise IsADirectoryError(errno.EISDIR, "a directory is in the way", str(final))
    parent = final.parent
    if not parent.is_dir():
        raise FileNotFoundError(errno.ENOENT, "no such directory", str(parent))
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, "directory is not writable", str(parent))


def publish_together(items: Iterable[tuple[str | os.PathLike, str | os.PathLike]]) -> list[Path]:
    """Rename each ``(temporary, final)`` into place, all or none; returns the final paths.

    Every destination is checked first (:func:`check_destination`). A file a destination already
    holds is kept under a hard-linked backup name until all renames succeeded, so when a rename
    fails (or Ctrl-C comes) the published files are removed and the replaced ones restored; then
    the error is raised again. Temporaries are removed in every case.
    """
    items = [(Path(t), Path(f)) for t, f in items]
    backups: dict[int, Path] = {}
    done: list[int] = []
    try:
        for _, final in items:
            check_destination(final)
        for i, (_, final) in enumerate(items):
            if os.path.lexists(final):
                backup = temp_path_for(final)
                os.unlink(backup)
                try:
                    os.link(final, backup, follow_symlinks=False)
                    backups[i] = backup
                except OSError:  # no hard links here: the old file cannot be restored, go on without
                    _forget(backup)  # its name was unlinked above: nothing for the sweep to remove
        mode = _umask_mode()  # again here: a writer may have recreated the temporary file (0600)
        for i, (tmp, final) in enumerate(items):
            os.chmod(tmp, mode)
            os.replace(tmp, final)
            _forget(tmp)
            done.append(i)
    except BaseException:
        for i in reversed(done):
            final = items[i][1]
            with contextlib.suppress(OSError):
                if i in backups:
                    backup = backups.pop(i)
                    os.replace(backup, final)
                    _forget(backup)
                else:
                    final.unlink()
        raise
    finally:
        for tmp, _ in items:
            _remove_quietly(tmp)
        for b in backups.values():
            _remove_quietly(b)
    return [f for _, f in items]


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on error it is deleted."""
    tmp = temp_path_for(path)
    try:
        yield tmp
        publish_together([(tmp, path)])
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

    def unstage(self, path: str | os.PathLike) -> None:
        """Drop ``path`` from the unit (its temporary file, if written, is removed)."""
        target = Path(path)
        for tmp, t in [x for x in self._staged if x[1] == target]:
            _remove_quietly(tmp)
            self._staged.remove((tmp, t))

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
            self.written = publish_together(self._staged)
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
