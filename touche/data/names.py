"""Names that become HDF5 groups or file names, and text that reaches a terminal.

A stream, clip, subject or split name is checked where it enters (the command line, a
manifest, a file being opened), never after a session has been recorded: it must be one
path component (no ``/``, not ``.`` or ``..``) without control, format (bidi overrides,
zero-width) or line-separator characters, so that it can neither leave its folder nor spoof
what ``touche info`` prints. :func:`printable` escapes such characters in text from files.
"""

from __future__ import annotations

import unicodedata

from touche import ToucheError

MAX_NAME_CHARS = 200
# Unicode categories refused in names and escaped on screen: control, format (bidi overrides,
# zero-width joiners), surrogates, private use, line and paragraph separators.
_HIDDEN = frozenset(("Cc", "Cf", "Cs", "Co", "Zl", "Zp"))


class BadNameError(ToucheError):
    """A name that cannot be used as a stream, clip, subject or file name."""


def name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a stream, clip, subject or split, or ``None``."""
    if not isinstance(name, str):
        return f"is a {type(name).__name__}, not text"
    if not name:
        return "is empty"
    if len(name) > MAX_NAME_CHARS:
        return f"is longer than {MAX_NAME_CHARS} characters"
    if name in (".", ".."):
        return "is a relative folder name"
    if "/" in name or "\\" in name:
        return "holds a path separator"
    if name != name.strip():
        return "starts or ends with white space"
    for ch in name:
        if unicodedata.category(ch) in _HIDDEN:
            return f"holds the invisible or control character U+{ord(ch):04X}"
    return None


def check_name(name: object, what: str) -> str:
    """``name`` if it is a valid name, else :class:`BadNameError` (``what``: "stream name", ...)."""
    problem = name_problem(name)
    if problem:
        raise BadNameError(f"{what} '{printable(name)}' {problem}; use letters, digits, '_', '-' or '.'")
    return name  # type: ignore[return-value]


def printable(text: object) -> str:
    """``text`` with control, bidi and other invisible characters escaped (``\\n``, ``\\u202e``)."""
    s = str(text)
    if s.isprintable():
        return s
    out = []
    for ch in s:
        if ch.isprintable():
            out.append(ch)
        elif ord(ch) < 0x100:
            out.append(ch.encode("unicode_escape").decode("ascii"))
        else:
            out.append(f"\\u{ord(ch):04x}" if ord(ch) <= 0xFFFF else f"\\U{ord(ch):08x}")
    return "".join(out)
