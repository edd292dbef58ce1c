"""The rooms of ARCHITECTURE.md, checked on the source (import-linter checks the same graph).

This catches what the import-linter contracts leave open: a tool module importing any
``*.ui`` package, and loading that can execute code.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("touche", "collector", "labeler", "augment", "trainers", "play", "studio")
QT = ("PySide6", "pyqtgraph", "OpenGL", "shiboken6")


def _modules():
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            yield path.relative_to(ROOT)


def _imports(path: Path):
    tree = ast.parse((ROOT / path).read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def _in_ui(path: Path) -> bool:
    return "ui" in path.parts[:-1] or path.parts[0] == "studio"


@pytest.mark.parametrize("path", list(_modules()), ids=str)
def test_module_stays_in_its_room(path):
    for name in _imports(path):
        top = name.split(".")[0]
        if not _in_ui(path):
            assert top not in QT, f"{path} imports {name}: Qt belongs in ui/ folders and studio/"
            assert "ui" not in name.split(".")[1:], f"{path} imports the ui package {name}"
        if path.parts[0] not in ("trainers", "studio"):
            assert top not in ("torch", "onnx"), f"{path} imports {name}: torch belongs in trainers/"
        if path.parts[0] == "studio" and top == "torch":
            pytest.fail(f"{path} imports torch: studio calls trainers/, never torch directly")
        assert top != "pickle", f"{path} imports pickle"


ALLOW_PICKLE = "allow_pickle" + "=True"  # spelled in two parts so that this file does not match itself
TORCH_LOAD = "torch." + "load("


def test_no_unsafe_loading():
    for path in _modules():
        text = (ROOT / path).read_text(encoding="utf-8")
        assert ALLOW_PICKLE not in text.replace(" ", ""), path
        if TORCH_LOAD in text:
            assert "weights_only" + "=True" in text, f"{path} loads torch files without weights_only"
