"""``make demo``: the whole pipeline on the embedded default data, stage by stage.

Every stage is the same ``touche`` command a user would type (printed before it runs), so the
demo is also a worked example. Results land in ``--out`` (default ``out/demo``):

  sample (virtual players) -> info -> qa -> held-out players ->
  synthetic mocap studio (C3D + BVH files, imported and cleaned) -> info ->
  train all (augment 6x, train both models, evaluate on their held-out splits, export,
  summary.json and report.html in runs/all) -> the recogniser without augmentation, for
  comparison -> the recogniser evaluated on the held-out virtual players -> real motion: the
  CMU swordplay (checked strikes, datasets/cmu_swordplay_strikes.json) and punches through
  mocap-to-stream, the recogniser evaluated on them (skipped when ../shared/data is absent) -> a 30 s headless
  fight for each of the paper's conditions A, D and C against the sparring virtual player (and
  a video of D) -> summary.json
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
SHARED_DATA = Path("../shared/data")  # the third-party files, beside the project (never copied in)
CMU = Path("real-strikes") / "cmu-swordplay"
CHECKED_STRIKES = Path("datasets") / "cmu_swordplay_strikes.json"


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


FIGHT_PRESETS = ("A", "D", "C")
FIGHT_KEYS = ("player_strikes", "blocked", "block_rate", "player_hits", "character_hits", "attacks", "counters",
              "aborts", "attack_rate_measured", "realtime_factor")


def fight_steps(out: Path) -> list[tuple[str, list[str]]]:
    """The fights at the end of the demo, from the run folders the demo trained."""
    runs, mocap, fights = out / "runs", out / "studio" / "mocap.h5", out / "fights"
    plan = []
    for preset in FIGHT_PRESETS:
        cmd = ["play", "--run", str(runs / "all"), "--mocap", str(mocap),
               "--player", "simulated", "--preset", preset, "--seconds", "30", "--seed", "0",
               "--log", str(fights / f"{preset}.jsonl"), "--stats", str(fights / f"{preset}.json")]
        if preset == "D":
            cmd += ["--record", str(fights / "D.h5"), "--video", str(fights / "D.mp4")]
        plan.append((f"A 30 s headless fight, preset {preset}, against the sparring virtual player", cmd))
    return plan


def fight_table(out: Path) -> tuple[dict, str]:
    """The fights' stats, and a table of them side by side (markdown)."""
    stats = {p: json.loads((out / "fights" / f"{p}.json").read_text()) for p in FIGHT_PRESETS
             if (out / "fights" / f"{p}.json").exists()}
    if not stats:
        return {}, ""
    rows = ["| | " + " | ".join(stats) + " |", "| --- |" + " --- |" * len(stats)]
    for key in FIGHT_KEYS:
        cells = [_cell(s.get(key)) for s in stats.values()]
        rows.append(f"| {key} | " + " | ".join(cells) + " |")
    return {p: {k: s.get(k) for k in FIGHT_KEYS} for p, s in stats.items()}, "\n".join(rows)


def _cell(v) -> str:
    if v is None:
        return "-"
    return f"{v:.2f}" if isinstance(v, float) else str(v)


def real_motion_steps(out: Path, shared: Path) -> list[tuple[str, list[str]]]:
    """The recogniser on real human motion CMU subject 02's swordplay with the
    strikes a curator checked, and its punches (no strike), as gesture streams; none when the
    third-party data are not there."""
    cmu = shared / CMU
    clips = [str(cmu / f"002_0{i}.bvh") for i in (7, 8, 9)]
    if not all(Path(c).is_file() for c in clips + [str(cmu / "002_05.bvh")]):
        return []
    real, run = out / "real", out / "runs" / "all" / "gesture"
    return [
        ("Real motion: CMU swordplay as gesture streams, with the checked strikes",
         ["mocap-to-stream", *clips, "--mapping", "character_creator", "--segments", str(CHECKED_STRIKES),
          "--out", str(real / "cmu_swordplay.h5")]),
        ("... the same strikes with a button press's bounds (as the collector labels a strike)",
         ["mocap-to-stream", *clips, "--mapping", "character_creator", "--segments", str(CHECKED_STRIKES),
          "--bounds", "button", "--out", str(real / "cmu_swordplay_button.h5")]),
        ("Real motion without strikes: CMU punches",
         ["mocap-to-stream", str(cmu / "002_05.bvh"), "--mapping", "character_creator", "--segment", "none",
          "--out", str(real / "cmu_punches.h5")]),
        ("Evaluate the recogniser on the real swordplay",
         ["evaluate", "gesture", str(run), str(real / "cmu_swordplay.h5"), "--out", str(out / "real_swordplay_report.json"),
          "--plots", str(out / "plots" / "real_swordplay")]),
        ("... on the same strikes with a button press's bounds",
         ["evaluate", "gesture", str(run), str(real / "cmu_swordplay_button.h5"), "--out", str(out / "real_swordplay_button_report.json")]),
        ("... and on the punches",
         ["evaluate", "gesture", str(run), str(real / "cmu_punches.h5"), "--out", str(out / "real_punches_report.json")]),
    ]


def summarise_real(out: Path) -> dict:
    """The real-motion figures, or why there are none."""
    sword, punch = out / "real_swordplay_report.json", out / "real_punches_report.json"
    if not sword.exists():
        return {"skipped": f"not evaluated: no CMU swordplay in the third-party data (--shared-data, default {SHARED_DATA})"}
    res = {"swordplay": _real(json.loads(sword.read_text()))}
    button = out / "real_swordplay_button_report.json"
    if button.exists():
        res["swordplay_button_bounds"] = _real(json.loads(button.read_text()))
    if punch.exists():
        p = json.loads(punch.read_text())
        res["punches"] = {"none_kept": p.get("none_kept"), "false_per_minute": (p.get("events") or {}).get("false_per_minute")}
    return res


def _real(r: dict) -> dict:
    events = r.get("events") or {}
    return {"strikes": events.get("segments"), "begins_before_half": events.get("before_half"),
            "recall_before_half": events.get("recall_before_half"), "none_kept": r.get("none_kept"), **_headline(r)}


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
    summary["real_motion"] = summarise_real(out)
    fights, _ = fight_table(out)
    if fights:
        summary["fights"] = fights
    return summary


def run(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m studio.demo", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/demo", help="results folder (replaced on each run)")
    p.add_argument("--sample", default="datasets/sample", help="where the embedded sample is generated")
    p.add_argument("--minutes", type=float, default=15.0, help="minutes of synthetic mocap")
    p.add_argument("--shared-data", default=str(SHARED_DATA), help="the third-party data folder (real motion; skipped if absent)")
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
    real = real_motion_steps(out, Path(args.shared_data))
    if not real:
        print(f"demo: no CMU swordplay under {args.shared_data}: the real-motion evaluation is skipped", flush=True)
    plan += real
    plan += fight_steps(out)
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
    print(f"\n== Done in {summary['seconds']:.0f} s. Results in {out}/ (summary.json, plots/, runs/all/report.html, fights/)")
    print(json.dumps({k: v for k, v in summary["results"].items() if k != "fights"}, indent=2))
    _, table = fight_table(out)
    if table:
        print(f"\nThe fights (30 s each, the same sparring player; video of D: {out / 'fights' / 'D.mp4'}):\n{table}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run())
