"""The streaming gesture recogniser, in numpy: one frame in, class, progress and events out.

The network is the paper's causal 1-D convolution (``trainers/gesture.py`` trains it). Here it
runs without torch from a model bundle (``gesture.safetensors`` + ``gesture.json``):

- :class:`ConvNet` holds the weights and runs a whole sequence at once (``forward``);
- :class:`StreamingConvNet` runs the same maths one frame at a time. Each layer keeps a ring
  buffer of its last ``(kernel - 1) * dilation + 1`` inputs, so a frame costs one small
  matrix-vector product per layer, never a recomputation of the 16-frame window. The buffers
  start at zero, which is exactly the causal zero padding of the batch model;
- :class:`EventDetector` turns per-frame predictions into the paper's events: a gesture
  *begins* when it is detected with progress under 50 % and *ends* when its progress passes
  50 %;
- :class:`GestureRecognizer` chains features (``touche.features.gesture``), network and events.

Shapes: T frames, F features (14; 28 with the features' rates), C channels, K taps, L classes (9).
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

from touche import ToucheError
from touche.data import CLASSES, GestureStream
from touche.data.limits import hint, limit
from touche.features.gesture import (
    FeatureNormalizer,
    FeatureSpec,
    GestureFeatureStream,
    stream_features,
)
from touche.runtime.bundle import BundleError, load_model, meta_dict, meta_float, meta_int, meta_vector, tensor
from touche.runtime.kernels import HAVE_NUMBA, conv_stack

MODEL_NAME = "gesture"


# --- the network --------------------------------------------------------------------------
@dataclass(frozen=True)
class ConvLayer:
    weight: np.ndarray  # (C_out, C_in, K), as torch's Conv1d stores it
    bias: np.ndarray  # (C_out,)
    dilation: int

    @property
    def span(self) -> int:
        return (self.weight.shape[2] - 1) * self.dilation + 1


class ConvNet:
    """Causal dilated 1-D convolutions with ReLU, then a class head and a progress head.

    ``progress_layers``: the progress head's own stack over the same normalised features (the
    trainer's ``progress_dilations``); empty, both heads read ``layers`` (the paper's network).
    """

    def __init__(
        self,
        layers: list[ConvLayer],
        class_w: np.ndarray,
        class_b: np.ndarray,
        progress_w: np.ndarray,
        progress_b: np.ndarray,
        normalizer: FeatureNormalizer,
        progress_layers: list[ConvLayer] | None = None,
    ) -> None:
        self.layers = layers
        self.progress_layers = list(progress_layers or [])
        self.class_w, self.class_b = class_w, class_b  # (L, C), (L,)
        self.progress_w, self.progress_b = progress_w.reshape(-1), float(np.ravel(progress_b)[0])  # (C,), scalar
        self.normalizer = normalizer
        self.n_features = len(normalizer.mean)
        c_out = _chain(layers, "layer", self.n_features)
        c_progress = _chain(self.progress_layers, "progress layer", self.n_features) if self.progress_layers else c_out
        if class_w.shape != (len(CLASSES), c_out) or self.progress_w.shape != (c_progress,):
            raise ToucheError(f"gesture model heads {class_w.shape} / {progress_w.shape} do not fit {c_out} / {c_progress} channels")

    @property
    def stacks(self) -> list[list[ConvLayer]]:
        """The class layers, then the progress layers where they have their own."""
        return [self.layers, self.progress_layers] if self.progress_layers else [self.layers]

    @property
    def receptive_field(self) -> int:
        return 1 + max(sum(layer.span - 1 for layer in stack) for stack in self.stacks)

    @classmethod
    def from_tensors(cls, tensors: dict[str, np.ndarray], meta: dict[str, Any], where: str = "gesture model") -> ConvNet:
        """The network of a bundle, every number of its description checked against the tensors."""
        n_in = _feature_spec(meta, where).n_features  # the features the bundle reads: 14, or 28 with rates
        channels, kernel, dilations, p_channels, p_dilations = _architecture(tensors, meta, n_in, where)
        layers = _layers(tensors, "convs", channels, kernel, dilations, n_in, where)
        progress_layers = _layers(tensors, "pconvs", p_channels, kernel, p_dilations, n_in, where)
        head = p_channels if p_dilations else channels
        norm = meta_dict(meta, "normalization", where)
        normalizer = FeatureNormalizer(meta_vector(norm, "mean", n_in, where), meta_vector(norm, "std", n_in, where, positive=True))
        return cls(
            layers,
            tensor(tensors, "class_head.weight", (len(CLASSES), channels), where).astype(np.float64),
            tensor(tensors, "class_head.bias", (len(CLASSES),), where).astype(np.float64),
            tensor(tensors, "progress_head.weight", (1, head), where).astype(np.float64),
            tensor(tensors, "progress_head.bias", (1,), where).astype(np.float64),
            normalizer,
            progress_layers,
        )

    def forward(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whole sequence: (T, F) raw features -> logits (T, L), progress (T,)."""
        x = self.normalizer.apply(np.asarray(features, dtype=np.float64))  # (T, F)
        h = _forward_stack(self.layers, x)
        hp = _forward_stack(self.progress_layers, x) if self.progress_layers else h
        logits = h @ self.class_w.T + self.class_b
        progress = _sigmoid(hp @ self.progress_w + self.progress_b)
        return logits, progress


