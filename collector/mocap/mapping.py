"""Skeleton mapping: markers or BVH joints -> the 24 joints and both blades, in character space.

The mapping file format is described in ``docs/mocap-import.md``. Glossary: ``p`` positions
(T, ..., 3) in metres, Y up; ``R`` rotation matrices (T, 3, 3) whose columns are the joint's
axes in the world; ``Q`` quaternions (x, y, z, w). In the rest pose of ``touche.skeleton`` every
joint rotation is the identity, the character faces +Z and its left is +X.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from touche import ToucheError
from touche.skeleton import JOINTS, PARENTS, REFERENCE_HEIGHT_M, Skeleton, default_skeleton

FORMAT = "touche-mapping"
VERSION = 1
MAPPINGS_DIR = Path(__file__).resolve().parent / "mappings"
BVH_UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001, "dm": 0.1, "in": 0.0254}
_AXES = "xyz"
_HIPS_REST_HEIGHT = 0.98  # hips above the floor in the 1.75 m rest skeleton
MAX_MISSING_SHARE = 0.5


class MappingError(ToucheError):
    """A mapping file, or data that does not fit it: the file and the problem named."""

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)


# --- the parsed mapping --------------------------------------------------------------------
@dataclass(frozen=True)
class Axis:
    axis: str  # "x", "y" or "z"
    src: tuple[str, ...]
    dst: tuple[str, ...]


@dataclass(frozen=True)
class JointSpec:
    name: str
    names: tuple[str, ...] = ()  # markers (centroid) or one BVH joint
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axes: tuple[Axis, ...] = ()
    derive: str = ""  # "", "rest" or "between"
    between: tuple[str, str] = ("", "")
    t: float = 0.5


@dataclass(frozen=True)
class BladeSpec:
    tip: tuple[str, ...] = ()
    hilt: tuple[str, ...] = ()
    tip_along: float = 0.0
    hilt_along: float = 0.0
    from_joint: str = ""
    blade_m: float = 1.0
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)
    hilt_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    aim: tuple[str, ...] = ()  # two joints: the blade runs from the first towards the second
    aim_max_m: float = 0.3  # ... while they are at most this far apart, else ``direction``

    @property
    def from_hand(self) -> bool:
        return bool(self.from_joint)


@dataclass(frozen=True)
class Mapping:
    source: str  # "markers" or "bvh"
    joints: dict[str, JointSpec]
    sword: BladeSpec | None
    opponent_sword: BladeSpec | None
    name: str = ""
    up_axis: str = "Z"
    forward_axis: str = "Z"
    units: str = ""  # "" = from the file
    scale: float | None = None  # BVH: explicit metres per unit
    subject: str = ""
    feet: tuple[str, str] = ("left_foot", "right_foot")
    floor: float | str = 0.0
    height_m: float | None = None
    rotations: str = "positions"  # BVH: "source" (the file's rotations, rest poses aligned) or "positions"
    path: str = ""
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    def source_names(self) -> list[str]:
        """Every marker (or BVH joint) the mapping reads."""
        out: list[str] = []
        for spec in self.joints.values():
            out += list(spec.names)
            for ax in spec.axes:
                out += list(ax.src) + list(ax.dst)
        for blade in (self.sword, self.opponent_sword):
            if blade is not None and not blade.from_hand:
                out += list(blade.tip) + list(blade.hilt)
        return list(dict.fromkeys(out))


# --- loading -------------------------------------------------------------------------------
def builtin_mappings() -> list[str]:
    return sorted(p.stem for p in MAPPINGS_DIR.glob("*.json"))


def load_mapping(path: str | os.PathLike) -> Mapping:
    """Read a mapping file (or a shipped one by name: ``bandai_namco``, ``cmu``, ...)."""
    p = Path(path)
    if not p.is_file() and p.suffix == "" and (MAPPINGS_DIR / f"{p.name}.json").exists():
        p = MAPPINGS_DIR / f"{p.name}.json"
    if not p.exists():
        known = ", ".join(builtin_mappings())
        raise MappingError(p, f"no such mapping file (shipped mappings: {known})")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise MappingError(p, f"cannot read: {e}") from None
    except json.JSONDecodeError as e:
        raise MappingError(p, f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    return mapping_from_dict(data, p)


def _names(value: Any, where: str, path: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, list) and value and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise MappingError(path, f"{where} must be a name or a non-empty list of names, not {value!r}")


def _vec3(value: Any, where: str, path: Any) -> tuple[float, float, float]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        v = ()
    if len(v) != 3 or not all(np.isfinite(v)):
        raise MappingError(path, f"{where} must be three numbers, not {value!r}")
    return v  # type: ignore[return-value]


def _joint_spec(name: str, value: Any, source: str, path: Any) -> JointSpec:
    where = f"joints.{name}"
    if isinstance(value, str) or (isinstance(value, list) and source == "markers"):
        return JointSpec(name, _names(value, where, path))
    if not isinstance(value, dict):
        raise MappingError(path, f"{where} must be an object, a name or a list of names")
    unknown = set(value) - {"markers", "joint", "offset", "axes", "derive", "between", "t"}
    if unknown:
        raise MappingError(path, f"{where} has unknown keys {sorted(unknown)}")
    derive = value.get("derive", "")
    if "between" in value or (isinstance(derive, dict) and "between" in derive):
        spec = value if "between" in value else derive
        pair = spec["between"]
        if not (isinstance(pair, list) and len(pair) == 2 and all(p in JOINTS for p in pair)):
            raise MappingError(path, f"{where}.between must name two of our joints, not {pair!r}")
        t = float(spec.get("t", 0.5))
        return JointSpec(name, derive="between", between=(pair[0], pair[1]), t=t)
    if derive:
        if derive != "rest":
            raise MappingError(path, f"{where}.derive must be \"rest\" or {{\"between\": [...]}}, not {derive!r}")
        return JointSpec(name, derive="rest")
    key = "markers" if "markers" in value else "joint"
    if key not in value:
        raise MappingError(path, f"{where} needs markers, joint, between or derive")
    names = _names(value[key], f"{where}.{key}", path)
    offset = _vec3(value.get("offset", (0, 0, 0)), f"{where}.offset", path)
    axes: list[Axis] = []
    if "axes" in value:
        ax = value["axes"]
        if not isinstance(ax, dict) or len(ax) != 2 or not set(ax) <= set(_AXES):
            raise MappingError(path, f"{where}.axes must give exactly two of x, y, z")
        for a, pair in ax.items():
            if not (isinstance(pair, list) and len(pair) == 2):
                raise MappingError(path, f"{where}.axes.{a} must be [FROM, TO]")
            axes.append(Axis(a, _names(pair[0], f"{where}.axes.{a}[0]", path), _names(pair[1], f"{where}.axes.{a}[1]", path)))
    return JointSpec(name, names, offset, tuple(axes))


def _blade_spec(value: Any, where: str, path: Any) -> BladeSpec | None:
    if value is None:
        return None
    if not isinstance(value, dict):
        raise MappingError(path, f"{where} must be an object or null")
    if "from_joint" in value:
        j = value["from_joint"]
        if j not in JOINTS:
            raise MappingError(path, f"{where}.from_joint must be one of our joints, not {j!r}")
        blade = float(value.get("blade_m", 1.0))
        if not blade > 0:
            raise MappingError(path, f"{where}.blade_m must be positive")
        d = np.array(_vec3(value.get("direction", (0, 0, 1)), f"{where}.direction", path))
        if np.linalg.norm(d) < 1e-9:
            raise MappingError(path, f"{where}.direction must not be zero")
        d = tuple(float(x) for x in d / np.linalg.norm(d))
        aim = tuple(value.get("aim", ()))
        if aim and (len(aim) != 2 or not all(a in JOINTS for a in aim)):
            raise MappingError(path, f"{where}.aim must name two of our joints, not {list(aim)!r}")
        return BladeSpec(from_joint=j, blade_m=blade, direction=d,  # type: ignore[arg-type]
                         hilt_offset=_vec3(value.get("hilt_offset", (0, 0, 0)), f"{where}.hilt_offset", path),
                         aim=aim, aim_max_m=float(value.get("aim_max_m", 0.3)), hilt_along=float(value.get("hilt_along", 0.0)))
    parts = {}
    for end in ("tip", "hilt"):
        if end not in value:
            raise MappingError(path, f"{where} needs tip and hilt (or from_joint)")
        v = value[end]
        if isinstance(v, dict):
            parts[end] = (_names(v.get("markers"), f"{where}.{end}.markers", path), float(v.get("along", 0.0)))
        else:
            parts[end] = (_names(v, f"{where}.{end}", path), 0.0)
    return BladeSpec(tip=parts["tip"][0], tip_along=parts["tip"][1], hilt=parts["hilt"][0], hilt_along=parts["hilt"][1])


def mapping_from_dict(data: Any, path: str | os.PathLike = "") -> Mapping:
    """The mapping a parsed mapping file describes (``path`` names it in errors); every key is
    checked, in the order the format lists them."""
    source = _check_header(data, path)
    joints = _joint_specs(data.get("joints"), source, path)
    feet, floor = _root_rule(data.get("root", {}) or {}, source, path)
    units = data.get("units", "")
    scale = data.get("scale")
    if source == "bvh" and units and units != "auto" and units not in BVH_UNIT_SCALE:
        raise MappingError(path, f"units {units!r} unknown; use one of {', '.join(BVH_UNIT_SCALE)} or auto")
    axes = {}
    for key, default in (("up_axis", "Z" if source == "markers" else "Y"), ("forward_axis", "Z")):
        v = str(data.get(key, default)).upper()
        if v.lstrip("+-") not in ("X", "Y", "Z"):
            raise MappingError(path, f"{key} must be X, Y or Z (optionally signed), not {v!r}")
        axes[key] = v
    height = data.get("height_m")
    rotations = _check_source_options(data, source, path)
    return Mapping(
        rotations=rotations,
        source=source,
        joints=joints,
        sword=_blade_spec(data.get("sword"), "sword", path),
        opponent_sword=_blade_spec(data.get("opponent_sword"), "opponent_sword", path),
        name=str(data.get("name", "")),
        up_axis=axes["up_axis"],
        forward_axis=axes["forward_axis"],
        units=str(units),
        scale=float(scale) if scale is not None else None,
        subject=str(data.get("subject", "")),
        feet=feet,  # type: ignore[arg-type]
        floor=floor if floor == "lowest" else float(floor),
        height_m=float(height) if height is not None else None,
        path=str(path),
        raw=data,
    )


def _check_header(data: Any, path: Any) -> str:
    """The format, version and source of a mapping document; returns the source."""
    if not isinstance(data, dict):
        raise MappingError(path, "a mapping must be a JSON object")
    if data.get("format") != FORMAT:
        raise MappingError(path, f"not a mapping file (format={data.get('format')!r}, expected {FORMAT!r})")
    if int(data.get("version", 0)) != VERSION:
        raise MappingError(path, f"mapping version {data.get('version')!r} is not supported (this reader knows {VERSION})")
    source = data.get("source")
    if source not in ("markers", "bvh"):
        raise MappingError(path, f"source must be \"markers\" or \"bvh\", not {source!r}")
    return source


def _joint_specs(joints_in: Any, source: str, path: Any) -> dict[str, JointSpec]:
    """Every joint but the root: as the ``joints`` object maps it, else placed from the rest pose."""
    if not isinstance(joints_in, dict) or not joints_in:
        raise MappingError(path, "joints must be a non-empty object")
    unknown = [j for j in joints_in if j not in JOINTS]
    if unknown:
        raise MappingError(path, f"unknown joint {unknown[0]!r}; joints are {', '.join(JOINTS[1:])}")
    if "root" in joints_in:
        raise MappingError(path, "joints.root is not mapped: set it with the \"root\" rule")
    joints = {}
    for j in JOINTS[1:]:
        joints[j] = _joint_spec(j, joints_in[j], source, path) if j in joints_in else JointSpec(j, derive="rest")
    return joints


def _root_rule(root: Any, source: str, path: Any) -> tuple[tuple[str, ...], float | str]:
    """The ``root`` rule's feet and floor (a height, or "lowest": the lowest foot of the take)."""
    mode = root.get("mode", "floor_between_feet")
    if mode != "floor_between_feet":
        raise MappingError(path, f"root.mode {mode!r} is not known (floor_between_feet)")
    feet = tuple(root.get("feet", ("left_foot", "right_foot")))
    if len(feet) != 2 or not all(f in JOINTS for f in feet):
        raise MappingError(path, f"root.feet must name two of our joints, not {feet!r}")
    floor = root.get("floor", 0.0 if source == "markers" else "lowest")
    if floor != "lowest" and not isinstance(floor, (int, float)):
        raise MappingError(path, f"root.floor must be a number or \"lowest\", not {floor!r}")
    return feet, floor


