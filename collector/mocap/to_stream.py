"""Mocap as a gesture stream: head and both controllers at 90 Hz from a mapped clip.

The performer becomes the player. A clip in character space (``datasets/SCHEMA.md``: the
performer faces +Z at the clip's first frame) is turned half a turn about +Y into the player's
world (facing -Z, right = +X, ARCHITECTURE.md), resampled to 90 Hz, and read like a VR rig
(:class:`StreamRig`, every number documented in ``docs/collector.md``):

- **head**: the head joint plus ``eye_offset`` in the head's own frame (+Y up, +Z forward:
  the eyes, where a headset's origin sits); the headset looks where the head faces.
- **controllers**: origin at the hand joint plus ``grip_m`` along the hand (the fist's centre,
  where a held controller's origin sits). The hand that holds the sword (the one whose
  distance to the blade's tip varies least) carries it: its controller's -Z points at the blade's tip (the mapping's blade, along the hands' line, a
  sword joint or sword markers), so the stream's blade (``blade_m`` long, ARCHITECTURE.md) ends
  at the mocap's tip. The other controller points along the blade too while its grip is within
  ``together_m`` of the carrier's (both hands on one hilt), else along its own hand's forward
  axis, blended over the last ``blend_m``. Neither rolls: each is the smallest turn of the
  body's ahead (its heading, the root's yaw) onto its -Z, as the virtual player holds its
  controllers; the hands' own roll differs from rig to rig and is not used.

Glossary (``touche.geometry``): p positions (..., 3), R ``Rotation`` stacks, a pose p ‖ Q.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from collector.mocap.importer import ImportOptions, Take, import_take, resample_mapped
from collector.mocap.mapping import Mapped, Mapping
from touche import ToucheError
from touche.data import Dataset, DatasetError, GestureStream, MocapClip
from touche.data.paths import same_file
from touche.data.schema import GESTURE_FPS
from touche.geometry import turn_ahead_to
from touche.skeleton import JOINTS, default_skeleton

J = {n: i for i, n in enumerate(JOINTS)}
HALF_TURN = Rotation.from_euler("y", np.pi)  # character space (faces +Z) -> player world (faces -Z)
SOURCE = "mocap-to-stream"


class MocapStreamError(ToucheError):
    """A file that cannot become a gesture stream (the file and the problem in one line)."""


@dataclass(frozen=True)
class StreamRig:
    """Where a headset and two controllers sit on a mapped skeleton (metres, joint frames)."""

    eye_offset: tuple[float, float, float] = (0.0, 0.08, 0.10)  # head frame: up, forward
    grip_m: float = 0.08  # controller origin: this far from the wrist along the hand
    together_m: float = 0.25  # grips closer than this hold one hilt
    blend_m: float = 0.05  # ... the free hand turns to its own axis over this last stretch
    fps: float = GESTURE_FPS

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


# --- files -> mapped clips -----------------------------------------------------------------
def read_clips(path: str | os.PathLike, mapping: Mapping | None, fps: float = GESTURE_FPS) -> tuple[list[MocapClip], float]:
    """The clips of one file at ``fps`` and the performer's height (m): BVH, C3D or Nexus CSV
    through ``mapping`` (read, clean, map as ``touche import-mocap`` does), or every clip of a
    mocap dataset (``.h5``)."""
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        return _dataset_clips(path, fps)
    if mapping is None:
        raise MocapStreamError(f"{path}: needs --mapping (a BVH, C3D or CSV file is mapped onto the skeleton first)")
    res = import_take(Take(path, kind="attack", mapping=mapping), ImportOptions(fps=fps))
    if not res.ok:
        raise MocapStreamError(res.error)
    return [res.clip], float(res.mapped.info["skeleton_height_m"])


def _dataset_clips(path: Path, fps: float) -> tuple[list[MocapClip], float]:
    try:
        with Dataset.open(path, kind="mocap") as ds:
            skeleton = ds.skeleton
            clips = list(ds.clips())
    except (DatasetError, OSError) as e:
        raise MocapStreamError(str(e) if str(path) in str(e) else f"{path}: {e}") from None
    if tuple(skeleton.joints) != JOINTS:
        raise MocapStreamError(f"{path}: its skeleton is not the 24-joint skeleton of touche/skeleton.py")
    if not clips:
        raise MocapStreamError(f"{path}: holds no clips")
    return [resample_clip(c, fps) for c in clips], float(skeleton.rest_positions()[:, 1].max())


def resample_clip(clip: MocapClip, fps: float) -> MocapClip:
    """Positions linearly, rotations by slerp (the importer's resampling), to ``fps``."""
    mapped = Mapped(clip.joint_pos, clip.joint_rot, clip.sword, clip.opponent_sword, default_skeleton(), {})
    out = resample_mapped(mapped, clip.fps, fps)
    n = out.joint_pos.shape[0]
    return clip.replace(t=np.arange(n) / fps, joint_pos=out.joint_pos, joint_rot=out.joint_rot,
                        sword=out.sword, opponent_sword=out.opponent_sword, fps=fps)


# --- a clip -> head and controllers ----------------------------------------------------------
def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n < 1e-12, 1.0, n)