def _chain(layers: list[ConvLayer], what: str, c_in: int) -> int:
    """The channels out of a stack that starts from ``c_in`` features; refused where they do not chain."""
    for i, layer in enumerate(layers):
        if layer.weight.ndim != 3 or layer.weight.shape[1] != c_in or layer.bias.shape != (layer.weight.shape[0],):
            raise ToucheError(f"gesture model {what} {i} has weights {layer.weight.shape} that do not chain")
        c_in = layer.weight.shape[0]
    return c_in


def _layers(tensors: dict[str, np.ndarray], prefix: str, channels: int, kernel: int, dilations: list[int], c_in: int,
            where: str) -> list[ConvLayer]:
    layers = []
    for i, d in enumerate(dilations):
        weight = tensor(tensors, f"{prefix}.{i}.weight", (channels, c_in, kernel), where)
        bias = tensor(tensors, f"{prefix}.{i}.bias", (channels,), where)
        layers.append(ConvLayer(weight.astype(np.float64), bias.astype(np.float64), d))
        c_in = channels
    return layers


def _forward_stack(layers: list[ConvLayer], h: np.ndarray) -> np.ndarray:
    T = h.shape[0]
    for layer in layers:
        K, d = layer.weight.shape[2], layer.dilation
        pad = np.concatenate([np.zeros((layer.span - 1, h.shape[1])), h])  # causal zero padding
        taps = np.concatenate([pad[k * d : k * d + T] for k in range(K)], axis=1)  # (T, K*C_in)
        w = layer.weight.transpose(0, 2, 1).reshape(layer.weight.shape[0], -1)  # (C_out, K*C_in)
        h = np.maximum(taps @ w.T + layer.bias, 0.0)
    return h


