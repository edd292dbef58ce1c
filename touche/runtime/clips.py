"""The character's animation clips for the fight, taken from a mocap file.

- **attack** clips by direction (the clip's ``direction``, a class index 1..8: the blade
  travels that way as the player sees it), played when the planner attacks, cut to the strike
  itself (:func:`active_range`: wind-up to follow-through);
- **walk** clips for Approach (the root walks towards +Z; ``distance_m`` is how far);
- **idle** clips, the fallback when nothing else plays;
- **blocks** for condition C: the stretch of a defence clip around each moment its blade meets
  the opponent's striking blade (:func:`contact_frames`), keyed by where the opponent's tip was
  at that moment.

Clips hold positions, rotations and their X/Y axes (the network's encoding) per frame, so that a
clip frame becomes a :class:`~touche.runtime.synthesis.CharacterPose` without conversion.
Clips a curator marked ``bad`` are left out, as the trainers do.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from touche import ToucheError
from touche.data import Dataset, MocapClip
from touche.features.defence import rotation_axes
from touche.geometry import closest_points_segments
from touche.runtime.synthesis import CharacterPose
from touche.skeleton import Skeleton

ANIMATION_FPS = 30.0
CONTACT_M = 0.05  # blades closer than this at a local minimum of their distance: a block
BLOCK_BEFORE, BLOCK_AFTER = 10, 16  # frames of a block kept before and after the contact
MIN_BLOCK_GAP = 30  # frames between two blocks of one clip (a strike recoils along the blade after contact)
STRIKE_SPEED = 1.5  # m/s of the opponent's tip at a block (slower: blades resting on each other)
ACTIVE_SPEED = 0.15  # attack clips without a strike attribute: moving faster than this share of the fastest
ACTIVE_MARGIN = 3  # frames kept before and after an attack's strike


@dataclass(frozen=True, eq=False)
class ClipMotion:
    """One clip (or a stretch of one) ready to play: frames ``start`` .. ``stop - 1``."""

    name: str
    kind: str
    direction: int
    joint_pos: np.ndarray  # (N, J, 3)
    joint_rot: np.ndarray  # (N, J, 4)
    axes: np.ndarray  # (N, J, 6)
    sword: np.ndarray  # (N, 2, 3)
    key: np.ndarray | None = None  # blocks: the opponent's tip at the contact (3,)
    contact: int = 0  # blocks: the frame of the contact

    @classmethod
    def of(cls, clip: MocapClip, start: int = 0, stop: int | None = None, **extra) -> ClipMotion:
        sl = slice(start, stop)
        rot = clip.joint_rot[sl].astype(np.float64)
        return cls(clip.name, clip.kind, clip.direction, clip.joint_pos[sl].astype(np.float64), rot,
                   rotation_axes(rot), clip.sword[sl].astype(np.float64), **extra)

    @property
    def n_frames(self) -> int:
        return int(self.joint_pos.shape[0])

    def pose(self, i: int) -> CharacterPose:
        i = min(max(int(i), 0), self.n_frames - 1)
        return CharacterPose(self.joint_pos[i], self.joint_rot[i], self.sword[i], axes=self.axes[i])


class ClipLibrary:
    """Attack, walk, idle and block clips of one skeleton (see the module docstring)."""

    def __init__(self, skeleton: Skeleton, clips: Iterable[MocapClip], source: str = "clips") -> None:
        self.skeleton = skeleton
        self.source = source
        self.attacks: dict[int, list[ClipMotion]] = {}
        self.walks: list[tuple[ClipMotion, float]] = []  # with the distance walked (m)
        self.idles: list[ClipMotion] = []
        self.blocks: list[ClipMotion] = []
        for clip in clips:
            if "bad" in (clip.attrs.get("flags") or []) or clip.n_frames < 2:
                continue
            if abs(clip.fps - ANIMATION_FPS) > 1e-6:
                raise ToucheError(f"{source}: clip {clip.name!r} is at {clip.fps:g} fps; the fight animates at {ANIMATION_FPS:g}")
            if clip.n_joints != skeleton.n_joints:
                raise ToucheError(f"{source}: clip {clip.name!r} has {clip.n_joints} joints, the skeleton {skeleton.n_joints}")
            self._add(clip)
        if not self.attacks:
            raise ToucheError(f"{source}: has no attack clips (kind 'attack' with a direction 1..8): the character cannot attack")
        self._block_keys = np.array([b.key for b in self.blocks]) if self.blocks else np.zeros((0, 3))

    def _add(self, clip: MocapClip) -> None:
        if clip.kind == "attack" and clip.direction > 0:
            self.attacks.setdefault(clip.direction, []).append(ClipMotion.of(clip, *active_range(clip)))
        elif clip.kind == "walk":
            root = clip.joint_pos[:, 0].astype(np.float64)
            self.walks.append((ClipMotion.of(clip), float(np.hypot(*(root[-1] - root[0])[[0, 2]]))))
        elif clip.kind == "idle":
            self.idles.append(ClipMotion.of(clip))
        elif clip.kind == "defence":
            for c in contact_frames(clip):
                lo, hi = max(0, c - BLOCK_BEFORE), min(clip.n_frames, c + BLOCK_AFTER)
                key = clip.opponent_sword[c, 0].astype(np.float64)
                self.blocks.append(ClipMotion.of(clip, lo, hi, key=key, contact=c - lo))

    @classmethod
    def load(cls, path: str | os.PathLike) -> ClipLibrary:
        with Dataset.open(path, kind="mocap") as ds:
            return cls(ds.skeleton, list(ds.clips()), source=str(path))

    # --- choosing ------------------------------------------------------------------------
    def attack(self, direction: int, rng: np.random.Generator) -> ClipMotion:
        """A clip striking in ``direction`` (a random one of them); the nearest direction round
        the circle when the file has none for it."""
        have = sorted(self.attacks)
        d = min(have, key=lambda k: (min((k - direction) % 8, (direction - k) % 8), k))
        options = self.attacks[d]
        return options[int(rng.integers(len(options)))]

    def walk(self, rng: np.random.Generator) -> tuple[ClipMotion, float] | None:
        return self.walks[int(rng.integers(len(self.walks)))] if self.walks else None

    def idle(self, rng: np.random.Generator) -> ClipMotion | None:
        return self.idles[int(rng.integers(len(self.idles)))] if self.idles else None

    def block_for(self, tip: np.ndarray) -> ClipMotion | None:
        """The block whose opponent's tip at contact lies nearest ``tip`` (character space)."""
        if not self.blocks:
            return None
        i = int(np.argmin(np.sum((self._block_keys - np.asarray(tip)) ** 2, axis=1)))
        return self.blocks[i]

    def guard_pose(self) -> CharacterPose:
        """A pose to start from: the first frame of an idle clip, else of an attack clip."""
        clip = self.idles[0] if self.idles else next(iter(self.attacks.values()))[0]
        return clip.pose(0)


