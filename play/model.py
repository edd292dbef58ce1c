"""The Play model: a fight as a designer runs it, Qt-free, steppable, built from a JSON spec.

``Play`` owns a :class:`touche.runtime.fight.Fight` and a player source (passed in), steps the
fight one 90 Hz frame at a time, and keeps what a designer needs:

- every event, in order, written to a JSON-lines log as it happens (a ``start`` line first, an
  ``end`` line last), so the log survives a killed run;
- the statistics (:func:`play.stats.fight_stats`, from the events alone);
- optionally the whole fight as a recording (``touche.data.fight``), written on ``finish``.

Views and workers subscribe (:meth:`Play.subscribe`) and get ``("frame", FrameResult)``,
``("event", dict)`` and ``("end", stats)``; the model never knows them. Parameters change
between frames (:meth:`Play.set_params`); :meth:`Play.pause` stops the clock (``step`` returns
None until :meth:`Play.resume`). :meth:`Play.from_spec` builds everything from a plain
JSON-ready dict (:class:`PlaySpec`), which is how a worker process starts one; a live source
(UDP, OpenVR) runs at the wall clock, the others as fast as the machine allows unless
``realtime`` is set.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from collector.devices.base import DeviceLost
from play.presets import Preset, load_preset
from play.recording import FightRecorder
from play.sources import is_live, open_source, player_of
from play.stats import fight_stats
from touche import ToucheError
from touche.data.fight import FightRecording, write_fight
from touche.runtime.fight import INPUT_HZ, Fight, FrameResult
from touche.runtime.settings import from_dict

READ_AHEAD = 9  # frames read from a non-live source at once
FIRST_POSE_S = 10.0  # a live device has this long to send its first pose


@dataclass
class PlaySpec:
    """Everything a fight is started from; JSON-ready (``to_dict`` / ``from_dict``)."""

    gesture_run: str
    defence_run: str | None
    mocap: str
    player: str = "simulated"
    preset: str = "D"  # A, D, C or a preset JSON file
    params: dict[str, float] = field(default_factory=dict)  # planner overrides
    seed: int = 0
    seconds: float | None = 60.0  # None: until the source ends or stop
    log: str | None = None
    record: bool = False
    realtime: bool | None = None  # None: only live sources run at the wall clock
    sparring: dict[str, float] = field(default_factory=dict)  # play.sparring.SparringStyle fields
    height_m: float = 1.75
    handedness: str = "right"
    blade_m: float = 1.0

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PlaySpec:
        return from_dict(cls, d, "play setting")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Play:
    """A fight and its player source, stepped frame by frame (see the module docstring)."""

    def __init__(self, fight: Fight, source, *, preset: Preset | None = None, seconds: float | None = 60.0,
                 log: str | os.PathLike | None = None, record: bool = False, realtime: bool | None = None,
                 info: dict[str, Any] | None = None) -> None:
        self.fight = fight
        self.source = source
        self.preset = preset
        self.seconds = seconds
        self.info = dict(info or {})
        self.realtime = is_live(source) if realtime is None else bool(realtime)
        self.events: list[dict[str, Any]] = []
        self.last: FrameResult | None = None
        self.last_input: tuple[np.ndarray, np.ndarray, bool] | None = None  # its poses (3, 7), tracked (3,), button
        self.finished = False
        self._subscribers: list[Callable[[str, Any], None]] = []
        self._recorder = FightRecorder(fight.library.skeleton) if record else None
        self._buffer: tuple[int, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_input: tuple[np.ndarray, np.ndarray, bool] | None = None
        self._wall0: float | None = None
        self._paused_at: float | None = None
        self._wall_s = 0.0
        if log is not None:
            Path(log).parent.mkdir(parents=True, exist_ok=True)
        self._log = open(log, "w", buffering=1) if log is not None else None  # line-buffered: each event lands
        self._emit({"type": "start", "t": 0.0, "frame": 0, "preset": preset.to_dict() if preset else None,
                    "params": fight.params.to_dict(), "seed": fight.seed, **self.info})

    @classmethod
    def from_spec(cls, spec: PlaySpec | dict[str, Any]) -> Play:
        """Load the models, the mocap and the preset, open the source: a fight ready to step."""
        spec = spec if isinstance(spec, PlaySpec) else PlaySpec.from_dict(spec)
        recorded = player_of(spec.player)  # a recorded player's own handedness wins
        handedness = recorded.get("handedness", spec.handedness)
        preset = load_preset(spec.preset).with_params(**spec.params)
        config = preset.fight_config(blade_m=spec.blade_m, handedness=handedness)
        defence = spec.defence_run if config.animation == "network" else None
        fight = Fight.load(spec.gesture_run, defence, spec.mocap, preset.planner, config, spec.seed)
        source = open_source(spec.player, seed=spec.seed, height_m=spec.height_m, handedness=handedness,
                             blade_m=spec.blade_m, sparring=spec.sparring)
        info = {"player": spec.player, "models": models_info(spec.gesture_run, defence, spec.mocap),
                "sparring": spec.sparring}
        return cls(fight, source, preset=preset, seconds=spec.seconds, log=spec.log, record=spec.record,
                   realtime=spec.realtime, info=info)

    # --- subscribers ---------------------------------------------------------------------
    def subscribe(self, callback: Callable[[str, Any], None]) -> Callable[[], None]:
        """Call ``callback(kind, payload)`` on each frame, event and the end; returns an unsubscribe."""
        self._subscribers.append(callback)
        return lambda: self._subscribers.remove(callback) if callback in self._subscribers else None

    def _emit(self, event: dict[str, Any]) -> None:
        self.events.append(event)
        if self._log is not None:
            self._log.write(json.dumps(event, separators=(",", ":")) + "\n")
        notice = getattr(self.source, "notice", None)
        if notice is not None:
            notice(event)
        for fn in list(self._subscribers):
            fn("event", event)

    # --- running -------------------------------------------------------------------------
    @property
    def frame(self) -> int:
        return self.fight.frame

    def pause(self) -> None:
        """Stop the clock (a real-time fight does not rush to catch up when resumed)."""
        if self._paused_at is None:
            self._paused_at = time.perf_counter()

    def resume(self) -> None:
        if self._paused_at is not None:
            if self._wall0 is not None:
                self._wall0 += time.perf_counter() - self._paused_at
            self._paused_at = None

    @property
    def paused(self) -> bool:
        return self._paused_at is not None

    def set_params(self, **changes: Any) -> None:
        """New planner parameters from the next frame on (a ``params`` event records them)."""
        self.fight.set_params(**changes)

    def step(self) -> FrameResult | None:
        """One frame; None while paused and once the fight is over (time up, the source ended, finished)."""
        if self.finished or self.paused:
            return None
        if self.seconds is not None and self.frame >= round(self.seconds * INPUT_HZ):
            self.finish("seconds")
            return None
        if self._wall0 is None:
            self._wall0 = time.perf_counter()
        try:
            poses, tracked, button = self._read(self.frame)
        except DeviceLost as e:
            self.finish(f"device lost: {e}")
            return None
        if getattr(self.source, "finished", False):
            self.finish("source finished")
            return None
        r = self.fight.step(poses[0], poses[1], poses[2])
        self.last_input = (poses, tracked, button)
        if self._recorder is not None:
            self._recorder.add(r, poses, tracked, button)
        for e in r.events:
            self._emit(e)
        self.last = r
        for fn in list(self._subscribers):
            fn("frame", r)
        return r

    def run(self) -> dict[str, Any]:
        """Step until the fight is over; returns the statistics."""
        while self.step() is not None:
            pass
        return self.stats

    def _read(self, frame: int) -> tuple[np.ndarray, np.ndarray, bool]:
        t = frame / INPUT_HZ
        if self.realtime:
            self._wait_until(t)
        if is_live(self.source) or not hasattr(self.source, "read_many"):
            s = self.source.read(t) if self._last_input is not None else self._first_sample()
            if s is not None:
                self._last_input = (s.poses, s.tracked, s.button)
            return self._last_input  # nothing new arrived: the last pose again
        b = self._buffer
        if b is None or not b[0] <= frame < b[0] + len(b[1]):
            ts = (frame + np.arange(READ_AHEAD)) / INPUT_HZ
            b = self._buffer = (frame, *self.source.read_many(ts))
        k = frame - b[0]
        return b[1][k], b[2][k], bool(b[3][k])

    def _first_sample(self):
        """A live device's first pose: wait for it (the fight's clock starts then)."""
        deadline = time.perf_counter() + FIRST_POSE_S
        while True:
            s = self.source.read(0.0)
            if s is not None:
                self._wall0 = time.perf_counter()
                return s
            if time.perf_counter() > deadline:
                raise DeviceLost(f"no pose from {getattr(self.source, 'name', 'the device')} in {FIRST_POSE_S:g} s")
            time.sleep(0.005)

    def _wait_until(self, t: float) -> None:
        delay = self._wall0 + t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)

    def finish(self, reason: str = "stopped") -> dict[str, Any]:
        """End the fight (idempotent): the last strikes' outcomes, the ``end`` event, the log closed."""
        if self.finished:
            return self.stats
        self.finished = True
        self._wall_s = time.perf_counter() - self._wall0 if self._wall0 is not None else 0.0
        for e in self.fight.finish():
            self._emit(e)
        t = self.fight.t
        self._emit({"type": "end", "t": t, "frame": self.frame, "frames": self.frame, "reason": reason,
                    "wall_s": round(self._wall_s, 4), "realtime_factor": round(t / self._wall_s, 2) if self._wall_s else None})
        if self._log is not None:
            self._log.close()
            self._log = None
        close = getattr(self.source, "close", None)
        if close is not None:
            close()
        stats = self.stats
        for fn in list(self._subscribers):
            fn("end", stats)
        return stats

    @property
    def stats(self) -> dict[str, Any]:
        return fight_stats(self.events)

    # --- recording -----------------------------------------------------------------------
    def recording(self) -> FightRecording:
        if self._recorder is None:
            raise ToucheError("this fight is not being recorded (record=True)")
        f = self.fight
        return self._recorder.recording(
            self.events, fps=INPUT_HZ, seed=f.seed, preset=self.preset.to_dict() if self.preset else {},
            params=f.params.to_dict(), config=f.config.to_dict(), models=self.info.get("models", {}),
            source={"player": self.info.get("player", getattr(self.source, "name", "")), "sparring": self.info.get("sparring", {})},
            stats=self.stats,
        )

    def save_recording(self, path: str | os.PathLike) -> Path:
        return write_fight(path, self.recording())


def models_info(gesture_run, defence_run, mocap) -> dict[str, Any]:
    """Which models and mocap a fight used: paths and SHA-256 of the weights / file."""
    out: dict[str, Any] = {"gesture": _file_info(Path(gesture_run) / "gesture.safetensors", gesture_run)}
    if defence_run is not None:
        out["defence"] = _file_info(Path(defence_run) / "defence.safetensors", defence_run)
    out["mocap"] = _file_info(Path(mocap), mocap)
    return out


def _file_info(path: Path, shown) -> dict[str, Any]:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"path": str(Path(shown).resolve()), "sha256": h.hexdigest()}
