"""``make demo``: the whole pipeline on the embedded default data, stage by stage.

Every stage is the same ``touche`` command a user would type (printed before it runs), so the
demo is also a worked example. Results land in ``--out`` (default ``out/demo``):

  sample (virtual players) -> info -> qa -> held-out players ->
  synthetic mocap studio (C3D + BVH files, imported and cleaned) -> info ->
  train all (augment 6x, train both models, evaluate on their held-out splits, export,
  summary.json and report.html in runs/all) -> the recogniser without augmentation, for
  comparison -> the recogniser evaluated on the held-out virtual players -> summary.json
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from studio.cli import main as touche

MARKER = ".touche-demo"


def steps(out: Path, sample_dir: Path, minutes: float) -> list[tuple[str, list[str]]]:
    sample = sample_dir / "gestures.h5"
    heldout = out / "heldout" / "gestures.h5"
    runs = out / "runs"
    mocap = out / "studio" / "mocap.h5"
    return [
        ("Embedded sample: virtual players answering prompted sessions", ["sample", "--out", str(sample_dir)]),
        ("What is in it", ["info", str(sample)]),
        ("Quality checks", ["qa", str(sample), "--out", str(out / "qa.json")]),
        ("Held-out virtual players (other seeds and heights)",
         ["sample", "--out", str(heldout.parent), "--recipe", "datasets/heldout_recipe.json"]),
        ("Synthetic mocap studio: C3D + BVH files, imported and cleaned",
         ["synth-mocap", "--out", str(mocap.parent), "--minutes", f"{minutes:g}", "--seed", "0"]),
        ("What is in it", ["info", str(mocap), "--quick"]),
        ("Train both models in one run: augment 6x, train, evaluate, export, report (quick preset)",
         ["train", "all", "--gestures", str(sample), "--mocap", str(mocap), "--out", str(runs / "all"),
          "--preset", "quick", "--augment", "6", "--seed", "0", "--no-progress"]),
        ("Train the recogniser without augmentation, for comparison",
         ["train", "gesture", str(sample), "--out", str(runs / "gesture_noaug"), "--preset", "quick", "--no-progress"]),
        ("Evaluate the recogniser on the held-out players",
         ["evaluate", "gesture", str(runs / "all" / "gesture"), str(heldout), "--out", str(out / "gesture_report.json"),
          "--plots", str(out / "plots" / "gesture"), "--compare", f"noaug={runs / 'gesture_noaug'}"]),
    ]


def _headline(report: dict) -> dict:
    events = report.get("events") or {}
    out = {k: report.get(k) for k in ("frame_accuracy", "mid_accuracy", "progress_mae")}
    out["events"] = {k: events.get(k) for k in ("precision", "recall", "f1", "median_latency_ms", "false_per_minute")}
    return out


def summarise(out: Path) -> dict:
    summary: dict = {}
    g = out / "gesture_report.json"
    if g.exists():
        r = json.loads(g.read_text())
        summary["gesture"] = _headline(r)
        for label, other in (r.get("compare") or {}).items():
            summary["gesture"][f"compare_{label}"] = _headline(other)
    d = out / "runs" / "all" / "defence" / "report.json"  # train all's, on the held-out clips
    if d.exists():
        r = json.loads(d.read_text())
        summary["defence"] = {k: r.get(k) for k in ("pose_difference", "mpjpe_m", "blade_contact_rate")}
    return summary


def run(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studio.demo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/demo", help="results folder (replaced on each run)")
    p.add_argument("--sample", default="datasets/sample", help="where the embedded sample is generated")
    p.add_argument("--minutes", type=float, default=15.0, help="minutes of synthetic mocap")
    args = p.parse_args(argv)
    out = Path(args.out)
    if out.exists():
        if not (out / MARKER).exists():
            print(f"demo: {out} exists and was not made by the demo: choose another --out", file=sys.stderr)
            return 2
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / MARKER).write_text("made by `make demo`; replaced on the next run\n")
    plan = steps(out, Path(args.sample), args.minutes)
    t_all = time.perf_counter()
    timings = []
    for i, (title, cmd) in enumerate(plan, 1):
        print(f"\n== [{i}/{len(plan)}] {title}\n$ touche {' '.join(cmd)}", flush=True)
        t0 = time.perf_counter()
        rc = touche(cmd)
        dt = time.perf_counter() - t0
        timings.append({"step": title, "command": "touche " + " ".join(cmd), "seconds": round(dt, 1)})
        if rc:
            print(f"demo: step {i} failed (exit {rc})", file=sys.stderr)
            return rc
        print(f"-- {dt:.1f} s", flush=True)
    summary = {"results": summarise(out), "steps": timings, "seconds": round(time.perf_counter() - t_all, 1)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"\n== Done in {summary['seconds']:.0f} s. Results in {out}/ (summary.json, plots/, runs/all/report.html)")
    print(json.dumps(summary["results"], indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(run())
