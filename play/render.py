"""Drawing a recorded fight without a display: a pinhole camera and opencv lines and circles.

No Qt, no OpenGL: frames are numpy images (H, W, 3) in BGR drawn with ``cv2``, so a server
or CI makes the same pictures as a desktop. Two cameras (:func:`camera_for`):

- ``player``: the player's eye (the head pose: looking along its -Z, its +Y up), 90°
  horizontal field of view, as the paper's questionnaire videos;
- ``side``: fixed, 3.8 m to the player's right of the midpoint between player and character,
  at 1.4 m, looking at the midpoint: both fighters in profile.

What is drawn: a floor grid; the character's bones (thicker when nearer, coloured by the
planner's state) and head; both blades (the character's silver, the player's gold); the
player's hands (and in the side view the head and torso); a flash at each contact for 0.25 s
(green block, yellow clash, red hit); a HUD with the time, the state and motion, the
recognised class with a progress bar, and the last events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from play.hud import CONTACT_RGB, HUD_TYPES, STATE_RGB, describe_event
from play.replay import player_blades
from touche.data.fight import STATES, FightRecording
from touche.data.schema import CLASSES
from touche.runtime.placement import CharacterFrame

VIEWS = ("player", "side")
NEAR = 0.05  # m: segments are clipped at this depth in front of the camera
FLASH_S = 0.25
STATE_COLOURS = {k: rgb[::-1] for k, rgb in STATE_RGB.items()}  # BGR, as opencv draws
FLASH_COLOURS = {k: rgb[::-1] for k, rgb in CONTACT_RGB.items()}
CHAR_BLADE, PLAYER_BLADE = (235, 235, 235), (60, 200, 255)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: ``eye`` (3,), ``rot`` (3, 3) columns = camera right, up, back."""

    eye: np.ndarray
    rot: np.ndarray
    width: int
    height: int
    fov_deg: float = 90.0

    @property
    def focal(self) -> float:
        return 0.5 * self.width / math.tan(math.radians(self.fov_deg) / 2)

    def to_camera(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) points in camera space (x right, y up, z towards the viewer)."""
        return (np.asarray(p, np.float64) - self.eye) @ self.rot

    def project(self, c: np.ndarray) -> np.ndarray:
        """(..., 2) pixel coordinates of camera-space points in front of the camera (z < 0)."""
        d = -c[..., 2]
        f = self.focal
        return np.stack([0.5 * self.width + f * c[..., 0] / d, 0.5 * self.height - f * c[..., 1] / d], axis=-1)


def look_at(eye, target, width: int, height: int, fov_deg: float = 60.0) -> Camera:
    eye, target = np.asarray(eye, np.float64), np.asarray(target, np.float64)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    return Camera(eye, np.stack([right, np.cross(back, right), back], axis=1), width, height, fov_deg)


def camera_for(view: str, rec: FightRecording, i: int, width: int, height: int) -> Camera:
    """The camera of ``view`` for frame ``i`` of ``rec``."""
    head = rec["player/head"][i].astype(np.float64)
    if view == "player":
        return Camera(head[:3], Rotation.from_quat(head[3:]).as_matrix(), width, height, 90.0)
    if view != "side":
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")
    root = CharacterFrame.from_pose(rec["character/placement"][-1]).origin
    mid = 0.5 * (rec["player/head"][:, :3].mean(axis=0) + root)
    mid[1] = 1.0
    along = root - rec["player/head"][:, :3].mean(axis=0)
    along[1] = 0.0
    side = np.cross(along / max(np.linalg.norm(along), 1e-9), [0.0, 1.0, 0.0])  # the player's right
    return look_at(mid + 3.8 * side + np.array([0.0, 0.4, 0.0]), mid, width, height, 55.0)


class FrameDrawer:
    """Draws frame ``i`` of a recording from a camera (see the module docstring)."""

    def __init__(self, rec: FightRecording, width: int = 960, height: int = 540) -> None:
        self.rec, self.width, self.height = rec, width, height
        bones = [(p, c) for p, c in rec.skeleton.bones() if p != 0]  # not the floor root -> hips
        self._bones = np.array(bones)
        self._head = rec.skeleton.index("head") if "head" in rec.skeleton.joints else None
        self._t = rec["player/t"]
        self._events = sorted(rec.events, key=lambda e: float(e.get("t", 0.0)))
        self._event_t = np.array([float(e.get("t", 0.0)) for e in self._events])
        self._blades = player_blades(rec)

    def draw(self, i: int, cam: Camera, view: str) -> np.ndarray:
        img = np.full((self.height, self.width, 3), 38, np.uint8)
        rec = self.rec
        self._grid(img, cam)
        frame = CharacterFrame.from_pose(rec["character/placement"][i])
        joints = frame.to_world(rec["character/joint_pos"][i])
        sword = frame.to_world(rec["character/sword"][i])
        state = STATES[int(rec["character/state"][i])]
        segs = [(joints[a], joints[b], STATE_COLOURS[state], 0.035) for a, b in self._bones]
        segs.append((sword[0], sword[1], CHAR_BLADE, 0.025))
        blade = self._blades[i]
        segs.append((blade[0], blade[1], PLAYER_BLADE, 0.025))
        head, left, right = (rec[f"player/{d}"][i, :3].astype(np.float64) for d in ("head", "left", "right"))
        if view != "player":
            segs.append((head - [0, 0.25, 0], head - [0, 0.85, 0], (120, 200, 120), 0.15))
        self._segments(img, cam, segs)
        if self._head is not None:
            self._ball(img, cam, 0.5 * (joints[self._head] + joints[min(self._head + 1, len(joints) - 1)]), 0.11, STATE_COLOURS[state])
        for hand in (left, right):
            self._ball(img, cam, hand, 0.045, (120, 200, 120))
        if view != "player":
            self._ball(img, cam, head, 0.12, (120, 200, 120))
        self._flashes(img, cam, float(self._t[i]))
        self._hud(img, i, state)
        return img

    # --- pieces --------------------------------------------------------------------------
    def _grid(self, img, cam: Camera) -> None:
        c = CharacterFrame.from_pose(self.rec["character/placement"][-1]).origin
        mid = 0.5 * (c + self.rec["player/head"][0, :3])
        lines = []
        for k in np.arange(-4.0, 4.01, 0.5):
            lines.append(((mid[0] + k, 0.0, mid[2] - 4), (mid[0] + k, 0.0, mid[2] + 4)))
            lines.append(((mid[0] - 4, 0.0, mid[2] + k), (mid[0] + 4, 0.0, mid[2] + k)))
        for a, b in lines:
            seg = self._clip(cam, np.array(a), np.array(b))
            if seg is not None:
                cv2.line(img, seg[0], seg[1], (70, 70, 70), 1, cv2.LINE_AA)

    def _clip(self, cam: Camera, a: np.ndarray, b: np.ndarray):
        """Pixel end points of the part of segment ab in front of the camera, or None."""
        ca, cb = cam.to_camera(a), cam.to_camera(b)
        za, zb = -ca[2], -cb[2]
        if za < NEAR and zb < NEAR:
            return None
        if za < NEAR:
            ca = ca + (cb - ca) * (NEAR - za) / (zb - za)
        elif zb < NEAR:
            cb = cb + (ca - cb) * (NEAR - zb) / (za - zb)
        pa, pb = cam.project(ca), cam.project(cb)
        if not (np.all(np.isfinite(pa)) and np.all(np.isfinite(pb))):
            return None
        lim = 1e5
        return tuple(int(v) for v in np.clip(pa, -lim, lim)), tuple(int(v) for v in np.clip(pb, -lim, lim))

    def _segments(self, img, cam: Camera, segs) -> None:
        """Thick lines far to near (a painter's algorithm), width from their radius and depth."""
        depth = [float(-cam.to_camera(0.5 * (np.asarray(a) + np.asarray(b)))[2]) for a, b, _, _ in segs]
        for k in np.argsort(depth)[::-1]:
            a, b, colour, radius = segs[k]
            seg = self._clip(cam, np.asarray(a, np.float64), np.asarray(b, np.float64))
            if seg is None:
                continue
            px = int(np.clip(2 * radius * cam.focal / max(depth[k], NEAR), 1, 40))
            cv2.line(img, seg[0], seg[1], colour, px, cv2.LINE_AA)

    def _ball(self, img, cam: Camera, p: np.ndarray, radius: float, colour) -> None:
        c = cam.to_camera(p)
        if -c[2] < NEAR:
            return
        u, v = cam.project(c)
        r = int(np.clip(radius * cam.focal / -c[2], 1, 200))
        if abs(u) < 1e5 and abs(v) < 1e5:
            cv2.circle(img, (int(u), int(v)), r, colour, -1, cv2.LINE_AA)

    def _flashes(self, img, cam: Camera, t: float) -> None:
        lo, hi = np.searchsorted(self._event_t, [t - FLASH_S, t + 1e-9])
        for e in self._events[lo:hi]:
            colour = FLASH_COLOURS.get(e.get("type"))
            if colour is None or "point" not in e:
                continue
            age = (t - float(e["t"])) / FLASH_S
            self._ball(img, cam, np.asarray(e["point"], np.float64), 0.04 + 0.12 * age, colour)

    def _hud(self, img, i: int, state: str) -> None:
        rec = self.rec
        t = float(self._t[i])
        label, progress = int(rec["recognition/label"][i]), float(rec["recognition/progress"][i])
        put = lambda text, y, colour=(235, 235, 235): cv2.putText(  # noqa: E731
            img, text, (14, y), cv2.FONT_HERSHEY_SIMPLEX, 0.55, colour, 1, cv2.LINE_AA)
        put(f"t {t:6.2f} s   {state.upper()}", 26, STATE_COLOURS[state])
        put(f"player: {CLASSES[label]}", 52)
        x0, y0, w = 14, 62, 200
        cv2.rectangle(img, (x0, y0), (x0 + w, y0 + 10), (90, 90, 90), 1)
        cv2.rectangle(img, (x0, y0), (x0 + int(w * min(max(progress, 0.0), 1.0)), y0 + 10), (235, 235, 235), -1)
        hi = int(np.searchsorted(self._event_t, t + 1e-9))
        shown = [e for e in self._events[:hi] if e.get("type") in HUD_TYPES][-4:]
        for k, e in enumerate(shown):
            put(f"{float(e['t']):6.2f} {describe_event(e)}", 100 + 22 * k, (200, 200, 200))