def _hand(clip: MocapClip, side: str, grip_m: float) -> tuple[np.ndarray, Rotation]:
    """Grip position and hand rotation of one hand, in the player's world."""
    j = J[f"{side}_hand"]
    rot = HALF_TURN * Rotation.from_quat(clip.joint_rot[:, j].astype(np.float64))
    along = default_skeleton().offsets[j].astype(np.float64)  # the hand's bone axis at rest
    p = HALF_TURN.apply(clip.joint_pos[:, j].astype(np.float64)) + rot.apply(grip_m * _unit(along))
    return p, rot


def sword_hand(clip: MocapClip, rig: StreamRig = StreamRig()) -> str:
    """``"right"`` or ``"left"``: the hand that holds the sword, the one whose distance to the
    blade's tip varies least (the blade is fixed in it; the other hand comes and goes)."""
    if clip.attrs.get("sword") == "absent" or not np.any(clip.sword):
        raise MocapStreamError(f"{clip.source or clip.name}: the clip has no sword; give a mapping with a \"sword\"")
    tip = HALF_TURN.apply(clip.sword[:, 0].astype(np.float64))
    spread = {s: np.std(np.linalg.norm(_hand(clip, s, rig.grip_m)[0] - tip, axis=1)) for s in ("right", "left")}
    return min(spread, key=spread.get)


def controller_poses(clip: MocapClip, rig: StreamRig = StreamRig()) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, str]:
    """(N, 7) head, left, right poses in the player's world, the blade length (m) from the
    carrier's grip to the tip, and the carrying hand."""
    carrier = sword_hand(clip, rig)
    other = "left" if carrier == "right" else "right"
    tip = HALF_TURN.apply(clip.sword[:, 0].astype(np.float64))
    p_c, _ = _hand(clip, carrier, rig.grip_m)
    p_o, r_o = _hand(clip, other, rig.grip_m)
    blade = tip - p_c
    blade_m = float(np.median(np.linalg.norm(blade, axis=1)))
    # the other hand: along the blade on the hilt, its own forward axis when free
    w = np.clip((rig.together_m - np.linalg.norm(p_o - p_c, axis=1)) / max(rig.blend_m, 1e-9), 0.0, 1.0)[:, None]
    aim_o = w * _unit(blade) + (1.0 - w) * r_o.apply([0.0, 0.0, 1.0])
    body = Rotation.from_quat(clip.joint_rot[:, J["root"]].astype(np.float64))  # heading (yaw): ahead is -Z at rest
    q = {carrier: _held(body, blade), other: _held(body, aim_o)}
    poses = {carrier: np.concatenate([p_c, q[carrier]], axis=1), other: np.concatenate([p_o, q[other]], axis=1)}
    return _head_pose(clip, rig), poses["left"], poses["right"], blade_m, carrier


def _held(body: Rotation, minus_z: np.ndarray) -> np.ndarray:
    """(N, 4) a controller pointing its -Z along ``minus_z`` with no roll: the smallest turn of
    the body's ahead onto it (as the virtual player holds its controllers)."""
    return (body * turn_ahead_to(_unit(body.inv().apply(minus_z)))).as_quat()


