"""The end of a ``train all`` run: ``summary.json`` (for programs) and ``report.html`` (for people).

Both hold the held-out metrics of both models beside the paper's, the data used (path, size,
SHA-256), the settings, the training figures and the time of each stage; the report shows the
Figure 3 and Figure 5 plots (files of the run, linked relatively, so the folder can move).
Torch-free: the Train page reads ``summary.json`` to fill its results card.
"""

from __future__ import annotations

import html
import os
import time
from pathlib import Path
from typing import Any

from touche.runtime.bundle import write_json
from trainers.all.folder import RunFolder
from trainers.defence.config import PAPER as PAPER_DEFENCE
from trainers.gesture.config import PAPER as PAPER_GESTURE
from trainers.rundir import finite

SUMMARY_FORMAT = "touche-train-all-summary"
# (label, model, key, paper's figure or None, format)
ROWS = (
    ("gesture mid accuracy (25-75 % of each gesture)", "gesture", "mid_accuracy", PAPER_GESTURE["mid_accuracy"], "{:.3f}"),
    ("gesture frame accuracy", "gesture", "frame_accuracy", None, "{:.3f}"),
    ("gesture progress MAE", "gesture", "progress_mae", None, "{:.3f}"),
    ("gesture begin events F1", "gesture", "event_f1", None, "{:.3f}"),
    ("gesture event latency (median, ms)", "gesture", "median_latency_ms", None, "{:.0f}"),
    ("defence pose difference D, mean (m²)", "defence", "pose_difference_mean", PAPER_DEFENCE["mean"], "{:.3f}"),
    ("defence pose difference D, median (m²)", "defence", "pose_difference_median", PAPER_DEFENCE["median"], "{:.3f}"),
    ("defence pose difference D, std (m²)", "defence", "pose_difference_std", PAPER_DEFENCE["std"], "{:.3f}"),
    ("defence sword's share of D", "defence", "sword_share", PAPER_DEFENCE["sword_share"], "{:.2f}"),
    ("defence blade contact rate (held-out attacks)", "defence", "blade_contact_rate", None, "{:.2f}"),
)
FIGURES = (("Figure 3: gesture class and progress", "gesture", "figure3.png"),
           ("Figure 5: pose difference", "defence", "pose_difference.png"),
           ("Recogniser training", "gesture", "training.png"),
           ("Defence model training", "defence", "training_curves.png"),
           ("Confusion matrix", "gesture", "confusion.png"))


def summarise(folder: RunFolder, state: dict[str, Any]) -> dict[str, Any]:
    stages = state.get("stages", {})
    res = {k: v.get("result", {}) for k, v in stages.items()}
    metrics = {m: {k: v for k, v in res.get(f"evaluate_{m}", {}).items() if k not in ("report", "plots", "data")}
               for m in ("gesture", "defence")}
    training = {m: {k: res.get(m, {}).get(k) for k in ("steps", "resumed", "val", "last", "seconds", "distributed") if k in res.get(m, {})}
                for m in ("gesture", "defence")}
    aug = res.get("augment", {})
    data = {**state.get("inputs", {}), "gestures_trained": aug.get("data") or state.get("inputs", {}).get("gestures")}
    return finite({
        "format": SUMMARY_FORMAT, "version": 1, "run": str(folder.path.resolve()),
        "settings": state.get("settings", {}), "data": data,
        "augment": {k: aug.get(k) for k in ("skipped", "streams", "copies", "frames") if k in aug},
        "metrics": metrics,
        "paper": {"gesture": PAPER_GESTURE, "defence": PAPER_DEFENCE},
        "training": training,
        "stages": {k: {"seconds": v.get("seconds"), "finished": v.get("finished")} for k, v in stages.items()},
        "seconds": state.get("wall_s"),  # wall time of the run's sessions (a killed one's is not counted)
        "stage_seconds": round(sum(float(v.get("seconds") or 0) for v in stages.values()), 1),
        "sessions": state.get("sessions", 1),
        "bundles": {m: f"{m}/{m}.json" for m in ("gesture", "defence")},
        "reports": {m: f"{m}/report.json" for m in ("gesture", "defence")},
        "plots": {name: f"{m}/plots/{name}" for _, m, name in FIGURES if (folder.plots_dir(m) / name).is_file()},
        "written": time.time(),
    })


