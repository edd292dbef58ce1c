"""``touche app [FILE]``: the Touché Studio window (every page; a file opens on its page)."""

from __future__ import annotations


def register(sub) -> None:
    from studio.pages import page_names

    p = sub.add_parser("app", help="open the Touché Studio window", description=__doc__)
    p.add_argument("file", nargs="?", help="a dataset (Label page), a mocap file (Import page), a fight file or "
                   "a run folder (Play page) to open")
    p.add_argument("--page", choices=page_names(), help="the page to show first")
    p.add_argument("--no-3d", action="store_true", help="leave the 3D views out (no OpenGL needed)")
    p.add_argument("--screenshot", metavar="PNG", help="render the window once to PNG and quit")
    p.add_argument("--size", metavar="WxH", help="the window's size (default: fit the screen)")
    p.set_defaults(func=run)


def run(args, pages: tuple[str, ...] | None = None) -> int:
    """The window with ``pages`` (default: all); a bad FILE fails here, in one line, before any window."""
    from touche import ToucheError

    if args.file:
        from pathlib import Path

        from studio.app import dataset_kind
        from studio.pages import MOCAP_SUFFIXES

        path = Path(args.file)
        if not path.is_file() and not path.is_dir():
            raise ToucheError(f"{path}: no such file or run folder")
        if path.is_dir():
            from play.runs import find_runs

            find_runs(path)  # a folder is a run folder for the Play page: both models in it
        elif path.suffix.lower() not in MOCAP_SUFFIXES:
            dataset_kind(path)
    from PySide6 import QtCore

    from studio.app import StudioWindow
    from studio.errors import ExceptionHook
    from touche.ui.application import application

    app = application()
    window = StudioWindow(args.file, with_3d=not args.no_3d, page=getattr(args, "page", None), pages=pages)
    if getattr(args, "size", None):
        w, _, h = args.size.partition("x")
        if not (w.isdigit() and h.isdigit()):
            raise ToucheError(f"--size {args.size}: expected WIDTHxHEIGHT, e.g. 1600x1000")
        window.resize(int(w), int(h))
    hook = ExceptionHook(window).install()
    window.show()
    if getattr(args, "screenshot", None):
        def shoot() -> None:
            window.screenshot().save(args.screenshot)
            window.close()
            app.quit()

        QtCore.QTimer.singleShot(1500, shoot)
    try:
        return int(app.exec())
    finally:
        hook.uninstall()
