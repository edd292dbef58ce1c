"""``touche label FILE.h5``: open the Labeler window on a gestures or mocap file."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("label", help="inspect, correct and quality-check a dataset in the Labeler window",
                       description=__doc__)
    p.add_argument("file", nargs="?", help="a .h5 dataset of schema v1 (or open one from File > Open)")
    p.add_argument("--no-3d", action="store_true", help="leave the 3D view out (no OpenGL needed)")
    p.set_defaults(func=run)


def run(args) -> int:
    from touche.data import Dataset

    if args.file:
        Dataset.open(args.file).close()  # a bad file fails here, in one line, before any window
    from labeler.ui.window import LabelerWindow
    from touche.ui.application import application

    app = application()
    window = LabelerWindow(args.file, with_3d=not args.no_3d)
    window.show()
    return int(app.exec())
