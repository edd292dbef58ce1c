"""The callbacks a Qt-free model (a page's session, a background job) tells about its changes.

A model keeps one :class:`Observers` and calls :meth:`Observers.notify` with what changed; the
Qt views subscribe in their constructor. A callback may subscribe or unsubscribe while it runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Observers:
    """A list of callbacks, called in the order they were added."""

    def __init__(self) -> None:
        self._fns: list[Callable[..., Any]] = []

    def add(self, fn: Callable[..., Any]) -> None:
        self._fns.append(fn)

    def remove(self, fn: Callable[..., Any]) -> None:
        if fn in self._fns:
            self._fns.remove(fn)

    def notify(self, *args: Any) -> None:
        for fn in list(self._fns):
            fn(*args)
