"""Atomic file replacement: write beside the target, fsync, then ``os.replace``.

A crash or ``kill -9`` at any point leaves either the previous file or the new one, never a
half-written mix. Leftover temporaries are named ``.NAME.tmp-PID`` and are safe to delete.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path


def temp_path_for(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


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
    fsync_file(temp)
    os.replace(temp, target)
    fsync_dir(target.parent)


def copy_for_edit(path: Path) -> Path:
    """Copy ``path`` to a temporary sibling to be edited and then committed."""
    temp = temp_path_for(path)
    shutil.copyfile(path, temp)
    return temp
