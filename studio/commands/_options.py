"""Options shared by several subcommands, and what every ``touche train MODEL`` does."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

from touche import ToucheError
from touche.data.paths import refuse_overwriting_inputs

RUN_FILES = ("config.json", "log.jsonl", "checkpoint.json", "checkpoint.safetensors")


def bundle_files(run, model: str) -> list[tuple[str, Path]]:
    """A run folder's bundle of ``model`` as labelled paths (weights, metadata, ONNX)."""
    return [(f"RUN file {model}{ext}", Path(run) / f"{model}{ext}") for ext in (".safetensors", ".json", ".onnx")]


def guard_train(run, model: str, data) -> None:
    """``touche train MODEL DATA --out RUN`` writes its run folder: never over DATA."""
    outputs = bundle_files(run, model) + [(f"RUN file {name}", Path(run) / name) for name in RUN_FILES]
    refuse_overwriting_inputs(outputs, [("DATA", data)])


def guard_evaluate(run, model: str, data, out, plots, plot_names: tuple[str, ...], compare=()) -> None:
    """``touche evaluate MODEL RUN DATA``: the report and plots over neither DATA nor a bundle."""
    outputs = [("--out", out)] + [(f"--plots file {n}", Path(plots) / n) for n in plot_names if plots]
    inputs = [("DATA", data)] + [f for f in bundle_files(run, model) if f[1].name != f"{model}.onnx"]
    for other in compare:
        inputs += bundle_files(other, model)
    refuse_overwriting_inputs(outputs, inputs)


def guard_export(run, model: str) -> None:
    """``touche export MODEL RUN`` writes ``RUN/MODEL.onnx``: never over the bundle it reads."""
    weights, meta, onnx = bundle_files(run, model)
    refuse_overwriting_inputs([onnx], [weights, meta])


def parse_key_values(items: list[str], option: str) -> dict:
    """``["a=1", "b=x"]`` -> ``{"a": 1, "b": "x"}``: values are JSON when they parse as JSON."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise ToucheError(f"{option} {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = json.loads(value)
        except ValueError:
            out[key.strip()] = value
    return out


def add_training_arguments(p, *, seed_help: str, threads_default: int | None, threads_help: str) -> None:
    """The options every ``touche train MODEL`` shares (after its data argument)."""
    p.add_argument("--out", required=True, help="run folder: checkpoints, log.jsonl, the model bundle")
    p.add_argument("--preset", default="quick", choices=["quick", "paper", "smoke"], help="training preset (default: quick)")
    p.add_argument("--steps", type=int, help="override the preset's number of steps")
    p.add_argument("--seed", type=int, help=seed_help)
    p.add_argument("--threads", type=int, default=threads_default, help=threads_help)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override any config field (JSON value), repeatable")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--restart", action="store_true",
                   help="start over, discarding RUN's checkpoint and training log (default: resume from them)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                   help="where to train (default cpu); under torchrun, one process per GPU or CPU process")


def config_overrides(args, options: tuple[str, ...]) -> dict:
    """The config fields given on the command line: ``--set`` items, then the named options."""
    overrides = parse_key_values(args.set, "--set")
    for key in options:
        if getattr(args, key) is not None:
            overrides[key] = getattr(args, key)
    return overrides


def torch_module(name: str, what: str):
    """Import ``name``, a module that needs torch; without torch, a one-line error saying so."""
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        missing = (e.name or "").split(".")[0]
        if missing not in ("torch", "onnx"):
            raise
        raise ToucheError(f"{what} needs {missing}, which is not installed: pip install 'touche-studio[train]'") from None


def require_torch(what: str) -> None:
    """A one-line error when torch is not installed, without importing it (a worker may)."""
    import importlib.util

    for name in ("torch", "onnx"):
        if importlib.util.find_spec(name) is None:
            raise ToucheError(f"{what} needs {name}, which is not installed: pip install 'touche-studio[train]'")


def train_then_export(args, train, export_run, cfg, data: str, *, desc: str, threads: int | None = None) -> dict | None:
    """``touche train MODEL``: train (a tqdm bar on stderr unless ``--no-progress``), then export.

    Under torchrun every process trains its shard; rank 0 alone exports and gets the result
    (the others get None and print nothing).
    """
    from trainers.distributed import setup
    from trainers.progress import TqdmBar

    dist = setup(args.device)
    bar = None if args.no_progress or not dist.main else TqdmBar(desc)
    try:
        result = train(cfg, data, args.out, on_progress=bar, resume=not args.restart, threads=threads, dist=dist)
    finally:
        if bar is not None:
            bar.close()
    if not dist.main:
        return None
    export_run(args.out)
    return result
