"""Every command that writes refuses to write over one of its inputs, however
the output is spelled: the same path, ``./`` or ``dir/..``, a symlink or a hard link to it."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.data.helpers import make_stream
from tests.fuzz.seeds import c3d, nexus_csv
from touche.data import Dataset
from touche.data.paths import OutputError, refuse_overwriting_inputs, same_file

ROOT = Path(__file__).resolve().parents[2]


def _touche(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "studio", *args], capture_output=True, text=True, cwd=cwd, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _refused(r: subprocess.CompletedProcess, *patterns: str) -> None:
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for p in patterns:
        assert p in lines[0], lines[0]


@pytest.fixture
def gestures(tmp_path) -> Path:
    path = tmp_path / "A.h5"
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream())
    return path


def _spellings(path: Path) -> dict[str, str]:
    """Ways of naming ``path`` from its folder: itself, ./, dir/.., a symlink, a hard link."""
    (path.parent / "sub").mkdir(exist_ok=True)
    (path.parent / "link.out").symlink_to(path.name)
    os.link(path, path.parent / "hard.out")
    return {"same": path.name, "dot": f"./{path.name}", "dotdot": f"sub/../{path.name}", "symlink": "link.out",
            "hardlink": "hard.out"}


@pytest.mark.parametrize("spelling", ["same", "dot", "dotdot", "symlink", "hardlink"])
def test_qa_refuses_to_write_its_report_over_the_file(gestures, spelling):
    out = _spellings(gestures)[spelling]
    before = _digest(gestures)
    _refused(_touche(["qa", gestures.name, "--out", out], gestures.parent), "--out is the same file as the FILE")
    assert _digest(gestures) == before


@pytest.mark.parametrize("spelling", ["same", "hardlink"])
def test_augment_refuses_to_write_over_its_input(gestures, spelling):
    out = _spellings(gestures)[spelling]
    before = _digest(gestures)
    _refused(_touche(["augment", gestures.name, "--out", out, "--overwrite", "--no-progress"], gestures.parent),
             "--out is the same file as the IN.h5")
    assert _digest(gestures) == before


def test_import_mocap_refuses_every_output_over_an_input(tmp_path):
    csv, c3d_file = nexus_csv(tmp_path), c3d(tmp_path)
    digests = {p: _digest(p) for p in (csv, c3d_file)}
    _refused(_touche(["import-mocap", csv.name, "--report", f"./{csv.name}"], tmp_path), "--report is the same file as the input")
    _refused(_touche(["import-mocap", c3d_file.name, "--c3d-out", c3d_file.name], tmp_path), "--c3d-out is the same file")
    _refused(_touche(["import-mocap", csv.name, "--mapping", "vicon_plug_in_gait", "--out", csv.name, "--overwrite"], tmp_path),
             "--out is the same file as the input")
    _refused(_touche(["import-mocap", c3d_file.name, "--report", "o.c3d", "--c3d-out", "o.c3d"], tmp_path), "--report and --c3d-out")
    (tmp_path / "folder").mkdir()
    _refused(_touche(["import-mocap", csv.name, "--report", "folder"], tmp_path), "folder: is a folder, not a file")
    assert all(_digest(p) == d for p, d in digests.items())


def test_a_manifest_name_cannot_leave_the_c3d_out_folder(tmp_path):
    c3d(tmp_path)
    manifest = tmp_path / "manifest.json"
    manifest.write_text(json.dumps({"takes": [{"file": "trial.c3d", "name": "../../escaped"}]}))
    (tmp_path / "cleaned").mkdir()
    _refused(_touche(["import-mocap", "--manifest", str(manifest), "--c3d-out", "cleaned"], tmp_path),
             "clip name '../../escaped' holds a path separator")
    assert not list(tmp_path.parent.parent.glob("escaped*")) and not list((tmp_path / "cleaned").iterdir())
    _refused(_touche(["import-mocap", "--manifest", str(manifest), "--report", "manifest.json"], tmp_path),
             "clip name")  # names are checked first; the report could not replace the manifest either


def test_import_mocap_report_cannot_replace_the_manifest(tmp_path):
    c3d(tmp_path)
    manifest = tmp_path / "manifest.json"
    manifest.write_text(json.dumps({"takes": [{"file": "trial.c3d", "name": "take1"}]}))
    before = _digest(manifest)
    _refused(_touche(["import-mocap", "--manifest", "manifest.json", "--report", "./manifest.json"], tmp_path),
             "--report is the same file as the --manifest")
    assert _digest(manifest) == before


def test_sample_refuses_to_write_over_its_recipe_and_names_stay_inside(tmp_path):
    recipe = json.loads((ROOT / "datasets" / "sample_recipe.json").read_text())
    out = tmp_path / "out"
    out.mkdir()
    (out / "gestures.h5").write_text(json.dumps(recipe))
    _refused(_touche(["sample", "--out", "out", "--recipe", "out/gestures.h5"], tmp_path), "--out is the same file as the --recipe")
    (tmp_path / "escape.json").write_text(json.dumps({**recipe, "file": "../escaped.h5"}))
    _refused(_touche(["sample", "--out", "out", "--recipe", "escape.json"], tmp_path), "file '../escaped.h5' holds a path separator")
    assert not (tmp_path / "escaped.h5").exists()


def test_record_refuses_to_record_over_the_file_it_replays(gestures):
    before = _digest(gestures)
    _refused(_touche(["record", "--source", "replay", "--replay-file", gestures.name, "--out", f"./{gestures.name}",
                      "--overwrite", "--speed", "max", "--quiet"], gestures.parent), "--out is the same file as the --replay-file")
    assert _digest(gestures) == before


def test_the_one_check_compares_resolved_paths_and_inodes(tmp_path):
    a = tmp_path / "a.h5"
    a.write_text("x")
    os.link(a, tmp_path / "b.h5")
    assert same_file(a, tmp_path / "b.h5") and same_file(a, tmp_path / "." / "a.h5")
    assert not same_file(a, tmp_path / "new.h5")
    refuse_overwriting_inputs([("--out", tmp_path / "new.h5"), ("--report", None)], [("IN", a)])  # nothing raised
    with pytest.raises(OutputError, match="--out and --report name the same file"):
        refuse_overwriting_inputs([("--out", tmp_path / "r"), ("--report", tmp_path / "x" / ".." / "r")], [])


def test_train_evaluate_and_export_refuse_their_inputs(tmp_path, gestures):
    """The trainer commands: a run folder over the data, a report or plot over the data or a
    bundle, an export over the bundle it reads. Refused before any training or reading."""
    before = _digest(gestures)
    run = tmp_path / "run"
    run.mkdir()
    (run / "gesture.json").symlink_to(gestures)  # a bundle file that is the data itself
    _refused(_touche(["train", "gesture", gestures.name, "--out", "run", "--preset", "smoke"], tmp_path),
             "RUN file gesture.json", "DATA")
    _refused(_touche(["train", "gesture", gestures.name, "--out", gestures.name, "--preset", "smoke"], tmp_path),
             gestures.name, "is a file, not a run folder")  # the run folder named as the data itself
    (run / "gesture.json").unlink()
    (run / "gesture.json").write_text("{}")
    _refused(_touche(["evaluate", "gesture", "run", gestures.name, "--out", f"./{gestures.name}"], tmp_path),
             "--out", "DATA")
    _refused(_touche(["evaluate", "gesture", "run", gestures.name, "--out", "run/gesture.json"], tmp_path),
             "--out", "RUN file gesture.json")
    (tmp_path / "plots").mkdir()
    os.link(run / "gesture.json", tmp_path / "plots" / "figure3.png")
    _refused(_touche(["evaluate", "gesture", "run", gestures.name, "--plots", "plots"], tmp_path),
             "--plots file figure3.png")
    (run / "gesture.onnx").symlink_to("gesture.json")
    (run / "gesture.safetensors").write_bytes(b"")
    _refused(_touche(["export", "gesture", "run"], tmp_path), "gesture.onnx")
    _refused(_touche(["evaluate", "defence", "run", gestures.name, "--out", gestures.name], tmp_path), "--out", "DATA")
    assert _digest(gestures) == before
