"""Character animation for the fight: the defence network and clips, faded, at 30 fps, shown at 90 Hz.

The animation runs at the mocap rate (``ANIMATION_FPS``, 30 fps): once every ``SUBSTEPS`` (3)
input frames :meth:`CharacterAnimator.tick` computes the next keyframe; the 90 Hz pose between
two keyframes interpolates them keeping bone lengths (each bone's direction a normalised lerp,
placed from its parent: :func:`touche.runtime.kernels.interpolate_bones`), the blade's ends and
each joint's X/Y axes linearly (made orthonormal again when rotations are asked for: a
normalised lerp, which for the small turn of one 33 ms frame equals a slerp to well under a
degree).

One motion plays at a time: the defence network (``DefenceSynthesizer``, fed the player's blade
in character space) or a clip (attack, walk, idle, block). Switching fades the incoming motion's
weight in over ``fade_s`` (``fade_weight``, a smoothstep) while the outgoing one fades out:
positions crossfaded, rotations slerped (``blend_poses``). An outgoing clip keeps playing
(clamped at its last frame); an outgoing network holds its last pose. While a clip plays the
network follows it (``DefenceSynthesizer.observe``: the shown pose and both blades' recent
motion), so when it is the incoming motion again it restarts from the pose being shown with the
true history of both blades and, during the fade, from each blended pose
(``DefenceSynthesizer.set_pose``): it never jumps back to where it was left.

Network poses and blends are put back on the skeleton's bone lengths (:mod:`touche.runtime.rigid`:
the network predicts each joint on its own and crossfaded positions shorten bones); clip frames
are rigid already.

A clip can be played through a floor transform (turn about +Y, then shift), which is how
consecutive walk clips continue from where the previous one ended.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from touche.runtime.clips import ANIMATION_FPS, ClipMotion
from touche.runtime.kernels import HAVE_NUMBA, interpolate_bones
from touche.runtime.rigid import RigidFit
from touche.runtime.synthesis import CharacterPose, DefenceNetwork, DefenceSynthesizer, blend_poses, fade_weight
from touche.skeleton import Skeleton

SUBSTEPS = 3  # input frames (90 Hz) per animation frame (30 fps)
NETWORK = "network"  # the role of the defence network (clips carry their own: attack, walk, idle, block)


class FloorTransform:
    """Character-space pose transform: turn by ``yaw`` about +Y, then shift by (tx, 0, tz)."""

    __slots__ = ("_r", "_rot", "shift")

    def __init__(self, yaw: float = 0.0, tx: float = 0.0, tz: float = 0.0) -> None:
        self._rot = Rotation.from_rotvec([0.0, float(yaw), 0.0])
        self._r = self._rot.as_matrix()
        self.shift = np.array([float(tx), 0.0, float(tz)])

    def apply(self, pose: CharacterPose) -> CharacterPose:
        r = self._r
        axes = pose.axes.reshape(-1, 2, 3) @ r.T
        q = (self._rot * Rotation.from_quat(pose.joint_rot)).as_quat()
        return CharacterPose(pose.joint_pos @ r.T + self.shift, q, pose.sword @ r.T + self.shift, axes=axes.reshape(-1, 6))

    def then(self, other: FloorTransform) -> FloorTransform:
        """This transform followed by ``other``."""
        yaw = float((other._rot * self._rot).as_rotvec()[1])
        s = other._r @ self.shift + other.shift
        return FloorTransform(yaw, s[0], s[2])


class Playback:
    """A clip being played from its first frame, optionally looping and through a transform."""

    def __init__(self, clip: ClipMotion, role: str, *, loop: bool = False, transform: FloorTransform | None = None) -> None:
        self.clip, self.role, self.loop, self.transform = clip, role, loop, transform
        self.frame = 0  # the clip frame the next advance returns

    @property
    def finished(self) -> bool:
        """Its last frame was shown (never for a loop)."""
        return not self.loop and self.frame >= self.clip.n_frames

    def advance(self) -> CharacterPose:
        n = self.clip.n_frames
        i = self.frame % n if self.loop else min(self.frame, n - 1)
        self.frame += 1
        pose = self.clip.pose(i)
        return self.transform.apply(pose) if self.transform is not None else pose


class _Hold:
    """An outgoing motion that holds one pose (a network faded out, a fade interrupted)."""

    finished = False

    def __init__(self, pose: CharacterPose) -> None:
        self.pose = pose

    def advance(self) -> CharacterPose:
        return self.pose


class CharacterAnimator:
    """Keyframes at 30 fps from the network or clips, faded; poses at 90 Hz in between."""

    compiled: bool = HAVE_NUMBA  # the 90 Hz interpolation through its compiled loop

    def __init__(self, first: CharacterPose, network: DefenceNetwork | None, skeleton: Skeleton, fade_s: float = 0.2) -> None:
        self.parents = np.asarray(skeleton.parents, np.int64)
        self.rigid = RigidFit(skeleton)  # network and blended poses back on the skeleton's bone lengths
        self.synth = DefenceSynthesizer(network, first) if network is not None else None
        self.fade_s = float(fade_s)
        self.key = first  # the keyframe shown at the last tick
        self.next = first  # the keyframe of the next tick
        self.playing: Playback | None = None  # None: the network
        self._out = None  # the outgoing motion while fading
        self._fade_ticks = 0  # ticks since the switch
        self._fade_now = self.fade_s  # the running fade's length

    # --- what plays ----------------------------------------------------------------------
    @property
    def role(self) -> str:
        """What the character is doing: ``network`` or the playing clip's role (attack, walk, ...)."""
        return NETWORK if self.playing is None else self.playing.role

    @property
    def fading(self) -> bool:
        return self._out is not None

    def play(self, clip: ClipMotion, role: str, *, loop: bool = False, transform: FloorTransform | None = None,
             fade_s: float | None = None) -> Playback:
        """Fade to ``clip`` (from its first frame) from what is playing now, over ``fade_s``
        (default: the animator's)."""
        self._start_fade(fade_s)
        self.playing = Playback(clip, role, loop=loop, transform=transform)
        return self.playing

    def play_network(self, fade_s: float | None = None) -> None:
        """Fade back to the defence network, which restarts from the pose being shown."""
        if self.synth is None:
            raise ValueError("this animator has no defence network (condition C plays clips only)")
        self._start_fade(fade_s)
        self.playing = None
        self.synth.set_pose(self.next)

    def _start_fade(self, fade_s: float | None) -> None:
        keep_clip = self.playing is not None and self._out is None
        self._out = self.playing if keep_clip else _Hold(self.next)
        self._fade_ticks = 0
        self._fade_now = self.fade_s if fade_s is None else float(fade_s)

    # --- time ----------------------------------------------------------------------------
    def tick(self, player_blade: np.ndarray) -> CharacterPose:
        """The next animation frame; ``player_blade`` (2, 3) [tip, hilt] in character space."""
        self.key = self.next
        if self.playing is not None:
            pose = self.playing.advance()
        else:
            pose = self.rigid.fit(self.synth.step(player_blade))
        if self._out is not None:
            self._fade_ticks += 1
            w = fade_weight(self._fade_ticks / ANIMATION_FPS, self._fade_now)
            if w >= 1.0:
                self._out = None
            else:
                pose = self.rigid.fit(blend_poses(self._out.advance(), pose, w))
        if self.playing is None:
            self.synth.set_pose(pose)  # the network goes on from what is shown
        if self.playing is not None and self.synth is not None:
            self.synth.observe(pose, player_blade)  # the network follows what is shown
        self.next = pose
        return pose

    def pose_at(self, sub: int) -> CharacterPose:
        """The pose ``sub`` input frames (0 .. SUBSTEPS - 1) after the last tick."""
        if sub <= 0:
            return self.key
        a, b, w = self.key, self.next, sub / SUBSTEPS
        return CharacterPose(
            interpolate_bones(a.joint_pos, b.joint_pos, w, self.parents, compiled=self.compiled), None,
            a.sword + w * (b.sword - a.sword), axes=a.axes + w * (b.axes - a.axes),
        )

    def transform(self, t: FloorTransform) -> None:
        """Move everything held (keyframes, the motions' poses) by ``t``: the character's frame
        in the world moved by the inverse, so the character stays where it is."""
        self.key, self.next = t.apply(self.key), t.apply(self.next)
        for m in (self.playing, self._out):
            if isinstance(m, Playback):
                m.transform = t if m.transform is None else m.transform.then(t)
            elif isinstance(m, _Hold):
                m.pose = t.apply(m.pose)
        if self.synth is not None and self.playing is None:
            self.synth.set_pose(self.next)


def root_of(pose: CharacterPose) -> np.ndarray:
    """(3,) the root joint on the floor."""
    r = np.asarray(pose.joint_pos[0], np.float64)
    return np.array([r[0], 0.0, r[2]])
