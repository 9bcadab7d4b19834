"""Files and folders written whole or not at all: written beside their target under a hidden name, renamed into
place when complete.

A rename within one folder is atomic on POSIX: a reader sees the old target or
the new one, never half of either, and a process killed mid-write leaves only a
hidden temporary (`.NAME.partial-PID`, or a name with the caller's suffix) that
never looks like a result. Every writer of swerve that must not leave half a
result (results folders, JUnit files, reports, cached designs and roads, the
maneuver library) goes through these three.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

try:
    import fcntl
except ImportError:  # not POSIX: a live writer is told from an orphan by age alone
    fcntl = None

_UMASK_LOCK = threading.Lock()


def _temporary_beside(target: Path, suffix: str) -> tuple[int, Path]:
    """A new temporary file beside `target` (descriptor, path) with the permissions a plain `open` would give
    it under the process's umask: `mkstemp` makes it readable by its owner alone, which the result must not
    inherit (a results folder shared with a team, a CI reading a JUnit file as another user)."""
    handle, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
    with _UMASK_LOCK:  # the umask can only be read by setting it: set it back at once
        umask = os.umask(0o022)
        os.umask(umask)
    os.chmod(name, 0o666 & ~umask)
    return handle, Path(name)


@contextlib.contextmanager
def path_written_whole(target: Path, suffix: str = ".partial") -> Iterator[Path]:
    """A fresh temporary path beside `target` for a writer that takes a path (a tool, a library call).

    Parameters
    ----------
    target : Path
        Where the result goes; its folder is created if missing.
    suffix : str
        The temporary's name ending (a cache's orphan sweep looks for its own).

    On a normal exit the temporary replaces `target`; on any exception (an
    interrupt included) it is removed and `target` is left as it was.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = _temporary_beside(target, suffix)
    os.close(handle)
    try:
        yield temporary
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def open_written_whole(
    target: Path, mode: str = "wb", *, fsync: bool = False, lock: bool = False, suffix: str = ".partial"
) -> Iterator[IO]:
    """An open stream on a temporary beside `target`, renamed into place when the block ends normally.

    Parameters
    ----------
    target : Path
        Where the result goes; its folder is created if missing.
    mode : str
        "wb" or "w" (text, UTF-8).
    fsync : bool
        Flush the data to the disk before the rename, so that the new name never points at unwritten blocks
        after a power loss (for records a CI reads back).
    lock : bool
        Hold an exclusive `flock` on the temporary while it is written, and rename it before unlocking, so that
        another process's orphan sweep (`swerve.control.cache.remove_orphans`) leaves a live writer alone.
    suffix : str
        The temporary's name ending.

    On any exception the temporary is removed and `target` is left as it was.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode must be 'wb' or 'w', not {mode!r}")
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = _temporary_beside(target, suffix)
    locked = lock and fcntl is not None
    try:
        with os.fdopen(handle, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as stream:
            if locked:
                fcntl.flock(stream.fileno(), fcntl.LOCK_EX)
            yield stream
            stream.flush()
            if fsync:
                os.fsync(stream.fileno())
            if locked:
                os.replace(temporary, target)  # renamed while still locked: the lock goes with the closing
        if not locked:
            os.replace(temporary, target)  # (an open file cannot be renamed on every platform)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


class FolderWrittenWhole:
    """A folder written into a hidden sibling and renamed into place only when complete.

    `with FolderWrittenWhole(target) as work:` writes into `work`
    (`.NAME.partial-PID`); on a normal exit `work` replaces `target` (an old
    `target` is moved aside and removed only then, so a failed or killed run
    leaves the old results whole); on any exception, an interrupt included,
    `work` is removed. `written` then lists the final files.

    Parameters
    ----------
    target : Path
        The folder to write; its parent is created if missing.
    """

    def __init__(self, target: Path):
        self.target = Path(target)
        self.work = self.target.parent / f".{self.target.name}.partial-{os.getpid()}"
        self.written: list[Path] = []

    def __enter__(self) -> Path:
        self.target.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(self.work, ignore_errors=True)
        self.work.mkdir()
        return self.work

    def __exit__(self, kind, error, trace) -> None:
        if kind is not None:
            shutil.rmtree(self.work, ignore_errors=True)
            return
        old = self.target.parent / f".{self.target.name}.old-{os.getpid()}"
        if self.target.exists():
            os.replace(self.target, old)
        os.replace(self.work, self.target)
        shutil.rmtree(old, ignore_errors=True)
        self.written = sorted(self.target.iterdir())
