"""The Play page's heads-up display: the planner's state, the recognised class, the last events.

A strip over the 3D view (not drawn into it, so that it reads the same whatever the camera):
the state in its colour with the motion playing and the fight's time; the recogniser's class
with its confidence and a progress bar; the last events (contacts, decisions, parameter
changes); and the running counts of the fight.
"""

from __future__ import annotations

from typing import Any

from PySide6 import QtCore, QtWidgets

from play.hud import STATE_RGB, class_text, describe_event
from play.session import ViewFrame

N_EVENTS = 5


def _css(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def stats_text(st: dict[str, Any]) -> str:
    """One line of counts: the player's strikes and how they ended, the character's attacks."""
    br = st.get("block_rate")
    rate = f" ({br:.0%})" if br is not None else ""
    return (f"strikes {st['player_strikes']} · blocked {st['blocked']}{rate} · player hits {st['player_hits']}   "
            f"attacks {st['attacks']} (counters {st['counters']}, aborted {st['aborts']}) · character hits "
            f"{st['character_hits']}")


class HudWidget(QtWidgets.QFrame):
    def __init__(self, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("hud")
        self.setStyleSheet("#hud { background: #1d2027; } QLabel { color: #dde; }")
        grid = QtWidgets.QGridLayout(self)
        grid.setContentsMargins(8, 4, 8, 4)
        grid.setHorizontalSpacing(14)
        grid.setVerticalSpacing(2)
        self.state = QtWidgets.QLabel("—")
        self.state.setObjectName("hud_state")
        self.state.setMinimumWidth(120)
        self.state.setToolTip("the behaviour planner's state (Figure 2) and what the animation plays")
        self.clock = QtWidgets.QLabel("")
        self.clock.setStyleSheet("font-family: monospace;")
        self.recognised = QtWidgets.QLabel("player: —")
        self.recognised.setToolTip("the gesture recogniser's class for the player's motion now, and its confidence")
        self.progress = QtWidgets.QProgressBar()
        self.progress.setObjectName("hud_progress")
        self.progress.setRange(0, 100)
        self.progress.setFormat("progress %p %")
        self.progress.setMaximumHeight(16)
        self.progress.setToolTip("the recogniser's estimate of how far the player's strike has gone")
        self.events = QtWidgets.QLabel("")
        self.events.setObjectName("hud_events")
        self.events.setStyleSheet("font-family: monospace; font-size: 8pt; color: #c8c8d0;")
        self.events.setAlignment(QtCore.Qt.AlignmentFlag.AlignTop | QtCore.Qt.AlignmentFlag.AlignLeft)
        self.events.setMinimumHeight(5 * 13)
        self.events.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Preferred)  # long lines clip, never widen the page
        self.events.setToolTip("the last events of the fight (the whole log is in the recording's .events.jsonl)")
        self.counts = QtWidgets.QLabel("")
        self.counts.setStyleSheet("font-size: 8pt; color: #a0a8b8;")
        self.counts.setWordWrap(True)
        self.counts.setSizePolicy(QtWidgets.QSizePolicy.Policy.Ignored, QtWidgets.QSizePolicy.Policy.Preferred)
        grid.addWidget(self.state, 0, 0)
        grid.addWidget(self.clock, 1, 0)
        grid.addWidget(self.recognised, 0, 1)
        grid.addWidget(self.progress, 1, 1)
        grid.addWidget(self.events, 0, 2, 3, 1)
        grid.addWidget(self.counts, 2, 0, 1, 2)
        grid.setColumnStretch(1, 2)
        grid.setColumnStretch(2, 3)

    def show_frame(self, f: ViewFrame | None, mode: str = "") -> None:
        if f is None:
            self.state.setText("—")
            self.clock.setText(mode)
            self.recognised.setText("player: —")
            self.progress.setValue(0)
            return
        colour = _css(STATE_RGB.get(f.state, (220, 220, 220)))
        self.state.setText(f"<span style='font-size: 15pt; font-weight: bold; color: {colour}'>{f.state.upper()}</span>")
        extra = [x for x in (f.motion, mode if mode in ("paused", "replay", "finished") else "") if x]
        self.clock.setText(f"t {f.t:7.2f} s" + "".join(f" · {x}" for x in extra))
        conf = "" if f.confidence != f.confidence else f" ({100 * f.confidence:.0f} %)"  # NaN in a replay
        self.recognised.setText(f"player: <b>{class_text(f.label)}</b>{conf}")
        self.progress.setValue(int(round(100 * f.progress)) if f.label else 0)

    def show_events(self, events: list[dict[str, Any]]) -> None:
        lines = [f"{float(e.get('t', 0.0)):7.2f}  {describe_event(e)}" for e in events[-N_EVENTS:]]
        self.events.setText("\n".join(lines))

    def show_stats(self, st: dict[str, Any] | None) -> None:
        self.counts.setText(stats_text(st) if st else "")
