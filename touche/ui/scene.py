"""``SceneView``: the shared 3D scene, made of layers that can be shown and hidden.

A layer is one actor or one kind of thing: the player (head, hands and blade), a character
(skeleton and sword, and the opponent's blade of a mocap clip), raw markers, contact flashes.
Several layers show at once (Play shows the player and the character; Import shows raw markers
beside the mapped skeleton). Each ``show_*`` call fills one layer and leaves the others alone;
:meth:`set_layer_visible` hides or shows a layer whatever its content (the user's choice, also
from the Layers button over the view).

Callers give everything in the project's Y-up coordinates (ARCHITECTURE.md); the view turns
them into pyqtgraph's Z-up world by a +90° rotation about X: (x, y, z) -> (x, -z, y).
The view only draws what it is given: it holds no model and polls nothing.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph.opengl as gl
from PySide6 import QtCore, QtGui, QtWidgets
from scipy.spatial.transform import Rotation

from touche.ui.forms import bare_column

HEAD_COLOR = (0.95, 0.85, 0.30, 1.0)
LEFT_COLOR = (0.30, 0.65, 1.00, 1.0)
RIGHT_COLOR = (1.00, 0.45, 0.35, 1.0)
UNTRACKED_COLOR = (0.5, 0.5, 0.5, 0.6)
BLADE_COLOR = (0.92, 0.92, 0.98, 1.0)
OPPONENT_BLADE_COLOR = (1.00, 0.35, 0.85, 1.0)
BONE_COLOR = (0.80, 0.85, 0.90, 1.0)
JOINT_COLOR = (0.40, 0.90, 0.60, 1.0)
MARKER_COLOR = (1.00, 0.75, 0.25, 1.0)
FLASH_COLOR = (1.00, 1.00, 0.40, 1.0)
AXIS_LEN = 0.12
# the legend of the player layer: (label, colour)
PLAYER_LEGEND = (("head", HEAD_COLOR), ("left hand", LEFT_COLOR), ("right hand", RIGHT_COLOR), ("blade", BLADE_COLOR))


def share_gl_contexts() -> None:
    """Let every GL view of the process share OpenGL resources; call before the QApplication.

    pyqtgraph caches each GL item's compiled shader program on the item's class, so a second
    view (another page, another window) would otherwise use a program that belongs to the
    first view's context ("invalid value" from glUseProgram).
    """
    if QtCore.QCoreApplication.instance() is None:
        QtCore.QCoreApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)


def to_view(p: np.ndarray) -> np.ndarray:
    """Y-up project coordinates (..., 3) -> pyqtgraph's Z-up coordinates."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def _rgb(color) -> str:
    r, g, b = (int(255 * c) for c in color[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


class Layer:
    """The GL items of one layer, whether it has something to show, and whether the user hides it."""

    def __init__(self, view: gl.GLViewWidget, name: str, items: dict[str, gl.GLGraphicsItem.GLGraphicsItem]) -> None:
        self.name = name
        self.items = items
        self.filled: dict[str, bool] = dict.fromkeys(items, False)
        self.shown = True
        for item in items.values():
            item.setVisible(False)
            view.addItem(item)

    def fill(self, key: str, **data) -> None:
        """Give one item new data (None hides that item)."""
        ok = all(v is not None for v in data.values()) and bool(data)
        if ok:
            self.items[key].setData(**data)
        self.filled[key] = ok
        self.items[key].setVisible(ok and self.shown)

    def empty(self) -> None:
        for key in self.items:
            self.filled[key] = False
            self.items[key].setVisible(False)

    def set_shown(self, shown: bool) -> None:
        self.shown = bool(shown)
        for key, item in self.items.items():
            item.setVisible(self.shown and self.filled[key])

    @property
    def has_content(self) -> bool:
        return any(self.filled.values())

    @property
    def visible(self) -> bool:
        return self.shown and self.has_content


def _lines(width: float, color=None) -> gl.GLLinePlotItem:
    kw = {"color": color} if color is not None else {}
    return gl.GLLinePlotItem(mode="lines", width=width, antialias=True, **kw)


def _points(size: float, color=None) -> gl.GLScatterPlotItem:
    kw = {"color": color} if color is not None else {}
    return gl.GLScatterPlotItem(size=size, pxMode=True, **kw)


class SceneView(QtWidgets.QWidget):
    """A 3D view of layers (player, characters, markers, flashes) over a floor grid."""

    layerVisibilityChanged = QtCore.Signal(str, bool)

    def __init__(self, parent: QtWidgets.QWidget | None = None, *, show_grid: bool = True) -> None:
        super().__init__(parent)
        _, layout = bare_column(self)
        self.view = gl.GLViewWidget()
        self.view.setBackgroundColor((24, 26, 32))
        layout.addWidget(self.view)
        if show_grid:
            grid = gl.GLGridItem()
            grid.setSize(6, 6)
            grid.setSpacing(0.5, 0.5)
            grid.setColor((90, 95, 110, 160))
            self.view.addItem(grid)
        self.layers: dict[str, Layer] = {}
        self._layers_button = QtWidgets.QToolButton(self)
        self._layers_button.setText("Layers")
        self._layers_button.setToolTip("Show or hide what the view draws")
        self._layers_button.setPopupMode(QtWidgets.QToolButton.ToolButtonPopupMode.InstantPopup)
        self._layers_button.setMenu(QtWidgets.QMenu(self._layers_button))
        self._layers_button.menu().aboutToShow.connect(self._fill_layers_menu)
        self._legend = QtWidgets.QLabel(self)
        self._legend.setStyleSheet("background: rgba(24, 26, 32, 190); color: #dde; padding: 3px; font-size: 8pt;")
        self._legend.setVisible(False)
        self.set_camera(distance=4.0, elevation=12.0, azimuth=-90.0, center=(0.0, 1.2, 0.0))

    # --- layers ------------------------------------------------------------------------
    def _player_layer(self, name: str) -> Layer:
        return self._layer(name, lambda: {"axes": _lines(3), "points": _points(14), "blade": _lines(5, BLADE_COLOR)})

    def _character_layer(self, name: str, sword_color=BLADE_COLOR) -> Layer:
        return self._layer(name, lambda: {"bones": _lines(3, BONE_COLOR), "joints": _points(7, JOINT_COLOR),
                                          "sword": _lines(5, sword_color), "opponent": _lines(5, OPPONENT_BLADE_COLOR)})

    def _layer(self, name: str, make) -> Layer:
        if name not in self.layers:
            self.layers[name] = Layer(self.view, name, make())
        return self.layers[name]

    def set_layer_visible(self, name: str, visible: bool) -> None:
        layer = self.layers.get(name)
        if layer is not None and layer.shown != bool(visible):
            layer.set_shown(visible)
            self.layerVisibilityChanged.emit(name, bool(visible))

    def layer_visible(self, name: str) -> bool:
        """The layer is drawn: it has content and the user has not hidden it."""
        layer = self.layers.get(name)
        return bool(layer and layer.visible)

    def _fill_layers_menu(self) -> None:
        menu = self._layers_button.menu()
        menu.clear()
        for name, layer in self.layers.items():
            act = menu.addAction(name)
            act.setCheckable(True)
            act.setChecked(layer.shown)
            act.setEnabled(layer.has_content)
            act.toggled.connect(lambda on, n=name: self.set_layer_visible(n, on))

    def set_legend(self, entries: tuple[tuple[str, tuple], ...] | None) -> None:
        """A small legend in the view's corner: (label, RGBA colour) pairs, or None for none."""
        if not entries:
            self._legend.setVisible(False)
            return
        self._legend.setText("  ".join(f"<span style='color:{_rgb(c)}'>●</span> {label}" for label, c in entries))
        self._legend.adjustSize()
        self._legend.setVisible(True)
        self._place_overlays()

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._place_overlays()

    def _place_overlays(self) -> None:
        b = self._layers_button
        b.adjustSize()
        b.move(self.width() - b.width() - 4, 4)
        self._legend.move(4, 4)
        b.raise_()
        self._legend.raise_()

    # --- camera ------------------------------------------------------------------------
    def set_camera(
        self,
        distance: float | None = None,
        elevation: float | None = None,
        azimuth: float | None = None,
        center: tuple[float, float, float] | None = None,
        fov_deg: float | None = None,
    ) -> None:
        """Orbit camera; angles in degrees (``fov_deg`` horizontal), ``center`` in Y-up coordinates."""
        if fov_deg is not None:
            self.view.opts["fov"] = float(fov_deg)
        kw = {}
        if distance is not None:
            kw["distance"] = float(distance)
        if elevation is not None:
            kw["elevation"] = float(elevation)
        if azimuth is not None:
            kw["azimuth"] = float(azimuth)
        if center is not None:
            c = to_view(np.asarray(center))
            kw["pos"] = QtGui.QVector3D(float(c[0]), float(c[1]), float(c[2]))
        self.view.setCameraPosition(**kw)

    # --- content -----------------------------------------------------------------------
    def clear(self, layer: str | None = None) -> None:
        """Empty one layer, or all of them."""
        for name, lay in self.layers.items():
            if layer is None or name == layer:
                lay.empty()

    def show_devices(
        self,
        head: np.ndarray | None,
        left: np.ndarray | None,
        right: np.ndarray | None,
        blade: np.ndarray | None = None,
        tracked: tuple[bool, bool, bool] = (True, True, True),
        *,
        layer: str = "player",
        blade_color: tuple | None = None,
    ) -> None:
        """Head and controllers as small coordinate frames; ``blade`` (2, 3) as [tip, hilt]
        (``blade_color``: RGBA, e.g. to tell the player's blade from a character's)."""
        lay = self._player_layer(layer)
        segs, seg_colors, pts, pt_colors = [], [], [], []
        for pose, base, ok in zip((head, left, right), (HEAD_COLOR, LEFT_COLOR, RIGHT_COLOR), tracked):
            if pose is None:
                continue
            pose = np.asarray(pose, dtype=np.float64)
            origin = pose[:3]
            axes = Rotation.from_quat(pose[3:7]).as_matrix().T * AXIS_LEN  # rows: x, y, z axes
            for k, axis_color in enumerate(((1, 0.3, 0.3, 1), (0.3, 1, 0.3, 1), (0.3, 0.5, 1, 1))):
                segs += [origin, origin + axes[k]]
                color = axis_color if ok else UNTRACKED_COLOR
                seg_colors += [color, color]
            pts.append(origin)
            pt_colors.append(base if ok else UNTRACKED_COLOR)
        if segs:
            lay.fill("axes", pos=to_view(np.array(segs)), color=np.array(seg_colors))
            lay.fill("points", pos=to_view(np.array(pts)), color=np.array(pt_colors))
        else:
            lay.fill("axes")
            lay.fill("points")
        color = {} if blade_color is None else {"color": blade_color}
        lay.fill("blade", pos=None if blade is None else to_view(np.asarray(blade, dtype=np.float64).reshape(2, 3)), **color)

    def show_skeleton(
        self,
        joint_pos: np.ndarray,
        parents,
        sword: np.ndarray | None = None,
        opponent_sword: np.ndarray | None = None,
        *,
        layer: str = "character",
        bone_color: tuple | None = None,
    ) -> None:
        """Bones of a skeleton (J, 3) with parent indices; both blades (2, 3) as [tip, hilt]
        (``bone_color``: RGBA, e.g. a fighter's state)."""
        lay = self._character_layer(layer)
        joint_pos = np.asarray(joint_pos, dtype=np.float64).reshape(-1, 3)
        pairs = [(p, i) for i, p in enumerate(parents) if p >= 0]
        color = {} if bone_color is None else {"color": bone_color}
        lay.fill("bones", pos=to_view(joint_pos[np.array(pairs).reshape(-1)]) if pairs else None, **color)
        lay.fill("joints", pos=to_view(joint_pos))
        for key, blade in (("sword", sword), ("opponent", opponent_sword)):
            lay.fill(key, pos=None if blade is None else to_view(np.asarray(blade, dtype=np.float64).reshape(2, 3)))

    def show_markers(self, points: np.ndarray | None, colors: np.ndarray | None = None, *, layer: str = "markers",
                     size: float = 6.0) -> None:
        """Points (M, 3) (NaN rows are left out), one colour or one RGBA row each."""
        lay = self._layer(layer, lambda: {"points": _points(size, MARKER_COLOR)})
        if points is None:
            lay.fill("points")
            return
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        keep = np.isfinite(points).all(axis=1)
        if not keep.any():
            lay.fill("points")
            return
        color = MARKER_COLOR if colors is None else np.asarray(colors, dtype=np.float64).reshape(-1, 4)[keep]
        lay.fill("points", pos=to_view(points[keep]), color=color)

    def look_from(self, eye: np.ndarray, forward: np.ndarray, *, distance: float = 1.5, fov_deg: float | None = None) -> None:
        """A camera at ``eye`` looking along ``forward`` (Y-up coordinates), e.g. a player's eye.

        pyqtgraph orbits a centre; the centre goes ``distance`` ahead of the eye, so dragging the
        view afterwards orbits what the eye looked at."""
        f = to_view(np.asarray(forward, dtype=np.float64))
        f = f / max(float(np.linalg.norm(f)), 1e-9)
        centre = to_view(np.asarray(eye, dtype=np.float64)) + distance * f
        elevation = np.degrees(np.arcsin(np.clip(-f[2], -1.0, 1.0)))
        azimuth = np.degrees(np.arctan2(-f[1], -f[0]))
        kw = {} if fov_deg is None else {"fov": float(fov_deg)}
        self.view.setCameraParams(center=QtGui.QVector3D(*(float(c) for c in centre)), distance=float(distance),
                                  elevation=float(elevation), azimuth=float(azimuth), **kw)

    def grab_image(self) -> QtGui.QImage:
        """The rendered 3D view as an image (renders now; needs a GL context)."""
        return self.view.grabFramebuffer()
