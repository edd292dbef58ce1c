"""Quality checks over a gestures or mocap file: statistics and a list of suspicious spans.

``run_qa(path)`` returns the JSON-able report that ``touche qa`` writes (``docs/labeler.md``
describes every key). For gestures files: ``class_counts``, ``durations`` (per class: count,
min, median, max in seconds), ``tracking_loss`` (per stream: share of frames with a device
untracked), ``suspicious`` (entries with ``stream``, ``start``, ``stop`` frames, ``seconds``,
``label``, ``reasons`` and ``details``) and a ``summary``. For mocap files: the clips, their
cleaning reports summed up (what was filled, what is still missing) and suspicious clips.

Reasons (``REASONS``) are a closed, documented set, so that tools can act on them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from touche.data import CLASSES, Dataset, FrameFlag, SegmentFlag
from touche.data.gestures import PROGRESS_EDITED_ATTR
from touche.data.schema import CLASS_DIRECTIONS, QUAT_TOLERANCE
from touche.geometry import blade_from_controller, yaw_of, yaw_rotation

REASONS: dict[str, str] = {
    "too_short": "the segment is shorter than min_s, or than rel_short x its class median",
    "too_long": "the segment is longer than max_s, or than rel_long x its class median",
    "direction_mismatch": "the blade tip travels more than max_angle_deg away from the class direction",
    "little_motion": "the blade tip travels less than min_motion_m over the segment",
    "tracking_lost": "a device is untracked (or disconnected) during the span",
    "progress_invalid": "progress does not rise from 0 to 1 over the segment (or is not 0 outside)",
    "label_invalid": "the per-frame label disagrees with the segment table",
    "prompt_mismatch": "the performed class differs from the prompted one",
    "flagged": "the segment carries flags (BAD, REDO, TOO_SHORT, ...) set by the recorder or a curator",
    "model_disagrees": "the recogniser (--model) predicts another class over the middle of the segment",
    "still_missing": "mocap: the cleaning report says data is still missing after cleaning",
    "not_finite": "positions (head, hands; mocap joints and blades) or times hold NaN or infinite values",
    "bad_rotation": "a rotation quaternion is zero, NaN or not of unit length",
}


@dataclass(frozen=True)
class QAConfig:
    min_s: float = 0.15
    max_s: float = 3.0
    rel_short: float = 1 / 3
    rel_long: float = 3.0
    min_class_n: int = 5  # relative duration checks need this many segments of the class
    max_angle_deg: float = 67.5  # beyond the two neighbouring classes
    min_motion_m: float = 0.05
    end_frames: int = 3  # frames averaged at each end of a segment for its motion
    dropout_min_frames: int = 1
    model_min_share: float = 0.5  # the middle half must be this sure of another class


def _stats(values: list[float]) -> dict[str, Any]:
    if not values:
        return {"count": 0, "min": None, "median": None, "max": None}
    a = np.asarray(values, dtype=np.float64)
    return {"count": int(a.size), "min": round(float(a.min()), 4), "median": round(float(np.median(a)), 4),
            "max": round(float(a.max()), 4)}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    b = np.concatenate([[False], mask.astype(bool), [False]])
    e = np.flatnonzero(np.diff(b.astype(np.int8)))
    return [(int(a), int(z)) for a, z in zip(e[0::2], e[1::2])]


def blade_motion(head: np.ndarray, hand: np.ndarray, blade_m: float, k: int) -> np.ndarray:
    """(right, up) travel of the blade tip over a span, in the head's yaw frame (player view)."""
    k = max(1, min(k, hand.shape[0] // 2 or 1))
    tip = blade_from_controller(np.concatenate([hand[:k], hand[-k:]]).astype(np.float64), blade_m)[:, 0]
    d = tip[k:].mean(axis=0) - tip[:k].mean(axis=0)
    yaw = float(np.angle(np.mean(np.exp(1j * yaw_of(head.astype(np.float64))))))
    local = yaw_rotation(yaw).inv().apply(d[None])[0]  # facing -Z: right is +x, up is +y
    return np.array([local[0], local[1]])


def bad_rotations(q: np.ndarray) -> np.ndarray:
    """(N,) True where any quaternion of the (N, ..., 4) array is zero, NaN or not unit length."""
    norm = np.linalg.norm(np.asarray(q, np.float64), axis=-1)
    bad = ~(np.abs(norm - 1.0) <= QUAT_TOLERANCE)  # NaN norms count as bad
    return bad.reshape(bad.shape[0], -1).any(axis=1)


def bad_positions(*arrays: np.ndarray) -> np.ndarray:
    """(N,) True where any value of the (N, ...) arrays is NaN or infinite."""
    out = np.zeros(arrays[0].shape[0], dtype=bool)
    for a in arrays:
        out |= ~np.isfinite(np.asarray(a, np.float64)).reshape(a.shape[0], -1).all(axis=1)
    return out


def _value_spans(name: str, fps: float, masks: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Suspicious entries for the runs of frames with bad values (reason -> (N,) mask)."""
    out = []
    for reason, mask in masks.items():
        for a, z in _runs(mask):
            out.append({"stream": name, "start": a, "stop": z, "seconds": [round(a / fps, 3), round(z / fps, 3)],
                        "label": "none", "reasons": [reason], "details": {"frames": z - a}})
    return out


def nearest_class(v: np.ndarray) -> int:
    dirs = np.array([CLASS_DIRECTIONS[c] for c in range(1, 9)])
    return int(np.argmax(dirs @ v)) + 1


def _flag_names(flags: int) -> list[str]:
    return [f.name for f in SegmentFlag if flags & f and f.name]


def _model_predictions(recognizer, stream) -> np.ndarray:
    return np.asarray(recognizer.run(stream)["probs"])


class FileSource:
    """What QA reads, from a file opened read-only."""

    def __init__(self, ds: Dataset) -> None:
        self.ds, self.kind = ds, ds.kind

    def names(self) -> list[str]:
        return self.ds.names()

    def info(self, name: str) -> dict[str, Any]:
        return self.ds.info(name)

    def read_frames(self, name: str, field: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        return self.ds.read_frames(name, field, start, stop)

    def has_field(self, name: str, field: str) -> bool:
        return field in self.ds.h5["streams" if self.kind == "gestures" else "clips"][name]

    def read_stream(self, name: str):
        return self.ds.read_stream(name)


class SessionSource:
    """What QA reads, from an ``EditSession``: the edits as they stand, saved or not."""

    def __init__(self, session) -> None:
        self.session, self.kind = session, session.kind

    def names(self) -> list[str]:
        return self.session.names()

    def info(self, name: str) -> dict[str, Any]:
        st = self.session.state(name)
        out = {k: v for k, v in st.attrs.items() if k != "segments"}
        out["frames"] = st.n_frames
        out["flags"] = list(st.flags)
        if self.kind == "gestures":
            out["segments"] = st.segments.copy()
            out[PROGRESS_EDITED_ATTR] = bool(st.curves)
        return out

    def read_frames(self, name: str, field: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        if field in ("label", "progress"):
            label, progress = self.session.labels(name, start, self.session.n_frames(name) if stop is None else stop)
            return label if field == "label" else progress
        return self.session.read(name, field, start, stop)

    def has_field(self, name: str, field: str) -> bool:
        return self.session.has_field(name, field)

    def read_stream(self, name: str):
        from touche.data import GestureStream

        st = self.session.state(name)
        r = self.read_frames
        return GestureStream.from_segments(name, r(name, "t"), r(name, "head"), r(name, "left"), r(name, "right"),
                                           st.segments, tracked=r(name, "tracked"), fps=st.fps)


@dataclass
class _Stream:
    """One stream's arrays as the per-segment checks read them."""

    name: str
    fps: float
    label: np.ndarray  # (N,) per-frame class
    progress: np.ndarray  # (N,) float64
    edited: bool  # progress curves hand-edited: monotone 0..1, not linear
    blade_m: float
    head: np.ndarray  # (N, 7)
    hand: np.ndarray  # (N, 7) the sword hand
    any_lost: np.ndarray  # (N,) some device untracked
    unusable: np.ndarray  # (N,) non-finite position or bad rotation
    probs: np.ndarray | None  # (N, classes) recogniser output, or None without --model


def _span(name: str, a: int, z: int, fps: float, label: str, reasons: list[str],
          details: dict[str, Any]) -> dict[str, Any]:
    return {"stream": name, "start": a, "stop": z, "seconds": [round(a / fps, 3), round(z / fps, 3)],
            "label": label, "reasons": reasons, "details": details}


def _lost_frames(ds: FileSource | SessionSource, name: str) -> np.ndarray:
    """(N, 3) True where head, left or right is untracked, or the frame is flagged DEVICE_LOST."""
    lost = ~ds.read_frames(name, "tracked")
    if ds.has_field(name, "frame_flags"):
        ff = ds.read_frames(name, "frame_flags")
        lost |= ((ff & FrameFlag.DEVICE_LOST) != 0)[:, None]
    return lost


def _progress_ok(p: np.ndarray, edited: bool) -> bool:
    """Edited curves need only rise monotonically from 0 to 1; generated ones are linear."""
    n = p.shape[0]
    if edited:
        return bool(np.all(np.diff(p) >= -1e-5) and abs(p[-1] - 1) <= 1e-5 and (n == 1 or abs(p[0]) <= 1e-5)
                    and np.all((p >= -1e-5) & (p <= 1 + 1e-5)))
    lin = np.arange(n) / (n - 1) if n > 1 else np.ones(1)
    return bool(np.allclose(p, lin, atol=1e-4))


def _motion_check(st: _Stream, a: int, z: int, c: int, cfg: QAConfig,
                  reasons: list[str], details: dict[str, Any]) -> None:
    """The blade tip's travel over the segment against its class direction."""
    if c not in CLASS_DIRECTIONS or z - a < 2 or st.unusable[a:z].any():
        return
    v = blade_motion(st.head[a:z], st.hand[a:z], st.blade_m, cfg.end_frames)
    dist = float(np.hypot(*v))
    details["motion_m"] = round(dist, 4)
    if dist < cfg.min_motion_m:
        reasons.append("little_motion")
        return
    cosang = float(np.dot(v / dist, CLASS_DIRECTIONS[c]))
    angle = float(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
    details["motion_angle_deg"] = round(angle, 1)
    if angle > cfg.max_angle_deg:
        reasons.append("direction_mismatch")
        details["motion_class"] = CLASSES[nearest_class(v / dist)]


def _model_check(probs: np.ndarray, a: int, z: int, c: int, cfg: QAConfig,
                 reasons: list[str], details: dict[str, Any]) -> None:
    """The recogniser's mean over the middle half of the segment, against its label."""
    k0, k1 = a + (z - a) // 4, a + max(1, (3 * (z - a)) // 4)
    mean = probs[k0:k1].mean(axis=0)
    pred = int(np.argmax(mean))
    if pred != c and mean[pred] >= cfg.model_min_share * mean.sum():
        reasons.append("model_disagrees")
        details["model_label"] = CLASSES[pred]
        details["model_confidence"] = round(float(mean[pred]), 3)


def _check_segment(st: _Stream, i: int, s: np.void, cfg: QAConfig) -> dict[str, Any]:
    """The suspicious entry of segment ``i`` (its ``reasons`` empty when nothing is wrong)."""
    a, z, c = int(s["start"]), int(s["stop"]), int(s["label"])
    reasons: list[str] = []
    details: dict[str, Any] = {"segment": i}
    if np.any(st.any_lost[a:z]):
        reasons.append("tracking_lost")
        details["lost_frames"] = int(st.any_lost[a:z].sum())
    if np.any(st.label[a:z] != c):
        reasons.append("label_invalid")
    if not _progress_ok(st.progress[a:z], st.edited):
        reasons.append("progress_invalid")
    prompted = int(s["prompted"])
    if prompted and prompted != c:
        reasons.append("prompt_mismatch")
        details["prompted"] = CLASSES[prompted]
    if int(s["flags"]):
        reasons.append("flagged")
        details["flags"] = _flag_names(int(s["flags"]))
    _motion_check(st, a, z, c, cfg, reasons, details)
    if st.probs is not None:
        _model_check(st.probs, a, z, c, cfg, reasons, details)
    return _span(st.name, a, z, st.fps, CLASSES[c] if 0 <= c < len(CLASSES) else str(c), reasons, details)


def _outside_segments(st: _Stream, inside: np.ndarray, cfg: QAConfig) -> list[dict[str, Any]]:
    """Tracking dropouts and stray labels or progress between the segments."""
    out = [_span(st.name, a, z, st.fps, "none", ["tracking_lost"], {"lost_frames": z - a})
           for a, z in _runs(st.any_lost & ~inside) if z - a >= cfg.dropout_min_frames]
    stray_progress = np.abs(st.progress) > 1e-5
    for a, z in _runs(~inside & ((st.label != 0) | stray_progress)):
        r = []
        if np.any(st.label[a:z] != 0):
            r.append("label_invalid")
        if np.any(stray_progress[a:z]):
            r.append("progress_invalid")
        out.append(_span(st.name, a, z, st.fps, "none", r, {}))
    return out


def _stream_arrays(ds: FileSource | SessionSource, name: str, info: dict[str, Any], any_lost: np.ndarray,
                 recognizer) -> tuple[_Stream, list[dict[str, Any]]]:
    """The stream's arrays, and the suspicious spans of its non-finite or bad-rotation frames."""
    fps = float(info["fps"])
    handed = str(info.get("handedness", "right"))
    head = ds.read_frames(name, "head")
    hand = ds.read_frames(name, "left" if handed == "left" else "right")
    other = ds.read_frames(name, "right" if handed == "left" else "left")
    poses = (head, hand, other)
    bad_pos = bad_positions(ds.read_frames(name, "t"), *(p[:, :3] for p in poses))
    bad_rot = bad_rotations(np.stack([p[:, 3:] for p in poses], axis=1))
    probs = None
    if recognizer is not None and len(info["segments"]):
        probs = _model_predictions(recognizer, ds.read_stream(name))
    st = _Stream(name=name, fps=fps, label=ds.read_frames(name, "label"),
                 progress=ds.read_frames(name, "progress").astype(np.float64),
                 edited=bool(info.get(PROGRESS_EDITED_ATTR)), blade_m=float(info.get("blade_m", 1.0) or 1.0),
                 head=head, hand=hand, any_lost=any_lost, unusable=bad_pos | bad_rot, probs=probs)
    return st, _value_spans(name, fps, {"not_finite": bad_pos, "bad_rotation": bad_rot})


def _duration_checks(per_segment: list[tuple[float, dict[str, Any]]], durations: dict[str, list[float]],
                     cfg: QAConfig) -> list[dict[str, Any]]:
    """Adds too_short / too_long (absolute, and against each class's median pooled over the file);
    returns the segments' entries that have any reason."""
    medians = {c: float(np.median(v)) for c, v in durations.items() if len(v) >= cfg.min_class_n}
    out = []
    for dur, entry in per_segment:
        med = medians.get(entry["label"])
        if dur < cfg.min_s or (med is not None and dur < cfg.rel_short * med):
            entry["reasons"].insert(0, "too_short")
        if dur > cfg.max_s or (med is not None and dur > cfg.rel_long * med):
            entry["reasons"].insert(0, "too_long")
        if entry["reasons"]:
            entry["details"]["duration_s"] = round(dur, 4)
            out.append(entry)
    return out


def _gestures_summary(streams: list[dict[str, Any]], total_s: float, tracking: dict[str, float],
                      suspicious: list[dict[str, Any]]) -> dict[str, Any]:
    total_frames = sum(s["frames"] for s in streams)
    by_reason = {r: 0 for r in REASONS}
    for e in suspicious:
        for r in e["reasons"]:
            by_reason[r] += 1
    lost_total = sum(tracking[s["name"]] * s["frames"] for s in streams)
    return {
        "streams": len(streams),
        "segments": sum(s["segments"] for s in streams),
        "frames": total_frames,
        "seconds": round(total_s, 3),
        "tracking_loss": round(lost_total / total_frames, 6) if total_frames else 0.0,
        "suspicious": len(suspicious),
        "by_reason": {r: k for r, k in by_reason.items() if k},
        "bad_streams": [s["name"] for s in streams if "bad" in s["flags"]],
    }


def qa_gestures(ds: Dataset | FileSource | SessionSource, config: QAConfig = QAConfig(), recognizer=None) -> dict[str, Any]:
    cfg = config
    ds = FileSource(ds) if isinstance(ds, Dataset) else ds
    suspicious: list[dict[str, Any]] = []
    class_counts = {c: 0 for c in CLASSES[1:]}
    durations: dict[str, list[float]] = {c: [] for c in CLASSES[1:]}
    tracking: dict[str, float] = {}
    tracking_dev: dict[str, dict[str, float]] = {}
    streams: list[dict[str, Any]] = []
    per_segment: list[tuple[float, dict[str, Any]]] = []
    total_s = 0.0
    for name in ds.names():
        info = ds.info(name)
        n, fps = int(info["frames"]), float(info["fps"])
        seg = np.asarray(info["segments"])
        total_s += n / fps
        lost = _lost_frames(ds, name)
        any_lost = lost.any(axis=1)
        tracking[name] = round(float(any_lost.mean()) if n else 0.0, 6)
        tracking_dev[name] = {d: round(float(lost[:, i].mean()) if n else 0.0, 6)
                              for i, d in enumerate(("head", "left", "right"))}
        streams.append({"name": name, "subject": info.get("subject", ""), "frames": n, "seconds": round(n / fps, 3),
                        "segments": len(seg), "flags": info.get("flags", []) or []})
        st, bad_values = _stream_arrays(ds, name, info, any_lost, recognizer)
        suspicious += bad_values
        inside = np.zeros(n, bool)
        for i, s in enumerate(seg):
            entry = _check_segment(st, i, s, cfg)
            inside[entry["start"]:entry["stop"]] = True
            dur = (entry["stop"] - entry["start"]) / fps
            if entry["label"] in class_counts:
                class_counts[entry["label"]] += 1
                durations[entry["label"]].append(dur)
            per_segment.append((dur, entry))
        suspicious += _outside_segments(st, inside, cfg)
    suspicious += _duration_checks(per_segment, durations, cfg)
    suspicious.sort(key=lambda e: (e["stream"], e["start"]))
    summary = _gestures_summary(streams, total_s, tracking, suspicious)
    return {
        "class_counts": class_counts,
        "durations": {c: _stats(v) for c, v in durations.items()},
        "tracking_loss": tracking,
        "tracking_loss_by_device": tracking_dev,
        "suspicious": suspicious,
        "streams": streams,
        "summary": summary,
    }


STILL_MISSING_KEYS = ("missing_after", "gaps_left", "still_missing", "unfilled")


def still_missing(cleaning: Any) -> tuple[int, list[str]]:
    """Samples still missing after cleaning, and the markers they belong to.

    Reads the collector's cleaning report (``summary.missing_after`` / ``gaps_left`` and
    ``markers.<label>.missing_after``); ``missing_before`` is what cleaning started from.
    """
    if not isinstance(cleaning, dict):
        return 0, []
    summary = cleaning.get("summary") if isinstance(cleaning.get("summary"), dict) else {}
    count = 0
    for k in STILL_MISSING_KEYS:
        v = summary.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0:
            count = max(count, int(v))
    markers = cleaning.get("markers") if isinstance(cleaning.get("markers"), dict) else {}
    names = sorted(m for m, v in markers.items() if isinstance(v, dict) and (v.get("missing_after") or 0) > 0)
    return count, names


def _clip_values_ok(ds: FileSource | SessionSource, name: str, n: int, step: int = 1 << 14) -> tuple[bool, bool]:
    """(every position finite, every rotation a unit quaternion) of a clip, read in blocks."""
    finite = unit = True
    for a in range(0, n, step):
        blocks = {f: ds.read_frames(name, f, a, a + step) for f in ("t", "joint_pos", "sword", "opponent_sword", "joint_rot")}
        finite &= not bad_positions(blocks["t"], blocks["joint_pos"], blocks["sword"], blocks["opponent_sword"]).any()
        unit &= not bad_rotations(blocks["joint_rot"]).any()
    return finite, unit


def qa_mocap(ds: Dataset | FileSource | SessionSource) -> dict[str, Any]:
    ds = FileSource(ds) if isinstance(ds, Dataset) else ds
    clips, suspicious = [], []
    totals: dict[str, float] = {}
    kinds: dict[str, int] = {}
    durations: dict[str, list[float]] = {}
    clips_missing = 0
    for name in ds.names():
        info = ds.info(name)
        n, fps = int(info["frames"]), float(info["fps"])
        kind = str(info.get("kind", ""))
        kinds[kind] = kinds.get(kind, 0) + 1
        durations.setdefault(kind, []).append(n / fps)
        cleaning = info.get("cleaning") if isinstance(info.get("cleaning"), dict) else {}
        summary = cleaning.get("summary", {}) if isinstance(cleaning.get("summary"), dict) else {}
        for k, v in summary.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                totals[k] = totals.get(k, 0) + v
        n_missing, markers = still_missing(cleaning)
        direction = int(info.get("direction", 0) or 0)
        label = CLASSES[direction] if direction else kind
        reasons = []
        if n_missing:
            reasons.append("still_missing")
            clips_missing += 1
        finite, unit = _clip_values_ok(ds, name, n)
        reasons += [reason for reason, ok in (("not_finite", finite), ("bad_rotation", unit)) if not ok]
        clips.append({"name": name, "kind": kind, "direction": CLASSES[direction], "frames": n,
                      "seconds": round(n / fps, 3), "cleaning": summary, "flags": info.get("flags", []) or []})
        if reasons:
            suspicious.append({"stream": name, "start": 0, "stop": n, "seconds": [0.0, round(n / fps, 3)],
                               "label": label, "reasons": reasons,
                               "details": {"still_missing": n_missing, "markers": markers}})
    return {
        "clips": clips,
        "clip_kinds": kinds,
        "durations": {k: _stats(v) for k, v in durations.items()},
        "cleaning": {"totals": totals, "clips_still_missing": clips_missing},
        "suspicious": suspicious,
        "summary": {
            "clips": len(clips),
            "suspicious": len(suspicious),
            "clips_cleaned": sum(1 for c in clips if c["cleaning"]),
            "clips_still_missing": clips_missing,
            **{f"total_{k}": v for k, v in totals.items()},
        },
    }


def load_recognizer(run: str | os.PathLike):
    """The gesture recogniser of a training run folder (``touche.runtime.recognizer``)."""
    from touche.runtime.recognizer import GestureRecognizer  # the runtime is optional for QA

    return GestureRecognizer.load(run)


def run_qa_session(session, *, model: str | os.PathLike | None = None,
                   config: QAConfig = QAConfig()) -> dict[str, Any]:
    """The QA report of an ``EditSession`` as its edits stand (saved or not)."""
    src = SessionSource(session)
    if session.kind == "gestures":
        report = qa_gestures(src, config, load_recognizer(model) if model is not None else None)
    else:
        report = qa_mocap(src)
    return {"file": str(session.path), "kind": session.kind, "reasons": REASONS, **report,
            "unsaved_edits": bool(session.dirty)}


def run_qa(path: str | os.PathLike, *, model: str | os.PathLike | None = None,
           config: QAConfig = QAConfig()) -> dict[str, Any]:
    """The QA report of a file (see the module docstring and docs/labeler.md)."""
    path = Path(path)
    with Dataset.open(path) as ds:
        if ds.kind == "gestures":
            recognizer = load_recognizer(model) if model is not None else None
            report = qa_gestures(ds, config, recognizer)
        else:
            if model is not None:
                from labeler.edits import EditError

                raise EditError(f"{path}: --model checks gestures files; this is a mocap file")
            report = qa_mocap(ds)
        report = {"file": str(path), "kind": ds.kind, "reasons": REASONS, **report}
        if model is not None:
            report["model"] = str(model)
    return report
