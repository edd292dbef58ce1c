"""``touche info FILE``: a dataset summary (kind, streams or clips, classes, splits, provenance).

Text from the file (names, subjects, sources, the writer) is printed escaped: a newline or a
right-to-left override in a name shows as ``\n`` or ``\u202e``, never as itself.
"""

from __future__ import annotations

import json
from typing import Any

from touche.data import Dataset
from touche.data.names import printable


def register(sub) -> None:
    p = sub.add_parser("info", help="summarise a gestures or mocap dataset", description=__doc__)
    p.add_argument("file", help="a .h5 dataset of schema v1")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quick", action="store_true", help="check structure only, do not read the frames")
    p.set_defaults(func=run)


def run(args) -> int:
    with Dataset.open(args.file) as ds:
        if not args.quick:
            ds.check()
        summary = ds.summary()
    if args.json:
        print(json.dumps(summary, indent=2))  # ASCII only: every other character is escaped
    else:
        print(format_summary(_escaped(summary)))
    return 0


def _escaped(value: Any) -> Any:
    """``value`` with every string (keys included) made :func:`printable`."""
    if isinstance(value, str):
        return printable(value)
    if isinstance(value, dict):
        return {printable(k): _escaped(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_escaped(v) for v in value]
    return value


def _describe_augment(params: dict) -> str:
    """One short line for a copy's drawn parameters (``--json`` keeps the full record)."""
    try:
        from augment.describe import describe

        return describe(params)
    except (ImportError, KeyError, TypeError, ValueError):
        return json.dumps(params, sort_keys=True)


def _fmt_seconds(s: float) -> str:
    m, sec = divmod(float(s), 60.0)
    return f"{int(m)} min {sec:04.1f} s" if m else f"{sec:.1f} s"


def format_summary(s: dict) -> str:
    lines = [
        f"{s['path']}",
        f"  kind      {s['kind']} (schema {s['schema']}), written by {s['writer']} on {s['created']}",
    ]
    if s["kind"] == "gestures":
        lines.append(f"  streams   {len(s['streams'])}, {s['frames']:,} frames, {_fmt_seconds(s['seconds'])}")
        counts = ", ".join(f"{k} {v}" for k, v in s["class_counts"].items())
        lines.append(f"  gestures  {sum(s['class_counts'].values())} ({counts})")
        for st in s["streams"]:
            prov = f"  <- {st['augmented_from']}" if st.get("augmented_from") else ""
            flag = f", {st['flagged_segments']} flagged" if st["flagged_segments"] else ""
            lines.append(
                f"    {st['name']:<28} {st['frames']:>8,} fr {_fmt_seconds(st['seconds']):>14}  "
                f"{st['subject'] or '-'} {st['height_m']:.2f} m {st['handedness']:<5} "
                f"{st['segments']} seg{flag}  [{st['source']}]{prov}"
            )
            if st.get("augment"):
                lines.append(f"      augment {_describe_augment(st['augment'])}")
    else:
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(s["clip_kinds"].items()))
        joints = s.get("skeleton", {}).get("joints", "?")
        lines.append(f"  clips     {len(s['clips'])} ({kinds}), {s['frames']:,} frames, {_fmt_seconds(s['seconds'])}, {joints} joints")
        for c in s["clips"]:
            extra = f"  cleaning {json.dumps(c['cleaning'], sort_keys=True)}" if c.get("cleaning") else ""
            lines.append(
                f"    {c['name']:<28} {c['frames']:>7,} fr {_fmt_seconds(c['seconds']):>14}  {c['kind']:<8} {c['direction']:<10} [{c['source']}]{extra}"
            )
    splits = ", ".join(f"{k} {v}" for k, v in s["splits"].items()) or "none"
    lines.append(f"  splits    {splits}")
    p = s["provenance"]
    lines.append(f"  provenance {p['originals']} original, {p['augmented']} augmented")
    return "\n".join(lines)
