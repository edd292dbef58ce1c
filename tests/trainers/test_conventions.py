"""What both trainers share: the entry point, config checks, presets, resume, progress, ONNX check."""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import json

import pytest
import torch

from studio.cli import main
from touche import ToucheError
from touche.data import Dataset
from trainers.rundir import RunDir

MODELS = ("gesture", "defence")
# a few steps with a validation every other step, on each model's tiny fixture
SMOKE = {"gesture": {"steps": 4, "eval_every": 2, "checkpoint_every": 2, "tune_events": False},
         "defence": {"steps": 4, "eval_every": 2, "checkpoint_every": 2, "rollout_every": 2}}


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


def _module(model: str, name: str):
    return importlib.import_module(f"trainers.{model}.{name}")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    from test_defence_train import make_mocap

    from trainers.gesture.toy import toy_stream

    root = tmp_path_factory.mktemp("data")
    with Dataset.create(root / "gestures.h5", "gestures") as ds:
        for i in range(4):
            ds.write_stream(toy_stream(f"toy{i}", seed=i, n_gestures=4))
    return {"gesture": root / "gestures.h5", "defence": make_mocap(root / "mocap.h5", n_clips=5)}


def _smoke(model: str, **overrides):
    return _module(model, "config").preset_config("smoke", **{**SMOKE[model], **overrides})


def test_both_entry_points_have_one_signature():
    sig = [[(p.name, p.kind, p.default) for p in inspect.signature(_module(m, "train").train).parameters.values()]
           for m in MODELS]
    assert sig[0] == sig[1]  # the same names, kinds and defaults (the config's type differs)
    assert [p[0] for p in sig[0]] == ["cfg", "data_path", "run_dir", "on_progress", "resume", "threads", "dist"]


@pytest.mark.parametrize("model", MODELS)
def test_presets_merge_overrides(model):
    config = _module(model, "config")
    base = config.preset_config("smoke")
    cfg = config.preset_config("smoke", steps=7, seed=3)
    assert (cfg.steps, cfg.seed, cfg.preset) == (7, 3, "smoke")
    assert dataclasses.replace(cfg, steps=base.steps, seed=base.seed) == base  # everything else is the preset's
    assert type(cfg).from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg  # through JSON and back
    with pytest.raises(ToucheError, match="unknown preset 'huge'; presets are"):
        config.preset_config("huge")


@pytest.mark.parametrize(("key", "value", "message"), [
    ("gird", [2, 2, 2], "unknown defence config keys: gird"),
    ("grid", [2, 2], r"defence config grid must be a list of 3 int, not \[2, 2\]"),
    ("grid", [2, 0, 2], r"defence config grid must be 3 positive integers, not \(2, 0, 2\)"),
    ("lr", "fast", "defence config lr must be float, not 'fast'"),
    ("lr", 0, "defence config lr must be positive, not 0.0"),
    ("steps", 2.5, "defence config steps must be int, not 2.5"),
    ("steps", 0, "defence config steps must be at least 1, not 0"),
    ("residual", 1, "defence config residual must be bool, not 1"),
    ("dropout", 1.0, r"defence config dropout must be in \[0, 1\), not 1.0"),
    ("region_lo", [0.0, 1.0], r"defence config region_lo must be a list of 3 float"),
    ("hidden", [64, "x"], "defence config hidden must be int, not 'x'"),
    ("rollout_share", 1.5, r"defence config rollout_share must be in \[0, 1\]"),
])
def test_defence_config_rejects_bad_values_naming_the_key(key, value, message):
    from trainers.defence.config import preset_config

    with pytest.raises(ToucheError, match=message) as e:
        preset_config("quick", **{key: value})
    assert "\n" not in str(e.value)


def test_defence_config_normalises_what_it_is_given():
    from trainers.defence.config import DefenceConfig, preset_config

    cfg = preset_config("quick", region_lo=[-0.6, 0, 0.3], hidden=[64, 64], reg=10, lr_final=None)
    assert cfg.region_lo == (-0.6, 0.0, 0.3) and cfg.hidden == (64, 64) and isinstance(cfg.reg, float)
    assert cfg.lr_final is None and DefenceConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ToucheError, match="defence config batch must be at least 1"):
        dataclasses.replace(cfg, batch=0)  # every way of making one checks it
    with pytest.raises(ToucheError, match="gesture config class_balance must be inverse or sqrt or none"):
        _module("gesture", "config").preset_config("quick", class_balance="log")


