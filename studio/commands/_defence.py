"""The defence model's commands: ``touche train|evaluate|export defence ...``.

Dispatched by ``studio/commands/train.py``, ``evaluate.py`` and ``export.py``. The trainers
are imported inside the command functions only; ``evaluate`` needs no torch (it runs the
numpy runtime), so it works on an installation without the ``train`` extra.
"""

from __future__ import annotations

import json
import time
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
        "defence",
        help="train the defence animation model (grid-blended network)",
        description="Train the defence model on the defence clips of a mocap file (80/20 by clip: "
        "the file's splits, or computed). Running again on the same RUN resumes from its last "
        "checkpoint (--restart starts over). Writes RUN/defence.safetensors, defence.json and defence.onnx.",
    )
    p.add_argument("mocap", help="mocap .h5 (schema v1)")
    add_training_arguments(p, seed_help="override the seed (split, batches, initialisation)", threads_default=1,
                           threads_help="torch CPU threads (default 1)")
    p.set_defaults(func=run_train)


def register_evaluate(sub) -> None:
    p = sub.add_parser(
        "defence",
        help="evaluate a defence model: pose difference (Figure 5), blade contact, stability",
        description="Roll RUN's model out (numpy runtime) on the held-out defence clips of MOCAP, "
        "fed only the opponent's blade, and compare with the clips.",
    )
    p.add_argument("run", help="run folder with defence.safetensors + defence.json")
    p.add_argument("mocap", help="mocap .h5 to evaluate on (its held-out defence clips)")
    p.add_argument("--out", default=None, help="report.json path (default: RUN/report.json)")
    p.add_argument("--plots", default=None, metavar="DIR", help="write pose_difference.png and training_curves.png here")
    p.set_defaults(func=run_evaluate)


def register_export(sub) -> None:
    p = sub.add_parser("defence", help="write RUN/defence.onnx from the run's bundle (checked with onnxruntime)")
    p.add_argument("run", help="run folder with defence.safetensors + defence.json")
    p.set_defaults(func=run_export)



def run_train(args) -> int:
    from trainers.defence.config import preset_config

    train = torch_module("trainers.defence.train", "training").train
    export_run = torch_module("trainers.defence.export", "training").export_run
    if not Path(args.mocap).is_file():
        raise ToucheError(f"{args.mocap}: no such file")
    guard_train(args.out, "defence", args.mocap)
    cfg = preset_config(args.preset, **config_overrides(args, ("steps", "seed")))
    t0 = time.perf_counter()
    result = train_then_export(args, train, export_run, cfg, args.mocap, desc="defence", threads=args.threads)
    if result is None:  # a torchrun process other than rank 0
        return 0
    print(json.dumps({"step": result["steps"], **result["last"], **{f"val_{k}": v for k, v in result["val"].items()}}))
    print(f"defence model written to {args.out} in {time.perf_counter() - t0:.0f} s")
    return 0


def run_evaluate(args) -> int:
    from trainers.defence.evaluate import evaluate_run

    out = args.out or str(Path(args.run) / "report.json")
    guard_evaluate(args.run, "defence", args.mocap, out, args.plots, ("pose_difference.png", "training_curves.png"))
    r = evaluate_run(args.run, args.mocap, out, args.plots)
    pd, st = r["pose_difference"], r["stability"]
    print(
        f"pose difference mean {pd['mean']:.3f} m² (paper 0.427), median {pd['median']:.3f}, std {pd['std']:.3f} "
        f"over {pd['n_frames']} frames of {r['n_clips']} held-out clips "
        f"(holding the first pose: {r['baseline_hold_first_pose']['mean']:.3f})"
    )
    print(f"sword share {r['per_bone_share'].get('sword', 0.0):.0%} (paper 28%), MPJPE {r['mpjpe_m'] * 100:.1f} cm")
    print(
        f"blade contact {r['blade_contact_rate']:.0%} of {r['n_attacks']} held-out attacks "
        f"(clips themselves {r['blade_contact_rate_ground_truth']:.0%}, holding the first pose "
        f"{r['baseline_hold_first_pose']['blade_contact_rate']:.0%})"
    )
    if r.get("blade_contact_rate_at_contact") is not None:
        print(
            f"blade contact within ±{r['at_contact_frames']} frames of the strike's contact frame: "
            f"{r['blade_contact_rate_at_contact']:.0%} (clips {r['blade_contact_rate_at_contact_ground_truth']:.0%}, "
            f"holding the first pose {r['baseline_hold_first_pose']['blade_contact_rate_at_contact']:.0%})"
        )
    if r.get("closest_approach_lag_frames_median") is not None:
        print(
            f"the model's blade comes closest {r['closest_approach_lag_frames_median']:+.0f} frames from the contact "
            f"frame (median); the blades are {r['blade_distance_at_contact_m_median'] * 100:.1f} cm apart at it"
        )
    print(f"{st['seconds']:.0f} s rollout {'stable' if st['stable'] else 'NOT stable'}: lowest joint "
          f"{st['lowest_joint_m']['min']:.3f}..{st['lowest_joint_m']['max']:.3f} m, root drift {st['root_drift_m']:.3f} m, "
          f"bone length error {st['bone_length_error']:.1%}")
    print(f"report written to {out}")
    return 0


def run_export(args) -> int:
    export_run = torch_module("trainers.defence.export", "export").export_run
    guard_export(args.run, "defence")
    print(f"wrote {export_run(args.run)}")
    return 0
