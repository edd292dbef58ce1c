"""The gesture recogniser's commands: ``touche train|evaluate|export gesture ...``.

Dispatched by ``studio/commands/train.py``, ``evaluate.py`` and ``export.py``. The trainers
are imported inside the command functions only; ``evaluate`` needs no torch (it runs the
numpy runtime), so it works on an installation without the ``train`` extra.
"""

from __future__ import annotations

import sys
from pathlib import Path

from studio.commands._options import (
    add_training_arguments,
    config_overrides,
    guard_evaluate,
    guard_export,
    guard_train,
    torch_module,
    train_then_export,
)
from touche import ToucheError


def register_train(sub) -> None:
    p = sub.add_parser(
        "gesture",
        help="train the gesture recogniser (the paper's causal 1-D convolution)",
        description="Train the gesture recogniser on a gestures file. Splits by stream come from "
        "the file (or 70/15/15 by stream, augmented copies with their originals). Running again "
        "on the same RUN resumes from its last checkpoint (--restart starts over).",
    )
    p.add_argument("data", help="gestures .h5 (schema v1)")
    add_training_arguments(p, seed_help="override the seed (batches, initialisation)", threads_default=None,
                           threads_help="torch CPU threads (default: the preset's)")
    p.set_defaults(func=run_train)


def register_evaluate(sub) -> None:
    p = sub.add_parser(
        "gesture",
        help="evaluate a gesture recogniser: Figure 3, confusion, events",
        description="Evaluate RUN's recogniser (numpy runtime) on DATA: the test split when DATA "
        "is the file it trained on, every stream otherwise (or --split).",
    )
    p.add_argument("run", help="run folder with gesture.safetensors + gesture.json")
    p.add_argument("data", help="gestures .h5 to evaluate on")
    p.add_argument("--out", default=None, help="report.json path (default: RUN/report.json)")
    p.add_argument("--plots", default=None, metavar="DIR", help="write figure3.png, confusion.png, training.png here")
    p.add_argument("--split", default="auto", help="a split name of DATA, 'all', or 'auto' (default)")
    p.add_argument("--compare", action="append", default=[], metavar="LABEL=RUN", help="also report another run on the same streams (e.g. noaug=runs/noaug)")
    p.set_defaults(func=run_evaluate)


def register_export(sub) -> None:
    p = sub.add_parser("gesture", help="write RUN/gesture.onnx from the run's bundle")
    p.add_argument("run", help="run folder with gesture.safetensors + gesture.json")
    p.set_defaults(func=run_export)



def run_train(args) -> int:
    from trainers.gesture.config import preset_config

    train = torch_module("trainers.gesture.train", "training").train
    export_run = torch_module("trainers.gesture.export", "training").export_run
    if not Path(args.data).is_file():
        raise ToucheError(f"{args.data}: no such file")
    guard_train(args.out, "gesture", args.data)
    cfg = preset_config(args.preset, **config_overrides(args, ("steps", "seed", "threads")))
    summary = train_then_export(args, train, export_run, cfg, args.data, desc=f"gesture {cfg.preset}")
    if summary is None:  # a torchrun process other than rank 0
        return 0
    val = summary["val"]
    print(
        f"trained {summary['steps']} steps in {summary['seconds']:.0f} s on {summary['train_frames']:,} frames"
        f"{' (resumed)' if summary['resumed'] else ''}: validation frame accuracy {val.get('frame_accuracy', float('nan')):.3f}, "
        f"mid accuracy {val.get('mid_accuracy', float('nan')):.3f}, progress MAE {val.get('progress_mae', float('nan')):.3f}"
    )
    print(f"bundle: {Path(args.out) / 'gesture.json'}, gesture.safetensors, gesture.onnx")
    return 0


def run_evaluate(args) -> int:
    from trainers.gesture.evaluate import evaluate_run, write_report
    from trainers.gesture.plots import write_plots

    compare = {}
    for item in args.compare:
        label, sep, run = item.partition("=")
        if not sep or not label or not run:
            raise ToucheError(f"--compare {item!r}: expected LABEL=RUN")
        compare[label] = run
    if not Path(args.data).is_file():
        raise ToucheError(f"{args.data}: no such file")
    out = Path(args.out) if args.out else Path(args.run) / "report.json"
    guard_evaluate(args.run, "gesture", args.data, out, args.plots, ("figure3.png", "confusion.png", "training.png"),
                   compare.values())
    report = evaluate_run(args.run, args.data, split=args.split, compare=compare)
    write_report(report, out)
    if args.plots:
        write_plots(report, args.run, args.plots)
    print(summary_line("model", report), file=sys.stdout)
    for label, other in report["compare"].items():
        print(summary_line(label, other))
    print(f"report: {out}" + (f", plots: {args.plots}" if args.plots else ""))
    return 0


def summary_line(label: str, r: dict) -> str:
    ev = r["events"]
    return (
        f"{label}: frame accuracy {r['frame_accuracy']:.3f}, mid accuracy {r['mid_accuracy']:.3f}, "
        f"progress MAE {r['progress_mae']:.3f}; events P {ev['precision']:.3f} R {ev['recall']:.3f} "
        f"F1 {ev['f1']:.3f}, latency {ev['median_latency_ms']:.0f} ms, {ev['false_per_minute']:.2f} false/min"
    )


def run_export(args) -> int:
    export_run = torch_module("trainers.gesture.export", "export").export_run
    guard_export(args.run, "gesture")
    print(f"wrote {export_run(args.run)}")
    return 0