def write_report(folder: RunFolder, _results: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``summary.json`` and ``report.html`` from the run's state; returns their paths."""
    summary = summarise(folder, folder.state())
    write_json(folder.summary_path, summary)
    _write_text(folder.report_path, render_html(summary))
    return {"summary": str(folder.summary_path), "report": str(folder.report_path)}


def _write_text(path: Path, text: str) -> None:
    from touche.data import atomic

    tmp = atomic.temp_path_for(path)
    tmp.write_text(text, encoding="utf-8")
    atomic.commit(tmp, path)


def _fmt(value: Any, fmt: str) -> str:
    return "—" if value is None else fmt.format(value)


def render_html(s: dict[str, Any]) -> str:
    e = html.escape
    rows = "".join(
        f"<tr><td>{e(label)}</td><td>{_fmt(s['metrics'].get(m, {}).get(key), fmt)}</td><td>{_fmt(paper, fmt)}</td></tr>"
        for label, m, key, paper, fmt in ROWS)
    figures = "".join(f"<figure><img src=\"{e(s['plots'][name])}\" alt=\"{e(title)}\"><figcaption>{e(title)}</figcaption></figure>"
                      for title, _m, name in FIGURES if name in s["plots"])
    data = "".join(f"<tr><td>{e(k)}</td><td>{e(str(v.get('path')))}</td><td>{v.get('bytes', 0):,}</td><td><code>{e(str(v.get('sha256')))}</code></td></tr>"
                   for k, v in s["data"].items() if v)
    settings = "".join(f"<tr><td>{e(k)}</td><td>{e(str(v))}</td></tr>" for k, v in s["settings"].items())
    stages = "".join(f"<tr><td>{e(k)}</td><td>{_fmt(v.get('seconds'), '{:.1f}')}</td></tr>" for k, v in s["stages"].items())
    training = "".join(f"<tr><td>{e(m)}</td><td>{t.get('steps')}</td><td>{'yes' if t.get('resumed') else 'no'}</td>"
                       f"<td>{e(_plain(t.get('val')))}</td></tr>" for m, t in s["training"].items())
    name = e(os.path.basename(s["run"]))
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Touché training run {name}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:70em}}table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #ccc;padding:.3em .6em;text-align:left}}figure{{display:inline-block;margin:.5em}}
img{{max-width:34em}}code{{font-size:.8em}}</style></head><body>
<h1>Training run {name}</h1>
<p>{e(s['run'])}: preset <b>{e(str(s['settings'].get('preset')))}</b>, {_fmt(s['seconds'], '{:.0f}')} s
(wall time, {s['sessions']} session{'s' if s['sessions'] != 1 else ''}; the stages' own times add up to {s['stage_seconds']:.0f} s,
the two models' lanes may run at once).
The held-out splits: the recogniser's test streams (with their augmented copies), the defence model's test clips.
The paper's figures come from real players' recordings; this data may be simpler.</p>
<h2>Metrics beside the paper's</h2>
<table><tr><th></th><th>this run</th><th>paper</th></tr>{rows}</table>
<h2>Plots</h2>{figures}
<h2>Data used</h2><table><tr><th></th><th>file</th><th>bytes</th><th>SHA-256</th></tr>{data}</table>
<h2>Settings</h2><table>{settings}</table>
<h2>Training</h2><table><tr><th>model</th><th>steps</th><th>resumed</th><th>last validation</th></tr>{training}</table>
<h2>Time per stage (s)</h2><table>{stages}</table>
</body></html>
"""


def _plain(val: Any) -> str:
    if not isinstance(val, dict):
        return "—"
    return ", ".join(f"{k} {v:.3g}" if isinstance(v, (int, float)) else f"{k} {v}" for k, v in val.items())
