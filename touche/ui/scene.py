"""``SceneView``: the shared 3D scene (head, controllers and blade; or skeleton and both blades).

Callers give everything in the project's Y-up coordinates (ARCHITECTURE.md); the view turns
them into pyqtgraph's Z-up world by a +90° rotation about X: (x, y, z) -> (x, -z, y).
The view only draws what it is given: it holds no model and polls nothing.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph.opengl as gl
from PySide6 import QtGui, QtWidgets
from scipy.spatial.transform import Rotation

HEAD_COLOR = (0.95, 0.85, 0.30, 1.0)
LEFT_COLOR = (0.30, 0.65, 1.00, 1.0)
RIGHT_COLOR = (1.00, 0.45, 0.35, 1.0)
UNTRACKED_COLOR = (0.5, 0.5, 0.5, 0.6)
BLADE_COLOR = (0.92, 0.92, 0.98, 1.0)
OPPONENT_BLADE_COLOR = (1.00, 0.35, 0.85, 1.0)
BONE_COLOR = (0.80, 0.85, 0.90, 1.0)
JOINT_COLOR = (0.40, 0.90, 0.60, 1.0)
AXIS_LEN = 0.12


def share_gl_contexts() -> None:
    """Let every GL view of the process share OpenGL resources; call before the QApplication.

    pyqtgraph caches each GL item's compiled shader program on the item's class, so a second
    view (another page, another window) would otherwise use a program that belongs to the
    first view's context ("invalid value" from glUseProgram).
    """
    from PySide6 import QtCore

    if QtCore.QCoreApplication.instance() is None:
        QtCore.QCoreApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)


def to_view(p: np.ndarray) -> np.ndarray:
    """Y-up project coordinates (..., 3) -> pyqtgraph's Z-up coordinates."""
    p = np.asarray(p, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


class SceneView(QtWidgets.QWidget):
    """A 3D view of tracked devices or of the skeleton, with a floor grid."""

    def __init__(self, parent: QtWidgets.QWidget | None = None, *, show_grid: bool = True) -> None:
        super().__init__(parent)
        layout = QtWidgets.QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.view = gl.GLViewWidget()
        self.view.setBackgroundColor((24, 26, 32))
        layout.addWidget(self.view)
        if show_grid:
            grid = gl.GLGridItem()
            grid.setSize(6, 6)
            grid.setSpacing(0.5, 0.5)
            grid.setColor((90, 95, 110, 160))
            self.view.addItem(grid)
        # devices: one line item with three small axes per device, plus the blade
        self._device_axes = gl.GLLinePlotItem(mode="lines", width=3, antialias=True)
        self._device_points = gl.GLScatterPlotItem(size=14, pxMode=True)
        self._blade = gl.GLLinePlotItem(mode="lines", width=5, antialias=True, color=BLADE_COLOR)
        # skeleton
        self._bones = gl.GLLinePlotItem(mode="lines", width=3, antialias=True, color=BONE_COLOR)
        self._joints = gl.GLScatterPlotItem(size=7, pxMode=True, color=JOINT_COLOR)
        self._sword = gl.GLLinePlotItem(mode="lines", width=5, antialias=True, color=BLADE_COLOR)
        self._opponent = gl.GLLinePlotItem(mode="lines", width=5, antialias=True, color=OPPONENT_BLADE_COLOR)
        self._items = (
            self._device_axes,
            self._device_points,
            self._blade,
            self._bones,
            self._joints,
            self._sword,
            self._opponent,
        )
        for item in self._items:
            item.setVisible(False)
            self.view.addItem(item)
        self.set_camera(distance=4.0, elevation=12.0, azimuth=-90.0, center=(0.0, 1.2, 0.0))

    # --- camera ------------------------------------------------------------------------
    def set_camera(
        self,
        distance: float | None = None,
        elevation: float | None = None,
        azimuth: float | None = None,
        center: tuple[float, float, float] | None = None,
    ) -> None:
        """Orbit camera; angles in degrees, ``center`` in Y-up coordinates."""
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
    def clear(self) -> None:
        for item in self._items:
            item.setVisible(False)

    def show_devices(
        self,
        head: np.ndarray | None,
        left: np.ndarray | None,
        right: np.ndarray | None,
        blade: np.ndarray | None = None,
        tracked: tuple[bool, bool, bool] = (True, True, True),
    ) -> None:
        """Head and controllers as small coordinate frames; ``blade`` (2, 3) as [tip, hilt]."""
        self._bones.setVisible(False)
        self._joints.setVisible(False)
        self._sword.setVisible(False)
        self._opponent.setVisible(False)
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
            self._device_axes.setData(pos=to_view(np.array(segs)), color=np.array(seg_colors))
            self._device_points.setData(pos=to_view(np.array(pts)), color=np.array(pt_colors))
        self._device_axes.setVisible(bool(segs))
        self._device_points.setVisible(bool(pts))
        if blade is not None:
            self._blade.setData(pos=to_view(np.asarray(blade, dtype=np.float64).reshape(2, 3)))
        self._blade.setVisible(blade is not None)

    def show_skeleton(
        self,
        joint_pos: np.ndarray,
        parents,
        sword: np.ndarray | None = None,
        opponent_sword: np.ndarray | None = None,
    ) -> None:
        """Bones of a skeleton (J, 3) with parent indices; both blades (2, 3) as [tip, hilt]."""
        self._device_axes.setVisible(False)
        self._device_points.setVisible(False)
        self._blade.setVisible(False)
        joint_pos = np.asarray(joint_pos, dtype=np.float64).reshape(-1, 3)
        pairs = [(p, i) for i, p in enumerate(parents) if p >= 0]
        if pairs:
            segs = joint_pos[np.array(pairs).reshape(-1)]
            self._bones.setData(pos=to_view(segs))
        self._bones.setVisible(bool(pairs))
        self._joints.setData(pos=to_view(joint_pos))
        self._joints.setVisible(True)
        for item, blade in ((self._sword, sword), (self._opponent, opponent_sword)):
            if blade is not None:
                item.setData(pos=to_view(np.asarray(blade, dtype=np.float64).reshape(2, 3)))
            item.setVisible(blade is not None)

    def grab_image(self) -> QtGui.QImage:
        """The rendered 3D view as an image (renders now; needs a GL context)."""
        return self.view.grabFramebuffer()
