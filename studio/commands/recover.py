"""``touche recover FILE``: make a recording left by a killed writer readable again.

Every frame flushed before the kill is kept; a gesture whose button was still held is kept as
a segment flagged INCOMPLETE. The damaged original stays beside it as NAME.unrecovered.h5
(NAME.unrecovered-2.h5, ... when an earlier backup is there: none is ever replaced). A file
whose writer is still recording is refused, and the recording goes on.
"""

from __future__ import annotations

from touche.data import recover
from touche.data.names import printable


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
        print(f"{args.file}: stream {printable(name)}: kept {r['frames']:,} frames, {r['segments']} segments{open_seg}")
    print(f"original kept as {report['backup']}")
    return 0
