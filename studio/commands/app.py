"""``touche app [FILE]``: the Touché Studio window (Record, Import and Label pages)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("app", help="open the Touché Studio window", description=__doc__)
    p.add_argument("file", nargs="?", help="a dataset to open in the Label page")
    p.add_argument("--page", choices=("Record", "Import", "Label"), help="the page to show first")
    p.add_argument("--no-3d", action="store_true", help="leave the 3D views out (no OpenGL needed)")
    p.add_argument("--screenshot", metavar="PNG", help="render the window once to PNG and quit")
    p.set_defaults(func=run)


def run(args) -> int:
    from touche.data import Dataset

    if args.file:
        Dataset.open(args.file).close()  # a bad file fails here, in one line
    from PySide6 import QtCore

    from studio.app import StudioWindow
    from touche.ui.application import application

    app = application()
    window = StudioWindow(args.file, with_3d=not args.no_3d, page=args.page)
    window.show()
    if args.screenshot:
        def shoot() -> None:
            window.grab().save(args.screenshot)
            window.close()
            app.quit()

        QtCore.QTimer.singleShot(1500, shoot)
    return int(app.exec())