def active_range(clip: MocapClip) -> tuple[int, int]:
    """[start, stop) of an attack clip's strike: from the wind-up to the end of the follow-through.

    The clip's ``strike`` attribute gives ``start`` (the wind-up) and ``hit`` (the blade most
    directly at the player) when it has them; else the start is the first frame whose tip speed
    passes ``ACTIVE_SPEED`` of the fastest, and the hit the frame whose tip is furthest towards
    the player (+Z). The stop is where the tip, after the hit, first slows below that share (the
    blade has struck through). The guard held before a strike and the way back to guard after it
    are left out: the defence network takes the character back from the follow-through, so an
    attack ends as soon as it has struck.
    """
    n = clip.n_frames
    speed = np.linalg.norm(np.diff(clip.sword[:, 0].astype(np.float64), axis=0), axis=1)
    if len(speed) < 2 or speed.max() <= 0:
        return 0, n
    slow = speed < ACTIVE_SPEED * speed.max()
    strike = clip.attrs.get("strike") if isinstance(clip.attrs.get("strike"), dict) else {}
    start = int(strike["start"]) if "start" in strike else int(np.argmax(~slow))
    hit = int(strike["hit"]) if "hit" in strike else int(np.argmax(clip.sword[:, 0, 2]))
    after = np.flatnonzero(slow[hit:])
    stop = hit + int(after[0]) + 1 if len(after) else n
    lo, hi = max(0, start - ACTIVE_MARGIN), min(n, stop + ACTIVE_MARGIN)
    return (lo, hi) if hi - lo >= 2 else (0, n)


def contact_frames(clip: MocapClip) -> list[int]:
    """Frames where the clip's blades meet in a strike.

    The clip's ``contacts`` attribute when it has one (the synthetic studio writes it); else
    found: frames whose blades are within ``CONTACT_M`` while the opponent's tip moves faster
    than ``STRIKE_SPEED`` (not guards at rest), the closest of them first, none within
    ``MIN_BLOCK_GAP`` frames of another (a strike recoils along the blade after its contact).
    """
    given = clip.attrs.get("contacts")
    if isinstance(given, list) and all(isinstance(c, int) and 0 <= c < clip.n_frames for c in given):
        return sorted(given)
    s, o = clip.sword.astype(np.float64), clip.opponent_sword.astype(np.float64)
    _, _, d = closest_points_segments(s[:, 0], s[:, 1], o[:, 0], o[:, 1])
    speed = np.r_[0.0, np.linalg.norm(np.diff(o[:, 0], axis=0), axis=1)] * clip.fps
    kept: list[int] = []
    candidates = np.flatnonzero((d < CONTACT_M) & (speed > STRIKE_SPEED))
    for i in candidates[np.argsort(d[candidates], kind="stable")]:
        if all(abs(int(i) - k) >= MIN_BLOCK_GAP for k in kept):
            kept.append(int(i))
    return sorted(kept)
