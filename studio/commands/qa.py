"""``touche qa FILE --out qa.json [--model RUN]``: quality checks of a gestures or mocap file.

Writes the report (class counts, durations, tracking loss, suspicious spans with reasons; for
mocap files the cleaning summary) as JSON and prints a short summary. See docs/labeler.md.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from touche.data.atomic import write_text
from touche.data.paths import refuse_overwriting_inputs


def register(sub) -> None:
    p = sub.add_parser("qa", help="quality-check a gestures or mocap dataset", description=__doc__)
    p.add_argument("file", help="a .h5 dataset of schema v1")
    p.add_argument("--out", help="where to write the JSON report (default: print it)")
    p.add_argument("--model", metavar="RUN", help="a training run folder: flag segments the recogniser disagrees with")
    p.set_defaults(func=run)


def run(args) -> int:
    from labeler.qa import run_qa

    model_files = [("--model", Path(args.model) / f) for f in ("gesture.json", "gesture.safetensors")] if args.model else []
    refuse_overwriting_inputs([("--out", args.out)], [("FILE", args.file), *model_files])
    report = run_qa(args.file, model=args.model)
    text = json.dumps(report, indent=2)
    if args.out:
        write_text(args.out, text + "\n")
    else:
        print(text)
    s = report["summary"]
    what = f"{s['streams']} streams, {s['segments']} segments" if report["kind"] == "gestures" else f"{s['clips']} clips"
    reasons = ", ".join(f"{k} {v}" for k, v in s.get("by_reason", {}).items()) or "none"
    line = f"{args.file}: {what}, {s['suspicious']} suspicious ({reasons})"
    if args.out:
        print(f"{line} -> {args.out}", flush=True)
    else:  # stdout holds the JSON; the summary goes beside it
        print(line, file=sys.stderr, flush=True)
    return 0
