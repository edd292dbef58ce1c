"""``touche import-mocap FILES...``: read, clean and map Vicon C3D, Nexus CSV and BVH files.

Without ``--mapping`` it reads and cleans the markers and prints (and with ``--report`` writes)
the cleaning report only, which is how to check a file before mapping it. With ``--mapping``
and ``--out`` every file becomes a clip of a mocap dataset (schema v1). ``--manifest`` lists
many files with a kind, direction and name each. See docs/mocap-import.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from studio.commands._options import parse_key_values
from touche.data.atomic import write_text
from touche.data.names import check_name
from touche.data.paths import refuse_overwriting_inputs


def register(sub) -> None:
    p = sub.add_parser("import-mocap", help="import Vicon C3D / Nexus CSV / BVH into a mocap dataset", description=__doc__)
    p.add_argument("files", nargs="*", help=".c3d, .csv (Nexus trajectories export) or .bvh files")
    p.add_argument("--mapping", help="mapping JSON (docs/mocap-import.md) or a shipped one: bandai_namco, cmu, mixamo, vicon_shogun, mocapbank, touche_skeleton, vicon_plug_in_gait")
    p.add_argument("--manifest", help="JSON list of takes with kind, direction and name each (docs/mocap-import.md)")
    p.add_argument("--fps", type=float, default=30.0, help="rate of the clips (default 30)")
    p.add_argument("--kind", default="defence", help="clip kind for files without one: defence, attack, walk, idle")
    p.add_argument("--direction", default="0", help="direction class (index or name such as up_left) for files without one")
    p.add_argument("--out", help="the mocap dataset to write (.h5); needs --mapping")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--report", help="write the report of every file as JSON here")
    p.add_argument("--c3d-out", help="write the cleaned markers back as C3D at the source rate (a file, or a folder for many)")
    p.add_argument("--height", type=float, help="height of the skeleton in metres (default: estimated from the first take)")
    p.add_argument("--up", default=None, help="up axis of marker files without a mapping (default Z, as Vicon)")
    p.add_argument("--clean-config", help="cleaning options from a JSON or TOML file (collector.mocap.clean.CleanConfig)")
    p.add_argument("--clean", action="append", default=[], metavar="KEY=VALUE", help="a cleaning option (repeatable); VALUE is JSON")
    p.add_argument("--quiet", action="store_true", help="print only errors and the last line")
    p.set_defaults(func=run)



def run(args) -> int:
    from collector.mocap.importer import import_takes, report_document, write_dataset

    takes, opts = _takes_and_options(args)
    _check_request(args, opts, takes)
    if args.c3d_out:
        c3d_out = Path(args.c3d_out)
        if c3d_out.suffix.lower() != ".c3d":
            c3d_out.mkdir(parents=True, exist_ok=True)
        opts.c3d_out = c3d_out

    results = import_takes(takes, opts)
    for r in results:
        if r.error:
            print(f"touche import-mocap: error: {r.error}", file=sys.stderr)
        elif not args.quiet:
            _print_result(r)
    if args.report:
        write_text(args.report, json.dumps(report_document(results), indent=2) + "\n")
    n_ok = sum(r.ok for r in results)
    written = 0
    if args.out and any(r.clip is not None for r in results):
        written = write_dataset(results, args.out, overwrite=True)
    tail = f"{n_ok} of {len(results)} files imported"
    if args.out:
        tail += f", {written} clips written to {args.out}"
    if args.report:
        tail += f", report in {args.report}"
    print(tail)
    return 0 if n_ok == len(results) else 2


def _takes_and_options(args):
    """The takes (FILES, then the manifest's) and the import options from the arguments."""
    from collector.mocap.importer import ImportOptions, Take, clean_options_from, load_manifest
    from collector.mocap.mapping import load_mapping

    direction: int | str = int(args.direction) if str(args.direction).isdigit() else args.direction
    takes = [Take(path=Path(f), kind=args.kind, direction=direction) for f in args.files]
    opts = ImportOptions(fps=args.fps, height_m=args.height, up_axis=args.up)
    if args.manifest:
        more, glob = load_manifest(args.manifest, {"kind": args.kind, "direction": direction})
        takes += more
        opts.mapping = glob.get("mapping")
        opts.clean_options = dict(glob.get("clean_options", {}))
        if "fps" in glob and args.fps == 30.0:
            opts.fps = glob["fps"]
    if args.clean_config:  # target_rate follows --fps, up_axis the mapping
        opts.clean_options.update(clean_options_from(args.clean_config))
    opts.clean_options.update(parse_key_values(args.clean, "--clean"))
    if args.mapping:
        opts.mapping = load_mapping(args.mapping)
    return takes, opts


def _check_request(args, opts, takes) -> None:
    """Refuses, before anything is read, what cannot be done or would overwrite a file."""
    from collector.mocap.importer import MocapImportError

    if not takes:
        raise MocapImportError("no files given (pass FILES or --manifest)")
    any_mapping = opts.mapping is not None or any(t.mapping is not None for t in takes)
    if args.out and not any_mapping:
        raise MocapImportError("--out needs --mapping (without it, import-mocap only reads, cleans and reports)")
    if args.out and Path(args.out).exists() and not args.overwrite:
        raise MocapImportError(f"{args.out}: already exists (pass --overwrite to replace it)")
    for t in takes:  # a clip name becomes an HDF5 group and a --c3d-out file name
        check_name(t.name, f"{args.manifest or t.path}: clip name")
    if args.c3d_out and len(takes) > 1 and Path(args.c3d_out).suffix.lower() == ".c3d":
        raise MocapImportError(f"--c3d-out {args.c3d_out}: give a folder when importing several files")
    refuse_overwriting_inputs(_outputs(args, takes), _inputs(args, opts, takes))


def _print_result(r) -> None:
    """What one imported file held, its cleaning report and where its clip and markers went."""
    from collector.mocap.importer import format_report

    raw = r.raw
    what = (
        f"{raw.n_markers} markers, {raw.n_frames} frames at {raw.rate:g} Hz, {raw.units}, read by {raw.meta.get('reader', '?')}"
        if hasattr(raw, "n_markers")
        else f"BVH, {raw.n_joints} joints, {raw.n_frames} frames at {raw.rate:.4g} Hz"
    )
    print(f"{r.take.path}  ({what})")
    print(format_report(r.report))
    if r.clip is not None:
        print(f"  -> clip {r.clip.name!r}: {r.clip.kind}, direction {r.clip.direction}, {r.clip.n_frames} frames at {r.clip.fps:g} fps")
    if r.c3d_out:
        print(f"  -> cleaned markers written to {r.c3d_out}")


def _outputs(args, takes) -> list[tuple[str, Path | None]]:
    """Every file the command will write (``--c3d-out`` as the importer names its files)."""
    from collector.mocap.importer import c3d_out_path

    outs: list[tuple[str, Path | None]] = [("--out", args.out), ("--report", args.report)]
    if args.c3d_out:
        for t in takes:
            path = c3d_out_path(Path(args.c3d_out), t)
            outs.append(("--c3d-out" if path == Path(args.c3d_out) else f"--c3d-out file of {t.name}", path))
    return outs


def _inputs(args, opts, takes) -> list[tuple[str, Path | None]]:
    """Every file the command reads: the takes, the manifest, mappings and cleaning options."""
    mappings = [m for m in [opts.mapping, *(t.mapping for t in takes)] if m is not None]
    return [
        *(("input", t.path) for t in takes),
        ("--manifest", args.manifest),
        ("--clean-config", args.clean_config),
        *(("mapping", Path(m.path)) for m in mappings if getattr(m, "path", None)),
    ]
