"""The interactive fight: one :meth:`Fight.step` per 90 Hz input frame (paper, Figure 1).

    player's poses -> gesture recogniser -> behaviour planner -> animation (network blended with
    clips) -> character pose -> collision -> events

Per frame ``i`` (time ``i / 90`` s):

1. every third frame the animation computes its next 30 fps keyframe (the network is fed the
   player's blade of this frame, in character space); the pose shown is interpolated between
   keyframes (:mod:`touche.runtime.animation`);
2. collision of that pose with the player's blade and body (:mod:`touche.runtime.collision`);
3. the recogniser reads the head and hands (:class:`~touche.runtime.recognizer.GestureRecognizer`);
4. the planner decides from the recognised strikes, the hit and the attack clip's end
   (:mod:`touche.runtime.planner`); its decisions start the motions of the next keyframes.

The character is placed in the world by one :class:`~touche.runtime.placement.CharacterFrame`:
on the first frame it stands ``start_distance`` in front of the player's head (the head's
forward direction on the floor), facing it, and walks in (Approach); when it arrives the frame
is re-based onto its root, turned to face the player, and stays there for the fight.

Condition C (``animation = "clips"``) uses no network: while defending it plays the block clip
whose opponent's tip was nearest to where the player's tip is heading, each time a swing of the
player's blade comes within ``block_trigger_m``; between blocks an idle clip loops.

Every event is a JSON-ready ``dict`` with ``type``, ``t`` (s) and ``frame``; the fight's state
(:meth:`Fight.state_dict`) and each frame's result (:meth:`FrameResult.to_dict`) are JSON-ready
too, so a worker process can stream them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from touche import ToucheError
from touche.runtime.animation import SUBSTEPS, CharacterAnimator, FloorTransform, root_of
from touche.runtime.clips import ANIMATION_FPS, ClipLibrary
from touche.runtime.collision import CollisionConfig, CollisionDetector
from touche.runtime.placement import CharacterFrame, rotate_vector
from touche.runtime.planner import ABORTS, APPROACH, ATTACK, DEFEND, BehaviourPlanner, PlannerParams
from touche.runtime.recognizer import GestureRecognizer, Recognition
from touche.runtime.settings import check_number, from_dict
from touche.runtime.synthesis import CharacterPose, DefenceNetwork

INPUT_HZ = 90.0
ANIMATIONS = ("network", "clips")


@dataclass(frozen=True)
class FightConfig:
    """How the character is animated and placed (the planner's parameters are separate)."""

    animation: str = "network"  # "network": the defence model; "clips": condition C
    fade_s: float = 0.2  # blending time between motions
    abort_fade_s: float = 0.1  # an aborted attack hands back to the defence this fast (quick defence)
    start_distance: float | None = None  # m from the player's head; None: IsClose + a walk clip's length
    blade_m: float = 1.0  # the player's blade
    handedness: str = "right"  # the player's upper hand on the hilt carries the blade
    block_trigger_m: float = 1.1  # condition C: a swinging tip this close to the character's chest starts a block
    block_lead_s: float = 0.15  # condition C: blocks are chosen where the tip will be this much later
    collision: CollisionConfig = field(default_factory=CollisionConfig)

    def __post_init__(self) -> None:
        if self.animation not in ANIMATIONS:
            raise ToucheError(f"animation must be one of {', '.join(ANIMATIONS)}, not {self.animation!r}")
        if self.handedness not in ("right", "left"):
            raise ToucheError(f"handedness must be right or left, not {self.handedness!r}")
        for name in ("fade_s", "abort_fade_s", "blade_m", "block_trigger_m", "block_lead_s"):
            object.__setattr__(self, name, check_number(name, getattr(self, name), 0.0, 10.0))
        if self.start_distance is not None:
            object.__setattr__(self, "start_distance", check_number("start_distance", self.start_distance, 0.1, 50.0))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FightConfig:
        d = dict(d)
        if "collision" in d:
            d["collision"] = CollisionConfig.from_dict(d["collision"] or {})
        return from_dict(cls, d, "fight setting")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class FrameResult:
    """What one input frame produced; ``pose`` is in character space, placed by ``placement``."""

    frame: int
    t: float
    pose: CharacterPose
    placement: CharacterFrame
    recognition: Recognition
    state: str
    motion: str  # what the animation plays: network, attack, walk, idle, block
    events: list[dict[str, Any]]
    player_blade: np.ndarray  # (2, 3) world [tip, hilt]

    def character_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(J, 3) joint positions and (2, 3) blade [tip, hilt] in the world."""
        return self.placement.to_world(self.pose.joint_pos), self.placement.to_world(self.pose.sword)

    def to_dict(self) -> dict[str, Any]:
        joints, sword = self.character_world()
        r = self.recognition
        return {
            "frame": self.frame, "t": self.t, "state": self.state, "motion": self.motion,
            "class": r.label, "class_name": r.name, "progress": round(r.progress, 4),
            "character": {"joint_pos": np.round(joints, 4).tolist(), "sword": np.round(sword, 4).tolist()},
            "player_blade": np.round(self.player_blade, 4).tolist(),
            "events": self.events,
        }


class Fight:
    """The loop: recogniser, planner, animation and collision, stepped by input frame."""

    def __init__(
        self,
        recognizer: GestureRecognizer,
        library: ClipLibrary,
        network: DefenceNetwork | None,
        params: PlannerParams | None = None,
        config: FightConfig | None = None,
        seed: int = 0,
    ) -> None:
        self.config = config or FightConfig()
        if self.config.animation == "network" and network is None:
            raise ToucheError("a fight with animation 'network' needs a defence model (or choose condition C, 'clips')")
        if network is not None and network.n_joints != library.skeleton.n_joints:
            raise ToucheError(f"the defence model has {network.n_joints} joints, the mocap's skeleton {library.skeleton.n_joints}")
        self.recognizer = recognizer
        self.library = library
        self.network = network if self.config.animation == "network" else None
        self.seed = int(seed)
        self.planner = BehaviourPlanner(params or PlannerParams(), np.random.default_rng([self.seed, 1]))
        self._rng = np.random.default_rng([self.seed, 2])  # clip choices
        self.collision = CollisionDetector(library.skeleton, self.config.collision, INPUT_HZ)
        self.frame = 0
        self.placement: CharacterFrame | None = None
        self.animator: CharacterAnimator | None = None
        self._attack_id: int | None = None
        self._attacks = 0
        self._pending: list[dict[str, Any]] = []  # events raised between frames (parameter changes)
        self._block_swing = -1  # condition C: the swing a block was last started for
        self._prev_tip: np.ndarray | None = None
        self._hand = 2 if self.config.handedness == "right" else 1
        recognizer.reset()

    @classmethod
    def load(cls, gesture_run, defence_run, mocap, params=None, config=None, seed: int = 0) -> Fight:
        """From a gesture run, a defence run (may be None for condition C) and a mocap file."""
        config = config or FightConfig()
        network = DefenceNetwork.load(defence_run) if defence_run is not None and config.animation == "network" else None
        return cls(GestureRecognizer.load(gesture_run), ClipLibrary.load(mocap), network, params, config, seed)

    @property
    def t(self) -> float:
        return self.frame / INPUT_HZ

    @property
    def params(self) -> PlannerParams:
        return self.planner.params

    def set_params(self, **changes: Any) -> PlannerParams:
        """Change planner parameters between frames (attack_rate, p_counter, reaction_time, p_abort,
        close_distance); raises ``PlannerError`` on a bad value, leaving them as they were."""
        params = self.planner.params.replace(**changes)
        self.planner.set_params(params, self.t)
        self._pending.append({"type": "params", "t": self.t, "frame": self.frame, **params.to_dict()})
        return params

    # --- the step ------------------------------------------------------------------------
    def step(self, head: np.ndarray, left: np.ndarray, right: np.ndarray) -> FrameResult:
        """One 90 Hz frame of the player's poses (7,) x y z qx qy qz qw each, in the world."""
        i, t = self.frame, self.t
        if self.placement is None:
            self._place(head)
        blade_w = self._player_blade(left, right)
        pts = self.placement.to_character(np.array([blade_w[0], blade_w[1], head[:3], left[:3], right[:3]]))
        blade_c = pts[:2]
        events, self._pending = self._pending, []
        if i % SUBSTEPS == 0:
            self._tick(blade_c)
        pose, placement = self.animator.pose_at(i % SUBSTEPS), self.placement  # this frame's, before any re-basing
        contacts, hit = self.collision.step(t, i, pose.joint_pos, pose.sword, blade_c,
                                            self.collision.player_capsules(pts[2:]),
                                            self._attack_id, placement.to_world)
        rec = self.recognizer.update(head, left, right)
        self.collision.recognised(rec.label)
        events += contacts + [_gesture_event(e, t, i) for e in rec.events]
        events += self._decide(t, i, rec, hit, placement.distance_to(head, pose.joint_pos[0]), head)
        if self.network is None:  # condition C: blocks from where the player's tip is going
            self._defend_with_clips(self.placement.to_character(blade_w[0]))  # placed anew when the character arrived
        self.frame += 1
        return FrameResult(i, t, pose, placement, rec, self.planner.state, self.animator.role, events, blade_w)

    def _decide(self, t: float, i: int, rec: Recognition, hit: bool, distance: float, head: np.ndarray) -> list[dict[str, Any]]:
        """The planner's frame, and the motions its transitions start."""
        decisions = self.planner.update(
            t, distance=distance, hit_by_player=hit,
            strikes_begun=[e.label for e in rec.events if e.kind == "begin"],
            strikes_ended=[e.label for e in rec.events if e.kind == "end" and e.complete],
            attack_finished=self.animator.role == "attack" and self.animator.playing.finished,
        )
        for e in decisions:
            e["frame"] = i
            if e["type"] == "state":
                self._enter(e["to"], e["from"], e["reason"], head)
        return decisions

    def finish(self) -> list[dict[str, Any]]:
        """The events that close the fight (the outcome of strikes still in progress)."""
        return self.collision.finish(self.t, self.frame)

    # --- pieces of the step --------------------------------------------------------------
    def _player_blade(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        hand = right if self._hand == 2 else left
        d = rotate_vector(hand[3:7], (0.0, 0.0, -self.config.blade_m))
        hilt = np.asarray(hand[:3], np.float64)
        return np.array([hilt + d, hilt])

    def _place(self, head: np.ndarray) -> None:
        """First frame: the character in front of the player, at the start of a walk clip."""
        walk = self.library.walk(self._rng)
        close = self.planner.params.close_distance
        start = self.config.start_distance
        if start is None:
            start = close - 0.05 + (walk[1] if walk else 0.0)
        forward = rotate_vector(head[3:7], (0.0, 0.0, -1.0))
        self.placement = CharacterFrame.facing(np.array([head[0], 0.0, head[2]]), start, forward)
        first = walk[0].pose(0) if walk else self.library.guard_pose()
        self.animator = CharacterAnimator(first, self.network, self.library.skeleton, self.config.fade_s)
        if walk:
            self.animator.play(walk[0], "walk")

    def _tick(self, blade_c: np.ndarray) -> None:
        a = self.animator
        if self.planner.state == APPROACH and a.role == "walk" and a.playing.finished:
            self._next_walk()
        a.tick(blade_c)

    def _next_walk(self) -> None:
        """Approach goes on: another walk clip, continuing from where the last one ended."""
        walk = self.library.walk(self._rng)
        if walk is None:
            return
        offset = root_of(self.animator.next) - root_of(walk[0].pose(0))
        self.animator.play(walk[0], "walk", transform=FloorTransform(0.0, offset[0], offset[2]))

    def _enter(self, state: str, previous: str, reason: str, head: np.ndarray) -> None:
        if previous == APPROACH:
            self._rebase(head)
        if state == ATTACK:
            self._attacks += 1
            self._attack_id = self._attacks
            clip = self.library.attack(self.planner.attack["direction"], self._rng)
            self.animator.play(clip, "attack")
        else:
            self._attack_id = None
            self._defend(self.config.abort_fade_s if reason in ABORTS else None)

    def _defend(self, fade_s: float | None = None) -> None:
        if self.network is not None:
            self.animator.play_network(fade_s)
            return
        idle = self.library.idle(self._rng)
        if idle is not None:
            self.animator.play(idle, "idle", loop=True)

    def _rebase(self, head: np.ndarray) -> None:
        """The walk's root motion handed to the placement: root at the origin, facing the player."""
        old = self.placement
        root_w = old.to_world(root_of(self.animator.next))
        to_player = np.array([head[0] - root_w[0], 0.0, head[2] - root_w[2]])
        new = CharacterFrame(root_w, math.atan2(to_player[0], to_player[2]))
        shift = new.to_character(old.origin)
        self.animator.transform(FloorTransform(old.yaw - new.yaw, shift[0], shift[2]))
        self.placement = new
        self.collision.moved()
        self._prev_tip = None

    def _defend_with_clips(self, tip: np.ndarray) -> None:
        """Condition C: a block clip for each swing that comes close, idle between."""
        prev, self._prev_tip = self._prev_tip, tip
        a, col = self.animator, self.collision
        if self.planner.state != DEFEND or (a.role == "block" and not a.playing.finished):
            return
        swing = col.player_strike.id if col.player_strike is not None else -1
        chest = np.array([0.0, 1.3, 0.0])
        if swing >= 0 and swing != self._block_swing and float(np.linalg.norm(tip - chest)) < self.config.block_trigger_m:
            v = (tip - prev) * INPUT_HZ if prev is not None else np.zeros(3)
            block = self.library.block_for(tip + v * self.config.block_lead_s)
            if block is not None:
                self._block_swing = swing
                a.play(block, "block")
                return
        if a.role == "block":
            self._defend()

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready: frame, time, planner, placement, motion, the character's attacks."""
        return {
            "frame": self.frame, "t": self.t, "planner": self.planner.to_dict(),
            "placement": self.placement.to_dict() if self.placement else None,
            "motion": self.animator.role if self.animator else None,
            "attacks": self._attacks, "animation": self.config.animation,
            "animation_fps": ANIMATION_FPS, "input_hz": INPUT_HZ, "seed": self.seed,
        }


def _gesture_event(e, t: float, frame: int) -> dict[str, Any]:
    return {"type": "gesture", "t": t, "frame": frame, "kind": e.kind, "label": e.label, "name": e.name,
            "complete": e.complete, "progress": round(e.progress, 4), "confidence": round(e.confidence, 4)}
