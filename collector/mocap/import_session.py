"""``ImportSession``: the Qt-free model of the Import page.

It holds the files to import, the mapping and rate, the result of each import (cleaning report,
cleaned markers, mapped clip) and what the user looks at (file, marker, frame). Views subscribe
with :meth:`subscribe` and get an event name: ``"files"``, ``"result"``, ``"selection"``,
``"frame"``, ``"error"``, ``"warning"`` (a take cleaned but not mapped: the mapping does not fit
it), ``"progress"`` and ``"running"``.

:meth:`start` imports in a background job (:mod:`collector.mocap.import_job`): the caller's
timer calls :meth:`poll`, results arrive take by take, and :meth:`cancel` stops after the
take in hand. :meth:`run` and :meth:`run_all` import in the caller's process (scripts, tests).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from collector.mocap.import_display import TakeDisplay, crop_offset
from collector.mocap.import_job import import_or_clean, options_spec, read_take, take_spec
from collector.mocap.importer import ImportOptions, Take, TakeResult, format_report
from collector.mocap.mapping import Mapping, load_mapping
from collector.mocap.markers import Markers
from touche import ToucheError
from touche.data import Dataset
from touche.data.store import default_writer
from touche.live import Job
from touche.observers import Observers
from touche.skeleton import PARENTS, Skeleton

Listener = Callable[[str], None]

# clip kinds named in file names: whole words (or camelCase parts) of the file's stem
KIND_WORDS = (
    ("attack", re.compile(r"attack\w*|strikes?|striking|slash\w*|thrust\w*")),
    ("defence", re.compile(r"defen[cs]e\w*|defend\w*|block\w*|parr(?:y|ies|ied|ying)")),
    ("walk", re.compile(r"walk\w*")),
    ("idle", re.compile(r"idle\w*")),
)


def kind_from_name(path: str | os.PathLike) -> str | None:
    """The clip kind a file's name names (``walk_02.c3d`` -> walk, ``BlockHigh.c3d`` ->
    defence), the first one it names, or None."""
    for word in re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])", Path(path).stem):
        for kind, pattern in KIND_WORDS:
            if pattern.fullmatch(word.lower()):
                return kind
    return None


class ImportSession:
    def __init__(self, options: ImportOptions | None = None) -> None:
        self.options = options or ImportOptions()
        self.takes: list[Take] = []
        self.results: dict[int, TakeResult] = {}
        self.current: int | None = None
        self.marker: str | None = None
        self.frame = 0
        self.last_error = ""
        self.last_warning = ""
        self.skeleton: Skeleton | None = None  # of the mapped clips: one for the whole file
        self.saved = True  # no imported clip waits to be saved
        self.progress = (0, 0, "")  # takes done, takes in the job, the file in hand
        self._report_texts: dict[int, str] = {}  # formatted by the import job
        self._landed: dict[int, dict] = {}  # take_done events whose files are not read yet
        self._displays: dict[int, TakeDisplay | None] = {}  # what the 3D view and plot draw, per take
        self._job: Job | None = None
        self._job_takes: list[int] = []  # the job's take i is self.takes[self._job_takes[i]]
        self._folder: Path | None = None
        self._observers = Observers()

    # --- observers -----------------------------------------------------------------------
    def subscribe(self, fn: Listener) -> None:
        self._observers.add(fn)

    def _emit(self, event: str) -> None:
        self._observers.notify(event)

    def _fail(self, message: str) -> None:
        self.last_error = message
        self._emit("error")

    def _warn_unfit(self, index: int, report: dict) -> None:
        """A take landed cleaned but not mapped: say so (event ``"warning"``)."""
        if report.get("mapping_error"):
            self.last_warning = f"{self.takes[index].path.name}: cleaned only, the mapping does not fit it (its report says why)"
            self._emit("warning")

    # --- files and options ---------------------------------------------------------------
    def add_files(self, paths: list[str | os.PathLike], kind: str = "defence", direction: int | str = 0) -> None:
        """Add takes; each gets the kind its file name names (see :func:`kind_from_name`), else ``kind``."""
        for p in paths:
            try:
                self.takes.append(Take(Path(p), kind=kind_from_name(p) or kind, direction=direction))
            except ToucheError as e:
                self._fail(str(e))
        if self.current is None and self.takes:
            self.current = 0
        self._emit("files")
        self._emit("selection")

    def remove(self, index: int) -> None:
        """Take a file off the list (a running import skips it or drops its result)."""
        if not 0 <= index < len(self.takes):
            return
        del self.takes[index]

        def shift(d: dict) -> dict:
            return {(i if i < index else i - 1): v for i, v in d.items() if i != index}

        self.results, self._report_texts, self._landed = shift(self.results), shift(self._report_texts), shift(self._landed)
        self._displays = shift(self._displays)
        self._job_takes = [-1 if i == index else i - 1 if i > index else i for i in self._job_takes]
        if not self.takes:
            self.current = None
        elif self.current is not None and (self.current > index or self.current == len(self.takes)):
            self.current -= 1
        if self.skeleton is not None and not self.results and not self._landed:
            self.skeleton = None
        self.saved = self.saved or not self.has_clips()
        self.frame = 0
        if self.current is not None:
            r = self._load(self.current)
            if r is not None:
                self._default_marker(r)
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
        """Use ``mapping`` (a Mapping, a file, or None: clean only) for the next import; the
        results so far were made with the old one and are forgotten."""
        if self.running:
            self._fail("an import is running: cancel it before changing the mapping")
            return
        try:
            self.options.mapping = load_mapping(mapping) if isinstance(mapping, (str, os.PathLike)) else mapping
        except ToucheError as e:
            self._fail(str(e))
            return
        self._forget_results()
        self._emit("files")
        self._emit("result")

    def clear_mapping(self) -> None:
        self.set_mapping(None)

    def _forget_results(self) -> None:
        self.results.clear()
        self._report_texts.clear()
        self._landed.clear()
        self._displays.clear()
        self.skeleton = None
        self.saved = True

    # --- running -------------------------------------------------------------------------
    def run(self, index: int | None = None) -> TakeResult | None:
        """Import one take here, in this process."""
        index = self.current if index is None else index
        if index is None:
            return None
        r = import_or_clean(self.takes[index], self.options)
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
        self._displays.pop(index, None)
        if r.clip is not None:
            self.saved = False
        self._emit("files")
        if index == self.current:  # the result on show changed
            self._default_marker(r)
            self.frame = 0
            self._emit("result")
        if r.error:
            self._fail(r.error)
        self._warn_unfit(index, r.report)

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
                self.progress = (ev["index"] + 1, self.progress[1], "")
                if index < 0:  # removed from the list while it was imported
                    self._emit("progress")
                    continue
                self.results.pop(index, None)
                self._displays.pop(index, None)
                self._landed[index] = ev
                self._report_texts[index] = ev.get("report_text") or ""
                if ev.get("clip"):
                    self.saved = False
                self._emit("files")
                if index == self.current:
                    self._emit("result")
                if ev.get("error"):
                    self._fail(ev["error"])
                self._warn_unfit(index, ev.get("report") or {})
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
        r = self.results.get(index)
        if ev is None and r is None:
            return "not imported"
        error, clip, report = (ev.get("error"), ev.get("clip"), ev.get("report") or {}) if ev is not None else (r.error, r.clip, r.report)
        if error:
            return "error"
        if clip:
            return "mapped"
        return "cleaned, not mapped" if report.get("mapping_error") else "cleaned"

    def mapping_problem(self, index: int | None = None) -> str:
        """Why the mapping did not fit take ``index`` (the current one), or ''."""
        index = self.current if index is None else index
        ev = self._landed.get(index) if index is not None else None
        r = self.results.get(index) if index is not None else None
        report = (ev.get("report") or {}) if ev is not None else r.report if r is not None else {}
        return str(report.get("mapping_error") or "")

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
        problem = r.report.get("mapping_error")
        head = f"cleaned only, not mapped: the mapping does not fit\n  {problem}\n\n" if problem else ""
        return f"{r.take.path}\n\n{head}{text}"

    def display(self, index: int | None = None) -> TakeDisplay | None:
        """What the views draw of take ``index`` (the current one): markers, gaps, frames;
        None for a take without markers (BVH, an error, not imported)."""
        index = self.current if index is None else index
        r = self._load(index)
        if r is None or r.error or not isinstance(r.raw, Markers) or r.cleaned is None or not r.raw.n_markers:
            return None
        if index not in self._displays:
            rate = r.clip.fps if r.clip is not None else r.cleaned.rate
            self._displays[index] = TakeDisplay(r.raw, r.cleaned, r.report, crop_offset(r.raw, r.take.start), rate)
        return self._displays[index]

    def trajectory(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None:
        """((t, before (T, 3)), (t, after (T', 3))) of the selected marker, metres, Y up, on the
        raw file's time axis."""
        d = self.display()
        if d is None or self.marker not in d.raw.labels:
            return None
        i = d.raw.labels.index(self.marker)
        before = d.raw.positions[:, i] * d.scale @ d.up.T
        j = d.column[i]
        if j < 0:
            return (d.raw.time(), before), (np.zeros(0), np.zeros((0, 3)))
        return (d.raw.time(), before), (d.cleaned.time() + d.offset / d.raw.rate, d.cleaned.positions[:, j])

    def gaps(self) -> list[tuple[float, float, str | None]]:
        """(t0, t1, fill method or None for open) of each gap of the selected marker, seconds."""
        d = self.display()
        return d.gaps(self.marker) if d is not None and self.marker in d.raw.labels else []

    def fill_summaries(self) -> dict[str, dict[str, int]]:
        """Raw marker label -> frames per fill method (and "open") of the current take."""
        d = self.display()
        return {} if d is None else {lab: d.fill_summary(lab) for lab in d.raw.labels}

    def n_frames(self) -> int:
        """Frames of the view: the mapped clip's, else the cleaned markers' (no mapping)."""
        r = self.result()
        if r is None or r.error:
            return 0
        if r.clip is not None:
            return r.clip.n_frames
        return r.cleaned.n_frames if r.cleaned is not None else 0

    def frame_rate(self) -> float:
        r = self.result()
        if r is None or r.error:
            return 0.0
        return r.clip.fps if r.clip is not None else r.cleaned.rate if r.cleaned is not None else 0.0

    def markers_frame(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(points (M, 3), states (M,)) of the raw markers at the frame, in the frame the
        skeleton is drawn in (``import_display``: recorded, filled by a method, or missing)."""
        d = self.display()
        if d is None or not d.consistent or self.n_frames() == 0:
            return None
        return d.markers_at(self.frame)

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