def _check_source_options(data: dict[str, Any], source: str, path: Any) -> str:
    """The options only one source takes (joint centres and marker size for markers, the
    file's rotations for BVH); returns ``rotations``."""
    centres = data.get("joint_centres")
    if centres not in (None, "plug_in_gait") or (centres and source != "markers"):
        raise MappingError(path, f"joint_centres must be \"plug_in_gait\" (marker sources only), not {centres!r}")
    diameter = data.get("marker_diameter_mm", 14.0)
    if not isinstance(diameter, (int, float)) or not 0 <= diameter < 100:
        raise MappingError(path, f"marker_diameter_mm must be a number of millimetres, not {diameter!r}")
    rotations = data.get("rotations", "source" if source == "bvh" else "positions")
    if rotations not in ("source", "positions") or (source == "markers" and rotations != "positions"):
        raise MappingError(path, f"rotations must be \"source\" or \"positions\" (BVH only), not {rotations!r}")
    return rotations


# --- vector helpers ------------------------------------------------------------------------
def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n < 1e-12, 1.0, n)


def frame_from_axes(first: str, a: np.ndarray, second: str, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation whose ``first`` axis is along ``a`` and ``second`` in the a-b plane."""
    a = _unit(a)
    b = _unit(b - np.sum(a * b, axis=-1, keepdims=True) * a)
    i, k = _AXES.index(first), _AXES.index(second)
    third = 3 - i - k
    # right-handed: e_third = e_i x e_k when (i, k, third) is cyclic, else -(e_i x e_k)
    c = np.cross(a, b)
    if (i, k, third) not in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        c = -c
    R = np.empty(a.shape[:-1] + (3, 3))
    R[..., :, i], R[..., :, k], R[..., :, third] = a, b, c
    return R


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) smallest rotations turning directions ``a`` into ``b`` (both (T, 3))."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(a * b, axis=-1)
    angle = np.arctan2(s, c)
    unit_axis = axis / np.where(s < 1e-12, 1.0, s)[..., None]
    # opposite vectors: any axis perpendicular to a
    opposite = (s < 1e-9) & (c < 0)
    if np.any(opposite):
        perp = np.cross(a[opposite], [1.0, 0.0, 0.0])
        bad = np.linalg.norm(perp, axis=-1) < 1e-6
        perp[bad] = np.cross(a[opposite][bad], [0.0, 1.0, 0.0])
        unit_axis[opposite] = _unit(perp)
    return Rotation.from_rotvec((unit_axis * angle[..., None]).reshape(-1, 3)).as_matrix().reshape(a.shape[:-1] + (3, 3))


def fill_gaps_linear(p: np.ndarray) -> tuple[np.ndarray, int]:
    """Fill NaN frames of (T, ..., 3) by linear interpolation in time (edges hold the nearest).

    Returns the filled array and the number of frames where anything was filled.
    """
    p = np.array(p, dtype=np.float64)
    T = p.shape[0]
    flat = p.reshape(T, -1)
    bad_any = np.isnan(flat).any(axis=1)
    if not bad_any.any():
        return p, 0
    t = np.arange(T)
    for c in range(flat.shape[1]):
        bad = np.isnan(flat[:, c])
        if bad.any() and not bad.all():
            flat[bad, c] = np.interp(t[bad], t[~bad], flat[~bad, c])
    return flat.reshape(p.shape), int(bad_any.sum())


def estimate_height(hips_height: float) -> float:
    """Body height from the hips' height above the floor (the skeleton's proportions)."""
    return float(hips_height) * REFERENCE_HEIGHT_M / _HIPS_REST_HEIGHT


# --- the shared solver ---------------------------------------------------------------------
@dataclass
class Mapped:
    """The result of a mapping, in character space (see the module docstring)."""

    joint_pos: np.ndarray  # (T, J, 3)
    joint_rot: np.ndarray  # (T, J, 4) x y z w
    sword: np.ndarray  # (T, 2, 3) tip, hilt
    opponent_sword: np.ndarray  # (T, 2, 3)
    skeleton: Skeleton
    info: dict[str, Any]

    def __iter__(self):  # unpack as (joint_pos, joint_rot, sword, opponent_sword)
        return iter((self.joint_pos, self.joint_rot, self.sword, self.opponent_sword))


def _children() -> dict[int, list[int]]:
    out: dict[int, list[int]] = {i: [] for i in range(len(JOINTS))}
    for i, p in enumerate(PARENTS):
        if p >= 0:
            out[p].append(i)
    return out


_INDEX = {name: i for i, name in enumerate(JOINTS)}


def _solve(
    direct: dict[str, np.ndarray],
    frames: dict[str, np.ndarray],
    mapping: Mapping,
    skeleton: Skeleton | None,
    source_points: dict[str, np.ndarray],
) -> Mapped:
    """Joints from positions of directly mapped joints and optional axes frames (world, Y up)."""
    n = len(JOINTS)
    T = next(iter(direct.values())).shape[0] if direct else 0
    if T == 0:
        raise MappingError(mapping.path, "no frames to map")
    pos = np.full((T, n, 3), np.nan)
    R = np.full((T, n, 3, 3), np.nan)
    known = np.zeros(n, bool)
    _place_direct(pos, known, direct, frames, mapping.joints)
    _place_between(pos, known, mapping)
    for req in ("hips",) + tuple(mapping.feet):
        if not known[_INDEX[req]]:
            raise MappingError(mapping.path, f"joint {req!r} must be mapped (it places the root)")
    # the skeleton: height from the hips above the floor in the first frame
    low_idx = [_INDEX[j] for j in ("left_foot", "right_foot", "left_toe", "right_toe") if known[_INDEX[j]]]
    floor = float(np.min(pos[:, low_idx, 1])) if mapping.floor == "lowest" else float(mapping.floor)
    if skeleton is None:
        height = mapping.height_m or estimate_height(float(np.percentile(pos[:, _INDEX["hips"], 1], 95)) - floor)
        if not 0.5 < height < 3.0:
            raise MappingError(mapping.path, f"the mapped figure would be {height:.2f} m tall: wrong units or up axis?")
        skeleton = default_skeleton(height)
    frames = _torso_frames(pos, R, known, frames, mapping.path)
    yaw = _place_root(pos, R, known, mapping.feet, floor)
    _place_chain(pos, R, known, frames, mapping.joints, skeleton.offsets.astype(np.float64))
    absent = [key for key, spec in (("sword", mapping.sword), ("opponent_sword", mapping.opponent_sword)) if spec is None]
    sword = _blade(mapping.sword, pos, R, source_points)
    opp = _blade(mapping.opponent_sword, pos, R, source_points)
    pos_c, Q, sword_c, opp_c, o0 = _to_character(pos, R, sword, opp, absent)
    info = {
        "skeleton_height_m": round(float(skeleton.rest_positions()[:, 1].max()), 4),
        "floor_m": floor,
        "derived_from_rest": [JOINTS[j] for j in range(1, n) if mapping.joints[JOINTS[j]].derive == "rest"],
        "absent": absent,
        "start_heading_rad": float(yaw[0]),
        # the world point that became character space's origin: world -> character is
        # (p - origin) @ Ry(start_heading), for views that show the source beside the clip
        "origin_m": [float(x) for x in o0],
    }
    return Mapped(pos_c, Q, sword_c, opp_c, skeleton, info)


def _place_direct(
    pos: np.ndarray, known: np.ndarray, direct: dict[str, np.ndarray], frames: dict[str, np.ndarray],
    specs: dict[str, JointSpec],
) -> None:
    """(a) The directly mapped joints, with offsets in the nearest frame given by axes (in place)."""

    def frame_of(j: int) -> np.ndarray | None:
        while j > 0:
            if JOINTS[j] in frames:
                return frames[JOINTS[j]]
            j = PARENTS[j]
        return None

    for name, p in direct.items():
        j = _INDEX[name]
        off = np.array(specs[name].offset)
        if np.any(off):
            F = frame_of(j)
            p = p + (F @ off if F is not None else off)
        pos[:, j] = p
        known[j] = True


def _place_between(pos: np.ndarray, known: np.ndarray, mapping: Mapping) -> None:
    """(b) The joints that lie between two others (in place)."""
    for name, spec in mapping.joints.items():
        if spec.derive == "between":
            a, b = _INDEX[spec.between[0]], _INDEX[spec.between[1]]
            if not (known[a] and known[b]):
                raise MappingError(mapping.path, f"joints.{name}: {spec.between[0]} and {spec.between[1]} must be mapped before it can lie between them")
            pos[:, _INDEX[name]] = (1 - spec.t) * pos[:, a] + spec.t * pos[:, b]
            known[_INDEX[name]] = True


def _torso_frames(
    pos: np.ndarray, R: np.ndarray, known: np.ndarray, frames: dict[str, np.ndarray], path: str
) -> dict[str, np.ndarray]:
    """(c) The rotations given by axes, the hips' (from the legs and spine unless given) and the
    chest's (from the neck and arms, when mapped), in place; returns the frames with the chest's."""
    J = _INDEX
    for name, F in frames.items():
        R[:, J[name]] = F
    if "hips" not in frames:
        x = pos[:, J["left_upleg"]] - pos[:, J["right_upleg"]] if known[J["left_upleg"]] and known[J["right_upleg"]] else None
        y = pos[:, J["spine"]] - pos[:, J["hips"]] if known[J["spine"]] else None
        if x is None or y is None:
            raise MappingError(path, "hips need axes, or mapped left_upleg, right_upleg and spine")
        R[:, J["hips"]] = frame_from_axes("y", y, "x", x)
    if "spine2" not in frames and known[J["spine2"]] and known[J["neck"]] and known[J["left_arm"]] and known[J["right_arm"]]:
        R[:, J["spine2"]] = frame_from_axes("y", pos[:, J["neck"]] - pos[:, J["spine2"]], "x", pos[:, J["left_arm"]] - pos[:, J["right_arm"]])
        frames = dict(frames, spine2=R[:, J["spine2"]])
    return frames


def _place_root(pos: np.ndarray, R: np.ndarray, known: np.ndarray, feet: tuple[str, str], floor: float) -> np.ndarray:
    """(c) The root, in place: on the floor below the feet, turned to the heading of the hips;
    returns that heading (yaw, radians) per frame."""
    fwd = R[:, _INDEX["hips"], :, 2].copy()
    fwd[:, 1] = 0.0
    yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
    R[:, 0] = Rotation.from_euler("y", yaw[:, None]).as_matrix()
    pos[:, 0] = 0.5 * (pos[:, _INDEX[feet[0]]] + pos[:, _INDEX[feet[1]]])
    pos[:, 0, 1] = floor
    known[0] = True
    return yaw


def _place_chain(
    pos: np.ndarray, R: np.ndarray, known: np.ndarray, frames: dict[str, np.ndarray],
    specs: dict[str, JointSpec], rest: np.ndarray,
) -> None:
    """(d) In skeleton order, in place: rest-derived positions, and the rotations not given by
    axes, each the parent's swung so that its bone points at its first mapped child."""
    kids = _children()
    for j in range(1, len(JOINTS)):
        p = PARENTS[j]
        if not known[j]:  # rest-derived
            pos[:, j] = pos[:, p] + np.einsum("tij,j->ti", R[:, p], rest[j])
            known[j] = True
        if JOINTS[j] in frames or (j == _INDEX["hips"]):
            continue
        child = next((c for c in kids[j] if specs[JOINTS[c]].derive != "rest" and known[c]), None)
        if child is None:
            R[:, j] = R[:, p]
            continue
        rest_dir = np.einsum("tij,j->ti", R[:, p], rest[child])
        R[:, j] = swing(rest_dir, pos[:, child] - pos[:, j]) @ R[:, p]