@pytest.mark.parametrize("model", MODELS)
def test_resume_same_config_refuse_another_or_start_over(model, data, tmp_path):
    train = _module(model, "train").train
    run = tmp_path / "run"
    first = train(_smoke(model, steps=2), data[model], run)
    assert first["steps"] == 2 and not first["resumed"] and first["stage"] == model
    longer = train(_smoke(model, steps=4), data[model], run)  # more steps: resumes from step 2
    assert longer["resumed"] and longer["steps"] == 4
    with pytest.raises(ToucheError, match=r"other settings \(seed\); use the same settings, a new --out, or --restart") as e:
        train(_smoke(model, seed=5), data[model], run)
    assert "\n" not in str(e.value)
    again = train(_smoke(model, seed=5), data[model], run, resume=False)  # told to start over
    assert not again["resumed"] and again["steps"] == 4
    assert RunDir(run).checkpoint_meta()["config"]["seed"] == 5
    steps = [r["step"] for r in RunDir(run).read_log() if "loss" in r]
    assert steps == sorted(set(steps)) and steps[-1] == 4  # one run's records, not two


@pytest.mark.parametrize("model", MODELS)
def test_progress_events_are_plain_json_for_a_gui(model, data, tmp_path):
    events: list[dict] = []
    result = _module(model, "train").train(_smoke(model), data[model], tmp_path / "run", on_progress=events.append)
    for e in events:
        json.dumps(e, allow_nan=False)  # plain JSON: a worker process can forward each as one line
        assert e["stage"] == model and e["steps"] == 4
    assert events[0]["step"] == 0 and events[0]["loss"] is None and not events[0]["resumed"]
    assert [e["step"] for e in events] == sorted(e["step"] for e in events)
    assert [e["step"] for e in events if "val" in e and not e["final"]] == [2, 4]  # at every validation
    assert all(set(e["val"]) == set(result["val"]) for e in events if "val" in e)
    progress = [e for e in events if e["step"] > 0 and not e["final"]]
    assert all(e["loss"] > 0 and e["steps_per_s"] > 0 and e["eta_s"] >= 0 and "loss" in e["scalars"] for e in progress)
    assert [e["final"] for e in events].count(True) == 1 and events[-1]["final"]
    assert events[-1]["result"]["steps"] == 4 and events[-1]["elapsed_s"] >= events[-2]["elapsed_s"]


@pytest.mark.parametrize("model", MODELS)
def test_the_command_trains_exports_shows_a_bar_and_restarts(model, data, tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", model, str(data[model]), "--out", str(run), "--preset", "smoke", "--steps", "2"]
    assert main(args) == 0
    assert (run / f"{model}.onnx").is_file()  # the command exports after training
    err = capsys.readouterr().err
    assert "2/2" in err and model in err  # the tqdm bar, one consumer of the progress events
    assert main([*args, "--seed", "9", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "other settings (seed)" in err and "--restart" in err
    assert main([*args, "--seed", "9", "--no-progress", "--restart"]) == 0
    assert RunDir(run).checkpoint_meta()["config"]["seed"] == 9


@pytest.mark.parametrize("model", MODELS)
def test_an_export_that_differs_from_torch_is_refused(model, data, tmp_path, monkeypatch):
    import trainers.onnx_export

    train, export = _module(model, "train").train, _module(model, "export")
    train(_smoke(model, steps=1), data[model], tmp_path)
    good = export.export_run(tmp_path).read_bytes()
    monkeypatch.setattr(trainers.onnx_export, "onnx_error", lambda *a: 0.5)
    with pytest.raises(ToucheError, match=rf"{model}\.onnx: the ONNX export differs from torch by 0.5"):
        export.export_run(tmp_path)
    assert (tmp_path / f"{model}.onnx").read_bytes() == good  # the checked file stays, no temporaries
    assert not list(tmp_path.glob(".*tmp*"))


@pytest.mark.parametrize("model", MODELS)
def test_a_cancelled_run_checkpoints_its_step_and_resumes_there(model, data, tmp_path):
    from trainers.progress import Cancelled

    def cancel_at_3(event):
        if event["step"] == 3:
            raise Cancelled

    train = _module(model, "train").train
    cfg = _smoke(model, checkpoint_every=2, eval_every=1)  # an event every step (a validation)
    with pytest.raises(Cancelled):
        train(cfg, data[model], tmp_path, on_progress=cancel_at_3)
    assert RunDir(tmp_path).checkpoint_meta()["step"] == 3  # not only the last multiple of checkpoint_every
    events: list[dict] = []
    result = train(cfg, data[model], tmp_path, on_progress=events.append)
    assert result["resumed"] and result["steps"] == 4 and events[0]["step"] == 3 and events[0]["resumed"]
