"""Player sources for a fight, from a short spec string (the ``--player`` option).

| spec | source |
| --- | --- |
| ``simulated``, ``sparring`` | the sparring virtual player (:mod:`play.sparring`) |
| ``replay:FILE.h5[:STREAM]`` | a recorded gestures stream (``collector.devices.replay``), or the player of a recorded fight file |
| ``udp:PORT`` / ``udp:HOST:PORT`` | poses from a game engine (``collector.devices.udp``), live |
| ``openvr`` | SteamVR headset and controllers (``collector.devices.openvr``), live |

Every source follows the device protocol of ``collector.devices.base``; a source is *live*
when its clock is the wall clock (a fight with it runs in real time). Sources are passed into
the Play model, never imported by a view.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from collector.devices import backend_info, open_device
from collector.devices.base import BackendInfo, DeviceUnavailable, Sample
from play.sparring import SparringPlayer, SparringStyle
from touche import ToucheError
from touche.data import Dataset, DatasetError
from touche.data.fight import is_fight, read_fight

LIVE = ("udp", "openvr")
# the player picker's choices, in its order: (kind, what it is)
PLAYERS = (("sparring", "the sparring virtual player: strikes at random, parries the character's attacks"),
           ("replay", "a recorded gestures stream (or the player of a fight file), replayed"),
           ("udp", "poses streamed by a game engine over UDP, live"),
           ("openvr", "a SteamVR headset and controllers, live"))


def parse_spec(spec: str) -> dict[str, Any]:
    """``{"kind": ..., ...}`` of a player spec string; raises ToucheError on a bad one."""
    kind, _, rest = str(spec).partition(":")
    if kind in ("simulated", "sparring") and not rest:
        return {"kind": "sparring"}
    if kind == "replay" and rest:
        path, _, stream = rest.partition(":")
        return {"kind": "replay", "path": path, "stream": stream or None}
    if kind == "udp" and rest:
        host, _, port = rest.rpartition(":")
        try:
            return {"kind": "udp", "host": host or "127.0.0.1", "port": int(port)}
        except ValueError:
            pass
    if kind == "openvr" and not rest:
        return {"kind": "openvr"}
    raise ToucheError(f"--player {spec!r}: expected simulated, sparring, replay:FILE.h5[:STREAM], udp:PORT or openvr")


def player_choices() -> list[BackendInfo]:
    """Every kind of player with its availability and, when it cannot be used, why (the device
    backends' own reasons: ``collector.devices.backend_info``)."""
    out = []
    for kind, text in PLAYERS:
        info = BackendInfo(kind, True) if kind == "sparring" else backend_info(kind)
        out.append(BackendInfo(kind, info.available, info.reason, text))
    return out


def open_source(spec: str | dict[str, Any], *, seed: int = 0, height_m: float = 1.75, handedness: str = "right",
                blade_m: float = 1.0, sparring: dict[str, Any] | None = None):
    """An opened device for ``spec`` (a string or :func:`parse_spec`'s dict)."""
    d = parse_spec(spec) if isinstance(spec, str) else dict(spec)
    kind = d["kind"]
    if kind == "sparring":
        dev = SparringPlayer(SparringStyle.from_dict(sparring or {}), seed=seed, height_m=height_m,
                             handedness=handedness, blade_m=blade_m)
    elif kind == "replay":
        dev = FightPlayerReplay(d["path"]) if is_fight(d["path"]) else open_device("replay", path=d["path"], stream=d["stream"])
    elif kind == "udp":
        dev = open_device("udp", host=d["host"], port=d["port"])
    else:
        dev = open_device(kind)
    try:
        dev.open()
    except DeviceUnavailable as e:
        raise ToucheError(f"player {kind}: {e}") from None
    return dev


def player_of(spec: str | dict[str, Any]) -> dict[str, Any]:
    """What a recorded source knows of its player: ``handedness`` and ``height_m`` (empty when
    the source does not say: live devices, the sparring player)."""
    d = parse_spec(spec) if isinstance(spec, str) else dict(spec)
    if d["kind"] != "replay" or not Path(d["path"]).is_file():
        return {}
    if is_fight(d["path"]):
        with h5py.File(d["path"], "r") as h5:
            config = json.loads(_text(h5.attrs.get("config", "{}")) or "{}")
        return {k: config[k] for k in ("handedness",) if k in config}
    try:
        with Dataset.open(d["path"], kind="gestures") as ds:
            name = d["stream"] or (ds.names() or [None])[0]
            info = ds.info(name) if name in ds.names() else {}
    except DatasetError:
        return {}
    return {k: info[k] for k in ("handedness", "height_m") if k in info}


def is_live(device) -> bool:
    return getattr(device, "name", "") in LIVE


def _text(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


class FightPlayerReplay:
    """The player of a recorded fight as a source: the same input for another preset."""

    name = "replay"

    def __init__(self, path: str) -> None:
        self.path = path
        rec = read_fight(path)
        self._t = rec["player/t"]
        self._poses = np.stack([rec["player/head"], rec["player/left"], rec["player/right"]], axis=1).astype(np.float64)
        self._tracked, self._button = rec["player/tracked"], rec["player/button"]
        self.finished = False

    def open(self) -> None:
        if len(self._t) == 0:
            raise DeviceUnavailable(f"{self.path}: the fight has no frames")

    def close(self) -> None:
        pass

    @property
    def duration(self) -> float:
        return float(self._t[-1]) if len(self._t) else 0.0

    def read_many(self, ts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts = np.atleast_1d(np.asarray(ts, np.float64))
        if ts[-1] > self._t[-1]:
            self.finished = True
        i = np.clip(np.searchsorted(self._t, ts + 1e-9, side="right") - 1, 0, len(self._t) - 1)
        return self._poses[i], self._tracked[i], self._button[i]

    def read(self, t: float) -> Sample:
        poses, tracked, button = self.read_many([t])
        return Sample(t=float(t), poses=poses[0], tracked=tracked[0], button=bool(button[0]))