class StreamingConvNet:
    """:class:`ConvNet` one frame at a time, with one ring buffer per layer.

    Layer i keeps its last ``span_i`` inputs as a (span_i, C_in) block, shifted by one row a
    frame, and its weights laid out over the whole block (zeros between dilated taps), so a
    frame costs one contiguous matrix-vector product per layer. Each block is followed by a
    constant 1 that carries the bias, the normalisation is folded into each stack's first layer,
    and each layer writes its output straight into the next layer's newest row (the last layer
    of a stack into its part of the heads' input): about ten numpy calls a frame and stack. A
    stack's first ring starts at the feature means (= 0 after normalisation) and the others at 0,
    exactly the batch model's causal zero padding. With numba (:attr:`compiled`) a frame is
    instead one compiled call per stack whose loops read only the K taps' rows of each ring
    (:func:`touche.runtime.kernels.conv_stack`); the numpy path stays as its twin.
    """

    compiled: bool = HAVE_NUMBA  # step through the compiled loops of touche.runtime.kernels

    def __init__(self, net: ConvNet, dtype: type = np.float32) -> None:
        self.net = net
        self.dtype = np.dtype(dtype)  # float32: the torch model's precision, twice as fast here
        stacks = net.stacks
        widths = [stack[-1].weight.shape[0] for stack in stacks]
        self._hidden = np.zeros(sum(widths) + 1, dtype=dtype)  # the stacks' outputs side by side, then 1
        self._hidden[-1] = 1.0
        c, L = widths[0], len(CLASSES)
        heads = np.zeros((L + 1, len(self._hidden)))
        heads[:L, :c], heads[:L, -1] = net.class_w, net.class_b
        p0 = c if len(stacks) > 1 else 0  # where the progress head's input starts
        heads[L, p0 : p0 + len(net.progress_w)], heads[L, -1] = net.progress_w, net.progress_b
        self._heads = np.ascontiguousarray(heads, dtype=dtype)  # (L + 1, H + 1)
        self._out = np.zeros(self._heads.shape[0], dtype=dtype)
        self._first_rings: list[np.ndarray] = []
        self._other_rings: list[np.ndarray] = []
        self._plans: list[list[tuple]] = []  # per stack: (shift source, target, weights, block, output)
        self._compiled_plans: list[tuple] = []  # per stack: conv_stack's arguments after the row
        offset = 0
        for stack, width in zip(stacks, widths):
            plan, compiled = self._build(stack, self._hidden[offset : offset + width], dtype)
            self._plans.append(plan)
            self._compiled_plans.append(compiled)
            offset += width
        self.reset()

    def _build(self, layers: list[ConvLayer], output: np.ndarray, dtype) -> tuple[list[tuple], tuple]:
        """One stack's rings and weights: its numpy plan and its compiled plan."""
        norm = self.net.normalizer
        rings, weights, flats = [], [], []
        for i, layer in enumerate(layers):
            c_out, c_in, _ = layer.weight.shape
            w = np.zeros((c_out, layer.span, c_in))
            w[:, :: layer.dilation, :] = layer.weight.transpose(0, 2, 1)  # taps oldest first
            b = layer.bias.copy()
            if i == 0:  # fold (x - mean) / std into the first layer
                w = w / norm.std
                b = b - np.einsum("osc,c->o", w, norm.mean)
            weights.append(np.ascontiguousarray(np.concatenate([w.reshape(c_out, -1), b[:, None]], axis=1), dtype=dtype))
            flat = np.zeros(layer.span * c_in + 1, dtype=dtype)
            flat[-1] = 1.0
            flats.append(flat)
            rings.append(flat[:-1].reshape(layer.span, c_in))
        self._first_rings.append(rings[0])
        self._other_rings += rings[1:]
        # (shift source, shift target, weights, block, where this layer's output goes) as persistent views
        targets = [r[-1] for r in rings[1:]] + [output]
        plan = [(ring[1:], ring[:-1], w, flat, target) for ring, w, flat, target in zip(rings, weights, flats, targets)]
        # the compiled path (touche.runtime.kernels.conv_stack): per layer only the K taps' rows,
        # as (K, C_in, C_out) taps oldest first and the bias, both taken from the folded weights;
        # each layer writes its output row into the next ring (shifted first) or the heads' input
        taps, biases = [], []
        for layer, w in zip(layers, weights):
            c_out, c_in, _ = layer.weight.shape
            full = w[:, :-1].reshape(c_out, layer.span, c_in)
            taps.append(np.ascontiguousarray(full[:, :: layer.dilation, :].transpose(1, 2, 0)))
            biases.append(np.ascontiguousarray(w[:, -1]))
        dilations = np.array([layer.dilation for layer in layers], dtype=np.int64)
        return plan, (tuple(rings), tuple(taps), tuple(biases), dilations, output)

    def reset(self) -> None:
        for ring in self._first_rings:
            ring[:] = self.net.normalizer.mean  # normalises to the zero padding
        for ring in self._other_rings:
            ring[:] = 0.0

    def step(self, features: np.ndarray) -> tuple[np.ndarray, float]:
        """One frame: (F,) raw features -> logits (L,), progress."""
        if self.compiled and HAVE_NUMBA:
            for rings, taps, biases, dilations, output in self._compiled_plans:
                conv_stack(features, rings, taps, biases, dilations, output)
        else:
            for ring, plan in zip(self._first_rings, self._plans):
                np.copyto(plan[0][1], plan[0][0])  # overlapping shift by one row (numpy buffers overlaps)
                ring[-1] = features
                for i, (_src, _dst, w, flat, target) in enumerate(plan):
                    if i + 1 < len(plan):
                        np.copyto(plan[i + 1][1], plan[i + 1][0])  # make room in the next ring first
                    np.dot(w, flat, out=target)
                    np.maximum(target, 0.0, out=target)
        out = np.dot(self._heads, self._hidden, out=self._out)
        return out[:-1].astype(np.float64), 0.5 + 0.5 * math.tanh(0.5 * float(out[-1]))


