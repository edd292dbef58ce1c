"""The Label page's edits of segments: on the selection (one undoable edit per command), the
context menu of the label track, and the keys that call them.

``SegmentCommands`` is a mixin of :class:`labeler.ui.page.LabelPage`: it uses the page's
``session`` (the ``EditSession``), ``stream``, ``model`` (the ``TimelineModel``, whose
``selection`` is the set of selected segments) and ``_edit`` (run a command, report it).
"""

from __future__ import annotations

import numpy as np
from PySide6 import QtWidgets

from labeler.edits import BAD
from touche.data import CLASSES, SegmentFlag

# the flags a curator sets by hand (the sampler's own ones can be corrected too)
MENU_FLAGS = (SegmentFlag.BAD, SegmentFlag.WRONG_DIRECTION, SegmentFlag.HESITATION, SegmentFlag.REDO,
              SegmentFlag.TOO_SHORT, SegmentFlag.TOO_LONG, SegmentFlag.TRACKING_LOST, SegmentFlag.DEVICE_LOST,
              SegmentFlag.INCOMPLETE)


def flag_label(flag: SegmentFlag) -> str:
    return flag.name.lower().replace("_", " ")


class SegmentCommands:
    # --- what is selected ------------------------------------------------------------------
    def selected_segments(self, quiet: bool = False) -> list[int]:
        """The selected segments, in order (empty, with a hint, when there are none)."""
        indices = self.model.selected_indices() if self.model is not None else []
        if not indices and not quiet:
            self.statusMessage.emit("select a segment first (click it, Ctrl+click, Shift+click, or Tab)", 3000)
        return indices

    def _selected(self) -> int:
        """The one segment a command that takes one applies to (the last selected)."""
        if self.model is None:
            return -1
        if self.model.selected < 0:
            self.statusMessage.emit("select a segment first (click it, or Tab)", 3000)
        return self.model.selected

    def _each(self, fn, *args) -> None:
        indices = self.selected_segments()
        if indices:
            self._edit(fn, self.stream, indices if len(indices) > 1 else indices[0], *args)

    # --- commands on the selection ---------------------------------------------------------
    def set_class(self, c: int) -> None:
        """The class of the selected segments (and of the segments drawn next)."""
        self.current_class = c
        if self.selected_segments(quiet=True):
            self._each(self.session.set_class, c)
        self._show_frame()

    def set_prompted(self, c: int) -> None:
        self._each(self.session.set_prompted, c)

    def toggle_flag(self, flag: SegmentFlag) -> None:
        """Set ``flag`` on every selected segment, or clear it when they all have it."""
        indices = self.selected_segments()
        if indices:
            on = not self._all_have(indices, flag)
            self._edit(self.session.set_segment_flag, self.stream, indices if len(indices) > 1 else indices[0], flag, on)

    def toggle_segment_bad(self) -> None:
        self.toggle_flag(SegmentFlag.BAD)

    def delete(self) -> None:
        if self.selected_segments():
            self._each(self.session.delete)
            self.model.select(-1, jump=False)

    def _all_have(self, indices: list[int], flag: SegmentFlag) -> bool:
        flags = self.session.segments(self.stream)["flags"][indices]
        return bool(np.all(flags & int(flag)))

    # --- commands on one segment -----------------------------------------------------------
    def split(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.split, self.stream, i, self.model.playhead)

    def merge(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.merge, self.stream, i)

    def derive_progress(self) -> None:
        i = self._selected()
        if i >= 0:
            self._edit(self.session.derive_progress, self.stream, i)

    # --- commands on the stream ------------------------------------------------------------
    def toggle_stream_bad(self) -> None:
        if self.session is not None and self.stream:
            bad = BAD not in self.session.state(self.stream).flags
            self._edit(self.session.mark_stream_bad, self.stream, bad)

    def trim_to_view(self) -> None:
        if self.model is not None:
            a, z = self.model.view_frames()
            self._edit(self.session.trim, self.stream, a, min(z, self.model.n_frames))

    def clamp_boundary(self, index: int, side: str, frame: int) -> int:
        """A dragged boundary stops at the neighbouring segment and keeps its segment one frame long."""
        seg = self.session.segments(self.stream)
        if side == "start":
            lo = int(seg["stop"][index - 1]) if index > 0 else 0
            hi = int(seg["stop"][index]) - 1
        else:
            lo = int(seg["start"][index]) + 1
            hi = int(seg["start"][index + 1]) if index + 1 < len(seg) else self.model.n_frames
        return int(np.clip(frame, lo, hi))

    # --- menus -----------------------------------------------------------------------------
    def add_class_menu(self, menu: QtWidgets.QMenu, title: str, apply, current: int | None, none: bool) -> None:
        sub = menu.addMenu(title)
        for c in range(0 if none else 1, len(CLASSES)):
            a = sub.addAction(CLASSES[c], lambda c=c: apply(c))
            a.setCheckable(True)
            a.setChecked(current == c)

    def add_flags_menu(self, menu: QtWidgets.QMenu, indices: list[int]) -> None:
        sub = menu.addMenu("Flags")
        for flag in MENU_FLAGS:
            a = sub.addAction(flag_label(flag), lambda f=flag: self.toggle_flag(f))
            a.setCheckable(True)
            a.setChecked(bool(indices) and self._all_have(indices, flag))

    def segment_menu(self, index: int, frame: int) -> QtWidgets.QMenu:
        """The label track's context menu for segment ``index`` (-1: empty ground) at ``frame``;
        a right-click in the selection edits every selected segment."""
        menu = QtWidgets.QMenu(self)
        s, name = self.session, self.stream
        if index >= 0 and s.kind == "gestures":
            if index not in self.model.selection:
                self.model.select(index, jump=False)
            indices = self.model.selected_indices()
            seg = s.segments(name)
            one = len(indices) == 1
            if not one:
                menu.addSection(f"{len(indices)} segments")
            same = lambda key: int(seg[key][indices[0]]) if len(set(seg[key][indices].tolist())) == 1 else None  # noqa: E731
            self.add_class_menu(menu, "Class", self.set_class, same("label"), none=False)
            self.add_class_menu(menu, "Prompted", self.set_prompted, same("prompted"), none=True)
            self.add_flags_menu(menu, indices)
            bad = self._all_have(indices, SegmentFlag.BAD)
            menu.addAction("Unmark bad" if bad else "Mark bad", self.toggle_segment_bad)
            menu.addAction("Delete", self.delete)
            if one:
                menu.addAction("Split here", lambda: self._edit(s.split, name, index, frame))
                menu.addAction("Merge with next", lambda: self._edit(s.merge, name, index))
                menu.addAction("Re-derive progress", lambda: self._edit(s.derive_progress, name, index))
        elif s.kind == "gestures":
            starts = s.segments(name)["start"]
            after = starts[starts > frame]
            z = int(min(frame + int(self.model.fps), self.model.n_frames, *(after[:1].tolist())))
            menu.addAction(f"Add a {CLASSES[self.current_class]} segment here (up to 1 s)",
                           lambda: self._edit(s.add_segment, name, frame, z, self.current_class))
        menu.addSeparator()
        bad_stream = BAD in s.state(name).flags
        menu.addAction("Unmark stream bad" if bad_stream else "Mark stream bad",
                       lambda: self._edit(s.mark_stream_bad, name, not bad_stream))
        return menu
