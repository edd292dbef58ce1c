"""``touche info FILE``: a dataset summary (kind, streams or clips, classes, splits, provenance),
or of a recorded fight (length, preset, seed, player, models, the fight's stats, events by type).

Text from the file (names, subjects, sources, the writer) is printed escaped: a newline or a
right-to-left override in a name shows as ``\n`` or ``\u202e``, never as itself.
"""

from __future__ import annotations

import json
from typing import Any

from touche.data import Dataset
from touche.data.fight import is_fight, read_fight
from touche.data.names import printable


def register(sub) -> None:
    p = sub.add_parser("info", help="summarise a gestures or mocap dataset, or a recorded fight", description=__doc__)
    p.add_argument("file", help="a .h5 file of schema v1 (gestures, mocap or fight)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quick", action="store_true", help="check structure only, do not read the frames")
    p.set_defaults(func=run)


def run(args) -> int:
    if is_fight(args.file):
        summary = fight_summary(args.file)
        print(json.dumps(summary, indent=2) if args.json else format_fight(_escaped(summary)))
        return 0
    with Dataset.open(args.file) as ds:
        if not args.quick:
            ds.check()
        summary = ds.summary()
    if args.json:
        print(json.dumps(summary, indent=2))  # ASCII only: every other character is escaped
    else:
        print(format_summary(_escaped(summary)))
    return 0


FIGHT_STATS = ("player_strikes", "blocked", "reached", "block_rate", "player_hits", "character_hits", "attacks",
               "counters", "aborts")


def fight_summary(path: str) -> dict[str, Any]:
    """A recorded fight's summary (read and checked whole by :func:`read_fight`)."""
    rec = read_fight(path)
    by_type: dict[str, int] = {}
    for e in rec.events:
        key = str(e.get("type", "?"))
        by_type[key] = by_type.get(key, 0) + 1
    return {
        "path": str(path), "kind": "fight", "frames": rec.n_frames, "seconds": round(rec.duration, 3), "fps": rec.fps,
        "preset": rec.preset.get("name", ""), "seed": rec.seed, "player": str(rec.source.get("player", "")),
        "params": rec.params, "models": rec.models, "joints": rec.skeleton.n_joints,
        "stats": {k: rec.stats[k] for k in FIGHT_STATS if k in rec.stats}, "events": by_type,
    }


def format_fight(s: dict) -> str:
    params = ", ".join(f"{k} {v}" for k, v in s["params"].items())
    models = ", ".join(f"{k} {v.get('path', '?') if isinstance(v, dict) else v}" for k, v in s["models"].items()) or "-"
    stats = ", ".join(f"{k} {v}" for k, v in s["stats"].items()) or "- (none stored)"
    events = ", ".join(f"{k} {v}" for k, v in sorted(s["events"].items()))
    return "\n".join([
        s["path"],
        f"  kind      fight, {s['frames']:,} frames at {s['fps']:g} fps, {_fmt_seconds(s['seconds'])}, {s['joints']} joints",
        f"  preset    {s['preset'] or '-'} (seed {s['seed']}), player {s['player'] or '-'}",
        f"  params    {params or '-'}",
        f"  models    {models}",
        f"  stats     {stats}",
        f"  events    {events or '-'}",
    ])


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