_CONV_KEY = re.compile(r"(p?convs)\.(\d+)\.")
MAX_CHANNELS = 4096


def _architecture(tensors: dict[str, np.ndarray], meta: dict[str, Any], n_in: int, where: str) -> tuple[int, int, list[int], int, list[int]]:
    """(channels, kernel size, dilations, progress channels, progress dilations) of a bundle
    that reads ``n_in`` features, checked before anything is allocated; no progress dilations:
    the heads share the layers."""
    arch = meta_dict(meta, "architecture", where)
    for key, n in (("in_features", n_in), ("n_classes", len(CLASSES))):
        if key in arch:  # written by the trainer; the tensors' shapes are checked either way
            meta_int(arch, key, n, n, where)
    channels = meta_int(arch, "channels", 1, MAX_CHANNELS, where)
    kernel = meta_int(arch, "kernel_size", 1, limit("max_kernel_size"), where)
    dilations = _dilations(arch, "dilations", 1, where)
    p_dilations = _dilations(arch, "progress_dilations", 0, where) if "progress_dilations" in arch else []
    p_channels = meta_int(arch, "progress_channels", 1, MAX_CHANNELS, where) if p_dilations else 0
    for prefix, what, key, n in (("convs", "", "dilations", len(dilations)),
                                 ("pconvs", "progress ", "progress_dilations", len(p_dilations))):
        layers = {int(m.group(2)) for k in tensors if (m := _CONV_KEY.match(k)) and m.group(1) == prefix}
        if layers != set(range(n)):
            raise BundleError(where, f"the weights hold {len(layers)} {what}convolution layers but {key} lists {n}")
    # the streaming rings hold span x C_in x C_out weights per layer: bound them before building
    cells = sum(((kernel - 1) * d + 1) * (n_in if i == 0 else c) * c
                for c, ds in ((channels, dilations), (p_channels, p_dilations)) for i, d in enumerate(ds))
    if cells > limit("max_streaming_weights"):
        raise BundleError(where, f"the streaming network would hold {cells:,} weights ({hint('max_streaming_weights')})")
    return channels, kernel, dilations, p_channels, p_dilations


def _dilations(arch: dict[str, Any], key: str, fewest: int, where: str) -> list[int]:
    raw = arch.get(key)
    if not isinstance(raw, list) or not fewest <= len(raw) <= limit("max_layers"):
        raise BundleError(where, f"{key} must be a list of {fewest}..{limit('max_layers')} integers")
    return [meta_int({"dilation": d}, "dilation", 1, limit("max_dilation"), where) for d in raw]


def _events(meta: dict[str, Any], where: str) -> EventConfig:
    """The bundle's event settings, every field of :class:`EventConfig` checked against its
    range (``EVENT_LIMITS``); an absent one takes its default."""
    d = meta.get("events") or {}
    if not isinstance(d, dict):
        raise BundleError(where, "events must be a JSON object")
    values: dict[str, Any] = {}
    for f in fields(EventConfig):
        lo, hi = EVENT_LIMITS[f.name]
        given = {f.name: d.get(f.name, f.default)}
        values[f.name] = (meta_int(given, f.name, lo, hi, where) if f.type == "int"
                          else meta_float(given, f.name, lo, hi, where))
    return EventConfig(**values)


def _feature_spec(meta: dict[str, Any], where: str) -> FeatureSpec:
    d = meta_dict(meta, "features", where)
    meta_float(d, "fps", 1.0, 10_000.0, where)
    meta_float(d, "head_time_constant_s", 1e-3, 1e3, where)
    names = d.get("names")
    if names is not None and not (isinstance(names, list) and all(isinstance(n, str) for n in names)):
        raise BundleError(where, "features names must be a list of feature names")
    return FeatureSpec.from_dict(d)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 + 0.5 * np.tanh(0.5 * x)  # = 1 / (1 + e^-x), without overflow for large |x|


