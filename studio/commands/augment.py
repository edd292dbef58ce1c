"""``touche augment IN.h5 --out OUT.h5``: the originals plus N perturbed copies of each stream.

Small random perturbations in height, scale, speed, trajectory and orientation (the paper's
six-fold augmentation). Each copy records ``augmented_from`` and the parameters it drew, and
stays in its original's split. The same seed gives the same file. Ranges: augment/defaults.toml,
overridden by --config (TOML or JSON); see docs/augment.md.
"""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("augment", help="write a dataset with N perturbed copies of each stream", description=__doc__)
    p.add_argument("input", metavar="IN.h5", help="a gestures dataset")
    p.add_argument("--out", required=True, metavar="OUT.h5", help="the augmented dataset to write")
    p.add_argument("--factor", type=int, default=6, help="perturbed copies per stream (default 6)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--config", metavar="FILE", help="TOML or JSON overriding augment/defaults.toml")
    p.add_argument("--overwrite", action="store_true", help="replace OUT.h5 if it exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import sys

    from tqdm import tqdm

    from augment import augment_file, load_config
    from touche.data import Dataset
    from touche.data.paths import refuse_overwriting_inputs

    refuse_overwriting_inputs([("--out", args.out)], [("IN.h5", args.input), ("--config", args.config)])
    cfg = load_config(args.config)  # a bad config fails before any work
    with Dataset.open(args.input, kind="gestures") as ds:
        total = sum(ds.n_frames(n) for n in ds.names()) * (max(args.factor, 0) + 1)
    with tqdm(total=total, unit="fr", unit_scale=True, desc="augment", disable=args.no_progress, file=sys.stderr) as bar:
        report = augment_file(
            args.input, args.out, factor=args.factor, seed=args.seed, config=cfg,
            overwrite=args.overwrite, progress=bar.update,
        )
    splits = ", ".join(f"{k} {v}" for k, v in report["splits"].items()) or "none"
    made = " (made)" if report["splits_made"] else " (kept from the input)"
    print(
        f"{args.out}: {report['streams']} originals + {report['copies']} copies, "
        f"{report['frames']:,} frames; splits {splits}{made}"
    )
    return 0
