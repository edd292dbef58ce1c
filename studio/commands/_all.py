"""``touche train all``: augment, train both models, evaluate, export and report, in one run folder.

Dispatched by ``studio/commands/train.py`` beside ``gesture`` and ``defence``. The same
command on the same ``--out`` resumes a run that was killed or cancelled, from its last
finished stage and its trainers' last checkpoints; under ``torchrun`` it trains with
DistributedDataParallel (``docs/training.md``).
"""

from __future__ import annotations

import sys

from studio.commands._options import require_torch


def register_train(sub) -> None:
    p = sub.add_parser(
        "all",
        help="augment, train both models, evaluate, export and write a report, in one run folder",
        description="Augment the gestures (skipped with --augment 0 or when the file already holds "
        "augmented copies), train the recogniser and the defence model, evaluate both on their "
        "held-out splits, export ONNX, and write RUN/summary.json and RUN/report.html. The same "
        "command again on the same --out resumes (--restart starts over). See docs/training.md.",
    )
    p.add_argument("--gestures", required=True, metavar="G.h5", help="gestures dataset (originals, or already augmented)")
    p.add_argument("--mocap", required=True, metavar="M.h5", help="mocap dataset with defence clips")
    p.add_argument("--out", required=True, metavar="RUN", help="the run folder (created; resumed when it holds this run)")
    p.add_argument("--preset", default="quick", choices=["quick", "paper", "smoke"], help="training preset of both models (default quick)")
    p.add_argument("--augment", type=int, default=6, metavar="N", help="perturbed copies per gesture stream (default 6; 0: none)")
    p.add_argument("--seed", type=int, default=0, help="seed of augmentation, splits, batches and initialisation (default 0)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"], help="where to train (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads of each training process (default 1)")
    lanes = p.add_mutually_exclusive_group()
    lanes.add_argument("--parallel", dest="parallel", action="store_true", default=None,
                       help="train both models at once in two processes (default: on a CPU with 2+ cores)")
    lanes.add_argument("--sequential", dest="parallel", action="store_false", help="one model after the other, in this process")
    p.add_argument("--restart", action="store_true", help="discard what RUN holds of this run and start over")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run_train)


def run_train(args) -> int:
    require_torch("training")  # a one-line error before any work
    from trainers.all.run import train_all
    from trainers.all.settings import Settings

    settings = Settings(gestures=args.gestures, mocap=args.mocap, preset=args.preset, augment=args.augment, seed=args.seed,
                        device=args.device, threads=args.threads, parallel=args.parallel)
    show = Console(bars=not args.no_progress)
    try:
        summary = train_all(settings, args.out, restart=args.restart, on_event=show)
    finally:
        show.close()
    for line in summary_lines(summary):
        print(line)
    return 0


class Console:
    """``train all``'s events on the terminal: a line per stage, a bar per stage in progress."""

    def __init__(self, bars: bool = True) -> None:
        self.bars_on = bars
        self.bars: dict = {}
        self.lanes: list[list[str]] = []

    def __call__(self, ev: dict) -> None:
        kind = ev.get("type")
        if kind == "plan":
            self.lanes = ev["lanes"]
            done = ", ".join(ev["done"])
            how = "both models at once" if ev["parallel"] else "one stage after the other"
            self._say(f"run {ev['run']}: {how}" + (f"; already done: {done}" if done else ""))
        elif kind == "stage":
            self._stage(ev)
        elif kind == "progress" and self.bars_on:
            self._bar(ev)
        elif kind == "log":
            self._say(ev.get("message", ""))

    def _stage(self, ev: dict) -> None:
        name = ev["stage"]
        if ev.get("state") == "started":
            self._say(f"- {ev.get('title', name)}")
            return
        bar = self.bars.pop(name, None)
        if bar is not None:
            bar.close()
        note = " (done before: skipped)" if ev.get("skipped") else ""
        why = (ev.get("result") or {}).get("skipped")
        self._say(f"  {name} done in {ev.get('seconds', 0):.1f} s{note}" + (f" (nothing to do: {why})" if why else ""))

    def _bar(self, ev: dict) -> None:
        from trainers.progress import TqdmBar

        name = ev["stage"]
        if name not in self.bars:
            lane = next((i for i, lane in enumerate(self.lanes) if name in lane), 0)
            self.bars[name] = TqdmBar(name, position=lane)
        self.bars[name](ev)

    def _say(self, text: str) -> None:
        from tqdm import tqdm

        tqdm.write(text, file=sys.stderr)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()
        self.bars.clear()


def summary_lines(s: dict) -> list[str]:
    if not s:
        return []
    g, d = s["metrics"].get("gesture", {}), s["metrics"].get("defence", {})
    pg, pd = s["paper"]["gesture"], s["paper"]["defence"]

    def f(v, fmt="{:.3f}"):
        return "n/a" if v is None else fmt.format(v)

    return [
        f"recogniser (held-out test split): mid accuracy {f(g.get('mid_accuracy'))} (paper ≈{pg['mid_accuracy']:.2f}), "
        f"frame accuracy {f(g.get('frame_accuracy'))}, events F1 {f(g.get('event_f1'))}",
        f"defence (held-out clips): pose difference mean {f(d.get('pose_difference_mean'))} m² (paper {pd['mean']}), "
        f"median {f(d.get('pose_difference_median'))}, blade contact {f(d.get('blade_contact_rate'), '{:.2f}')}",
        f"{f(s.get('seconds'), '{:.0f}')} s (wall, {s.get('sessions', 1)} session(s)); run folder {s['run']}: "
        "summary.json, report.html, gesture/, defence/",
    ]
