"""A live fight in its own worker process (a :mod:`touche.live` job), for the Play page.

The fight loop is paced at the 90 Hz of its input; inside the GUI process it would share the GIL
and the event loop with drawing, so the page runs :func:`fight` as a job. The worker builds a
:class:`play.model.Play` from its JSON spec, steps it at the wall clock, and

- writes every frame the view needs into a :class:`~touche.live.SharedRing` of :data:`FRAMES`
  rows (the player's head, hands and blade, the character's joints and sword in the world, the
  planner's state, the motion, the recogniser's class, progress and confidence), which the
  page's model reads on its own timer;
- sends every event of the fight (contacts, the planner's transitions, gestures, parameter
  changes, the end) as a job event ``fight`` (``{"event": {...}}``), and ``ready`` once the
  models are loaded (the skeleton to draw, the preset and parameters in force);
- takes the page's commands between frames: ``params`` (``{"changes": {...}}``, the planner's
  parameters, logged as a ``params`` event), ``pause``, ``resume``, ``stop`` (and ``cancel``,
  which the job machinery sends when the GUI goes away: the fight ends the same way).

When the fight ends (stopped, time up, the source ended) the recording, if one was asked for, is
written atomically; the event log beside it has been written line by line all along, so a
killed worker keeps every event so far. :class:`play.session.PlaySession` is the model side.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any

import numpy as np

from play.model import Play
from touche import ToucheError
from touche.data.fight import STATES
from touche.live import JobContext, RingLayout, SharedRing, job_target
from touche.runtime.fight import FrameResult
from touche.skeleton import default_skeleton

N_JOINTS = default_skeleton().n_joints
MOTIONS = ("network", "attack", "walk", "idle", "block")  # what the animation plays (FrameResult.motion)
FRAMES = RingLayout(
    columns=(("t", 1), ("frame", 1), ("head", 7), ("left", 7), ("right", 7), ("tracked", 3), ("blade", 6),
             ("joints", 3 * N_JOINTS), ("sword", 6), ("state", 1), ("motion", 1), ("label", 1), ("progress", 1),
             ("confidence", 1)),
    status=("ready", "paused", "finished"),
)
PAUSED_SLEEP_S = 0.01


def frame_row(r: FrameResult, poses: np.ndarray, tracked: np.ndarray) -> dict[str, np.ndarray]:
    """The ring row of one frame (every column with one row)."""
    joints, sword = r.character_world()
    rec = r.recognition
    values = {
        "t": r.t, "frame": r.frame, "head": poses[0], "left": poses[1], "right": poses[2], "tracked": tracked,
        "blade": r.player_blade, "joints": joints, "sword": sword, "state": STATES.index(r.state),
        "motion": MOTIONS.index(r.motion) if r.motion in MOTIONS else -1, "label": rec.label,
        "progress": rec.progress, "confidence": float(rec.probs[rec.label]),
    }
    return {k: np.asarray(v, np.float64).reshape(1, -1) for k, v in values.items()}


class _Loop:
    """The commands of the page applied to the fight between frames."""

    def __init__(self, ctx: JobContext, play: Play) -> None:
        self.ctx, self.play = ctx, play
        self.parent_gone = False

    def commands(self) -> None:
        for cmd in self.ctx.take_commands():
            name = cmd["cmd"]
            if name == "params":
                try:
                    self.play.set_params(**dict(cmd.get("changes") or {}))
                except (ToucheError, TypeError) as e:
                    self.ctx.emit("refused", message=str(e))
            elif name == "pause":
                self.play.pause()
            elif name == "resume":
                self.play.resume()
            elif name in ("stop", "cancel"):
                self.parent_gone |= cmd.get("reason") == "parent gone"
                self.play.finish("stopped")


@job_target
def fight(ctx: JobContext, *, ring: str, rows: int, spec: dict[str, Any], record: str | None = None) -> dict[str, Any]:
    """Run one fight (``spec``: a :class:`play.model.PlaySpec` dict) until it ends or is stopped;
    ``record``: the fight file written at the end. Returns the stats and what was written."""
    shared = SharedRing(ring, FRAMES, rows)
    signal.signal(signal.SIGTERM, lambda *_: ctx.command({"cmd": "stop"}))  # terminate = end the fight, keep it
    loop = None
    try:
        play = Play.from_spec({**spec, "record": record is not None, "realtime": True})
        skeleton = play.fight.library.skeleton
        if skeleton.n_joints != N_JOINTS:
            raise ToucheError(f"{spec.get('mocap')}: its skeleton has {skeleton.n_joints} joints; the Play page "
                              f"draws the {N_JOINTS}-joint skeleton (touche play runs any)")
        for e in play.events:  # the start event, logged before anyone could subscribe
            ctx.emit("fight", event=e)
        play.subscribe(lambda kind, payload: ctx.emit("fight", event=payload) if kind == "event" else None)
        loop = _Loop(ctx, play)
        ctx.emit("ready", joints=list(skeleton.joints), parents=[int(p) for p in skeleton.parents],
                 preset=play.preset.to_dict(), params=play.fight.params.to_dict(), config=play.fight.config.to_dict(),
                 realtime=play.realtime)
        shared.set_status(ready=1)
        while not play.finished:
            loop.commands()
            shared.set_status(paused=float(play.paused))
            if play.paused:
                time.sleep(PAUSED_SLEEP_S)
                continue
            r = play.step()
            if r is not None:
                poses, tracked, _ = play.last_input
                shared.write(r.frame, frame_row(r, poses, tracked))
        shared.set_status(finished=1)
        out = {"stats": play.stats, "frames": play.frame, "log": spec.get("log"), "record": None}
        if record is not None and play.frame:
            out["record"] = str(play.save_recording(record))
        return out
    finally:
        shared.close()
        if loop is not None and loop.parent_gone:  # nobody will clean up after us
            Path(ring).unlink(missing_ok=True)
