"""``ImportSession``: the Qt-free model of the Import page.

It holds the files to import, the mapping and rate, the result of each import (cleaning report,
cleaned markers, mapped clip) and what the user looks at (file, marker, frame). Views subscribe
with :meth:`subscribe` and get an event name: ``"files"``, ``"result"``, ``"selection"``,
``"frame"``, ``"error"``, ``"progress"`` and ``"running"``.

:meth:`start` imports in a background job (:mod:`collector.mocap.import_job`): the caller's
timer calls :meth:`poll`, results arrive take by take, and :meth:`cancel` stops after the
take in hand. :meth:`run` and :meth:`run_all` import in the caller's process (scripts, tests).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from collector.mocap.import_job import options_spec, read_take, take_spec
from collector.mocap.importer import ImportOptions, Take, TakeResult, format_report, import_take
from collector.mocap.mapping import Mapping, load_mapping, up_to_y
from collector.mocap.markers import Markers
from touche import ToucheError
from touche.data import Dataset
from touche.data.store import default_writer
from touche.live import Job
from touche.skeleton import PARENTS, Skeleton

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
        self.skeleton: Skeleton | None = None  # of the mapped clips: one for the whole file
        self.saved = True  # no imported clip waits to be saved
        self.progress = (0, 0, "")  # takes done, takes in the job, the file in hand
        self._report_texts: dict[int, str] = {}  # formatted by the import job
        self._landed: dict[int, dict] = {}  # take_done events whose files are not read yet
        self._job: Job | None = None
        self._job_takes: list[int] = []  # the job's take i is self.takes[self._job_takes[i]]
        self._folder: Path | None = None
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
        self._report_texts = {(i if i < index else i - 1): t for i, t in self._report_texts.items() if i != index}
        self._landed = {(i if i < index else i - 1): e for i, e in self._landed.items() if i != index}
        if not self.takes:
            self.current = None
        elif self.current is not None and self.current >= len(self.takes):
            self.current = len(self.takes) - 1
        self._emit("files")
        self._emit("selection")

    def set_take(self, index: int, *, kind: str | None = None, direction: int | str | None = None) -> None:
        """Change a take's clip kind or direction (an imported clip follows without re-import)."""
        old = self.takes[index]
        self._load(index)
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
        self._forget_results()
        self._emit("files")
        self._emit("result")

    def _forget_results(self) -> None:
        self.results.clear()
        self._report_texts.clear()
        self._landed.clear()
        self.skeleton = None
        self.saved = True

    # --- running -------------------------------------------------------------------------
    def run(self, index: int | None = None) -> TakeResult | None:
        """Import one take here, in this process."""
        index = self.current if index is None else index
        if index is None:
            return None
        r = import_take(self.takes[index], self.options)
        self._land(index, r, r.mapped.skeleton if r.ok and r.mapped is not None else None)
        return r

    def run_all(self) -> None:
        for i in range(len(self.takes)):
            self.run(i)

    def _land(self, index: int, r: TakeResult, skeleton: Skeleton | None) -> None:
        if skeleton is not None and self.options.skeleton is None:
            self.options.skeleton = skeleton  # one skeleton for the whole file
        if skeleton is not None and self.skeleton is None:
            self.skeleton = skeleton
        self.results[index] = r
        if r.clip is not None:
            self.saved = False
        self._emit("files")
        if index == self.current:  # the result on show changed
            self._default_marker(r)
            self.frame = 0
            self._emit("result")
        if r.error:
            self._fail(r.error)

    # --- in the background ---------------------------------------------------------------
    @property
    def running(self) -> bool:
        return self._job is not None and self._job.state == "running"

    def start(self, indices: list[int] | None = None) -> None:
        """Import the takes (all, or ``indices``) in a worker process; poll() brings the results."""
        if self.running:
            raise ToucheError("an import is running already")
        indices = list(range(len(self.takes))) if indices is None else list(indices)
        if not indices:
            return
        self._drop_folder()
        self._folder = Path(tempfile.mkdtemp(prefix="touche-import-"))
        self._job_takes = indices
        spec = {"takes": [take_spec(self.takes[i]) for i in indices], "options": options_spec(self.options),
                "folder": str(self._folder)}
        self._job = Job("collector.mocap.import_job:import_files", spec, name="import").start()
        self.progress = (0, len(indices), self.takes[indices[0]].path.name)
        self._emit("running")
        self._emit("progress")

    def poll(self) -> bool:
        """Take in the job's news; True while it runs."""
        if self._job is None:
            return False
        for ev in self._job.poll():
            kind = ev["type"]
            if kind == "take_started":
                self.progress = (self.progress[0], self.progress[1], Path(ev["path"]).name)
                self._emit("progress")
            elif kind == "take_done":
                # the files are read when the take is looked at or saved, so that a batch
                # landing costs the window next to nothing
                index = self._job_takes[ev["index"]]
                self.results.pop(index, None)
                self._landed[index] = ev
                self._report_texts[index] = ev.get("report_text") or ""
                if ev.get("clip"):
                    self.saved = False
                self._emit("files")
                if index == self.current:
                    self._emit("result")
                if ev.get("error"):
                    self._fail(ev["error"])
                self.progress = (ev["index"] + 1, self.progress[1], "")
                self._emit("progress")
            elif kind == "error":
                self._fail(ev["message"])
            elif kind == "exit":
                self._emit("running")
        return self.running

    def cancel(self) -> None:
        """Stop after the take in hand; the takes done so far stay."""
        if self._job is not None:
            self._job.cancel()

    def close(self) -> None:
        """Stop a running import and remove its files."""
        if self._job is not None:
            self._job.close()
            self._job = None
        self._drop_folder()

    def _drop_folder(self) -> None:
        if self._folder is not None and not self.running:
            shutil.rmtree(self._folder, ignore_errors=True)
            self._folder = None

    def _load(self, index: int | None) -> TakeResult | None:
        """The result of take ``index``, reading the files of a background import first."""
        if index is None:
            return None
        ev = self._landed.pop(index, None)
        if ev is not None:
            try:
                r, skeleton = read_take(self.takes[index], ev)
            except (ToucheError, OSError, ValueError) as e:
                r, skeleton = TakeResult(self.takes[index], error=f"{self.takes[index].path}: {e}"), None
            if skeleton is not None and self.skeleton is None:
                self.skeleton = skeleton
            self.results[index] = r
            if index == self.current:
                self._default_marker(r)
        return self.results.get(index)

    def has_clips(self) -> bool:
        return any(r.clip is not None for r in self.results.values()) or any(e.get("clip") for e in self._landed.values())

    def save(self, path: str | os.PathLike) -> int:
        """Write every imported clip to a mocap dataset at ``path`` (atomically); returns how many."""
        for i in list(self._landed):
            self._load(i)
        clips = [self.results[i].clip for i in sorted(self.results) if self.results[i].ok and self.results[i].clip]
        if not clips:
            raise ToucheError(f"{path}: no take imported with a mapping, nothing to save")
        names: dict[str, int] = {}
        with Dataset.create(path, "mocap", overwrite=True, writer=default_writer("touche import (page)")) as ds:
            ds.write_skeleton(self.skeleton)
            for clip in clips:
                k = names[clip.name] = names.get(clip.name, 0) + 1
                ds.write_clip(clip if k == 1 else clip.replace(name=f"{clip.name}_{k}"))
        self.saved = True
        return len(clips)

    # --- what is shown -------------------------------------------------------------------
    def select(self, index: int) -> None:
        self.current = index
        r = self._load(index)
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
        return self._load(self.current)

    def status(self, index: int) -> str:
        ev = self._landed.get(index)
        if ev is not None:
            return "error" if ev.get("error") else "mapped" if ev.get("clip") else "cleaned"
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
        text = self._report_texts.get(self.current) or format_report(r.report)
        return f"{r.take.path}\n\n{text}"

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
