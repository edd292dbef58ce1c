"""Atomic file replacement: write beside the target, fsync, then ``os.replace``.

A crash or ``kill -9`` at any point leaves either the previous file or the new one, never a
half-written mix. Temporaries are named ``.NAME.tmp-PID`` (``.NAME.tmp-PID.K`` when that name
is taken) and are safe to delete. They are created exclusively (``O_CREAT | O_EXCL``, which
never follows a symlink), so a file or link planted under that name is never written through.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

_EXCLUSIVE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
_TRIES = 1000


def create_exclusive(path: Path, mode: int = 0o644) -> int:
    """Open a new file at ``path`` for writing; ``FileExistsError`` if anything is there."""
    return os.open(path, _EXCLUSIVE, mode)


def open_temp(path: Path) -> tuple[Path, int]:
    """Create a temporary sibling of ``path`` exclusively: its name and a writable descriptor."""
    path = Path(path)
    base = f".{path.name}.tmp-{os.getpid()}"
    for k in range(_TRIES):
        temp = path.with_name(base if k == 0 else f"{base}.{k}")
        try:
            return temp, create_exclusive(temp)
        except FileExistsError:
            continue  # a leftover or a planted link: never reuse it
    raise FileExistsError(17, f"no free temporary name beside it after {_TRIES} tries", str(path))


def temp_path_for(path: Path) -> Path:
    """Create an empty temporary sibling of ``path`` exclusively and return its name."""
    temp, fd = open_temp(path)
    os.close(fd)
    return temp


def fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def commit(temp: Path, target: Path) -> None:
    """Make ``temp`` durable and move it over ``target`` in one step."""
    if os.path.isdir(target):
        raise IsADirectoryError(21, "is a folder, not a file", str(target))
    fsync_file(temp)
    os.replace(temp, target)
    fsync_dir(Path(target).parent)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically, creating its folder; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temp, fd = open_temp(path)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        commit(temp, path)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    return path


def copy_for_edit(path: Path) -> Path:
    """Copy ``path`` to a temporary sibling to be edited and then committed."""
    temp = temp_path_for(path)
    try:
        shutil.copyfile(path, temp)
    except BaseException:
        temp.unlink(missing_ok=True)
        raise
    return temp
