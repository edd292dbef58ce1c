"""The procedural sword fighter as a Python API: ground-truth clips of all four kinds.

``generate_clips(minutes, seed)`` returns the 24-joint skeleton and clips at 30 fps in
character space (root on the floor between the feet, +Y up, facing +Z towards the player),
with ``joint_rot`` global rotations consistent with the positions (see ``body.py``) and both
blades as [tip, hilt]. The mix follows what the defence model and the loop need: defence
clips (about 62 % of the time, strikes from the 8 directions in balanced turns), attacks in
the 8 directions (about 18 %, at least one per direction), walks towards the opponent (8 %)
and idle guard (12 %). Each clip is drawn from its own seed, so the output depends only on
``(minutes, seed)``.

Clip attributes beyond the schema: defence clips carry ``contacts`` (contact frame of every
strike) and ``strikes`` (per strike: direction class, wind-up/start/contact/end frames, the
drawn target and the contact point on the character's blade); attacks carry ``strike``
(start, hit and end frames); walks ``distance_m``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from collector.synth.actions import attack_clip, idle_clip, walk_clip
from collector.synth.defence import defence_clip
from touche.data import MocapClip
from touche.geometry import continuous_quaternions
from touche.skeleton import Skeleton, default_skeleton

SHARES = {"defence": 0.62, "attack": 0.18, "walk": 0.08, "idle": 0.12}
DEFENCE_SECONDS = (30.0, 45.0)
IDLE_SECONDS = (8.0, 16.0)


def generate_clips(minutes: float, seed: int) -> tuple[Skeleton, list[MocapClip]]:
    """At least ``minutes`` of ground-truth clips of every kind, deterministic in ``seed``."""
    if not minutes > 0:
        raise ValueError(f"minutes must be positive, not {minutes}")
    skeleton = default_skeleton()
    root = np.random.default_rng(seed)
    clips: list[MocapClip] = []
    total = minutes * 60.0

    def rng() -> np.random.Generator:
        return np.random.default_rng(int(root.integers(2**63)))

    # defence: strike directions in balanced shuffled rounds across all clips
    budget = SHARES["defence"] * total
    done, i = 0.0, 0
    while done < budget or i == 0:
        r = rng()
        seconds = float(np.clip(budget - done, 8.0, r.uniform(*DEFENCE_SECONDS)))
        order = [int(k) for _ in range(8) for k in r.permutation(np.arange(1, 9))]
        clip = defence_clip(skeleton, r, f"defence_{i:03d}", seconds, order)
        clips.append(clip)
        done += clip.duration
        i += 1
    budget = SHARES["attack"] * total
    done, i = 0.0, 0
    while done < budget or i < 8:
        k = 1 + i % 8
        clip = attack_clip(skeleton, rng(), f"attack_{i:03d}", k)
        clips.append(clip)
        done += clip.duration
        i += 1
    budget = SHARES["walk"] * total
    done, i = 0.0, 0
    while done < budget or i == 0:
        clip = walk_clip(skeleton, rng(), f"walk_{i:03d}")
        clips.append(clip)
        done += clip.duration
        i += 1
    budget = SHARES["idle"] * total
    done, i = 0.0, 0
    while done < budget or i == 0:
        r = rng()
        seconds = float(np.clip(budget - done, 4.0, r.uniform(*IDLE_SECONDS)))
        clip = idle_clip(skeleton, r, f"idle_{i:03d}", seconds)
        clips.append(clip)
        done += clip.duration
        i += 1
    return skeleton, [to_character_space(c) for c in clips]


def to_character_space(clip: MocapClip) -> MocapClip:
    """The clip moved rigidly so that its first frame's root is at the origin with no yaw.

    This is the character space the importer (``collector.mocap.mapping``) gives every clip.
    """
    o = clip.joint_pos[0, 0].astype(np.float64)
    inv = Rotation.from_quat(clip.joint_rot[0, 0].astype(np.float64)).inv()

    def move(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64)
        return inv.apply((p - o).reshape(-1, 3)).reshape(p.shape)

    q = (inv * Rotation.from_quat(clip.joint_rot.reshape(-1, 4).astype(np.float64))).as_quat()
    attrs = dict(clip.attrs)
    if "strikes" in attrs:
        attrs["strikes"] = [
            {**s, **{k: [round(float(x), 4) for x in move(np.array(s[k]))] for k in ("target", "contact_point")}}
            for s in attrs["strikes"]
        ]
    return clip.replace(
        joint_pos=move(clip.joint_pos),
        joint_rot=continuous_quaternions(q.reshape(clip.joint_rot.shape)),
        sword=move(clip.sword),
        opponent_sword=move(clip.opponent_sword),
        attrs=attrs,
    )
