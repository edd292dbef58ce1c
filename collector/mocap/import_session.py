"""``ImportSession``: the Qt-free model of the Import page.

It holds the files to import, the mapping and rate, the result of each import (cleaning report,
cleaned markers, mapped clip) and what the user looks at (file, marker, frame). Views subscribe
with :meth:`subscribe` and get an event name: ``"files"``, ``"result"``, ``"selection"``,
``"frame"``, ``"error"``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from collector.mocap.bvh import BvhClip
from collector.mocap.importer import ImportOptions, Take, TakeResult, format_report, import_take, write_dataset
from collector.mocap.mapping import Mapping, load_mapping, up_to_y
from collector.mocap.markers import Markers
from touche import ToucheError
from touche.skeleton import PARENTS

Listener = Callable[[str], None]


class ImportSession:
    def __init__(self, options: ImportOptions | None = None) -> None:
        self.options = options or ImportOptions()
        self.takes: list[Take] = []
        self.results: dict[int, TakeResult] = {}
        self.current: int | None = None
        self.marker: str | None = None
        self.frame = 0
        self.last_error = ""
        self._listeners: list[Listener] = []

    # --- observers -----------------------------------------------------------------------
    def subscribe(self, fn: Listener) -> None:
        self._listeners.append(fn)

    def _emit(self, event: str) -> None:
        for fn in list(self._listeners):
            fn(event)

    def _fail(self, message: str) -> None:
        self.last_error = message
        self._emit("error")

    # --- files and options ---------------------------------------------------------------
    def add_files(self, paths: list[str | os.PathLike], kind: str = "defence", direction: int | str = 0) -> None:
        for p in paths:
            try:
                self.takes.append(Take(Path(p), kind=kind, direction=direction))
            except ToucheError as e:
                self._fail(str(e))
        if self.current is None and self.takes:
            self.current = 0
        self._emit("files")
        self._emit("selection")

    def remove(self, index: int) -> None:
        del self.takes[index]
        self.results = {(i if i < index else i - 1): r for i, r in self.results.items() if i != index}
        if not self.takes:
            self.current = None
        elif self.current is not None and self.current >= len(self.takes):
            self.current = len(self.takes) - 1
        self._emit("files")
        self._emit("selection")

    def set_take(self, index: int, *, kind: str | None = None, direction: int | str | None = None) -> None:
        """Change a take's clip kind or direction (an imported clip follows without re-import)."""
        old = self.takes[index]
        try:
            new = Take(old.path, kind=kind or old.kind, direction=old.direction if direction is None else direction,
                       name=old.name, mapping=old.mapping, start=old.start, stop=old.stop)
        except ToucheError as e:
            self._fail(str(e))
            return
        self.takes[index] = new
        r = self.results.get(index)
        if r is not None:
            r.take = new
            if r.clip is not None:
                r.clip = r.clip.replace(kind=new.kind, direction=new.direction)
        self._emit("files")

    def set_mapping(self, mapping: Mapping | str | os.PathLike | None) -> None:
        try:
            self.options.mapping = load_mapping(mapping) if isinstance(mapping, (str, os.PathLike)) else mapping
        except ToucheError as e:
            self._fail(str(e))
            return
        self.results.clear()
        self._emit("files")
        self._emit("result")

    def set_fps(self, fps: float) -> None:
        self.options.fps = float(fps)
        self.results.clear()
        self._emit("result")

    # --- running -------------------------------------------------------------------------
    def run(self, index: int | None = None) -> TakeResult | None:
        index = self.current if index is None else index
        if index is None:
            return None
        r = import_take(self.takes[index], self.options)
        if r.ok and r.mapped is not None and self.options.skeleton is None:
            self.options.skeleton = r.mapped.skeleton  # one skeleton for the whole file
        self.results[index] = r
        if index == self.current:
            self._default_marker(r)
            self.frame = 0
        self._emit("files")
        self._emit("result")
        if r.error:
            self._fail(r.error)
        return r

    def run_all(self) -> None:
        for i in range(len(self.takes)):
            self.run(i)

    def save(self, path: str | os.PathLike) -> int:
        ordered = [self.results[i] for i in sorted(self.results)]
        return write_dataset(ordered, path, overwrite=True)

    # --- what is shown -------------------------------------------------------------------
    def select(self, index: int) -> None:
        self.current = index
        r = self.results.get(index)
        if r is not None:
            self._default_marker(r)
        self.frame = 0
        self._emit("selection")

    def select_marker(self, label: str) -> None:
        self.marker = label
        self._emit("selection")

    def set_frame(self, frame: int) -> None:
        n = self.n_frames()
        self.frame = int(np.clip(frame, 0, max(n - 1, 0)))
        self._emit("frame")

    def result(self) -> TakeResult | None:
        return None if self.current is None else self.results.get(self.current)

    def status(self, index: int) -> str:
        r = self.results.get(index)
        if r is None:
            return "not imported"
        if r.error:
            return "error"
        return "mapped" if r.clip is not None else "cleaned"

    def marker_labels(self) -> list[str]:
        r = self.result()
        if r is None or not isinstance(r.raw, Markers):
            return []
        return list(r.raw.labels)

    def _default_marker(self, r: TakeResult) -> None:
        if isinstance(r.raw, Markers) and r.raw.n_markers:
            if self.marker not in r.raw.labels:
                # the marker with the most missing samples shows the cleaning best
                self.marker = r.raw.labels[int(np.argmax(r.raw.missing.sum(axis=0)))]
        else:
            self.marker = None

    def report_text(self) -> str:
        r = self.result()
        if self.current is None:
            return "No file."
        if r is None:
            return f"{self.takes[self.current].path}\n\nNot imported yet."
        if r.error:
            return f"{r.take.path}\n\nerror: {r.error}"
        return f"{r.take.path}\n\n{format_report(r.report)}"

    def trajectory(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None:
        """((t, before (T, 3)), (t, after (T', 3))) of the selected marker, metres, Y up."""
        r = self.result()
        if r is None or not isinstance(r.raw, Markers) or r.cleaned is None or self.marker is None:
            return None
        raw = r.raw
        i = raw.labels.index(self.marker)
        up = r.report.get("units", {}).get("up_axis", "Z")
        before = raw.in_metres().positions[:, i] @ up_to_y(up).T
        renamed = r.report.get("labels", {}).get("renamed", {})
        name = renamed.get(self.marker, self.marker)
        if name not in r.cleaned.labels:
            return (raw.time(), before), (np.zeros(0), np.zeros((0, 3)))
        after = r.cleaned.positions[:, r.cleaned.labels.index(name)]
        return (raw.time(), before), (r.cleaned.time(), after)

    def n_frames(self) -> int:
        r = self.result()
        return 0 if r is None or r.clip is None else r.clip.n_frames

    def skeleton_frame(self) -> tuple[np.ndarray, tuple[int, ...], np.ndarray | None, np.ndarray | None] | None:
        """(joint_pos (J, 3), parents, sword (2, 3) | None, opponent_sword | None) of the frame."""
        r = self.result()
        if r is None or r.clip is None:
            return None
        c, f = r.clip, min(self.frame, r.clip.n_frames - 1)
        absent = c.attrs
        sword = None if absent.get("sword") == "absent" else c.sword[f]
        opp = None if absent.get("opponent_sword") == "absent" else c.opponent_sword[f]
        return c.joint_pos[f], PARENTS, sword, opp

    def source_kind(self) -> str:
        r = self.result()
        if r is None or r.raw is None:
            return ""
        return "bvh" if isinstance(r.raw, BvhClip) else "markers"
