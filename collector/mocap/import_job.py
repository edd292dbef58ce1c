"""The import as a background job: files are read, cleaned and mapped in a worker process.

A native reader that crashes (ezc3d on a corrupt C3D) takes down the worker, not the window,
and the window stays responsive during a long batch. Each take's results land as files in the
job's folder as soon as it is done, and a ``take_done`` event names them; the Import page's
model (:class:`~collector.mocap.import_session.ImportSession`) loads them back:

- ``take-N.npz``: the raw markers (``raw_positions`` (T, M, 3) in the file's units,
  ``raw_residuals`` (T, M)) and the cleaned markers (``clean_positions`` (T', M', 3), metres,
  Y up); plain arrays, read with ``allow_pickle=False``. Labels, rates and units are in the event.
- ``take-N.h5``: a mocap dataset holding the mapped clip and the skeleton (when mapped).

The event also carries the report formatted as text, so that the window never formats (or
imports the cleaning code) on its own thread.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from collector.mocap.importer import ImportOptions, Take, TakeResult, format_report, import_take, jsonable
from collector.mocap.mapping import load_mapping
from collector.mocap.markers import Markers
from touche.data import Dataset
from touche.data.store import default_writer
from touche.live import JobContext, job_target
from touche.skeleton import Skeleton


def take_spec(take: Take) -> dict[str, Any]:
    """A take as JSON (its own mapping by path)."""
    return {"path": str(take.path), "kind": take.kind, "direction": take.direction, "name": take.name,
            "mapping": str(take.mapping.path) if take.mapping is not None else None,
            "start": take.start, "stop": take.stop}


def options_spec(opts: ImportOptions) -> dict[str, Any]:
    return {"fps": opts.fps, "mapping": str(opts.mapping.path) if opts.mapping is not None else None,
            "height_m": opts.height_m, "up_axis": opts.up_axis, "clean_options": jsonable(opts.clean_options)}


def _markers_meta(m: Markers) -> dict[str, Any]:
    return {"labels": list(m.labels), "rate": float(m.rate), "units": m.units, "subjects": list(m.subjects),
            "first_frame": int(m.first_frame), "source": m.source}


def import_or_clean(take: Take, opts: ImportOptions) -> TakeResult:
    """:func:`import_take`, falling back to cleaning only when the mapping does not fit the file.

    A file that reads but that the mapping cannot map (markers the mapping names are missing,
    a BVH mapping for markers, a figure of an impossible height...) is kept cleaned, not mapped,
    with the mapping's one-line reason in ``report["mapping_error"]``; a file that cannot be
    read or cleaned stays an error.
    """
    result = import_take(take, opts)
    if not result.error or result.raw is None or (take.mapping or opts.mapping) is None:
        return result
    reason = result.error
    if result.cleaned is None and result.report.get("summary", {}).get("source") != "bvh":
        # refused before cleaning (a mapping for the other kind of source): clean it alone
        alone = import_take(dataclasses.replace(take, mapping=None), dataclasses.replace(opts, mapping=None))
        if alone.error:
            return result
        result = alone
    result.error, result.mapped, result.clip = "", None, None
    result.report["mapping_error"] = reason
    return result


def write_take(result: TakeResult, folder: Path, index: int) -> dict[str, Any]:
    """The files of one done take, and the event payload that names them."""
    out: dict[str, Any] = {"index": index, "error": result.error, "report": jsonable(result.report),
                           "report_text": format_report(result.report) if result.ok else ""}
    arrays = {}
    if isinstance(result.raw, Markers):
        arrays["raw_positions"] = result.raw.positions.astype(np.float32)
        arrays["raw_residuals"] = result.raw.residuals.astype(np.float32)
        out["raw"] = _markers_meta(result.raw)
    elif result.raw is not None:
        out["raw"] = {"kind": "bvh"}
    if result.cleaned is not None:
        arrays["clean_positions"] = result.cleaned.positions.astype(np.float32)
        out["cleaned"] = _markers_meta(result.cleaned)
    if arrays:
        path = folder / f"take-{index}.npz"
        np.savez(path, **arrays)
        out["arrays"] = str(path)
    if result.clip is not None and result.mapped is not None:
        path = folder / f"take-{index}.h5"
        with Dataset.create(path, "mocap", overwrite=True, writer=default_writer("touche import (page)")) as ds:
            ds.write_skeleton(result.mapped.skeleton)
            ds.write_clip(result.clip)
        out["clip"] = str(path)
    return out


def read_take(take: Take, event: dict[str, Any]) -> tuple[TakeResult, Skeleton | None]:
    """The :class:`TakeResult` (and skeleton) of a ``take_done`` event, from its files."""
    res = TakeResult(take, report=event.get("report") or {}, error=event.get("error") or "")
    skeleton = None
    arrays = np.load(event["arrays"], allow_pickle=False) if event.get("arrays") else {}
    raw = event.get("raw") or {}
    if "raw_positions" in arrays:
        res.raw = Markers(arrays["raw_positions"], raw["labels"], raw["rate"], units=raw["units"],
                          residuals=arrays["raw_residuals"], subjects=tuple(raw["subjects"]),
                          first_frame=raw["first_frame"], source=raw.get("source", ""))
    if "clean_positions" in arrays:
        c = event["cleaned"]
        res.cleaned = Markers(arrays["clean_positions"], c["labels"], c["rate"], units=c["units"],
                              subjects=tuple(c["subjects"]))
    if event.get("clip"):
        with Dataset.open(event["clip"]) as ds:
            skeleton = ds.skeleton
            (res.clip,) = [ds.read_clip(n) for n in ds.names()]
    return res, skeleton


@job_target
def import_files(ctx: JobContext, *, takes: list[dict], options: dict, folder: str) -> dict:
    """Import each take in turn into ``folder``; one ``take_done`` event per take."""
    mapping = load_mapping(options["mapping"]) if options.get("mapping") else None
    opts = ImportOptions(fps=float(options["fps"]), mapping=mapping, height_m=options.get("height_m"),
                         up_axis=options.get("up_axis"), clean_options=options.get("clean_options") or {})
    if opts.height_m:
        from touche.skeleton import default_skeleton

        opts = dataclasses.replace(opts, skeleton=default_skeleton(opts.height_m))
    out = Path(folder)
    for i, spec in enumerate(takes):
        ctx.check()
        take = Take(Path(spec["path"]), kind=spec["kind"], direction=spec["direction"], name=spec["name"],
                    mapping=load_mapping(spec["mapping"]) if spec.get("mapping") else None,
                    start=spec.get("start"), stop=spec.get("stop"))
        ctx.emit("take_started", index=i, path=spec["path"])
        result = import_or_clean(take, opts)
        if result.ok and result.mapped is not None and opts.skeleton is None:
            opts = dataclasses.replace(opts, skeleton=result.mapped.skeleton)  # one skeleton for the whole file
        ctx.emit("take_done", **write_take(result, out, i))
        ctx.progress(i + 1, len(takes), file=Path(spec["path"]).name)
    return {"takes": len(takes)}
