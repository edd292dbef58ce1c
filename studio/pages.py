"""The registry of the shell's pages: each page registered once, with what it needs.

A page is registered with its name, its shortcut, the kinds of file it opens, and a builder
that makes its Qt-free model and the view over it (imports happen inside the builder, so that
listing the pages costs nothing). The shell, ``touche app --page`` and File > Open all read
this one list.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from touche.ui.page import Page

MOCAP_SUFFIXES = (".c3d", ".bvh", ".csv")
RUN_FOLDER = "run"  # what a page opens when it opens a folder: a training run's (both models)


@dataclass(frozen=True)
class PageContext:
    """What the shell gives every builder."""

    with_3d: bool = True


@dataclass(frozen=True)
class PageSpec:
    name: str
    shortcut: str
    opens: tuple[str, ...]  # dataset kinds ("gestures", "mocap"), file suffixes (".c3d", ...), RUN_FOLDER
    build: Callable[[PageContext], Page]
    tip: str = ""


_PAGES: list[PageSpec] = []


def register(name: str, shortcut: str, opens: tuple[str, ...] = (), tip: str = ""):
    """Decorator: register ``build(context) -> Page`` as the page ``name``."""

    def wrap(build: Callable[[PageContext], Page]) -> Callable[[PageContext], Page]:
        if any(p.name == name for p in _PAGES):
            raise ValueError(f"page {name!r} is registered twice")
        _PAGES.append(PageSpec(name, shortcut, tuple(opens), build, tip))
        return build

    return wrap


def pages() -> tuple[PageSpec, ...]:
    return tuple(_PAGES)


def page_names() -> tuple[str, ...]:
    return tuple(p.name for p in _PAGES)


def spec(name: str) -> PageSpec:
    for p in _PAGES:
        if p.name.lower() == str(name).lower():
            return p
    raise ValueError(f"no page {name!r}; pages are {', '.join(page_names())}")


# --- the pages -----------------------------------------------------------------------------------
@register("Record", "Ctrl+1", tip="record prompted strikes from a VR device or the virtual player")
def _record(ctx: PageContext) -> Page:
    from collector.record_model import RecordModel
    from collector.ui.record_page import RecordPage

    return RecordPage(RecordModel(), scene=ctx.with_3d)


@register("Import", "Ctrl+2", opens=MOCAP_SUFFIXES, tip="import and clean Vicon C3D, Nexus CSV and BVH mocap")
def _import(ctx: PageContext) -> Page:
    from collector.mocap.import_session import ImportSession
    from collector.ui.import_page import ImportPage

    return ImportPage(ImportSession(), with_3d=ctx.with_3d)


@register("Label", "Ctrl+3", opens=("gestures", "mocap"), tip="browse, correct and quality-check a dataset")
def _label(ctx: PageContext) -> Page:
    from labeler.document import LabelDocument
    from labeler.ui.page import LabelPage

    return LabelPage(LabelDocument(), with_3d=ctx.with_3d)


@register("Train", "Ctrl+4", tip="train both models in one run: progress, live curves, results, runs compared")
def _train(ctx: PageContext) -> Page:
    from trainers.all.session import TrainSession
    from trainers.ui.train_page import TrainPage

    return TrainPage(TrainSession())


@register("Play", "Ctrl+5", opens=("fight", RUN_FOLDER), tip="fight the character live: presets, live parameters, record and replay")
def _play(ctx: PageContext) -> Page:
    from play.session import PlaySession
    from play.ui.play_page import PlayPage

    return PlayPage(PlaySession(), with_3d=ctx.with_3d)
