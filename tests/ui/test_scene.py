import numpy as np
import pytest

from touche.geometry import blade_from_controller
from touche.skeleton import default_skeleton

pytestmark = pytest.mark.gl


def _nonbackground_pixels(img) -> int:
    from PySide6.QtGui import QImage

    img = img.convertToFormat(QImage.Format.Format_RGB32)
    w, h = img.width(), img.height()
    arr = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes()).reshape(h, img.bytesPerLine() // 4, 4)
    arr = arr[:, :w, :3].astype(int)
    bg = np.array([32, 26, 24])  # BGR of the background
    return int(np.count_nonzero(np.abs(arr - bg).sum(axis=2) > 60))


def test_scene_draws_devices_and_skeleton(qtbot, tmp_path):
    from touche.ui.scene import SceneView

    view = SceneView()
    qtbot.addWidget(view)
    view.resize(480, 360)
    view.show()
    qtbot.waitExposed(view)
    empty = _nonbackground_pixels(view.grab_image())

    right = np.array([0.15, 1.2, -0.35, 0, 0, 0, 1.0])
    view.show_devices(np.array([0, 1.7, 0, 0, 0, 0, 1.0]), np.array([0.1, 1.1, -0.3, 0, 0, 0, 1.0]), right,
                      blade=blade_from_controller(right))
    devices = _nonbackground_pixels(view.grab_image())
    assert devices > empty + 200

    sk = default_skeleton()
    pos = sk.rest_positions()
    view.show_skeleton(pos, sk.parents, sword=np.array([[0.3, 1.9, 0.4], [0.0, 1.1, 0.2]]),
                       opponent_sword=np.array([[0.0, 1.5, 0.6], [0.2, 1.2, 1.5]]))
    img = view.grab_image()
    img.save(str(tmp_path / "scene.png"))
    import os
    if os.environ.get("TOUCHE_SCREENSHOT"):
        img.save(os.environ["TOUCHE_SCREENSHOT"])
    assert _nonbackground_pixels(img) > empty + 500


def test_layers_show_together_and_hide_alone(qtbot):
    from touche.ui.scene import PLAYER_LEGEND, SceneView

    view = SceneView()
    qtbot.addWidget(view)
    view.resize(480, 360)
    view.show()
    qtbot.waitExposed(view)
    empty = _nonbackground_pixels(view.grab_image())
    right = np.array([0.15, 1.2, -0.35, 0, 0, 0, 1.0])
    view.show_devices(np.array([0, 1.7, 0, 0, 0, 0, 1.0]), np.array([0.1, 1.1, -0.3, 0, 0, 0, 1.0]), right,
                      blade=blade_from_controller(right))
    player = _nonbackground_pixels(view.grab_image()) - empty
    sk = default_skeleton()
    view.show_skeleton(sk.rest_positions() + [0, 0, -1.5], sk.parents, sword=np.array([[0.3, 1.9, -1.1], [0.0, 1.1, -1.3]]))
    view.show_markers(np.array([[0.5, 1.0, 0.0], [np.nan, 0, 0], [0.6, 1.4, 0.1]]))
    both = _nonbackground_pixels(view.grab_image()) - empty
    assert view.layer_visible("player") and view.layer_visible("character") and view.layer_visible("markers")
    assert both > player + 300  # the character is drawn beside the player, not instead
    view.set_layer_visible("character", False)
    assert not view.layer_visible("character") and view.layer_visible("player")
    assert _nonbackground_pixels(view.grab_image()) - empty < both - 300
    view.show_skeleton(sk.rest_positions(), sk.parents)  # new content keeps the user's choice
    assert not view.layer_visible("character")
    view.set_layer_visible("character", True)
    view.clear("markers")
    assert not view.layer_visible("markers") and view.layer_visible("character")
    view.set_legend(PLAYER_LEGEND)
    assert "left hand" in view._legend.text()