def _head_pose(clip: MocapClip, rig: StreamRig) -> np.ndarray:
    r_head = HALF_TURN * Rotation.from_quat(clip.joint_rot[:, J["head"]].astype(np.float64))
    p = HALF_TURN.apply(clip.joint_pos[:, J["head"]].astype(np.float64)) + r_head.apply(np.array(rig.eye_offset))
    hmd = r_head * HALF_TURN  # the headset's -Z is the head's forward (+Z)
    return np.concatenate([p, hmd.as_quat()], axis=1)


def clip_to_stream(clip: MocapClip, rig: StreamRig = StreamRig(), *, name: str = "", subject: str = "",
                   height_m: float = 1.75, attrs: dict[str, Any] | None = None) -> GestureStream:
    """One mapped clip -> a schema-v1 gestures stream at ``rig.fps`` (no segments yet)."""
    if abs(clip.fps - rig.fps) > 1e-6:
        clip = resample_clip(clip, rig.fps)
    head, left, right, blade_m, carrier = controller_poses(clip, rig)
    n = head.shape[0]
    stream = GestureStream.from_segments(
        name or clip.name, np.arange(n) / rig.fps, head, left, right, [], fps=rig.fps,
        subject=subject or clip.name, source=SOURCE, height_m=height_m, handedness=carrier,
        attrs={"blade_m": round(blade_m, 4), "mocap_source": clip.source, "rig": rig.to_dict(), **(attrs or {})},
    )
    problems = stream.problems()
    if problems:
        raise MocapStreamError(f"{clip.source or clip.name}: the stream is not valid: {problems[0]}")
    return stream


# --- files -> a gestures dataset -------------------------------------------------------------
@dataclass
class Converted:
    """What became of one input file: its streams, or the one-line error."""

    path: Path
    streams: list[GestureStream]
    error: str = ""


def convert_file(path: str | os.PathLike, mapping: Mapping | None, rig: StreamRig = StreamRig(), *,
                 segment: str = "auto", seg_config: Any = None) -> Converted:
    """One file's clips as streams, with proposed strike segments when ``segment == "auto"``."""
    from collector.strike_segments import SegmentConfig, find_strikes

    path = Path(path)
    try:
        clips, height = read_clips(path, mapping, rig.fps)
        streams = []
        for clip in clips:
            name = clip.name if len(clips) > 1 else path.stem
            attrs = {"mapping": Path(mapping.path).name} if mapping is not None else {}
            s = clip_to_stream(clip, rig, name=name, subject=path.stem, height_m=height, attrs=attrs)
            if segment == "auto":
                s = s.with_segments(find_strikes(s, seg_config or SegmentConfig()))
            streams.append(s)
        return Converted(path, streams)
    except ToucheError as e:
        return Converted(path, [], str(e) if str(path) in str(e) or path.name in str(e) else f"{path}: {e}")


def refuse_input_as_output(out: str | os.PathLike, inputs) -> None:
    """:class:`MocapStreamError` when ``out`` is one of ``inputs`` (None skipped; the same file
    by any spelling or link, ``touche.data.paths.same_file``)."""
    for p in inputs:
        if p is not None and same_file(out, p):
            raise MocapStreamError(f"{out}: is one of the inputs; choose another --out")


def write_streams(converted: list[Converted], out: str | os.PathLike, *, overwrite: bool = False) -> int:
    """Every converted stream into one gestures dataset (atomically); returns how many."""
    out = Path(out)
    refuse_input_as_output(out, [c.path for c in converted])
    streams = [s for c in converted for s in c.streams]
    names = [s.name for s in streams]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup:
        raise MocapStreamError(f"{out}: two inputs give the stream name {dup!r}; rename one file")
    with Dataset.create(out, "gestures", writer=_writer(), overwrite=overwrite) as ds:
        for s in streams:
            ds.write_stream(s)
    return len(streams)


def _writer() -> str:
    from touche.data.store import default_writer

    return default_writer("touche mocap-to-stream")
