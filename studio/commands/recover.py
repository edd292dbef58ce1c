"""``touche recover FILE``: make a recording left by a killed writer readable again.

Every frame flushed before the kill is kept; a gesture whose button was still held is kept as
a segment flagged INCOMPLETE. The damaged original stays beside it as NAME.unrecovered.h5.
"""

from __future__ import annotations

from touche.data import recover


def register(sub) -> None:
    p = sub.add_parser("recover", help="repair a recording left by a killed writer", description=__doc__)
    p.add_argument("file")
    p.set_defaults(func=run)


def run(args) -> int:
    report = recover(args.file)
    if report["status"] == "complete":
        print(f"{args.file}: complete, nothing to recover")
        return 0
    for name, r in report["streams"].items():
        open_seg = ", last gesture incomplete" if r["open_segment"] else ""
        print(f"{args.file}: stream {name}: kept {r['frames']:,} frames, {r['segments']} segments{open_seg}")
    print(f"original kept as {report['backup']}")
    return 0
