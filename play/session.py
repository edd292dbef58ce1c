"""``PlaySession``: the Qt-free model of the Play page, a live fight or the replay of a recorded one.

It holds the designer's choices (the models: a run folder or the gesture and defence runs and a
mocap file; the preset and the four live parameters; the player source; seed, length and the
recording), starts the fight as a background job (:func:`play.live.fight`, in its own process,
at 90 Hz), and on :meth:`poll` (the view's timer) reads the job's ring and events. A recorded
fight opens for replay (:meth:`open_fight`): :meth:`seek` and :meth:`advance` move through it.
Either way the view reads the same things: :attr:`frame` (a :class:`ViewFrame`, world
coordinates), :meth:`hud_events`, :meth:`flashes`, :meth:`stats`.

Views call :meth:`subscribe` with ``f(session, changed: set[str])``; ``changed`` names what
moved: ``"frame"``, ``"events"``, ``"mode"``, ``"params"`` (the preset or a parameter),
``"models"``, ``"player"``, ``"record"`` (the next recording's file), ``"notice"`` (a line for the status bar), ``"error"``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from play.hud import CONTACT_TYPES, HUD_TYPES
from play.live import FRAMES, MOTIONS
from play.presets import Preset, load_preset, save_preset
from play.replay import FightReplay
from play.runs import bundle_in, run_mocap
from play.sources import parse_spec, player_choices
from play.stats import fight_stats
from touche import ToucheError
from touche.data.fight import STATES
from touche.data.schema import CLASSES
from touche.live import Job, SharedRing, new_ring_path
from touche.observers import Observers
from touche.runtime.planner import PlannerParams

MODES = ("idle", "starting", "running", "paused", "finished", "error", "replay")
RING_ROWS = 270  # 3 s at 90 Hz; the view reads the newest row many times a second


@dataclass(frozen=True)
class ViewFrame:
    """One frame as the view draws it, in the world: the player and the character."""

    t: float
    frame: int
    state: str
    motion: str  # "" in a replay (not recorded)
    label: int
    progress: float
    confidence: float  # NaN in a replay
    head: np.ndarray  # (7,) x y z qx qy qz qw
    left: np.ndarray
    right: np.ndarray
    tracked: tuple[bool, bool, bool]
    blade: np.ndarray  # (2, 3) the player's [tip, hilt]
    joints: np.ndarray  # (J, 3)
    sword: np.ndarray  # (2, 3) the character's [tip, hilt]

    @property
    def class_name(self) -> str:
        return CLASSES[self.label]

    @classmethod
    def from_row(cls, row: dict[str, np.ndarray]) -> ViewFrame:
        """The newest row of the live ring (:data:`play.live.FRAMES`, ``latest(1)``)."""
        g = {k: v[-1] for k, v in row.items()}
        motion = int(g["motion"])
        return cls(t=float(g["t"]), frame=int(g["frame"]), state=STATES[int(g["state"])],
                   motion=MOTIONS[motion] if 0 <= motion < len(MOTIONS) else "", label=int(g["label"]),
                   progress=float(g["progress"]), confidence=float(g["confidence"]), head=g["head"].copy(),
                   left=g["left"].copy(), right=g["right"].copy(), tracked=tuple(bool(x > 0.5) for x in g["tracked"]),
                   blade=g["blade"].reshape(2, 3), joints=g["joints"].reshape(-1, 3), sword=g["sword"].reshape(2, 3))

    @classmethod
    def from_replay(cls, replay: FightReplay, i: int) -> ViewFrame:
        f = replay.frame(i)
        tracked = replay.recording["player/tracked"][i]
        return cls(t=f["t"], frame=f["frame"], state=f["state"], motion="", label=f["class"], progress=f["progress"],
                   confidence=float("nan"), head=np.asarray(f["player"]["head"]), left=np.asarray(f["player"]["left"]),
                   right=np.asarray(f["player"]["right"]), tracked=tuple(bool(x) for x in tracked),
                   blade=np.asarray(f["player_blade"]), joints=np.asarray(f["character"]["joint_pos"]),
                   sword=np.asarray(f["character"]["sword"]))


class PlaySession:
    """The Play page's model (see the module docstring)."""

    def __init__(self, *, rows: int = RING_ROWS) -> None:
        self.rows = rows
        self.run: Path | None = None  # the run folder chosen, when the models came from one
        self.gesture_run: Path | None = None
        self.defence_run: Path | None = None
        self.mocap: Path | None = None
        self.preset: Preset = load_preset("D")
        self.preset_source = "D"  # what the preset was loaded from: A, D, C or a preset file's path
        self.params: PlannerParams = self.preset.planner
        self.player = "simulated"
        self.seed = 0
        self.seconds: float | None = None  # None: until Stop (or the source ends)
        self.record_path: Path | None = None
        self.mode = "idle"
        self.error = ""
        self.notice = ""
        self.events: list[dict[str, Any]] = []  # the live fight's, in order
        self.frame: ViewFrame | None = None
        self.parents: list[int] = []
        self.running_preset: dict[str, Any] | None = None  # what the worker plays (its "ready")
        self.result: dict[str, Any] | None = None  # a finished fight: stats, frames, record, log
        self.replay: FightReplay | None = None
        self.replay_path: Path | None = None
        self._observers = Observers()  # called with (session, changed fields)
        self._job: Job | None = None
        self._ring: SharedRing | None = None
        self._pending: dict[str, float] = {}  # parameter changes not yet sent (one message per poll)
        self._alive = False

    # --- observers -----------------------------------------------------------------------
    def subscribe(self, callback: Callable[[PlaySession, set[str]], None]) -> None:
        self._observers.add(callback)

    def _notify(self, changed: set[str]) -> None:
        if changed:
            self._observers.notify(self, changed)

    def _say(self, text: str) -> None:
        self.notice = text
        self._notify({"notice"})

    # --- the models ----------------------------------------------------------------------
    def set_run(self, run: str | os.PathLike) -> None:
        """Both bundles from one run folder (``touche train all``'s, or one holding both), and the
        mocap file it trained on when it names one; a one-line error when the folder lacks a bundle."""
        run = Path(run)
        gesture, defence = bundle_in(run, "gesture"), bundle_in(run, "defence")
        mocap = run_mocap(run)
        self.run, self.gesture_run, self.defence_run = run, gesture, defence
        if mocap is not None:
            self.mocap = mocap
        self._notify({"models"})

    def set_models(self, *, gesture_run=None, defence_run=None, mocap=None) -> None:
        """Set any of the three (``""`` clears one)."""
        for name, value in (("gesture_run", gesture_run), ("defence_run", defence_run), ("mocap", mocap)):
            if value is not None:
                setattr(self, name, Path(value) if str(value) else None)
        if gesture_run is not None or defence_run is not None:
            self.run = None  # the models no longer come from one run folder
        self._notify({"models"})

    def models_problem(self) -> str:
        """Why a fight cannot start with these models ('' when it can)."""
        if self.gesture_run is None:
            return "choose a run folder (the gesture recogniser and the defence model)"
        if self.mocap is None:
            return "choose the mocap file with the character's attack, walk and idle clips"
        if self.preset.animation == "network" and self.defence_run is None:
            return f"preset {self.preset.name} animates with the defence model: choose a run that has one (or preset C)"
        for path, what in ((self.gesture_run, "run folder"), (self.mocap, "mocap file")):
            if not path.exists():
                return f"{path}: no such {what}"
        return ""

    # --- preset and parameters -----------------------------------------------------------
    def choose_preset(self, name_or_path: str | os.PathLike) -> None:
        """A built-in preset (A, D, C) or a preset file: its parameters, live if a fight runs."""
        preset = load_preset(name_or_path)
        self.preset, self.params = preset, preset.planner
        self.preset_source = str(name_or_path)
        if self.live:
            self._pending.update(self.params.to_dict())
            if self.running_preset and self.running_preset.get("animation") != preset.animation:
                self._say(f"preset {preset.name}'s parameters apply now; its animation ({preset.animation}) from the next Start")
        self._notify({"params"})

    def set_param(self, name: str, value: float) -> None:
        """One planner parameter (raises ``PlannerError`` on a bad value); live if a fight runs."""
        params = self.params.replace(**{name: float(value)})
        if params == self.params:
            return
        self.params = params
        if self.live:
            self._pending[name] = float(value)
        self._notify({"params"})

    @property
    def edited(self) -> bool:
        """The parameters differ from the chosen preset's: a custom preset (until saved)."""
        return self.params != self.preset.planner

    def current_preset(self, name: str | None = None) -> Preset:
        """The preset as it stands: the chosen one with the parameters as edited."""
        p = self.preset
        return Preset(name or p.name, self.params, p.animation, p.description, dict(p.fight))

    def save_preset(self, path: str | os.PathLike) -> Path:
        """Write the current preset (named after the file) as JSON; it becomes the chosen preset."""
        path = Path(path)
        preset = self.current_preset(path.stem)
        out = save_preset(preset, path)
        self.preset, self.preset_source = preset, str(out)
        self._notify({"params"})
        self._say(f"preset saved to {out}")
        return out

    # --- the player ----------------------------------------------------------------------
    @staticmethod
    def players():
        return player_choices()

    def set_player(self, spec: str) -> None:
        """A player spec (``simulated``, ``replay:FILE.h5[:STREAM]``, ``udp:PORT``, ``openvr``)."""
        parse_spec(spec)  # a malformed one fails here
        self.player = spec
        self._notify({"player"})

    # --- the live fight ------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """The fight's worker process is alive."""
        return self._job is not None and self._job.running

    @property
    def live(self) -> bool:
        return self.running and self.mode in ("starting", "running", "paused")

    @property
    def recording(self) -> bool:
        return self.live and self.record_path is not None

    def log_path(self) -> Path | None:
        """Where a recorded fight's events go as JSON lines: beside the recording."""
        return None if self.record_path is None else self.record_path.with_suffix(".events.jsonl")

    def spec(self) -> dict[str, Any]:
        """The :class:`play.model.PlaySpec` of the fight to start (JSON): the chosen preset (its
        animation and fight settings) with the parameters as they stand."""
        return {"gesture_run": str(self.gesture_run), "defence_run": str(self.defence_run) if self.defence_run else None,
                "mocap": str(self.mocap), "player": self.player, "preset": self.preset_source,
                "params": self.params.to_dict(), "seed": int(self.seed), "seconds": self.seconds,
                "log": str(self.log_path()) if self.record_path else None}

    def start(self) -> None:
        """Start the fight in its worker; a one-line ``ToucheError`` when something is missing."""
        if self.running:
            raise ToucheError("a fight is already running: stop it first")
        problem = self.models_problem()
        if problem:
            raise ToucheError(problem)
        self._check_record_path()
        self.close_ring()
        self._ring = SharedRing(new_ring_path("play"), FRAMES, self.rows, create=True)
        args = {"ring": str(self._ring.path), "rows": self.rows, "spec": self.spec(),
                "record": str(self.record_path) if self.record_path else None}
        self._job = Job("play.live:fight", args, name="fight").start()
        self.events, self.result, self.frame, self.error, self.running_preset = [], None, None, "", None
        self.replay = self.replay_path = None
        self._pending = {}
        self._alive = True
        self._set_mode("starting")

    def _check_record_path(self) -> None:
        path = self.record_path
        if path is None:
            return
        if path.exists():
            raise ToucheError(f"{path}: already exists: choose another file to record the fight into")
        inputs = [self.mocap, *(r / f"{n}.safetensors" for r, n in ((self.gesture_run, "gesture"),
                                                                      (self.defence_run, "defence")) if r)]
        if self.player.startswith("replay:"):
            inputs.append(Path(parse_spec(self.player)["path"]))
        if path.resolve() in {Path(p).resolve() for p in inputs if p is not None}:
            raise ToucheError(f"{path}: is one of the fight's inputs; choose another file")

    def pause(self) -> None:
        if self.mode == "running" and self._job is not None:
            self._job.send("pause")

    def resume(self) -> None:
        if self.mode == "paused" and self._job is not None:
            self._job.send("resume")

    def stop(self, wait: float = 15.0) -> None:
        """End the fight (its recording is written) and wait for the worker."""
        if self.running:
            self._job.send("stop")
            if not self._job.wait(wait):
                self._job.close(timeout=5)
        self.poll()

    def wait(self, timeout: float) -> bool:
        """Wait for the fight to end by itself (its length, the source); True when it did."""
        if self._job is None or self._job.wait(timeout):
            self.poll()
            return True
        return False

    def poll(self) -> set[str]:
        """Send pending parameters, read the worker's events and the newest frame; notify."""
        changed: set[str] = set()
        if self._pending and self.live:
            self._job.send("params", changes=self._pending)
        self._pending = {}
        if self._job is not None:
            for ev in self._job.poll():
                changed |= self._on_event(ev)
        changed |= self._read_ring()
        alive = self.running
        if self._alive and not alive:
            changed.add("mode")
            if self.mode in ("starting", "running", "paused"):  # gone without a word: the job reported why
                self.mode = "error" if self._job.state == "failed" else "finished"
        self._alive = alive
        self._notify(changed)
        return changed

    def _on_event(self, ev: dict[str, Any]) -> set[str]:
        kind = ev["type"]
        if kind == "fight":
            self.events.append(ev["event"])
            return {"events"}
        if kind == "ready":
            self.parents, self.running_preset = list(ev["parents"]), ev["preset"]
            return self._set_mode("running", notify=False)
        if kind == "refused":
            self.notice = ev["message"]
            return {"notice"}
        if kind == "result":
            self.result = ev["value"]
            saved = f"; recorded to {self.result['record']}" if self.result.get("record") else ""
            if self.result.get("record") and self.record_path is not None:
                self.record_path = next_free(self.record_path)  # the next Start records anew, never over it
                changed = {"record"}
            else:
                changed = set()
            self.notice = f"the fight ended after {self.result['frames'] / 90:.1f} s{saved}"
            return changed | {"notice"} | self._set_mode("finished", notify=False)
        if kind == "error":
            self.error = ev["message"]
            return {"error"} | self._set_mode("error", notify=False)
        if kind == "cancelled":
            return self._set_mode("finished", notify=False)
        return set()

    def _read_ring(self) -> set[str]:
        ring = self._ring
        if ring is None or not ring.count:
            return set()
        changed = set()
        if self.mode in ("running", "paused"):
            paused = bool(ring.get("paused"))
            if paused != (self.mode == "paused"):
                changed |= self._set_mode("paused" if paused else "running", notify=False)
        if self.frame is None or ring.count - 1 != self.frame.frame:
            self.frame = ViewFrame.from_row(ring.latest(1))
            changed.add("frame")
        return changed

    def _set_mode(self, mode: str, notify: bool = True) -> set[str]:
        if mode == self.mode:
            return set()
        self.mode = mode
        if notify:
            self._notify({"mode"})
        return {"mode"}

    # --- replay --------------------------------------------------------------------------
    def open_fight(self, path: str | os.PathLike) -> None:
        """A recorded fight for replay (a one-line ``DatasetError`` when the file is not one)."""
        if self.live:
            raise ToucheError(f"{path}: stop the fight first, then open a recorded one")
        replay = FightReplay.open(path)
        if replay.n_frames == 0:
            raise ToucheError(f"{path}: the fight has no frames")
        self.close_ring()
        self.replay, self.replay_path = replay, Path(path)
        self.parents = list(replay.recording.skeleton.parents)
        self.events, self.result = [], None
        self._set_mode("replay", notify=False)
        self._notify({"mode", "events"})
        self.seek(0)

    @property
    def position(self) -> int:
        return self.replay.position if self.replay is not None else 0

    def seek(self, i: int) -> None:
        """Show frame ``i`` of the replay (clamped)."""
        if self.replay is None:
            return
        self.replay.seek(i)
        self.frame = ViewFrame.from_replay(self.replay, self.replay.position)
        self._notify({"frame", "events"})

    def advance(self, seconds: float) -> bool:
        """Move the replay on by ``seconds`` of fight time; False at its end."""
        if self.replay is None:
            return False
        last = self.replay.n_frames - 1
        i = min(last, self.replay.index_at(self.frame.t + seconds) if self.frame else 0)
        if i == self.position:
            i = min(last, i + 1)
        self.seek(i)
        return i < last

    # --- what the view reads -------------------------------------------------------------
    def _events_so_far(self) -> list[dict[str, Any]]:
        if self.replay is not None:
            return self.replay.events_until(self.position)
        return self.events

    def hud_events(self, n: int = 6) -> list[dict[str, Any]]:
        """The last ``n`` events a HUD lists (contacts, decisions, parameter changes), oldest first."""
        out = []
        for e in reversed(self._events_so_far()):
            if e.get("type") in HUD_TYPES:
                out.append(e)
                if len(out) == n:
                    break
        return out[::-1]

    def flashes(self, window_s: float = 0.4) -> list[tuple[np.ndarray, str, float]]:
        """Contacts of the last ``window_s`` before the frame shown: (point (3,), type, age 0..1)."""
        if self.frame is None:
            return []
        t, out = self.frame.t, []
        for e in reversed(self._events_so_far()):
            age = t - float(e.get("t", 0.0))
            if age > window_s + 0.5:  # events arrive in time order, give or take a frame's batch
                break
            if e.get("type") in CONTACT_TYPES and "point" in e and 0.0 <= age <= window_s:
                out.append((np.asarray(e["point"], np.float64), e["type"], age / window_s))
        return out

    def stats(self) -> dict[str, Any]:
        if self.replay is not None:
            return fight_stats(self.replay.events_until(self.position))
        return fight_stats(self.events)

    # --- lifetime ------------------------------------------------------------------------
    def close_ring(self) -> None:
        if self._ring is not None:
            self._ring.unlink()
        self._ring = None

    def close(self) -> None:
        """Stop a running fight (keeping its recording) and release the ring."""
        if self.running:
            self.stop()
        if self._job is not None:
            self._job.close()
        self.close_ring()


def next_free(path: Path) -> Path:
    """``path`` when nothing is there, else the first free ``STEM-2.h5``, ``STEM-3.h5``, ... beside
    it (a ``-N`` already at the stem's end counts on from N)."""
    stem, _, n = path.stem.rpartition("-")
    stem, k = (stem, int(n)) if stem and n.isdigit() else (path.stem, 1)
    while path.exists() or path.with_suffix(".events.jsonl").exists():
        k += 1
        path = path.with_name(f"{stem}-{k}{path.suffix}")
    return path