def _blade(spec: BladeSpec | None, pos: np.ndarray, R: np.ndarray, source_points: dict[str, np.ndarray]) -> np.ndarray:
    """(e) One blade's (T, 2, 3) tip and hilt in the world: from a hand joint or from source
    points; zeros where the mapping has no such blade."""
    if spec is None:
        return np.zeros((pos.shape[0], 2, 3))
    if spec.from_hand:
        j = _INDEX[spec.from_joint]
        d = R[:, j] @ np.array(spec.direction)
        if spec.aim:  # two-handed grip: along the line through both hands
            v = pos[:, _INDEX[spec.aim[1]]] - pos[:, _INDEX[spec.aim[0]]]
            near = np.linalg.norm(v, axis=-1) <= spec.aim_max_m
            d = np.where(near[:, None], _unit(v), d)
        hilt = pos[:, j] + R[:, j] @ np.array(spec.hilt_offset) + spec.hilt_along * d
        tip = hilt + d * spec.blade_m
    else:
        tip = np.mean([source_points[m] for m in spec.tip], axis=0)
        hilt = np.mean([source_points[m] for m in spec.hilt], axis=0)
        d = _unit(tip - hilt)
        tip, hilt = tip + spec.tip_along * d, hilt + spec.hilt_along * d
    return np.stack([tip, hilt], axis=1)


