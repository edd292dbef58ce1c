"""Outputs never written over inputs: the one check every writing command calls.

Two spellings name the same file when they resolve to the same real path (``./a.h5``,
``dir/../a.h5``, a symlink) or, for files that exist, to the same inode (a hard link).
:func:`refuse_overwriting_inputs` compares every output a command is about to write with
every input it reads, and with the other outputs, before any work starts.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from touche import ToucheError

PathLike = str | os.PathLike


class OutputError(ToucheError):
    """An output that would replace one of the command's inputs (or another output)."""


def same_file(a: PathLike, b: PathLike) -> bool:
    """True when ``a`` and ``b`` name the same file (real path, or inode when both exist)."""
    a, b = Path(a), Path(b)
    try:
        if os.path.samefile(a, b):
            return True
    except OSError:
        pass  # one of them does not exist (yet): compare the resolved spellings
    return os.path.realpath(a) == os.path.realpath(b)


def _labelled(items: Iterable[tuple[str, PathLike | None]]) -> list[tuple[str, Path]]:
    return [(label, Path(p)) for label, p in items if p is not None and str(p) != ""]


def refuse_overwriting_inputs(
    outputs: Iterable[tuple[str, PathLike | None]],
    inputs: Iterable[tuple[str, PathLike | None]],
) -> None:
    """Raise :class:`OutputError` if an output names an input, or two outputs name one file.

    ``outputs`` and ``inputs`` are ``(label, path)`` pairs such as ``("--out", "qa.json")``;
    ``None`` paths are skipped (an option not given).
    """
    outs, ins = _labelled(outputs), _labelled(inputs)
    for label, out in outs:
        for in_label, src in ins:
            if same_file(out, src):
                raise OutputError(
                    f"{out}: {label} is the same file as the {in_label} {src}; "
                    "refusing to write over an input (choose another output path)"
                )
    for i, (label, out) in enumerate(outs):
        for other_label, other in outs[i + 1:]:
            if same_file(out, other):
                raise OutputError(f"{out}: {label} and {other_label} name the same file; give them different paths")

