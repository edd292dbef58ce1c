"""``touche mocap-to-stream FILES --mapping MAP --out gestures.h5``: mocap as gesture streams.

Each BVH, C3D or Nexus CSV file (mapped onto the 24-joint skeleton by MAP, as import-mocap
does) or each clip of a mocap dataset (.h5) becomes one gestures stream at 90 Hz: the head
from the head joint (plus --eye-offset), the controllers from the hands (plus --grip), the
blade from the mapping's sword. --segment auto (the default) proposes the strikes found from
the blade's motion, labelled with its direction as the player sees it, each flagged PROPOSED
for a curator to check in the Labeler. --segments CHECKED.json gives a curator's checked
strikes instead (kept as a small JSON file, e.g. datasets/cmu_swordplay_strikes.json; the
stream names and lengths must match); --bounds button widens them to what a collector's button
press spans (the segmenter cuts only the fast part), so that they are labelled as recorded
training data are. See docs/collector.md ("Mocap as a gesture stream").
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("mocap-to-stream", help="turn mocap into head + controller gesture streams", description=__doc__)
    p.add_argument("files", nargs="+", metavar="FILE", help=".bvh, .c3d, .csv (Nexus trajectories) or a mocap .h5")
    p.add_argument("--mapping", metavar="MAP", help="mapping file or shipped name (needed for .bvh/.c3d/.csv)")
    p.add_argument("--out", required=True, metavar="OUT.h5", help="the gestures dataset to write")
    p.add_argument("--segment", choices=["auto", "none"], default="auto", help="propose strike segments (default auto)")
    p.add_argument("--segments", metavar="CHECKED.json", help="a curator's checked strikes for these streams (replaces --segment)")
    p.add_argument("--bounds", choices=["checked", "button"], default="checked",
                   help="with --segments: the strikes' bounds as checked (the fast part) or widened to a button press's (default checked)")
    p.add_argument("--eye-offset", nargs=3, type=float, metavar=("X", "Y", "Z"), default=[0.0, 0.08, 0.10],
                   help="eyes from the head joint in its frame, metres (+Y up, +Z forward; default 0 0.08 0.10)")
    p.add_argument("--grip", type=float, default=0.08, metavar="M", help="controller origin this far along the hand from the wrist (default 0.08)")
    p.add_argument("--overwrite", action="store_true", help="replace OUT.h5 if it exists")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from collector.checked_segments import apply_checked, read_checked
    from collector.mocap.mapping import load_mapping
    from collector.mocap.to_stream import StreamRig, convert_file, refuse_input_as_output, write_streams
    from touche import ToucheError
    from touche.data.schema import CLASSES

    # before any conversion (a large C3D takes a while): the output is none of the inputs
    refuse_input_as_output(args.out, [*args.files, args.segments, args.mapping])
    mapping = load_mapping(args.mapping) if args.mapping else None
    rig = StreamRig(eye_offset=tuple(args.eye_offset), grip_m=args.grip)
    if args.bounds != "checked" and not args.segments:
        raise ToucheError("--bounds needs --segments (the checked strikes it widens)")
    checked = read_checked(args.segments) if args.segments else None
    converted = [convert_file(f, mapping, rig, segment="none" if checked else args.segment) for f in args.files]
    for c in converted:
        if checked is not None:
            c.streams = [apply_checked(s, checked, args.segments, args.bounds) for s in c.streams]
        if c.error:
            print(f"touche mocap-to-stream: error: {c.error}", file=sys.stderr)
        for s in c.streams:
            counts = ", ".join(f"{CLASSES[k]} {n}" for k, n in enumerate(s.class_counts()) if k and n)
            kind = "checked" if checked else "proposed"
            found = f"{len(s.segments)} {kind} strikes ({counts})" if checked or args.segment == "auto" else "no segments"
            print(f"{c.path}: {s.name}: {s.n_frames} frames ({s.duration:.1f} s), {s.handedness}-handed, "
                  f"blade {s.attrs['blade_m']:.2f} m, {found}")
    if not any(c.streams for c in converted):
        raise ToucheError("no input could be converted; nothing written")
    n = write_streams(converted, args.out, overwrite=args.overwrite)
    print(f"{args.out}: {n} streams")
    return 2 if any(c.error for c in converted) else 0