def _to_character(
    pos: np.ndarray, R: np.ndarray, sword: np.ndarray, opp: np.ndarray, absent: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(f) Positions, rotations (as quaternions with continuous signs) and present blades in the
    character space of the first frame; returns them and that space's origin in the world."""
    T, n = pos.shape[:2]
    o0 = pos[0, 0]
    inv = R[0, 0].T

    def to_char(p: np.ndarray) -> np.ndarray:
        return (p - o0) @ inv.T

    pos_c = to_char(pos)
    sword_c = to_char(sword) if "sword" not in absent else sword
    opp_c = to_char(opp) if "opponent_sword" not in absent else opp
    R_c = np.einsum("ij,tnjk->tnik", inv, R)
    Q = Rotation.from_matrix(R_c.reshape(-1, 3, 3)).as_quat().reshape(T, n, 4)
    # continuous quaternion signs over time
    dots = np.sum(Q[1:] * Q[:-1], axis=-1)
    flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    Q[1:] *= flips[..., None]
    return pos_c, Q, sword_c, opp_c, o0


# --- markers -------------------------------------------------------------------------------
def _marker_lookup(markers: Any, mapping: Mapping, origin: str) -> dict[str, int]:
    labels = list(markers.labels)
    short = list(markers.short_labels)
    out: dict[str, int] = {}
    missing = []
    ambiguous = [n for n in mapping.source_names() if not mapping.subject and n not in labels and short.count(n) > 1]
    if ambiguous:
        subs = sorted({markers.subjects[i] for i, s_ in enumerate(short) if s_ == ambiguous[0]})
        raise MappingError(origin, f"marker {ambiguous[0]!r} belongs to several subjects ({', '.join(subs)}): set \"subject\" in the mapping")
    for name in mapping.source_names():
        cands = [f"{mapping.subject}:{name}"] if mapping.subject else []
        cands += [name]
        idx = next((labels.index(c) for c in cands if c in labels), None)
        if idx is None and not mapping.subject and short.count(name) == 1:
            idx = short.index(name)
        if idx is None and mapping.subject:
            idx = next((i for i, (s, lab) in enumerate(zip(markers.subjects, short)) if s == mapping.subject and lab == name), None)
        if idx is None:
            missing.append(name)
        else:
            out[name] = idx
    if missing:
        more = f" (and {len(missing) - 5} more)" if len(missing) > 5 else ""
        raise MappingError(origin, f"markers {', '.join(missing[:5])}{more} named by the mapping {Path(mapping.path).name or ''} are not in the file")
    return out


def map_markers(markers: Any, mapping: Mapping, *, skeleton: Skeleton | None = None) -> Mapped:
    """Markers -> the 24 joints and both blades.

    Cleaned markers (``meta["cleaned"]``) are metres and Y up already; markers straight from a
    reader are scaled to metres and turned from the mapping's ``up_axis`` to Y up here.

    Returns a :class:`Mapped` that unpacks as ``joint_pos (T, J, 3), joint_rot (T, J, 4),
    sword (T, 2, 3), opponent_sword (T, 2, 3)``; ``.skeleton`` and ``.info`` say more.
    Samples still missing are filled linearly in time (counted in ``info``).
    """
    if mapping.source != "markers":
        raise MappingError(mapping.path, "is a BVH mapping; this source is markers")
    m = markers.in_metres()
    if not m.meta.get("cleaned"):  # straight from a reader: bring the mapping's up axis to +Y
        m = m.replace(positions=m.positions @ up_to_y(mapping.up_axis).T)
    origin = m.source or "markers"
    if mapping.raw.get("joint_centres") == "plug_in_gait":
        m = _with_plug_in_gait(m, mapping, origin)
    idx = _marker_lookup(m, mapping, origin)
    T = m.n_frames
    if T == 0:
        raise MappingError(origin, "has no frames")
    pts: dict[str, np.ndarray] = {}
    filled: dict[str, int] = {}
    for name, i in idx.items():
        p = m.positions[:, i]
        miss = np.isnan(p).any(axis=1)
        if miss.mean() > MAX_MISSING_SHARE:
            raise MappingError(origin, f"marker {m.labels[i]!r} is missing in {miss.mean():.0%} of the frames even after cleaning: cannot map it")
        p, k = fill_gaps_linear(p)
        if k:
            filled[name] = k
        pts[name] = p

    def centroid(names: tuple[str, ...]) -> np.ndarray:
        return np.mean([pts[x] for x in names], axis=0)

    direct = {name: centroid(spec.names) for name, spec in mapping.joints.items() if spec.names}
    frames = {}
    for name, spec in mapping.joints.items():
        if spec.axes:
            a, b = spec.axes
            frames[name] = frame_from_axes(a.axis, centroid(a.dst) - centroid(a.src), b.axis, centroid(b.dst) - centroid(b.src))
    out = _solve(direct, frames, mapping, skeleton, pts)
    out.info["frames_interpolated"] = filled
    return out


def _with_plug_in_gait(m: Any, mapping: Mapping, origin: str) -> Any:
    """The markers plus Plug-in Gait's joint centres (``LHJC``, ``LKJC``, ...) as virtual markers."""
    from collector.mocap.plug_in_gait import with_joint_centres

    try:
        return with_joint_centres(m, float(mapping.raw.get("marker_diameter_mm", 14.0)))
    except (ValueError, KeyError) as e:
        raise MappingError(origin, f"cannot place the Plug-in Gait joint centres: {str(e).strip(chr(39))}") from None


# --- BVH -----------------------------------------------------------------------------------
def up_to_y(up_axis: str) -> np.ndarray:
    """(3, 3) rotation taking a source whose up is ``up_axis`` (e.g. "Z", "-Y") to Y up."""
    sign = -1.0 if up_axis.startswith("-") else 1.0
    ax = up_axis.lstrip("+-")
    src = np.zeros(3)
    src[_AXES.index(ax.lower())] = sign
    if src[1] == -1.0:
        return np.diag([1.0, -1.0, -1.0])  # half turn about X, as cleaning does
    return swing(src[None], np.array([[0.0, 1.0, 0.0]]))[0]


def bvh_scale(clip: Any, mapping: Mapping) -> float:
    """Metres per BVH unit: the mapping's ``scale`` or ``units``, or guessed from the figure."""
    if mapping.scale:
        return float(mapping.scale)
    if mapping.units and mapping.units != "auto":
        return BVH_UNIT_SCALE[mapping.units]
    h = clip.rest_height(up_axis=mapping.up_axis)
    if not h > 0:
        return 1.0
    best = min(BVH_UNIT_SCALE.values(), key=lambda s: abs(np.log(h * s / 1.7)))
    if 1.0 <= h * best <= 2.5:
        return best
    return REFERENCE_HEIGHT_M / h


def _bvh_lookup(names: list[str], want: str) -> int | None:
    if want in names:
        return names.index(want)
    short = [n.rsplit(":", 1)[-1] for n in names]
    want_s = want.rsplit(":", 1)[-1]
    return short.index(want_s) if short.count(want_s) == 1 else None


def map_bvh(clip: Any, mapping: Mapping, *, skeleton: Skeleton | None = None) -> Mapped:
    """A :class:`collector.mocap.bvh.BvhClip` -> the 24 joints and both blades (see map_markers)."""
    if mapping.source != "bvh":
        raise MappingError(mapping.path, "is a marker mapping; this source is a BVH skeleton")
    origin = getattr(clip, "source", "") or "bvh"
    gpos, _ = clip.fk()
    scale = bvh_scale(clip, mapping)
    A = up_to_y(mapping.up_axis)
    gpos = (gpos * scale) @ A.T
    names = list(clip.joints)
    direct: dict[str, np.ndarray] = {}
    missing = []
    for name, spec in mapping.joints.items():
        if spec.names:
            i = _bvh_lookup(names, spec.names[0])
            if i is None:
                missing.append(spec.names[0])
            else:
                direct[name] = gpos[:, i]
    blade_points: dict[str, np.ndarray] = {}  # blades from BVH joints (a sword joint): tip, hilt
    for blade in (mapping.sword, mapping.opponent_sword):
        for want in () if blade is None or blade.from_hand else blade.tip + blade.hilt:
            i = _bvh_lookup(names, want)
            if i is None:
                missing.append(want)
            else:
                blade_points[want] = gpos[:, i]
    if missing:
        raise MappingError(origin, f"joints {', '.join(missing[:5])} named by the mapping {Path(mapping.path).name} are not in the BVH")
    frames: dict[str, np.ndarray] = {}
    if mapping.rotations == "source":
        frames = _source_frames(clip, mapping, scale, A)
    out = _solve(direct, frames, mapping, skeleton, blade_points)
    out.info["units_scale"] = scale
    out.info["rotations"] = mapping.rotations
    return out


def _align(d: list[np.ndarray], e: list[np.ndarray]) -> np.ndarray:
    """(3, 3) rotation S with S d_0 = e_0 exactly and S d_1 in the plane of e_0, e_1 (when a
    second direction is given and not parallel to the first), else the smallest rotation."""
    if len(d) >= 2:
        spread_d = np.linalg.norm(np.cross(_unit(d[0]), _unit(d[1])))
        spread_e = np.linalg.norm(np.cross(_unit(e[0]), _unit(e[1])))
        if min(spread_d, spread_e) > 0.1:
            Fd = frame_from_axes("x", d[0][None], "y", d[1][None])[0]
            Fe = frame_from_axes("x", e[0][None], "y", e[1][None])[0]
            return Fe @ Fd.T
    return swing(np.asarray(d[0])[None], np.asarray(e[0])[None])[0]


def _source_frames(clip: Any, mapping: Mapping, scale: float, A: np.ndarray) -> dict[str, np.ndarray]:
    """Our joints' rotations from the BVH's global rotations: R = A R_bvh A^T S.

    The constant S turns our rest pose onto the BVH's rest pose at that joint: the bone to the
    next mapped joint down the main chain (or, for an end joint, the bone from its parent)
    exactly, and the line between the side children (left minus right hip, shoulder) as the
    second direction. S is the identity when the BVH's rest pose is ours, so the file's
    rotations, twist included, come through unchanged.
    """
    _, gq = clip.fk()
    T, Jb = gq.shape[:2]
    Rb = Rotation.from_quat(gq.reshape(-1, 4)).as_matrix().reshape(T, Jb, 3, 3)
    Rb = np.einsum("ij,tnjk,lk->tnil", A, Rb, A)  # the same rotations seen in the Y-up frame
    rest_b = (clip.rest_positions() * scale) @ A.T
    rest_o = default_skeleton().rest_positions()
    names = list(clip.joints)
    bvh_of = {JOINTS.index(n): _bvh_lookup(names, spec.names[0]) for n, spec in mapping.joints.items() if spec.names}
    kids = _children()

    def pair(a: int, b: int) -> tuple[np.ndarray, np.ndarray] | None:
        d, e = rest_o[b] - rest_o[a], rest_b[bvh_of[b]] - rest_b[bvh_of[a]]
        return (d, e) if np.linalg.norm(d) > 1e-6 and np.linalg.norm(e) > 1e-9 else None

    frames: dict[str, np.ndarray] = {}
    for j, k in bvh_of.items():
        vecs = []
        c = kids[j][0] if kids[j] else None
        while c is not None and c not in bvh_of:  # down the main chain to a mapped joint
            c = kids[c][0] if kids[c] else None
        if c is not None:
            vecs.append(pair(j, c))
        elif PARENTS[j] in bvh_of:
            vecs.append(pair(PARENTS[j], j))
        if len(kids[j]) >= 3 and kids[j][1] in bvh_of and kids[j][2] in bvh_of:
            vecs.append(pair(kids[j][2], kids[j][1]))  # right side -> left side
        vecs = [v for v in vecs if v is not None]
        S = _align([v[0] for v in vecs], [v[1] for v in vecs]) if vecs else np.eye(3)
        frames[JOINTS[j]] = Rb[:, k] @ S
    return frames
