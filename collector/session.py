"""The recording session (Qt-free): a prompted protocol and its automatic labels.

The player is shown a class, holds the gesture button while striking, and each press-release
becomes a segment labelled with the prompted class (schema v1: progress rises linearly over
it; :mod:`touche.data` derives it). The protocol asks for ``reps`` takes of each class in a
balanced, seeded random order (each round of 8 is a shuffled permutation), with a countdown,
rest breaks and a redo of the last take. Presses shorter or longer than the configured bounds,
takes cut by a lost device and takes struck in another direction (known to a simulated player)
are flagged, kept, and asked for again, so that the good takes stay balanced.

The session is driven one frame at a time by :meth:`Session.step` (by the recorder, in the
sampler's process) and tells what happened through :class:`Event` objects; views subscribe to
a model that relays :meth:`Session.status`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from touche import ToucheError
from touche.data.schema import CLASSES, GESTURE_FPS, HANDEDNESS, SegmentFlag
from touche.geometry import DEFAULT_BLADE_M

GESTURE_CLASSES = tuple(range(1, len(CLASSES)))
# Takes with these flags do not count and their class is prompted again.
REPEAT_FLAGS = (
    SegmentFlag.TOO_SHORT | SegmentFlag.TOO_LONG | SegmentFlag.DEVICE_LOST | SegmentFlag.TRACKING_LOST
    | SegmentFlag.INCOMPLETE | SegmentFlag.WRONG_DIRECTION
)


class SessionError(ToucheError):
    pass


def flag_text(flags: int) -> str:
    """Segment flags as words: ``"wrong direction, redo"`` ('' for none)."""
    return ", ".join(f.name.lower().replace("_", " ") for f in SegmentFlag if int(flags) & f and f.name)


@dataclass(frozen=True)
class Subject:
    """Who records: an id, body height, handedness (the upper hand on the hilt), free notes."""

    name: str = "s01"
    height_m: float = 1.75
    handedness: str = "right"
    notes: str = ""
    arm_length_m: float | None = None

    def __post_init__(self) -> None:
        if not self.name or any(c in self.name for c in "/\\ \t"):
            raise SessionError(f"subject name {self.name!r} must be a non-empty id without spaces or slashes")
        if not 1.0 <= float(self.height_m) <= 2.4:
            raise SessionError(f"subject height {self.height_m} m is outside 1.0..2.4 m")
        if self.handedness not in HANDEDNESS:
            raise SessionError(f"handedness must be 'right' or 'left', not {self.handedness!r}")
        if self.arm_length_m is not None and not 0.4 <= float(self.arm_length_m) <= 1.2:
            raise SessionError(f"arm length {self.arm_length_m} m is outside 0.4..1.2 m")


@dataclass(frozen=True)
class SessionConfig:
    reps: int = 5  # good takes per class
    classes: tuple[int, ...] = GESTURE_CLASSES
    seed: int = 0
    fps: float = GESTURE_FPS
    countdown_s: float = 3.0
    gap_s: float = 1.0  # between a take and the next prompt
    rest_every: int = 24  # good takes between rest breaks (0: never)
    rest_s: float = 10.0
    min_press_s: float = 0.15
    max_press_s: float = 3.0
    blade_m: float = DEFAULT_BLADE_M
    repeat_flagged: bool = True
    more_of_weak: int = 0  # with a recogniser: up to this many extra takes per class it misses

    def __post_init__(self) -> None:
        if self.reps < 1:
            raise SessionError(f"reps must be at least 1, not {self.reps}")
        if not self.classes or any(c not in GESTURE_CLASSES for c in self.classes):
            raise SessionError(f"classes must be gesture classes 1..{len(CLASSES) - 1}")
        if not 0 < self.min_press_s < self.max_press_s:
            raise SessionError(f"press bounds must satisfy 0 < min ({self.min_press_s}) < max ({self.max_press_s})")
        if self.blade_m <= 0:
            raise SessionError(f"blade length must be positive, not {self.blade_m}")
        if self.more_of_weak < 0:
            raise SessionError(f"more_of_weak must be 0 or more, not {self.more_of_weak}")


def balanced_order(classes: tuple[int, ...], reps: int, seed: int) -> list[int]:
    """``reps`` rounds, each a seeded permutation of ``classes``, never the same class twice in a row."""
    rng = np.random.default_rng(seed)
    order: list[int] = []
    for _ in range(reps):
        block = [int(c) for c in rng.permutation(classes)]
        if order and len(block) > 1 and block[0] == order[-1]:
            block[0], block[-1] = block[-1], block[0]
        order.extend(block)
    return order


@dataclass
class Take:
    """One press-release: frames [start, stop) of the stream."""

    index: int  # row in the segment table
    start: int
    stop: int
    prompted: int
    label: int
    flags: int = 0

    @property
    def good(self) -> bool:
        return not (self.flags & (REPEAT_FLAGS | SegmentFlag.REDO))


@dataclass(frozen=True)
class Event:
    kind: str  # "countdown", "prompt", "take", "flags" (a take's flags changed), "rest", "lost", "done"
    frame: int
    label: int = 0
    take: Take | None = None


STATES = ("ready", "countdown", "prompt", "take", "gap", "rest", "paused", "lost", "done")


@dataclass
class Session:
    """The state machine of one recording session (see the module doc)."""

    config: SessionConfig = field(default_factory=SessionConfig)
    subject: Subject = field(default_factory=Subject)
    truth: Callable[[float, float], tuple[int, int] | None] | None = None  # a generator's ground truth

    def __post_init__(self) -> None:
        c = self.config
        self.plan: list[int] = balanced_order(c.classes, c.reps, c.seed)
        self.position = 0  # index into plan of the class prompted now
        self.state = "ready"
        self.takes: list[Take] = []
        self.good_takes = 0
        self._until = 0.0  # end time of the countdown / gap / rest
        self._press: tuple[int, float, bool] | None = None  # (frame, t, tracking lost so far)
        self._armed = True  # a rising edge counts only after the button was seen released
        self._prev_button = False
        self._since_rest = 0
        self._resume_to = "gap"
        self.frame = 0
        self.t = 0.0
        self._pending: list[Event] = []
        self.extra = np.zeros(len(CLASSES), dtype=int)  # takes added per class because the model missed them
        self.script: list[tuple[float, float, int]] | None = None  # prompts that follow a replay (follow())

    def follow(self, script: list[tuple[float, float, int]]) -> None:
        """Prompt from a script instead of the protocol: one ``(t_show, t_hide, class)`` per take,
        in stream seconds, as a replayed recording gives them (the prompts follow the replayed
        segments). Each prompt shows from ``t_show`` until its take is released or ``t_hide``
        passes; nothing is asked again, redone or rested."""
        if self.state != "ready":
            raise SessionError("a session follows a script from its start only")
        self.script = [(float(a), float(z), int(c)) for a, z, c in script]
        self.plan = [c for _, _, c in self.script]

    # --- what the views show ----------------------------------------------------------------
    @property
    def prompted(self) -> int:
        """The class asked for now (0 when none is shown)."""
        if self.state in ("prompt", "take") and self.position < len(self.plan):
            return self.plan[self.position]
        return 0

    @property
    def next_class(self) -> int:
        return self.plan[self.position] if self.position < len(self.plan) else 0

    @property
    def total_takes(self) -> int:
        return len(self.plan)

    @property
    def done(self) -> bool:
        return self.state == "done"

    def counts(self) -> np.ndarray:
        """Good takes per class (9,)."""
        out = np.zeros(len(CLASSES), dtype=int)
        for k in self.takes:
            if k.good:
                out[k.label] += 1
        return out

    def status(self) -> dict:
        left = max(0.0, self._until - self.t) if self.state in ("countdown", "gap", "rest") else 0.0
        left = left if np.isfinite(left) else 0.0
        return {
            "state": self.state,
            "prompted": self.prompted,
            "next": self.next_class,
            "takes_done": self.good_takes,
            "takes_total": self.total_takes,
            "takes_flagged": sum(1 for k in self.takes if not k.good),
            "seconds_left": left,
            "frame": self.frame,
        }

    # --- user actions ------------------------------------------------------------------------
    def start(self, t: float = 0.0) -> list[Event]:
        if self.state != "ready":
            raise SessionError("the session has already started")
        self.t = t
        self.state = "countdown"
        self._until = t + self.config.countdown_s if self.script is None else self._next_prompt_time(t)
        return [Event("countdown", self.frame)]

    def _next_prompt_time(self, t: float) -> float:
        """When the next prompt shows: after the gap, or at the script's next ``t_show``."""
        if self.script is None:
            return t + self.config.gap_s
        # after the script's last take: on until the replay ends (the recorder stops then)
        return self.script[self.position][0] if self.position < len(self.script) else np.inf

    def redo(self) -> list[Event]:
        """Flag the last good take REDO and ask for its class again, next."""
        if self.script is not None:
            return []  # a replay's takes come as recorded
        for take in reversed(self.takes):
            if take.flags & SegmentFlag.REDO:
                continue
            if not take.good:
                return []  # the last take is already being asked again
            take.flags |= int(SegmentFlag.REDO)
            self.good_takes -= 1
            self._since_rest = max(0, self._since_rest - 1)
            if self.state == "take":  # asked again after the take being held
                self.plan.insert(self.position + 1, take.prompted)
                return [Event("flags", self.frame, take.label, take)]
            self.plan.insert(self.position, take.prompted)
            events = [Event("flags", self.frame, take.label, take)]
            if self.state == "done":
                self.state = "gap"
                self._until = self.t + self.config.gap_s
            elif self.state == "prompt":
                events.append(self._prompt())
            return events
        return []

    def on_recognition(self, index: int, recognised: bool) -> bool:
        """The recogniser's judgement of take ``index``: a good take it missed asks one more take
        of that class at the end (``more_of_weak`` per class at most). True when one was added."""
        if recognised or not 0 <= index < len(self.takes) or self.state == "done" or self.script is not None:
            return False
        take = self.takes[index]
        if not take.good or self.extra[take.label] >= self.config.more_of_weak:
            return False
        self.extra[take.label] += 1
        at = len(self.plan)
        if at - 1 > self.position and self.plan[-1] == take.label:
            at -= 1  # never the same class twice in a row
        self.plan.insert(at, take.label)
        return True

    def pause(self) -> None:
        if self.state not in ("done", "paused", "ready"):
            self._resume_to = "gap" if self.state != "rest" else "rest"
            if self.state == "take":
                self._pending.extend(self._end_take(self.frame, SegmentFlag.INCOMPLETE))
            self.state = "paused"

    def resume(self) -> None:
        if self.state == "paused":
            self.state = self._resume_to
            self._until = self._next_prompt_time(self.t) if self.state == "gap" else self.t + self.config.rest_s

    def stop(self, frame: int | None = None) -> list[Event]:
        """End the session now; a held take is kept, flagged INCOMPLETE."""
        events = list(self._pending)
        self._pending.clear()
        if self.state == "take":
            events += self._end_take(self.frame if frame is None else frame, SegmentFlag.INCOMPLETE)
        if self.state != "done":
            self.state = "done"
            events.append(Event("done", self.frame))
        return events

    # --- the clock ----------------------------------------------------------------------------
    def step(self, frame: int, t: float, button: bool, ok: bool = True, tracked: bool = True) -> list[Event]:
        """Advance to ``frame`` (sampled at stream time ``t``): ``button`` held, the device
        connected (``ok``) and every device tracked (``tracked``)."""
        self.frame, self.t = frame, t
        events, self._pending = self._pending, []
        button = bool(button) and ok
        rising = button and not self._prev_button
        self._prev_button = button
        if not button:
            self._armed = True
        if not ok:
            if self.state == "take":
                events += self._end_take(frame, SegmentFlag.DEVICE_LOST)
            if self.state not in ("lost", "done", "ready", "paused"):
                self._resume_to = "gap" if self.state != "rest" else "rest"
                self.state = "lost"
                self._armed = False
                events.append(Event("lost", frame))
            return events
        if self.state == "lost":
            self.state = self._resume_to
            self._until = self._next_prompt_time(t) if self.state == "gap" else t + self.config.rest_s
        if self.state == "take" and not tracked and self._press is not None:
            self._press = (self._press[0], self._press[1], True)
        if self.state in ("countdown", "gap", "rest") and t >= self._until:
            if self.position >= len(self.plan):
                self.state = "done"
                events.append(Event("done", frame))
                return events
            events.append(self._prompt())
        if self.state == "prompt" and rising and self._armed:
            self.state = "take"
            self._press = (frame, t, not tracked)
        elif self.state == "prompt" and self.script is not None and t >= self.script[self.position][1]:
            self.position += 1  # the replay passed this take without a press here
            self.state = "gap"
            self._until = self._next_prompt_time(t)
        elif self.state == "take" and not button:
            events += self._end_take(frame, 0)
        return events

    # --- internals ----------------------------------------------------------------------------
    def _prompt(self) -> Event:
        self.state = "prompt"
        return Event("prompt", self.frame, self.plan[self.position])

    def _end_take(self, stop: int, flags: int) -> list[Event]:
        assert self._press is not None
        start, t_start, lost_tracking = self._press
        self._press = None
        c = self.config
        prompted = self.plan[self.position]
        label = prompted
        stop = max(stop, start + 1)
        duration = (stop - start) / c.fps
        flags = int(flags)
        if not flags & SegmentFlag.INCOMPLETE:
            if duration < c.min_press_s:
                flags |= SegmentFlag.TOO_SHORT
            elif duration > c.max_press_s:
                flags |= SegmentFlag.TOO_LONG
        if lost_tracking:
            flags |= SegmentFlag.TRACKING_LOST
        if self.truth is not None:
            truth = self.truth(t_start, t_start + duration)
            if truth is not None:
                label, extra = int(truth[0]), int(truth[1])
                flags |= extra
        take = Take(index=len(self.takes), start=start, stop=stop, prompted=prompted, label=label, flags=flags)
        self.takes.append(take)
        events = [Event("take", stop, label, take)]
        repeat = c.repeat_flagged and bool(flags & REPEAT_FLAGS) and self.script is None
        if not repeat:
            self.position += 1
        if take.good:
            self.good_takes += 1
            self._since_rest += 1
        if self.state == "take":
            if (c.rest_every and self._since_rest >= c.rest_every and self.position < len(self.plan)
                    and self.script is None):
                self._since_rest = 0
                self.state = "rest"
                self._until = self.t + c.rest_s
                events.append(Event("rest", stop))
            else:
                self.state = "gap"
                self._until = self._next_prompt_time(self.t)
        return events
