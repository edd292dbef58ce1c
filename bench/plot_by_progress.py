"""Accuracy by progress (the paper's Figure 3, green line) of one recogniser on several data
sets, from the reports of ``touche evaluate gesture``:

    .venv/bin/python bench/plot_by_progress.py "virtual=rep_heldout.json" "real=rep_real.json" \\
        --out docs/img/accuracy-by-progress.png

prints the per-decile accuracies (and the headline figures) as a markdown table."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from trainers.gesture.plots import plot_accuracy_by_progress


def table(reports: dict[str, dict]) -> str:
    rows = ["| data | " + " | ".join(f"{10 * i}-{10 * i + 10} %" for i in range(10)) + " | mid | begins before half |",
            "| --- |" + " --- |" * 12]
    for label, r in reports.items():
        acc = ["-" if a is None else f"{a:.2f}" for a in r["accuracy_by_progress"]["accuracy"]]
        ev = r.get("events") or {}
        mid = "-" if r.get("mid_accuracy") is None else f"{r['mid_accuracy']:.3f}"
        rows.append(f"| {label} | " + " | ".join(acc) + f" | {mid} | {ev.get('before_half')} of {ev.get('segments')} |")
    return "\n".join(rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("reports", nargs="+", help="LABEL=report.json")
    p.add_argument("--out", required=True, help="the plot (.png)")
    args = p.parse_args()
    reports = {}
    for item in args.reports:
        label, _, path = item.partition("=")
        reports[label] = json.loads(Path(path).read_text())
    plot_accuracy_by_progress(reports, args.out)
    print(table(reports))


if __name__ == "__main__":
    main()
