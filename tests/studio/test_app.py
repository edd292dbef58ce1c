"""The application shell starts, hosts every page, opens a dataset and quits."""

import pytest

from tests.data.helpers import make_stream
from touche.data import Dataset


@pytest.fixture
def dataset(tmp_path):
    path = tmp_path / "g.h5"
    with Dataset.create(path, "gestures") as ds:
        ds.write_stream(make_stream("take1"))
    return path


@pytest.mark.qt_log_ignore("propagateSizeHints")  # the offscreen platform's limitation, not ours
def test_shell_hosts_pages_and_opens_a_dataset(qtbot, dataset):
    from studio.app import PAGES, StudioWindow

    win = StudioWindow(with_3d=False)
    qtbot.addWidget(win)
    win.show()
    assert [win.tabs.tabText(i) for i in range(win.tabs.count())] == list(PAGES)
    win.show_page("Import")
    assert win.tabs.currentWidget() is win.import_page
    win.open_dataset(dataset)
    assert win.tabs.currentWidget() is win.labeler
    assert str(dataset) in win.statusBar().currentMessage()
    with pytest.raises(ValueError):
        win.show_page("Nope")
    win.close()


@pytest.mark.gl
def test_shell_with_3d_views_renders(qtbot, dataset, tmp_path):
    from studio.app import StudioWindow

    win = StudioWindow(dataset, with_3d=True)
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    img = win.grab()
    assert img.width() > 800
    img.save(str(tmp_path / "app.png"))
    win.close()
