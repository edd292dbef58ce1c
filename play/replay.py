"""A recorded fight for playback: any frame by index or time, the events so far, the stats.

What the Play page's time slider and ``touche play --replay`` read. ``frame(i)`` returns the
same JSON-ready shape as :meth:`touche.runtime.fight.FrameResult.to_dict` (world positions),
plus the player's head and hands; :meth:`FightReplay.seek` also tells subscribers.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from play.stats import fight_stats
from touche.data import atomic
from touche.data.fight import STATES, FightRecording, read_fight
from touche.data.schema import CLASSES
from touche.geometry import blade_from_controller
from touche.runtime.placement import CharacterFrame


class FightReplay:
    def __init__(self, recording: FightRecording) -> None:
        self.recording = recording
        self.position = 0
        self._subscribers: list[Callable[[str, Any], None]] = []
        self._frames = np.array([int(e.get("frame", 0)) for e in recording.events])
        self._blades = player_blades(recording)

    @classmethod
    def open(cls, path: str | os.PathLike) -> FightReplay:
        return cls(read_fight(path))

    @property
    def n_frames(self) -> int:
        return self.recording.n_frames

    def index_at(self, t: float) -> int:
        """The frame shown at time ``t`` (s), clamped to the recording."""
        i = int(np.searchsorted(self.recording["player/t"], t + 1e-9, side="right")) - 1
        return min(max(i, 0), self.n_frames - 1)

    def frame(self, i: int) -> dict[str, Any]:
        r = self.recording
        place = CharacterFrame.from_pose(r["character/placement"][i])
        label = int(r["recognition/label"][i])
        lo, hi = np.searchsorted(self._frames, [i, i + 1])
        return {
            "frame": i, "t": float(r["player/t"][i]), "state": STATES[int(r["character/state"][i])],
            "class": label, "class_name": CLASSES[label], "progress": float(r["recognition/progress"][i]),
            "character": {"joint_pos": place.to_world(r["character/joint_pos"][i]).tolist(),
                          "sword": place.to_world(r["character/sword"][i]).tolist()},
            "player_blade": self._blades[i].tolist(),
            "player": {d: r[f"player/{d}"][i].tolist() for d in ("head", "left", "right")},
            "events": r.events[lo:hi],
        }

    def events_until(self, i: int) -> list[dict[str, Any]]:
        return self.recording.events[: int(np.searchsorted(self._frames, i, side="right"))]

    def subscribe(self, callback: Callable[[str, Any], None]) -> Callable[[], None]:
        self._subscribers.append(callback)
        return lambda: self._subscribers.remove(callback) if callback in self._subscribers else None

    def seek(self, i: int) -> dict[str, Any]:
        """Go to frame ``i`` (clamped); subscribers get ``("frame", frame(i))``."""
        self.position = min(max(int(i), 0), self.n_frames - 1)
        f = self.frame(self.position)
        for fn in list(self._subscribers):
            fn("frame", f)
        return f

    @property
    def stats(self) -> dict[str, Any]:
        """The statistics of the recorded events (the same function as the live fight's)."""
        return fight_stats(self.recording.events)

    def write_log(self, path: str | os.PathLike) -> None:
        """The recorded events as JSON lines (written atomically)."""
        path = Path(path)
        temp = atomic.temp_path_for(path)
        temp.write_text("".join(json.dumps(e, separators=(",", ":")) + "\n" for e in self.recording.events))
        atomic.commit(temp, path)


def player_blades(rec: FightRecording) -> np.ndarray:
    """(N, 2, 3) the player's blade [tip, hilt] in the world, from the hand that carries it."""
    hand = "player/left" if rec.config.get("handedness") == "left" else "player/right"
    return blade_from_controller(rec[hand].astype(np.float64), float(rec.config.get("blade_m", 1.0)))
