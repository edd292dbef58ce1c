"""The list of streams or clips of a file, with filters by subject, class and flag (Qt-free).

Rows come from each stream's attributes and segment table (``EditSession.state``), never from
its frames, so a file of long streams lists at once. The rows follow the edits: the model
listens to the session and rebuilds the row of the stream that changed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from labeler.edits import BAD, EditSession
from labeler.qa import still_missing
from touche.data import CLASSES, SegmentFlag

ANY = ""


@dataclass(frozen=True)
class Row:
    name: str
    subject: str
    seconds: float
    frames: int
    class_counts: dict[str, int] = field(default_factory=dict)  # gestures; mocap: the clip's direction
    flags: tuple[str, ...] = ()  # stream flags ("bad") and the names of segment flags present
    kind: str = ""  # mocap clip kind
    segments: int = 0

    @property
    def classes_text(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in self.class_counts.items() if v)


def _row(session: EditSession, name: str) -> Row:
    st = session.state(name)
    a = st.attrs
    flags = list(st.flags)
    if session.kind == "gestures":
        seg = st.segments
        counts = np.bincount(seg["label"].astype(int), minlength=len(CLASSES))[: len(CLASSES)]
        cc = {CLASSES[i]: int(counts[i]) for i in range(1, len(CLASSES))}
        bits = int(np.bitwise_or.reduce(seg["flags"])) if len(seg) else 0
        flags += [f.name.lower() for f in SegmentFlag if bits & f and f.name]
        return Row(name, str(a.get("subject", "")), st.duration, st.n_frames, cc, tuple(flags), "", len(seg))
    direction = int(a.get("direction", 0) or 0)
    cc = {CLASSES[direction]: 1} if direction else {}
    if still_missing(a.get("cleaning"))[0]:
        flags.append("still_missing")
    return Row(name, str(a.get("subject", "")), st.duration, st.n_frames, cc, tuple(flags), str(a.get("kind", "")))


class BrowserModel:
    """Rows of the file and the filters over them."""

    def __init__(self, session: EditSession) -> None:
        self.session = session
        self.subject = ANY
        self.cls = ANY
        self.flag = ANY
        self._rows: dict[str, Row] = {}
        self._listeners: list[Callable[[], None]] = []
        self.refresh()
        session.subscribe(self._on_session)

    def subscribe(self, listener: Callable[[], None]) -> None:
        self._listeners.append(listener)

    def _emit(self) -> None:
        for fn in list(self._listeners):
            fn()

    def _on_session(self, what: str, stream: str | None) -> None:
        if what == "saved":
            self.refresh()
        elif stream is not None and what in ("segments", "flags", "trim"):
            self._rows[stream] = _row(self.session, stream)
            self._emit()

    def refresh(self) -> None:
        self._rows = {n: _row(self.session, n) for n in self.session.names()}
        self._emit()

    # --- filters -----------------------------------------------------------------------
    def set_filter(self, *, subject: str | None = None, cls: str | None = None, flag: str | None = None) -> None:
        if subject is not None:
            self.subject = subject
        if cls is not None:
            self.cls = cls
        if flag is not None:
            self.flag = flag
        self._emit()

    def subjects(self) -> list[str]:
        return sorted({r.subject for r in self._rows.values()})

    def classes(self) -> list[str]:
        if self.session.kind == "gestures":
            return list(CLASSES[1:])
        return sorted({r.kind for r in self._rows.values()} | {c for r in self._rows.values() for c in r.class_counts})

    def flags(self) -> list[str]:
        known = [BAD] + [f.name.lower() for f in SegmentFlag if f.name] + ["still_missing"]
        present = {f for r in self._rows.values() for f in r.flags}
        return [f for f in known if f in present] + ["unflagged"]

    def _keep(self, r: Row) -> bool:
        if self.subject and r.subject != self.subject:
            return False
        if self.cls and not (r.class_counts.get(self.cls, 0) > 0 or r.kind == self.cls):
            return False
        if self.flag == "unflagged":
            return not r.flags
        return not (self.flag and self.flag not in r.flags)

    def rows(self) -> list[Row]:
        return [r for r in self._rows.values() if self._keep(r)]

    def all_rows(self) -> list[Row]:
        return list(self._rows.values())
