"""The Play page: a Qt view over :class:`play.session.PlaySession`, the interactive fight.

Left: the controls (:mod:`play.ui.controls`: models, the preset and the four parameters as
live sliders with Load/Save, the player source, seed, length and the recording) and Start /
Pause / Stop. Right: the HUD (:mod:`play.ui.hud`), the 3D view (the character's skeleton
coloured by the planner's state and its sword, the player's head, hands and blade, a flash at
each contact) and under it the camera (the player's eye, or free: drag to orbit) and the replay
bar (play, the time slider). The fight runs in its own process at 90 Hz; this page only reads
its ring and events on a 30 Hz timer. Keys: Ctrl+Return start, Ctrl+P pause/resume, Esc stop
(no single letters: the sliders and fields stay live while a fight runs).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtWidgets

from play.hud import CONTACT_RGB, STATE_RGB
from play.session import PlaySession, ViewFrame
from play.ui.controls import PlayControls, fmt_seconds
from play.ui.hud import HudWidget
from touche import ToucheError
from touche.runtime.placement import rotate_vector
from touche.ui.page import Page

PLAYER_BLADE = (1.00, 0.78, 0.24, 1.0)  # gold, the character's sword stays silver (the video's colours)
CAMERAS = (("player's eye", "eye"), ("free (drag to orbit)", "free"))
FREE_CAMERA = {"distance": 4.6, "elevation": 14.0, "azimuth": -28.0, "center": (0.0, 1.0, -1.1)}
EYE_FOV_DEG = 90.0  # as the headless video's player view
FLASH_WINDOW_S = 0.4
MODE_TEXT = {"idle": "Choose a run, then Start (Ctrl+Return)", "starting": "Loading the models…",
             "running": "Fighting", "paused": "Paused (Ctrl+P resumes)", "finished": "The fight is over",
             "error": "Error", "replay": "Replay"}


def rgba(rgb, alpha: float = 1.0) -> tuple[float, float, float, float]:
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, alpha)


class PlayPage(Page):
    """The view: takes a :class:`PlaySession`, subscribes to it, writes user input back."""

    def __init__(self, session: PlaySession, parent: QtWidgets.QWidget | None = None, *, with_3d: bool = True,
                 poll_hz: float = 30.0) -> None:
        super().__init__(parent)
        self.session = session
        self.setObjectName("PlayPage")
        root = QtWidgets.QHBoxLayout(self)
        root.setContentsMargins(4, 4, 4, 4)
        left = QtWidgets.QWidget()
        left.setLayout(self._build_left())
        left.setMaximumWidth(self.controls.maximumWidth() + 24)
        root.addWidget(left, 0)
        root.addLayout(self._build_right(with_3d), 1)
        self._menu = self._build_menu()
        self.timer = QtCore.QTimer(self)
        self.timer.setInterval(int(1000 / poll_hz))
        self.timer.timeout.connect(self._tick)
        self._clock = QtCore.QElapsedTimer()
        self._last_stats_ms = -1e9
        session.subscribe(self._on_session)
        self._show_mode()

    # --- building ------------------------------------------------------------------------
    def _build_left(self) -> QtWidgets.QVBoxLayout:
        left = QtWidgets.QVBoxLayout()
        self.controls = PlayControls(self.session)
        self.controls.problem.connect(self._problem)
        self.controls.replayRequested.connect(self._open_replay)
        scroll = QtWidgets.QScrollArea()  # scrolls on a small screen instead of being cut off
        scroll.setWidget(self.controls)
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
        scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMinimumWidth(self.controls.minimumSizeHint().width() + 16)
        left.addWidget(scroll, 1)
        buttons = QtWidgets.QGridLayout()
        self.start_button = QtWidgets.QPushButton("Start (Ctrl+Return)")
        self.start_button.setToolTip("start the fight: the loop runs in its own process at 90 Hz")
        self.pause_button = QtWidgets.QPushButton("Pause (Ctrl+P)")
        self.pause_button.setCheckable(True)
        self.pause_button.setToolTip("stop the fight's clock; again to resume")
        self.stop_button = QtWidgets.QPushButton("Stop (Esc)")
        self.stop_button.setToolTip("end the fight; a recording is written")
        self.replay_fight = QtWidgets.QPushButton("Replay a fight…")
        self.replay_fight.setToolTip("open a recorded fight file and move through it with the time slider")
        self.replay_fight.clicked.connect(self.controls.choose_replay)
        self.replay_it = QtWidgets.QPushButton("Replay it")
        self.replay_it.setToolTip("open the fight just recorded, with the time slider")
        self.start_button.clicked.connect(self.start)
        self.pause_button.clicked.connect(self.toggle_pause)
        self.stop_button.clicked.connect(self.stop)
        self.replay_it.clicked.connect(self._replay_recorded)
        buttons.addWidget(self.start_button, 0, 0, 1, 2)
        buttons.addWidget(self.pause_button, 1, 0)
        buttons.addWidget(self.stop_button, 1, 1)
        buttons.addWidget(self.replay_fight, 2, 0)
        buttons.addWidget(self.replay_it, 2, 1)
        self.status = QtWidgets.QLabel()
        self.status.setWordWrap(True)
        self.error = QtWidgets.QLabel()
        self.error.setWordWrap(True)
        self.error.setStyleSheet("color: #ff7060;")
        buttons.addWidget(self.status, 3, 0, 1, 2)
        buttons.addWidget(self.error, 4, 0, 1, 2)
        left.addLayout(buttons)
        return left

    def _build_right(self, with_3d: bool) -> QtWidgets.QVBoxLayout:
        right = QtWidgets.QVBoxLayout()
        self.hud = HudWidget()
        right.addWidget(self.hud)
        self.scene = None
        if with_3d:
            from touche.ui.scene import PLAYER_LEGEND, SceneView

            self.scene = SceneView()
            self.scene.setMinimumSize(300, 220)
            # the character's bones take its planner state's colour (as the HUD's state), its sword
            # stays silver (left out of the legend, which must fit a 1000-pixel window)
            legend = (*PLAYER_LEGEND[:3], ("player's blade", PLAYER_BLADE), *((k, rgba(c)) for k, c in STATE_RGB.items()),
                      *((k, rgba(c)) for k, c in CONTACT_RGB.items()))
            self.scene.set_legend(legend)
            right.addWidget(self.scene, 1)
        else:
            right.addStretch(1)
        bar = QtWidgets.QHBoxLayout()
        self.camera = QtWidgets.QComboBox()
        self.camera.setToolTip("the camera: at the player's eye (as the paper's videos), or free")
        for text, key in CAMERAS:
            self.camera.addItem(text, key)
        self.camera.setCurrentIndex(1)
        self.camera.currentIndexChanged.connect(self._camera_changed)
        self.play_replay = QtWidgets.QPushButton("▶")
        self.play_replay.setCheckable(True)
        self.play_replay.setToolTip("play the replay at real speed (or pause it)")
        self.play_replay.setMaximumWidth(36)
        self.play_replay.toggled.connect(self._replay_toggled)
        self.time_slider = QtWidgets.QSlider(QtCore.Qt.Orientation.Horizontal)
        self.time_slider.setObjectName("time_slider")
        self.time_slider.setToolTip("the replayed fight's time: drag to any frame")
        self.time_slider.valueChanged.connect(self._slider_seek)
        self.time_label = QtWidgets.QLabel("")
        self.time_label.setMinimumWidth(90)
        bar.addWidget(QtWidgets.QLabel("camera"))
        bar.addWidget(self.camera)
        bar.addSpacing(10)
        bar.addWidget(self.play_replay)
        bar.addWidget(self.time_slider, 1)
        bar.addWidget(self.time_label)
        right.addLayout(bar)
        self._camera_changed()
        return right

    def _build_menu(self) -> QtWidgets.QMenu:
        m = QtWidgets.QMenu("&Play", self)
        self.add_action(m, "&Start the fight", ["Ctrl+Return", "Ctrl+Enter"], self.start)
        self.add_action(m, "&Pause / resume", "Ctrl+P", self.toggle_pause)
        self.add_action(m, "S&top the fight", "Esc", self.stop)
        m.addSeparator()
        self.add_action(m, "&Load a preset…", None, self.controls.choose_preset_file)
        self.add_action(m, "Sa&ve the preset…", None, self.controls.save_preset_file)
        self.add_action(m, "&Replay a fight…", None, self.controls.choose_replay)
        m.addSeparator()
        self.add_action(m, "Camera at the player's &eye", None, lambda: self.camera.setCurrentIndex(0))
        self.add_action(m, "&Free camera", None, lambda: self.camera.setCurrentIndex(1))
        return m

    # --- actions -------------------------------------------------------------------------
    def start(self) -> None:
        if self.session.running:
            return
        try:
            self.controls.apply()
            self.session.start()
        except ToucheError as e:
            self._problem(str(e))
            return
        self.error.setText("")
        self.play_replay.setChecked(False)
        self.controls.set_running(True)
        if self.scene is not None:
            self.scene.clear()
        self.hud.show_events([])
        self.hud.show_stats(None)
        self.timer.start()

    def toggle_pause(self) -> None:
        s = self.session
        if s.mode == "paused":
            s.resume()
        elif s.mode == "running":
            s.pause()
        else:
            self.pause_button.setChecked(False)

    def stop(self) -> None:
        if self.session.running:
            self.session.stop()
        elif self.session.mode == "replay":
            self.play_replay.setChecked(False)

    def _replay_recorded(self) -> None:
        r = self.session.result or {}
        if r.get("record"):
            self._open_replay(r["record"])

    def _open_replay(self, path: str) -> None:
        try:
            self.open_file(path)
        except ToucheError as e:
            self._problem(str(e))

    def _problem(self, text: str) -> None:
        """A one-line problem: beside the buttons until the next action, and the shell's dialog."""
        self.error.setText(text)
        self.errorRaised.emit(text)

    # --- what the shell asks -------------------------------------------------------------
    def document(self) -> str | None:
        s = self.session
        return str(s.replay_path) if s.mode == "replay" and s.replay_path else None

    def open_file(self, path: str | os.PathLike) -> None:
        """A run folder (both models: "Play this run") or a recorded fight (replay)."""
        path = Path(path)
        if self.session.live:
            raise ToucheError(f"{path}: stop the fight first")
        if path.is_dir():
            self.session.set_run(path)
            self.controls.refresh()
            self.statusMessage.emit(f"models from {path}: Start (Ctrl+Return) to fight", 8000)
        else:
            self.session.open_fight(path)
            self.statusMessage.emit(f"replaying {path}", 5000)
        self.error.setText("")

    def busy_reason(self) -> str:
        s = self.session
        if not s.recording:
            return ""
        t = s.frame.t if s.frame is not None else 0.0
        return f"A fight is being recorded ({t:.0f} s so far, into {s.record_path})"

    def stop_work(self) -> None:
        self.session.stop()

    def page_menus(self) -> list[QtWidgets.QMenu]:
        return [self._menu]

    def shutdown(self) -> None:
        self.timer.stop()
        self.session.close()

    # --- the timer -----------------------------------------------------------------------
    def _tick(self) -> None:
        s = self.session
        if s.mode == "replay":
            dt = self._clock.restart() / 1000.0 if self._clock.isValid() else 0.0
            if not s.advance(dt):
                self.play_replay.setChecked(False)
            return
        s.poll()
        if not s.running and s.mode in ("finished", "error", "idle"):
            self.timer.stop()

    def _replay_toggled(self, on: bool) -> None:
        s = self.session
        if on and s.mode == "replay":
            if s.position >= s.replay.n_frames - 1:
                s.seek(0)
            self._clock.start()
            self.timer.start()
        elif s.mode == "replay":
            self.timer.stop()
        self.play_replay.setText("❚❚" if on else "▶")

    def _slider_seek(self, i: int) -> None:
        if self.session.mode == "replay" and i != self.session.position:
            self.session.seek(i)

    # --- session -> view -----------------------------------------------------------------
    def _on_session(self, session: PlaySession, changed: set[str]) -> None:
        if "frame" in changed:
            self._draw(session.frame)
        if changed & {"events", "frame"}:
            self._show_events()
        if changed & {"mode", "models"}:
            self._show_mode()
        if "params" in changed:
            self.controls.refresh_params()
        if "record" in changed and session.record_path is not None:
            self.controls.record_path.setText(str(session.record_path))
        if "notice" in changed and session.notice:
            self.statusMessage.emit(session.notice, 8000)
            self.status.setText(session.notice)
        if "error" in changed:
            self._problem(session.error)

    def _show_events(self) -> None:
        s = self.session
        self.hud.show_events(s.hud_events())
        now = QtCore.QDateTime.currentMSecsSinceEpoch()
        if now - self._last_stats_ms > 500 or s.mode != "running":  # the counts are recomputed from every event
            self._last_stats_ms = now
            self.hud.show_stats(s.stats())

    def _show_mode(self) -> None:
        s = self.session
        live = s.live
        self.start_button.setEnabled(not s.running)
        self.pause_button.setEnabled(s.mode in ("running", "paused"))
        self.pause_button.setChecked(s.mode == "paused")
        self.pause_button.setText("Resume (Ctrl+P)" if s.mode == "paused" else "Pause (Ctrl+P)")
        self.stop_button.setEnabled(live)
        self.replay_it.setEnabled(bool((s.result or {}).get("record")) and not s.running)
        self.replay_fight.setEnabled(not s.running)
        self.controls.set_running(s.running)
        replay = s.mode == "replay" and s.replay is not None
        self.play_replay.setEnabled(replay)
        self.time_slider.setEnabled(replay)
        if replay:
            self.time_slider.blockSignals(True)
            self.time_slider.setRange(0, s.replay.n_frames - 1)
            self.time_slider.setValue(s.position)
            self.time_slider.blockSignals(False)
        text = MODE_TEXT.get(s.mode, s.mode)
        if s.mode == "idle" and not s.models_problem():
            text = "Ready: Start (Ctrl+Return) to fight"
        if s.mode == "replay" and s.replay_path:
            text = f"Replaying {s.replay_path.name}: the time slider or ▶"
        self.status.setText(text if s.mode != "finished" or not s.notice else s.notice)
        if not s.running and s.mode != "replay":
            self.controls.set_running(False)
        self.stateChanged.emit()

    def _draw(self, f: ViewFrame | None) -> None:
        s = self.session
        self.hud.show_frame(f, s.mode)
        if f is None:
            return
        if s.mode == "replay":
            self.time_slider.blockSignals(True)
            self.time_slider.setValue(s.position)
            self.time_slider.blockSignals(False)
            self.time_label.setText(f"{fmt_seconds(f.t)} / {fmt_seconds(s.replay.recording.duration)}")
        else:
            self.time_label.setText(fmt_seconds(f.t))
        if self.scene is None:
            return
        sc = self.scene
        sc.show_skeleton(f.joints, s.parents, f.sword, bone_color=rgba(STATE_RGB.get(f.state, (200, 200, 200))))
        sc.show_devices(f.head, f.left, f.right, blade=f.blade, tracked=f.tracked, blade_color=PLAYER_BLADE)
        flashes = s.flashes(FLASH_WINDOW_S)
        if flashes:
            points = np.array([p for p, _, _ in flashes])
            colours = np.array([rgba(CONTACT_RGB[kind], 1.0 - 0.7 * age) for _, kind, age in flashes])
            sc.show_markers(points, colours, layer="flashes", size=22.0)
        else:
            sc.show_markers(None, layer="flashes", size=22.0)
        if self.camera.currentData() == "eye":
            self._eye_camera(f)

    def _eye_camera(self, f: ViewFrame) -> None:
        forward = rotate_vector(f.head[3:7], (0.0, 0.0, -1.0))  # the head looks along its -Z
        self.scene.look_from(f.head[:3], forward, distance=1.7, fov_deg=EYE_FOV_DEG)

    def _camera_changed(self) -> None:
        if self.scene is None:
            return
        if self.camera.currentData() == "free":
            self.scene.set_camera(fov_deg=60.0, **FREE_CAMERA)
        elif self.session.frame is not None:
            self._eye_camera(self.session.frame)
