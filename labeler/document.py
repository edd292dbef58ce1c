"""``LabelDocument``: the Qt-free model of the Label page: which file is open, and its edits.

It holds at most one :class:`~labeler.edits.EditSession`. Opening another file or closing
replaces it; whether unsaved edits may be dropped is the caller's question to ask first
(:attr:`dirty`), never this model's decision. Listeners hear ``"opened"``, ``"closed"``,
``"saved"`` and everything the edit session says (``what``, ``stream``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from labeler.edits import EditSession

Listener = Callable[[str, str | None], None]


class LabelDocument:
    def __init__(self) -> None:
        self.session: EditSession | None = None
        self._listeners: list[Listener] = []

    def subscribe(self, fn: Listener) -> None:
        self._listeners.append(fn)

    def _emit(self, what: str, stream: str | None = None) -> None:
        for fn in list(self._listeners):
            fn(what, stream)

    @property
    def path(self) -> Path | None:
        return None if self.session is None else self.session.path

    @property
    def dirty(self) -> bool:
        return self.session is not None and self.session.dirty

    def open(self, path: str | os.PathLike) -> EditSession:
        """Open ``path`` (a bad file raises a one-line ``DatasetError`` and changes nothing)."""
        session = EditSession(path)
        self._drop()
        self.session = session
        session.subscribe(self._emit)
        self._emit("opened")
        return session

    def save(self) -> None:
        if self.session is not None:
            self.session.save()

    def save_as(self, path: str | os.PathLike) -> None:
        if self.session is not None:
            self.session.save_as(path)
            self._emit("opened")

    def close(self) -> None:
        if self.session is not None:
            self._drop()
            self._emit("closed")

    def _drop(self) -> None:
        if self.session is not None:
            self.session.unsubscribe(self._emit)
            self.session.close()
            self.session = None
