"""BVH: read and write skeleton clips; forward kinematics to global positions and rotations.

Degrees exist only in the file: a :class:`BvhClip` holds local rotations as quaternions
(x, y, z, w). Channel rotations compose in the order written: ``Zrotation Xrotation Yrotation``
means R = R_z · R_x · R_y (intrinsic axes), and a joint's local transform is
translation(offset or position channels) · R. Any channel order and count per joint is read,
including 6 channels on every joint. ``End Site`` offsets are kept per joint (``end_sites``),
not as joints.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from touche import ToucheError

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
MAX_BVH_FRAMES = 10_000_000


class BvhError(ToucheError):
    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path, self.problem = str(path), problem
        super().__init__(f"{path}: {problem}")


@dataclass(frozen=True, eq=False)
class BvhClip:
    """A BVH skeleton and its motion. ``local_pos`` (T, J, 3) is each joint's translation from
    its parent in the parent's frame (the OFFSET unless position channels drive it);
    ``local_rot`` (T, J, 4) its local rotation (x, y, z, w). Units are the file's."""

    joints: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray  # (J, 3)
    channels: tuple[tuple[str, ...], ...]
    local_pos: np.ndarray  # (T, J, 3)
    local_rot: np.ndarray  # (T, J, 4)
    frame_time: float
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    source: str = ""

    @property
    def n_frames(self) -> int:
        return int(self.local_rot.shape[0])

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def rate(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        return self.joints.index(name)

    def fk(self, frames: slice | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Global positions (T, J, 3) and rotations (T, J, 4) by forward kinematics."""
        sl = frames or slice(None)
        lp, lq = self.local_pos[sl], self.local_rot[sl]
        T, J = lq.shape[:2]
        gp = np.zeros((T, J, 3))
        gR = np.zeros((T, J, 3, 3))
        lR = Rotation.from_quat(lq.reshape(-1, 4)).as_matrix().reshape(T, J, 3, 3)
        for j, p in enumerate(self.parents):
            if p < 0:
                gp[:, j] = lp[:, j]
                gR[:, j] = lR[:, j]
            else:
                gp[:, j] = gp[:, p] + np.einsum("tik,tk->ti", gR[:, p], lp[:, j])
                gR[:, j] = gR[:, p] @ lR[:, j]
        gq = Rotation.from_matrix(gR.reshape(-1, 3, 3)).as_quat().reshape(T, J, 4)
        return gp, gq

    def rest_positions(self) -> np.ndarray:
        """(J, 3) global positions of the offsets with every rotation zero."""
        pos = np.zeros((self.n_joints, 3))
        for j, p in enumerate(self.parents):
            pos[j] = self.offsets[j] + (pos[p] if p >= 0 else 0.0)
        return pos

    def rest_height(self, up_axis: str = "Y") -> float:
        """Extent of the first frame along the up axis (file units), end sites included."""
        gp, gq = self.fk(slice(0, 1))
        pts = [gp[0]]
        R = Rotation.from_quat(gq[0])
        for j, off in self.end_sites.items():
            pts.append((gp[0, j] + R[j].apply(off))[None])
        pts = np.concatenate(pts)
        k = "XYZ".index(up_axis.lstrip("+-").upper())
        return float(pts[:, k].max() - pts[:, k].min())


def _tokens(text: str) -> list[str]:
    return re.findall(r"[{}]|[^\s{}]+", text)


def read_bvh(path: str | os.PathLike) -> BvhClip:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except IsADirectoryError:
        raise BvhError(path, "is a directory, not a BVH file") from None
    head, sep, motion = text.partition("MOTION")
    if not sep or "HIERARCHY" not in head:
        raise BvhError(path, "not a BVH file (no HIERARCHY and MOTION sections)")
    tok = _tokens(head.split("HIERARCHY", 1)[1])
    joints: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end_sites: dict[int, np.ndarray] = {}
    stack: list[int] = []
    pending: int | None = None  # joint waiting for its "{"
    in_end: list[bool] = []
    i = 0
    try:
        while i < len(tok):
            t = tok[i]
            if t in ("ROOT", "JOINT"):
                name = tok[i + 1]
                if t == "ROOT" and joints:
                    raise BvhError(path, "has more than one ROOT (only one skeleton per file is supported)")
                joints.append(name)
                parents.append(stack[-1] if stack else -1)
                offsets.append([0.0, 0.0, 0.0])
                channels.append(())
                pending = len(joints) - 1
                i += 2
            elif t == "End":
                i += 2  # "End Site"
                pending = -2
            elif t == "{":
                in_end.append(pending == -2)
                if pending is None:
                    raise BvhError(path, "unexpected '{' in the hierarchy")
                if pending >= 0:
                    stack.append(pending)
                pending = None
                i += 1
            elif t == "}":
                if not in_end:
                    raise BvhError(path, "unbalanced '}' in the hierarchy")
                if not in_end.pop():
                    stack.pop()
                i += 1
            elif t == "OFFSET":
                off = [float(x) for x in tok[i + 1:i + 4]]
                if in_end and in_end[-1]:
                    end_sites[stack[-1]] = np.array(off)
                else:
                    offsets[stack[-1]] = off
                i += 4
            elif t == "CHANNELS":
                n = int(tok[i + 1])
                ch = tuple(tok[i + 2:i + 2 + n])
                bad = [c for c in ch if c not in _CHANNELS]
                if bad or len(ch) != n:
                    raise BvhError(path, f"joint {joints[stack[-1]]!r} has unknown channels {bad or ch}")
                channels[stack[-1]] = ch
                i += 2 + n
            else:
                raise BvhError(path, f"unexpected word {t!r} in the hierarchy")
    except (IndexError, ValueError) as e:
        if isinstance(e, BvhError):
            raise
        raise BvhError(path, f"malformed hierarchy near word {i} ({e})") from None
    if not joints:
        raise BvhError(path, "has no joints")
    if in_end:
        raise BvhError(path, "the hierarchy is not closed ('{' without '}')")

    m = re.search(r"Frames:\s*(\d+)\s+Frame\s+Time:\s*([0-9.eE+-]+)", motion)
    if not m:
        raise BvhError(path, "MOTION lacks 'Frames:' and 'Frame Time:'")
    n_frames, frame_time = int(m.group(1)), float(m.group(2))
    if not frame_time > 0:
        raise BvhError(path, f"frame time {frame_time} is not positive")
    if n_frames > MAX_BVH_FRAMES:
        raise BvhError(path, f"claims {n_frames:,} frames: corrupt or absurd")
    n_ch = sum(len(c) for c in channels)
    try:
        values = np.array(motion[m.end():].split(), dtype=np.float64)
    except ValueError:
        raise BvhError(path, "the motion data holds something other than numbers") from None
    if n_ch == 0:
        data = np.zeros((n_frames, 0))
    else:
        if values.size < n_frames * n_ch:
            raise BvhError(path, f"declares {n_frames} frames of {n_ch} channels but holds {values.size / n_ch:.1f}")
        data = values[: n_frames * n_ch].reshape(n_frames, n_ch)

    J = len(joints)
    off = np.array(offsets, dtype=np.float64)
    local_pos = np.broadcast_to(off, (n_frames, J, 3)).copy()
    local_rot = np.zeros((n_frames, J, 4))
    local_rot[..., 3] = 1.0
    col = 0
    for j, ch in enumerate(channels):
        rot_axes = ""
        rot_cols = []
        for c in ch:
            if c.endswith("position"):
                local_pos[:, j, "XYZ".index(c[0])] = data[:, col]
            else:
                rot_axes += c[0]
                rot_cols.append(col)
            col += 1
        if rot_axes:
            local_rot[:, j] = Rotation.from_euler(rot_axes.upper(), data[:, rot_cols], degrees=True).as_quat()
    return BvhClip(
        joints=tuple(joints),
        parents=tuple(parents),
        offsets=off,
        channels=tuple(channels),
        local_pos=local_pos,
        local_rot=local_rot,
        frame_time=frame_time,
        end_sites=end_sites,
        source=str(path),
    )


def write_bvh(
    path: str | os.PathLike,
    joints: list[str] | tuple[str, ...],
    parents: list[int] | tuple[int, ...],
    offsets: np.ndarray,
    local_rot: np.ndarray,
    root_pos: np.ndarray,
    frame_time: float,
    *,
    order: str = "ZXY",
    end_sites: dict[int, np.ndarray] | None = None,
    positions: dict[int, np.ndarray] | None = None,
) -> None:
    """Write a BVH: position channels on the root, ``order`` rotation channels on every joint.

    ``local_rot`` (T, J, 4) x y z w; ``root_pos`` (T, 3); offsets (J, 3); units as given.
    ``positions`` gives further joints position channels: joint -> (T, 3) local translation.
    """
    positions = dict(positions or {})
    offsets = np.asarray(offsets, dtype=np.float64)
    local_rot = np.asarray(local_rot, dtype=np.float64)
    T, J = local_rot.shape[:2]
    kids: dict[int, list[int]] = {j: [] for j in range(J)}
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    end_sites = end_sites or {}
    lines = ["HIERARCHY"]
    rot_ch = " ".join(f"{a}rotation" for a in order)

    def emit(j: int, depth: int) -> None:
        pad = "  " * depth
        kw = "ROOT" if parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{kw} {joints[j]}")
        lines.append(f"{pad}{{")
        o = offsets[j]
        lines.append(f"{pad}  OFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        if parents[j] < 0 or j in positions:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {rot_ch}")
        else:
            lines.append(f"{pad}  CHANNELS 3 {rot_ch}")
        for c in kids[j]:
            emit(c, depth + 1)
        if not kids[j]:
            e = end_sites.get(j, np.zeros(3))
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    for root in [j for j in range(J) if parents[j] < 0]:
        emit(root, 0)
    # channels in depth-first order, as the hierarchy lists them
    dfs: list[int] = []

    def walk(j: int) -> None:
        dfs.append(j)
        for c in kids[j]:
            walk(c)

    for root in [j for j in range(J) if parents[j] < 0]:
        walk(root)
    euler = Rotation.from_quat(local_rot.reshape(-1, 4)).as_euler(order, degrees=True).reshape(T, J, 3)
    cols = []
    for j in dfs:
        if parents[j] < 0:
            cols.append(np.asarray(root_pos, dtype=np.float64).reshape(T, 3))
        elif j in positions:
            cols.append(np.asarray(positions[j], dtype=np.float64).reshape(T, 3))
        cols.append(euler[:, j])
    data = np.concatenate(cols, axis=1)
    lines += ["MOTION", f"Frames: {T}", f"Frame Time: {frame_time:.8f}"]
    body = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in data)
    Path(path).write_text("\n".join(lines) + "\n" + body + "\n", encoding="utf-8")


def write_skeleton_bvh(
    path: str | os.PathLike,
    skeleton,
    joint_pos: np.ndarray,
    joint_rot: np.ndarray,
    fps: float,
    *,
    units: str = "cm",
) -> None:
    """Write global joints of the 24-joint skeleton (``touche.skeleton``) as a BVH.

    ``joint_pos`` (T, J, 3) metres and ``joint_rot`` (T, J, 4) global x y z w, as a
    ``MocapClip`` holds them. Local rotations are ``R_parent^-1 R``; the root and ``hips`` carry
    position channels (the pelvis moves relative to the floor-level root), the other joints
    their rest offsets. Read back with the shipped mapping ``touche_skeleton`` (names one to one).
    """
    scale = {"m": 1.0, "cm": 100.0, "mm": 1000.0}[units]
    pos = np.asarray(joint_pos, dtype=np.float64)
    q = np.asarray(joint_rot, dtype=np.float64)
    T, J = q.shape[:2]
    R = Rotation.from_quat(q.reshape(-1, 4))
    Rm = R.as_matrix().reshape(T, J, 3, 3)
    local = np.empty((T, J, 4))
    parents = skeleton.parents
    for j, p in enumerate(parents):
        if p < 0:
            local[:, j] = q[:, j]
        else:
            local[:, j] = Rotation.from_matrix(np.swapaxes(Rm[:, p], 1, 2) @ Rm[:, j]).as_quat()
    hips = skeleton.index("hips")
    root = parents.index(-1)
    hips_local = np.einsum("tji,tj->ti", Rm[:, root], pos[:, hips] - pos[:, root])
    ends = {j: np.zeros(3) for j in range(J) if j not in parents}
    write_bvh(
        path, skeleton.joints, parents, skeleton.offsets * scale, local, pos[:, root] * scale, 1.0 / fps,
        end_sites=ends, positions={hips: hips_local * scale},
    )