def softmax(logits: np.ndarray) -> np.ndarray:
    z = np.exp(logits - logits.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


# --- events -------------------------------------------------------------------------------
@dataclass(frozen=True)
class EventConfig:
    """When predictions become events (stored in the bundle JSON, editable there)."""

    split: float = 0.5  # progress below: a gesture may begin; above: it ends (the paper's 50 %)
    min_confidence: float = 0.0  # class probability needed to count as detected
    hold_frames: int = 2  # frames a class must persist before it counts (debounce)
    rebound_frames: int = 0  # fewer frames than this after a gesture is lost, its own class or the opposite one does not begin


# the range a bundle may give each EventConfig field (a field without one fails the loader's test)
EVENT_LIMITS = {"split": (0.0, 1.0), "min_confidence": (0.0, 1.0), "hold_frames": (1, 10_000), "rebound_frames": (0, 10_000)}


@dataclass(frozen=True)
class GestureEvent:
    kind: str  # "begin" or "end"
    label: int  # class index 1..8
    frame: int  # frame index since the recogniser's start (or reset)
    progress: float
    confidence: float
    complete: bool = True  # False for an "end" because the gesture was lost before 50 %

    @property
    def name(self) -> str:
        return CLASSES[self.label]


class EventDetector:
    """The paper's begin / end events over per-frame class and progress.

    - idle, class c detected (``hold_frames`` in a row) with progress < split when its run
      began: **begin** c (the hold only debounces: a strike first seen before the split
      begins even when the hold ends just past it, as it does on fast real strikes);
    - c active and detected with progress > split: **end** c (complete);
    - c active, then "none" or another class detected before its end: **end** c, incomplete
      (and another class under split begins at once);
    - a class first detected already past the split is taken as seen: no begin, no end; unless,
      still held, its progress falls under the split: then it begins there. A strike's first
      frames can still read the stillness before it as a strike's end (on a real fast cut the
      progress read 0.85 where the class was first seen and 0.43 six frames on);
    - so is, for good (it does not begin later), less than ``rebound_frames`` after a gesture was
      lost (to "none" or another class), its own class or the opposite one (``opposite_class``):
      the blade swinging back through the follow-through and the recovery is no new strike.
    """

    def __init__(self, config: EventConfig | None = None) -> None:
        self.config = config or EventConfig()
        self.reset()

    def reset(self) -> None:
        self.frame = -1
        self.active = 0  # the gesture currently followed (0: none)
        self.ended = True
        self._cand = 0
        self._count = 0
        self._cand_progress = 0.0  # the progress when the candidate's run began
        self._lost = (0, -(10**9))  # the last gesture followed and the frame it was lost
        self._seen = False  # the class followed was taken as seen past the split (it may still begin)

    def update(self, label: int, confidence: float, progress: float) -> list[GestureEvent]:
        cfg = self.config
        self.frame += 1
        if confidence < cfg.min_confidence:
            label = 0
        if label == self._cand:
            self._count += 1
        else:
            self._cand, self._count, self._cand_progress = label, 1, progress
        if self._count < cfg.hold_frames:
            return []
        events: list[GestureEvent] = []
        if label == self.active:
            if label and not self.ended and progress > cfg.split:
                events.append(GestureEvent("end", label, self.frame, progress, confidence))
                self.ended = True
            elif label and self._seen and progress < cfg.split:  # seen too late after all: it begins now
                events.append(GestureEvent("begin", label, self.frame, progress, confidence))
                self.ended, self._seen = False, False
            return events
        # "none" or a new class: the gesture followed is lost
        if self.active:
            if not self.ended:
                events.append(GestureEvent("end", self.active, self.frame, progress, confidence, complete=False))
            self._lost = (self.active, self.frame)
        self.active, self.ended, self._seen = label, True, False
        if label and not self._rebound(label):
            if self._cand_progress < cfg.split:
                events.append(GestureEvent("begin", label, self.frame, progress, confidence))
                self.ended = False
            else:
                self._seen = True
        return events

    def _rebound(self, label: int) -> bool:
        last, frame = self._lost
        return bool(last) and self.frame - frame < self.config.rebound_frames and label in (last, opposite_class(last))


def opposite_class(label: int) -> int:
    """The class striking the other way (``up`` <-> ``down``, ``right`` <-> ``left``, ...)."""
    return (int(label) + 3) % 8 + 1 if label else 0


def detect_events(probs: np.ndarray, progress: np.ndarray, config: EventConfig | None = None) -> list[GestureEvent]:
    """Events of a whole sequence of predictions (T, L) and (T,)."""
    det = EventDetector(config)
    labels = np.argmax(probs, axis=1)
    conf = probs[np.arange(len(labels)), labels]
    out: list[GestureEvent] = []
    for lab, c, p in zip(labels.tolist(), conf.tolist(), np.asarray(progress).tolist()):
        out += det.update(lab, c, p)
    return out


# --- the recogniser -----------------------------------------------------------------------
@dataclass
class Recognition:
    """The recogniser's answer for one frame."""

    probs: np.ndarray  # (L,)
    progress: float
    events: list[GestureEvent] = field(default_factory=list)

    @property
    def label(self) -> int:
        return int(np.argmax(self.probs))

    @property
    def name(self) -> str:
        return CLASSES[self.label]


class GestureRecognizer:
    """Head and hand poses in, one frame at a time; class, progress and events out."""

    def __init__(self, net: ConvNet, spec: FeatureSpec, events: EventConfig | None = None, meta: dict | None = None) -> None:
        self.net = net
        self.spec = spec
        self.meta = meta or {}
        self.features = GestureFeatureStream(spec)
        self.stream = StreamingConvNet(net)
        self.events = EventDetector(events)

    @classmethod
    def load(cls, run_dir: str | os.PathLike, name: str = MODEL_NAME, events: EventConfig | None = None) -> GestureRecognizer:
        """From a run folder's bundle (no torch, nothing executed from the files).

        ``run_dir`` may also be a ``touche train all`` run, whose recogniser is in ``RUN/gesture/``.
        """
        if not os.path.isfile(os.path.join(run_dir, f"{name}.json")) and os.path.isfile(os.path.join(run_dir, name, f"{name}.json")):
            run_dir = os.path.join(run_dir, name)  # a train-all run folder
        tensors, meta = load_model(run_dir, name)
        where = os.path.join(str(run_dir), f"{name}.json")
        if meta.get("model") != "gesture-conv1d":
            raise BundleError(where, f"is a {meta.get('model')!r} model, not a gesture recogniser")
        if meta.get("classes") != list(CLASSES):
            raise BundleError(where, "its classes differ from the schema's nine")
        try:
            net = ConvNet.from_tensors(tensors, meta, where)
            spec = _feature_spec(meta, where)
            config = events or _events(meta, where)
        except BundleError:
            raise
        except ToucheError as e:
            raise BundleError(where, str(e)) from None
        return cls(net, spec, config, meta)

    def reset(self) -> None:
        self.features.reset()
        self.stream.reset()
        self.events.reset()

    def step_features(self, features: np.ndarray) -> Recognition:
        logits, progress = self.stream.step(features)
        probs = softmax(logits)
        label = int(np.argmax(probs))
        return Recognition(probs, float(progress), self.events.update(label, float(probs[label]), float(progress)))

    def update(self, head: np.ndarray, left: np.ndarray, right: np.ndarray) -> Recognition:
        """One frame of (7,) poses x y z qx qy qz qw."""
        return self.step_features(self.features.update(head, left, right))

    def run(self, stream: GestureStream) -> dict[str, Any]:
        """A whole stream at once (same numbers as frame by frame): probs, progress, events."""
        logits, progress = self.net.forward(stream_features(stream, self.spec))
        probs = softmax(logits)
        return {"probs": probs, "progress": progress, "events": detect_events(probs, progress, self.events.config)}

    def describe(self) -> dict[str, Any]:
        return {"receptive_field": self.net.receptive_field, "features": self.spec.to_dict(), "events": asdict(self.events.config)}
