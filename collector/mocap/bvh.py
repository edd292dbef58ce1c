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
from touche.data.limits import hint, limit
from touche.data.names import printable
from touche.data.schema import FPS_RANGE

_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
MAX_POSITION = 1e7  # file units (10 km in mm): offsets and position channels
MAX_ANGLE_DEG = 1e6  # unwrapped angles may exceed 360, never by this much


class BvhError(ToucheError):
    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path, self.problem = str(path), problem
        super().__init__(f"{printable(path)}: {problem}")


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


@dataclass
class _Hierarchy:
    joints: list[str] = field(default_factory=list)
    parents: list[int] = field(default_factory=list)
    offsets: list[list[float]] = field(default_factory=list)
    channels: list[tuple[str, ...]] = field(default_factory=list)
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)


def read_bvh(path: str | os.PathLike) -> BvhClip:
    """A BVH file's skeleton and motion; :class:`BvhError` (one line) for anything else.

    Every number must be finite and plausible (offsets and positions within ±1e7 file units,
    angles within ±1e6 degrees, a rate of 1..10000 Hz), and every size is checked against the
    values the file really holds and the limits of :mod:`touche.data.limits` before arrays
    are made (``max_motion_file_bytes``, ``max_bvh_joint_frames``).
    """
    path = Path(path)
    text = _read_text(path)
    head, sep, motion = text.partition("MOTION")
    if not sep or "HIERARCHY" not in head:
        raise BvhError(path, "not a BVH file (no HIERARCHY and MOTION sections)")
    h = _parse_hierarchy(path, _tokens(head.split("HIERARCHY", 1)[1]))
    frame_time, data = _parse_motion(path, motion, sum(len(c) for c in h.channels), len(h.joints))
    local_pos, local_rot = _local_motion(path, h, data)
    return BvhClip(
        joints=tuple(h.joints),
        parents=tuple(h.parents),
        offsets=np.array(h.offsets, dtype=np.float64),
        channels=tuple(h.channels),
        local_pos=local_pos,
        local_rot=local_rot,
        frame_time=frame_time,
        end_sites=h.end_sites,
        source=str(path),
    )


def _read_text(path: Path) -> str:
    if path.is_dir():
        raise BvhError(path, "is a directory, not a BVH file")
    size = path.stat().st_size
    if size > limit("max_motion_file_bytes"):
        raise BvhError(path, f"is {size:,} bytes ({hint('max_motion_file_bytes')})")
    return path.read_text(encoding="utf-8", errors="replace")


def _number(path: Path, word: str, bound: float, what: str) -> float:
    try:
        value = float(word)
    except ValueError:
        raise BvhError(path, f"{what} {printable(word)[:40]!r} is not a number") from None
    if not (np.isfinite(value) and abs(value) <= bound):
        raise BvhError(path, f"{what} {printable(word)[:40]!r} is not a finite number within ±{bound:g}")
    return value


class _HierarchyParser:
    """The HIERARCHY section's words, read statement by statement into a :class:`_Hierarchy`.

    ``stack`` holds the open joints, ``in_end`` one entry per open ``{`` (True for an End
    Site) and ``pending`` the joint whose ``{`` comes next (-2: an End Site). Each statement's
    method checks it is in place and returns how many words it took.
    """

    def __init__(self, path: Path, tok: list[str]) -> None:
        self.path, self.tok = path, tok
        self.h = _Hierarchy()
        self.stack: list[int] = []
        self.pending: int | None = None
        self.in_end: list[bool] = []

    def parse(self) -> _Hierarchy:
        path, h = self.path, self.h
        statements = {"ROOT": self._joint, "JOINT": self._joint, "End": self._end_site, "{": self._open,
                      "}": self._close, "OFFSET": self._offset, "CHANNELS": self._channel_list}
        i = 0
        try:
            while i < len(self.tok):
                t = self.tok[i]
                if t not in statements:
                    raise BvhError(path, f"unexpected word {printable(t)[:40]!r} in the hierarchy")
                i += statements[t](t, i)
        except IndexError:
            raise BvhError(path, f"the hierarchy ends in the middle of a statement (word {i})") from None
        if not h.joints:
            raise BvhError(path, "has no joints")
        if self.in_end or self.pending is not None:
            raise BvhError(path, "the hierarchy is not closed ('{' without '}')")
        return h

    def _joint(self, t: str, i: int) -> int:
        h = self.h
        if self.pending is not None:
            raise BvhError(self.path, f"expected '{{' before {t!r} in the hierarchy")
        if (t == "ROOT") != (not h.joints) or (t == "JOINT" and not self.stack):
            raise BvhError(self.path, "one ROOT first, every JOINT inside a joint (only one skeleton per file)")
        name = self.tok[i + 1]
        if name in h.joints:
            raise BvhError(self.path, f"names the joint {printable(name)!r} twice")
        h.joints.append(name)
        h.parents.append(self.stack[-1] if self.stack else -1)
        h.offsets.append([0.0, 0.0, 0.0])
        h.channels.append(())
        self.pending = len(h.joints) - 1
        return 2

    def _end_site(self, t: str, i: int) -> int:
        if self.pending is not None:
            raise BvhError(self.path, f"expected '{{' before {t!r} in the hierarchy")
        if not self.stack or (self.in_end and self.in_end[-1]):
            raise BvhError(self.path, "an End Site outside a joint")
        self.pending = -2
        return 2  # "End Site"

    def _open(self, t: str, i: int) -> int:
        if self.pending is None:
            raise BvhError(self.path, "unexpected '{' in the hierarchy")
        self.in_end.append(self.pending == -2)
        if self.pending >= 0:
            self.stack.append(self.pending)
        self.pending = None
        return 1

    def _close(self, t: str, i: int) -> int:
        if not self.in_end or self.pending is not None:
            raise BvhError(self.path, "unbalanced '}' in the hierarchy")
        if not self.in_end.pop():
            self.stack.pop()
        return 1

    def _offset(self, t: str, i: int) -> int:
        off = [_number(self.path, x, MAX_POSITION, "offset") for x in self.tok[i + 1:i + 4]]
        if len(off) != 3 or not self.stack or self.pending is not None:
            raise BvhError(self.path, f"an OFFSET out of place near word {i}")
        if self.in_end[-1]:
            self.h.end_sites[self.stack[-1]] = np.array(off)
        else:
            self.h.offsets[self.stack[-1]] = off
        return 4

    def _channel_list(self, t: str, i: int) -> int:
        if not self.stack or self.pending is not None or self.in_end[-1]:
            raise BvhError(self.path, f"CHANNELS out of place near word {i}")
        j = self.stack[-1]
        self.h.channels[j] = _channels(self.path, self.tok, i, self.h.joints[j])
        return 2 + len(self.h.channels[j])


