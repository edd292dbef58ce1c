"""Collision in the fight: blocks between the blades, hits of a blade on a body.

Everything is computed in character space, once per 90 Hz frame:

- **block**: the two blades (segments [tip, hilt]) come closer than the sum of their radii;
- **hit by the player**: the player's blade touches one of the character's capsules, one per
  bone (parent joint to child joint, radius by bone: ``BONE_RADII``);
- **hit by the character**: the character's blade touches one of the player's capsules, made
  from what is tracked: the head, the torso hanging below it, and both hands.

The paper names its basic collision as a weakness; here a *strike* is the unit:

- the player's strikes are *swings* of their blade, found from the tip's speed
  (:class:`SwingTracker`: on above ``swing_on_speed``, off after ``swing_off_s`` below
  ``swing_off_speed``, long enough that the wind-up, the strike and the recovery of one strike
  make one swing); the character's strikes are its attacks (the planner's, one id each);
- a strike resolves at most once: ``blocked`` (the blades met while the character was
  defending; for the character's attack: the player's blade met it), ``clashed`` (the player's
  strike met the blade of an attacking character) or ``hit`` (a body was touched), so a hit
  counts once per strike and a blade resting on a body is not a hit;
- a block stops a hit behind it: once blocked a strike cannot hit, and when the blades meet
  and the body is touched in the same frame the block wins;
- a strike that neither met the other blade nor hit but passed within ``reach_m`` of the body
  it was aimed at is ``unblocked`` (it reached the character and would have hit a little
  further in); otherwise ``missed``. When a strike ends, a ``strike`` event gives its outcome,
  and for the player's swings the class the recogniser gave on most of its frames, when on at
  least ``RECOGNISED_FRAMES`` (``recognised``; 0 for none: a parry or a guard change rather than
  a strike; the recogniser's per-frame class, not its begin/end events, which a fast strike can
  pass without).

Contact events carry the time, the frame, the contact point (in the world, by the ``to_world``
callable passed in) and the relative speed of the two touching points (m/s), from the previous
frame's positions of the same points on each segment.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from touche.runtime.kernels import HAVE_NUMBA, segment_capsules
from touche.runtime.settings import check_number, from_dict
from touche.skeleton import Skeleton

# capsule radius (m) of the bone ending at each joint; the root -> hips link is no bone
BONE_RADII = {
    "spine": 0.14, "spine1": 0.14, "spine2": 0.15, "neck": 0.06, "head": 0.09, "head_end": 0.11,
    "left_shoulder": 0.07, "left_arm": 0.06, "left_forearm": 0.05, "left_hand": 0.045,
    "right_shoulder": 0.07, "right_arm": 0.06, "right_forearm": 0.05, "right_hand": 0.045,
    "left_upleg": 0.09, "left_leg": 0.07, "left_foot": 0.06, "left_toe": 0.045,
    "right_upleg": 0.09, "right_leg": 0.07, "right_foot": 0.06, "right_toe": 0.045,
}
DEFAULT_BONE_RADIUS = 0.05
PLAYER_PARTS = ("head", "torso", "left_hand", "right_hand")
PART_POINTS = np.array([0, 0, 1, 2])  # the tracked point (head, left, right) each part hangs from
RECOGNISED_FRAMES = 5  # frames of one class during a swing that make it a recognised strike


@dataclass(frozen=True)
class CollisionConfig:
    player_blade_radius: float = 0.02
    character_blade_radius: float = 0.02
    head_radius: float = 0.12
    torso_radius: float = 0.16
    torso_top_m: float = 0.25  # below the head
    torso_bottom_m: float = 0.85
    hand_radius: float = 0.05
    swing_on_speed: float = 2.5  # m/s of the player's tip: a swing starts
    swing_off_speed: float = 1.0  # ... and ends after swing_off_s below this
    swing_off_s: float = 0.35  # long enough that wind-up, strike and recovery make one swing
    reach_m: float = 0.1
    grip_m: float = 0.2  # the swords' grips behind the hilt, held by the hands: blades meet along tip .. pommel

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_number(f"collision {f.name}", getattr(self, f.name), 0.0, 10.0))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CollisionConfig:
        return from_dict(cls, d, "collision setting")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class SwingTracker:
    """Swings of a blade tip from its speed, with hysteresis."""

    def __init__(self, on_speed: float, off_speed: float, off_frames: int) -> None:
        self.on, self.off, self.off_frames = on_speed, off_speed, max(1, int(off_frames))
        self.active = False
        self.count = 0  # swings so far; the active one's id is count - 1
        self._slow = 0

    def update(self, speed: float) -> tuple[bool, bool]:
        """(started, ended) this frame."""
        if not self.active:
            if speed >= self.on:
                self.active, self._slow = True, 0
                self.count += 1
                return True, False
            return False, False
        self._slow = self._slow + 1 if speed < self.off else 0
        if self._slow >= self.off_frames:
            self.active = False
            return False, True
        return False, False


@dataclass
class Strike:
    attacker: str  # "player" or "character"
    id: int
    t_start: float
    outcome: str | None = None  # "blocked", "clashed" or "hit" once resolved
    clearance: float = np.inf  # the closest the blade came to the body it was aimed at (m)
    recognised: int = 0  # the player's: the class the recogniser saw during the swing (0: none)
    seen: dict = field(default_factory=dict)  # frames of each class seen during the swing

    def event(self, t: float, frame: int, reach_m: float) -> dict[str, Any]:
        outcome = self.outcome or ("unblocked" if self.clearance < reach_m else "missed")
        out = {"type": "strike", "t": t, "frame": frame, "attacker": self.attacker, "strike": self.id,
               "t_start": self.t_start, "outcome": outcome, "clearance_m": round(float(self.clearance), 4)}
        if self.attacker == "player":
            out["recognised"] = self.recognised
        return out


class CollisionDetector:
    """Blocks and hits between the character (bones, blade) and the player (capsules, blade)."""

    compiled: bool = HAVE_NUMBA  # the capsule queries through the compiled loop

    def __init__(self, skeleton: Skeleton, config: CollisionConfig | None = None, hz: float = 90.0) -> None:
        self.config = c = config or CollisionConfig()
        self.hz = float(hz)
        bones = [(p, ch) for p, ch in skeleton.bones() if p != 0]  # not root -> hips
        self._parents = np.array([p for p, _ in bones])
        self._children = np.array([ch for _, ch in bones])
        self.bone_names = [skeleton.joints[ch] for _, ch in bones]
        self._bone_r = np.array([BONE_RADII.get(n, DEFAULT_BONE_RADIUS) for n in self.bone_names]) + c.player_blade_radius
        self._player_r = np.array([c.head_radius, c.torso_radius, c.hand_radius, c.hand_radius]) + c.character_blade_radius
        self._contact = np.array([c.player_blade_radius + c.character_blade_radius])
        # the player's capsules from the tracked points (head, head, left, right): a short one for
        # the head, the torso hanging below it, a ball at each hand
        self._part_a = np.array([[0, 0, 0], [0, -c.torso_top_m, 0], [0, 0, 0], [0, 0, 0]], np.float64)
        self._part_b = np.array([[0, -0.10, 0], [0, -c.torso_bottom_m, 0], [0, 0, 0], [0, 0, 0]], np.float64)
        self._swings = SwingTracker(c.swing_on_speed, c.swing_off_speed, round(c.swing_off_s * self.hz))
        self._prev: tuple[np.ndarray, ...] | None = None
        self._touching = False
        self.player_strike: Strike | None = None
        self.character_strike: Strike | None = None

    def player_capsules(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(4, 3) axis ends a, b of the player's capsules (head, torso, hands) from the tracked
        points (3, 3) head, left hand, right hand, in character space."""
        base = points[PART_POINTS]
        return base + self._part_a, base + self._part_b

    def step(
        self,
        t: float,
        frame: int,
        joint_pos: np.ndarray,
        sword: np.ndarray,
        player_blade: np.ndarray,
        player_parts: tuple[np.ndarray, np.ndarray],
        attack_id: int | None,
        to_world: Callable[[np.ndarray], np.ndarray],
    ) -> tuple[list[dict[str, Any]], bool]:
        """One frame (character space): the contact and strike events, and whether the player hit
        the character. ``attack_id`` is the character's current attack (None when not attacking)."""
        events: list[dict[str, Any]] = []
        bone_a, bone_b = joint_pos[self._parents], joint_pos[self._children]
        pa, pb = player_parts
        prev = self._prev
        self._prev = (player_blade, sword, bone_a, bone_b, pa, pb)
        self._track_strikes(t, frame, player_blade, prev, attack_id, events)
        # blades: a block (the character's sword as a capsule of both radii; both swords tip to pommel)
        ps_, cs_ = self._with_grip(player_blade), self._with_grip(sword)
        _, clear, u, s = segment_capsules(ps_[0], ps_[1], cs_[:1], cs_[1:], self._contact, compiled=self.compiled)
        touching = clear < 0
        if touching and not self._touching:
            events.append(self._block(t, frame, ps_, cs_, s, u, prev, to_world))
        self._touching = touching
        # bodies: hits, unless a block stopped them
        hit = False
        if self.player_strike is not None:
            hit = self._body(t, frame, self.player_strike, player_blade, bone_a, bone_b, self._bone_r, self.bone_names,
                             prev and (prev[0], prev[2], prev[3]), touching, to_world, events)
        if self.character_strike is not None:
            self._body(t, frame, self.character_strike, sword, pa, pb, self._player_r, PLAYER_PARTS,
                       prev and (prev[1], prev[4], prev[5]), touching, to_world, events)
        return events, hit

    def _with_grip(self, blade: np.ndarray) -> np.ndarray:
        """(2, 3) [tip, pommel]: the blade [tip, hilt] continued by the grip."""
        (tx, ty, tz), (hx, hy, hz) = blade.tolist()
        dx, dy, dz = hx - tx, hy - ty, hz - tz
        n = math.sqrt(dx * dx + dy * dy + dz * dz)
        g = self.config.grip_m / n if n > 1e-9 else 0.0
        return np.array([[tx, ty, tz], [hx + dx * g, hy + dy * g, hz + dz * g]])

    def _body(self, t, frame, strike, blade, a, b, radius, names, prev, touching, to_world, events) -> bool:
        """The striking blade against the capsules (a, b, radius) of the body it is aimed at."""
        i, clear, s, u = segment_capsules(blade[0], blade[1], a, b, radius, compiled=self.compiled)
        strike.clearance = min(strike.clearance, clear)
        if clear >= 0 or strike.outcome is not None or touching:
            return False
        strike.outcome = "hit"
        p_blade, p_body = _lerp(blade[0], blade[1], s), _lerp(a[i], b[i], u)
        speed = 0.0
        if prev:
            blade0, a0, b0 = prev
            v = (p_blade - _lerp(blade0[0], blade0[1], s)) - (p_body - _lerp(a0[i], b0[i], u))
            speed = float(np.linalg.norm(v)) * self.hz
        events.append({"type": "hit", "t": t, "frame": frame, "attacker": strike.attacker, "target": names[i],
                       "strike": strike.id, "point": _round(to_world(p_blade)), "relative_speed": round(speed, 3)})
        return True

    def _track_strikes(self, t, frame, player_blade, prev, attack_id, events) -> None:
        if prev is None:
            speed = 0.0
        else:
            (x, y, z), (px, py, pz) = player_blade[0].tolist(), prev[0][0].tolist()
            speed = math.sqrt((x - px) ** 2 + (y - py) ** 2 + (z - pz) ** 2) * self.hz
        started, ended = self._swings.update(speed)
        if ended and self.player_strike is not None:
            events.append(self.player_strike.event(t, frame, self.config.reach_m))
            self.player_strike = None
        if started:
            self.player_strike = Strike("player", self._swings.count - 1, t)
        cs = self.character_strike
        if cs is not None and cs.id != attack_id:
            events.append(cs.event(t, frame, self.config.reach_m))
            self.character_strike = None
        if attack_id is not None and self.character_strike is None:
            self.character_strike = Strike("character", int(attack_id), t)

    def _block(self, t, frame, player_blade, sword, s, u, prev, to_world) -> dict[str, Any]:
        """The blades met (at ``s`` along the character's blade, ``u`` along the player's). A
        player's strike is *blocked* when the character is defending and *clashed* when it is
        attacking; the character's attack is blocked (parried) either way."""
        ps, cs = self.player_strike, self.character_strike
        attackers = []
        if ps is not None and ps.outcome is None:
            ps.outcome = "clashed" if cs is not None else "blocked"
            attackers.append("player")
        if cs is not None and cs.outcome is None:
            cs.outcome = "blocked"
            attackers.append("character")
        c1, c2 = _lerp(sword[0], sword[1], s), _lerp(player_blade[0], player_blade[1], u)
        speed = 0.0
        if prev is not None:
            (p0, p1), (c0, c1_) = self._with_grip(prev[0]), self._with_grip(prev[1])
            v_c = c1 - _lerp(c0, c1_, s)
            v_p = c2 - _lerp(p0, p1, u)
            speed = float(np.linalg.norm(v_p - v_c)) * self.hz
        ev = {"type": "block" if len(attackers) == 1 else "clash", "t": t, "frame": frame,
              "point": _round(to_world(0.5 * (c1 + c2))), "relative_speed": round(speed, 3)}
        if len(attackers) == 1:
            ev["attacker"] = attackers[0]
            ev["strike"] = (ps if attackers[0] == "player" else cs).id
        return ev

    def recognised(self, label: int) -> None:
        """The recogniser's class of this frame (0: none), during the player's current swing: the
        swing is *recognised* as the class seen on the most frames, once seen on ``RECOGNISED_FRAMES``."""
        ps = self.player_strike
        if ps is not None and label:
            ps.seen[label] = ps.seen.get(label, 0) + 1
            best = max(ps.seen, key=ps.seen.get)
            if ps.seen[best] >= RECOGNISED_FRAMES:
                ps.recognised = best

    def finish(self, t: float, frame: int) -> list[dict[str, Any]]:
        """The outcome events of the strikes still in progress (at the end of a fight)."""
        out = [s.event(t, frame, self.config.reach_m) for s in (self.player_strike, self.character_strike) if s is not None]
        self.player_strike = self.character_strike = None
        return out

    def moved(self) -> None:
        """Character space moved (the placement was re-based): forget the previous frame, whose
        positions would give a false speed."""
        self._prev = None


def _lerp(a, b, w: float) -> np.ndarray:
    a = np.asarray(a, np.float64)
    return a + w * (np.asarray(b, np.float64) - a)


def _round(p: np.ndarray) -> list[float]:
    return [round(float(x), 4) for x in p]
