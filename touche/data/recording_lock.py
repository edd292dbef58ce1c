"""The lock a live recording holds, so that nobody recovers or edits a file being written.

The writer takes an exclusive ``flock`` on a sibling ``.NAME.lock`` (holding its process id)
for as long as it records; the kernel drops the lock when the writer exits or is killed, so a
lock file left by ``kill -9`` is stale and harmless. The lock is on a separate file, not on
the HDF5 file itself, because libhdf5 takes and drops its own ``flock`` on the data file, and
SWMR readers (a live view) must keep opening it. Where the filesystem cannot lock, recording
goes on without a lock (a warning says so) and :func:`holder` sees none.
"""

from __future__ import annotations

import fcntl
import os
import time
import warnings
from pathlib import Path

_OPEN = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def lock_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(f".{path.name}.lock")


class RecordingLock:
    """Hold the recording lock of ``path`` (``acquire`` raises ``BlockingIOError`` when held)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = lock_path(path)
        self._fd: int | None = None

    def acquire(self) -> RecordingLock:
        try:
            fd = os.open(self.path, _OPEN, 0o644)
        except OSError as e:
            warnings.warn(f"{self.path}: cannot create the recording lock ({e.strerror}); recording without it",
                          RuntimeWarning, stacklevel=2)
            return self
        try:
            _lock_soon(fd)
        except BlockingIOError:
            os.close(fd)
            raise
        except OSError as e:  # a filesystem without flock
            os.close(fd)
            warnings.warn(f"{self.path}: cannot lock ({e.strerror}); recording without a lock", RuntimeWarning, stacklevel=2)
            return self
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        self.path.unlink(missing_ok=True)  # while still held: nobody takes a lock on a dying file
        os.close(self._fd)
        self._fd = None


def _lock_soon(fd: int, tries: int = 20) -> None:
    """Exclusive lock, retried for ~0.2 s: :func:`holder` may be peeking with a shared lock."""
    for i in range(tries):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if i == tries - 1:
                raise
            time.sleep(0.01)


def holder(path: str | os.PathLike) -> int | str | None:
    """The process id (or ``"unknown"``) of another live process holding ``path``'s lock, else
    ``None`` (this process's own lock, during a recovery, does not count)."""
    lock = lock_path(path)
    try:
        fd = os.open(lock, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return None  # no lock file: nobody records (or the lock could not be made)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = os.read(fd, 32).decode("ascii", "replace").strip()
            if not text.isdigit():
                return "unknown"
            return None if int(text) == os.getpid() else int(text)
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)