def _parse_hierarchy(path: Path, tok: list[str]) -> _Hierarchy:
    return _HierarchyParser(path, tok).parse()


def _channels(path: Path, tok: list[str], i: int, joint: str) -> tuple[str, ...]:
    """The channel names after ``CHANNELS n`` at word ``i``: 0..6 known names, none twice."""
    count = tok[i + 1]
    if not count.isdigit() or int(count) > len(_CHANNELS):
        raise BvhError(path, f"joint {printable(joint)!r} declares {printable(count)[:20]!r} channels (0..6 expected)")
    ch = tuple(tok[i + 2:i + 2 + int(count)])
    if len(ch) != int(count) or any(c not in _CHANNELS for c in ch) or len(set(ch)) != len(ch):
        raise BvhError(path, f"joint {printable(joint)!r} has unknown or repeated channels {printable(' '.join(ch))[:80]!r}")
    return ch


def _parse_motion(path: Path, motion: str, n_ch: int, n_joints: int) -> tuple[float, np.ndarray]:
    """(frame time, (frames, channels) values) of the MOTION section, sizes checked first."""
    m = re.search(r"Frames:\s*(\d{1,12})\s+Frame\s+Time:\s*(\S+)", motion)
    if not m:
        raise BvhError(path, "MOTION lacks 'Frames:' and 'Frame Time:'")
    n_frames = int(m.group(1))
    frame_time = _number(path, m.group(2), 1.0 / FPS_RANGE[0], "frame time")
    if not 1.0 / FPS_RANGE[1] <= frame_time <= 1.0 / FPS_RANGE[0]:
        raise BvhError(path, f"frame time {frame_time:g} s is not a rate of {FPS_RANGE[0]:g}..{FPS_RANGE[1]:g} Hz")
    if n_frames == 0 or n_ch == 0:
        raise BvhError(path, f"holds no motion ({n_frames} frames of {n_ch} channels)")
    body = motion[m.end():]
    # every value takes two characters at least ("0 "): the frames the text can hold
    if n_frames * n_ch > (len(body) + 1) // 2:
        raise BvhError(path, f"declares {n_frames:,} frames of {n_ch} channels but holds far fewer values")
    if n_frames * n_joints > limit("max_bvh_joint_frames"):
        raise BvhError(path, f"{n_frames:,} frames of {n_joints} joints ({hint('max_bvh_joint_frames')})")
    data = _values(path, body, n_frames * n_ch).reshape(n_frames, n_ch)
    bad = ~np.isfinite(data)
    if np.any(bad):
        frame, col = (int(x[0]) for x in np.nonzero(bad))
        raise BvhError(path, f"the motion data holds NaN or infinite values (frame {frame + 1}, channel {col + 1})")
    return frame_time, data


def _values(path: Path, body: str, count: int) -> np.ndarray:
    """The first ``count`` numbers of ``body``, parsed in blocks (no list of every word)."""
    out = np.empty(count, dtype=np.float64)
    got, pos, block = 0, 0, 1 << 20
    while got < count and pos < len(body):
        end = min(len(body), pos + block)
        while end < len(body) and not body[end].isspace():
            end += 1  # never cut a number in two
        words = body[pos:end].split()[: count - got]
        try:
            out[got:got + len(words)] = np.array(words, dtype=np.float64)
        except ValueError:
            raise BvhError(path, "the motion data holds something other than numbers") from None
        got, pos = got + len(words), end
    if got < count:
        raise BvhError(path, f"declares {count:,} motion values but holds {got:,}")
    return out


def _local_motion(path: Path, h: _Hierarchy, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(local_pos (T, J, 3), local_rot (T, J, 4)) from the channel values."""
    n_frames, J = data.shape[0], len(h.joints)
    local_pos = np.broadcast_to(np.array(h.offsets, dtype=np.float64), (n_frames, J, 3)).copy()
    local_rot = np.zeros((n_frames, J, 4))
    local_rot[..., 3] = 1.0
    col = 0
    for j, ch in enumerate(h.channels):
        rot_axes, rot_cols = "", []
        for c in ch:
            if c.endswith("position"):
                local_pos[:, j, "XYZ".index(c[0])] = data[:, col]
                bound, what = MAX_POSITION, "position"
            else:
                rot_axes += c[0]
                rot_cols.append(col)
                bound, what = MAX_ANGLE_DEG, "angle"
            if np.any(np.abs(data[:, col]) > bound):
                raise BvhError(path, f"joint {printable(h.joints[j])!r} has a {what} beyond ±{bound:g} (channel {c})")
            col += 1
        if rot_axes:
            local_rot[:, j] = Rotation.from_euler(rot_axes.upper(), data[:, rot_cols], degrees=True).as_quat()
    return local_pos, local_rot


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
