"""``touche synth-mocap --out DIR``: a synthetic Vicon studio with known ground truth.

A procedural sword fighter performs defence (blocks of strikes from the 8 directions),
attacks in the 8 directions, walks towards the opponent and idles in guard. The studio writes
what a Vicon session would leave (C3D takes of a 72-marker set on the body and both blades,
with noise, occlusion gaps, spikes and label swaps; a BVH of each take), the ground truth
(``ground_truth.h5`` and ``faults.json``), the marker set's mapping, and then imports the
takes through the same pipeline as ``touche import-mocap`` into ``DIR/mocap.h5``.
See docs/synthetic-studio.md.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from touche import ToucheError


def register(sub) -> None:
    p = sub.add_parser(
        "synth-mocap", help="write a synthetic mocap studio (C3D, BVH, ground truth) and import it", description=__doc__
    )
    p.add_argument("--out", required=True, help="folder to write (created)")
    p.add_argument("--minutes", type=float, default=15.0, help="minutes of clips (default 15, as the paper's capture)")
    p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same studio)")
    p.add_argument("--rate", type=float, default=100.0, help="capture rate of the C3D takes in Hz (default 100)")
    p.add_argument("--no-bvh", action="store_true", help="do not write a BVH per take")
    p.add_argument("--no-import", action="store_true", help="write the studio only; do not import it into mocap.h5")
    p.add_argument("--overwrite", action="store_true", help="replace an existing studio in --out")
    p.set_defaults(func=run)


def run(args) -> int:
    from collector.synth.studio import write_studio

    out = Path(args.out)
    if not args.minutes > 0:
        raise ToucheError(f"--minutes must be positive, not {args.minutes}")
    if not 30.0 <= args.rate <= 1000.0:
        raise ToucheError(f"--rate must be between 30 and 1000 Hz, not {args.rate}")
    if out.exists() and not out.is_dir():
        raise ToucheError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not args.overwrite:
            raise ToucheError(f"{out}: is not empty (pass --overwrite to replace the studio in it)")
        if not (out / "studio.json").exists():
            raise ToucheError(f"{out}: is not empty and holds no studio.json: refusing to overwrite it")
        shutil.rmtree(out)
    t0 = time.perf_counter()
    info = write_studio(
        out,
        minutes=args.minutes,
        seed=args.seed,
        rate=args.rate,
        bvh=not args.no_bvh,
        progress=lambda m: print(f"  {m}"),
    )
    f = info["faults"]
    print(
        f"{out}: {info['clips']} takes, {info['seconds'] / 60:.1f} min at {info['rate_hz']:g} Hz, {info['markers']} markers; "
        f"injected {f['gaps']} gaps, {f['spikes']} spike samples, {f['swaps']} swaps ({time.perf_counter() - t0:.1f} s)"
    )
    if args.no_import:
        return 0
    return _import(out)


def _import(out: Path) -> int:
    from collector.mocap.importer import import_manifest

    t0 = time.perf_counter()
    clean_options = json.loads((out / "clean.json").read_text(encoding="utf-8"))
    print(
        f"importing: touche import-mocap --manifest {out / 'manifest.json'} --clean-config {out / 'clean.json'} "
        f"--out {out / 'mocap.h5'} --report {out / 'import_report.json'}"
    )
    results = import_manifest(
        out / "manifest.json", out / "mocap.h5", report=out / "import_report.json", clean_options=clean_options
    )
    failed = [r for r in results if r.error]
    for r in failed:
        print(f"  failed: {r.error}")
    ok = len(results) - len(failed)
    if ok:
        _copy_truth(out / "ground_truth.h5", out / "mocap.h5")
    print(
        f"{out / 'mocap.h5'}: {ok} clips imported, {len(failed)} failed ({time.perf_counter() - t0:.1f} s); see touche info {out / 'mocap.h5'}"
    )
    return 1 if failed else 0


TRUTH_ATTRS = ("strikes", "contacts", "strike", "distance_m")


def _copy_truth(src: Path, dst: Path) -> None:
    """Give the imported file the ground truth's splits and the generator's clip attributes
    (``strikes``, ``contacts``, ...: frames at 30 fps, which the import keeps), so models
    trained on the imported clips can be scored at the scheduled contacts."""
    from touche.data import Dataset

    with Dataset.open(src) as gt:
        splits = gt.splits()
        extra = {c.name: {k: c.attrs[k] for k in TRUTH_ATTRS if k in c.attrs} for c in gt.clips()}
    with Dataset.edit(dst) as ds:
        names = set(ds.names())
        for name in names:
            if extra.get(name):
                clip = ds.read_clip(name)
                ds.write_clip(
                    clip.replace(attrs={**clip.attrs, **extra[name], "ground_truth": "ground_truth.h5"}), overwrite=True
                )
        for split, members in splits.items():
            ds.set_split(split, [m for m in members if m in names])
