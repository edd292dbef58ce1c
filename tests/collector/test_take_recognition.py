"""The model's feedback while recording: judging takes from the recogniser's begin events."""

from __future__ import annotations

import h5py
import numpy as np

from collector.session import Session, SessionConfig
from collector.take_recognition import LIVE_RECOGNITION, RECOGNITION_DTYPE, TakeRecognition, _Take, judge_take
from touche.live import SharedRing
from touche.runtime.recognizer import EventConfig, GestureEvent, Recognition


class ScriptedRecognizer:
    """Stands in for ``GestureRecognizer``: class ``c`` from frame ``a`` to ``b`` (begin at ``a``)."""

    def __init__(self, script: list[tuple[int, int, int]]) -> None:
        self.script = script
        self.events = type("E", (), {"config": EventConfig(hold_frames=2)})()
        self.meta = {"model": "scripted"}
        self.frame = -1

    def describe(self) -> dict:
        return {"events": {"hold_frames": 2}}

    def update(self, head, left, right) -> Recognition:
        self.frame += 1
        probs = np.full(9, 0.01)
        events = []
        for a, b, c in self.script:
            if a <= self.frame < b:
                probs[c] = 0.9
                if self.frame == a:
                    events.append(GestureEvent("begin", c, self.frame, 0.2, 0.9))
        return Recognition(probs / probs.sum(), (self.frame % 50) / 50, events)


def _cols(i0: int, k: int) -> dict:
    pose = np.tile([0, 1.6, 0, 0, 0, 0, 1.0], (k, 1))
    return {"t": (i0 + np.arange(k)) / 90, "head": pose, "left": pose, "right": pose}


def test_a_take_is_recognised_by_a_begin_of_its_class_in_time():
    take = _Take(index=0, start=100, stop=150, prompted=3, label=3)
    lead = 18
    r = judge_take(take, [(110, 3, 0.25, 0.8)], lead)
    assert r["recognised"] and r["class"] == 3 and r["begin"] == 110
    assert abs(r["begin_progress"] - 10 / 49) < 1e-3 and r["model_progress"] == 0.25
    assert judge_take(take, [(90, 3, 0.1, 0.8)], lead)["begin_progress"] == 0.0  # moving before the press counts
    assert not judge_take(take, [(70, 3, 0.1, 0.8)], lead)["recognised"]  # too early: another strike
    assert not judge_take(take, [(150, 3, 0.1, 0.8)], lead)["recognised"]  # after the release: too late
    wrong = judge_take(take, [(105, 5, 0.1, 0.8), (130, 3, 0.3, 0.8)], lead)
    assert wrong["recognised"] and wrong["begin"] == 130  # the right class, later, still counts
    missed = judge_take(take, [(105, 5, 0.1, 0.8)], lead)
    assert not missed["recognised"] and missed["class"] == 5 and abs(missed["begin_progress"] - 5 / 49) < 1e-3
    nothing = judge_take(take, [], lead)
    assert nothing["class"] == 0 and nothing["begin"] == -1 and nothing["begin_progress"] is None


def test_takes_are_judged_once_their_end_is_seen_and_go_into_the_file(tmp_path):
    live = SharedRing(tmp_path / "live", LIVE_RECOGNITION, 500, create=True)
    judge = TakeRecognition(ScriptedRecognizer([(105, 140, 3), (300, 330, 6)]), fps=90.0, run="r", live=live)
    judge.add_take(0, 100, 150, 3, 3)
    judge.add_take(1, 290, 340, 7, 7)
    assert judge.feed(0, _cols(0, 150)) == []  # the end of take 0 is seen, but not the frames after it
    (first,) = judge.feed(150, _cols(150, 10))
    assert first["index"] == 0 and first["recognised"] and abs(first["begin_progress"] - 5 / 49) < 1e-3
    assert judge.feed(160, _cols(160, 100)) == []
    (second,) = judge.finish(260)  # the recording ended before take 1's end was seen
    assert not second["recognised"] and second["class"] == 0
    got = live.latest(3)
    assert got["t"].tolist() == [257 / 90, 258 / 90, 259 / 90] and live.count == 260
    path = tmp_path / "g.h5"
    with h5py.File(path, "w") as f:
        f.create_group("streams").create_group("s")
    judge.write(path, "s")
    with h5py.File(path) as f:
        rows = f["streams/s/take_recognition"][()]
        assert rows.dtype == RECOGNITION_DTYPE and '"run": "r"' in f["streams/s"].attrs["recognizer"]
    assert rows["recognised"].tolist() == [1, 0] and rows["begin"].tolist() == [105, -1]
    assert np.isnan(rows["begin_progress"][1]) and rows["start"].tolist() == [100, 290]
    live.unlink()


def test_more_of_the_weak_classes_asks_again_what_the_model_missed():
    session = Session(config=SessionConfig(reps=1, classes=(2, 5), more_of_weak=1))
    session.start(0.0)
    frame = 0
    while session.state != "prompt":
        frame += 1
        session.step(frame, frame / 90, False)
    session.step(frame + 1, (frame + 1) / 90, True)
    session.step(frame + 40, (frame + 40) / 90, False)  # a good take of the first class
    (take,) = session.takes
    assert session.total_takes == 2
    assert not session.on_recognition(0, True)  # recognised: nothing to add
    assert session.on_recognition(0, False) and session.total_takes == 3
    assert session.plan[-1] == take.label or session.plan[-2] == take.label
    assert not session.on_recognition(0, False)  # at most more_of_weak extra takes per class
    assert session.total_takes == 3
    off = Session(config=SessionConfig(reps=1, classes=(2, 5)))
    off.takes = list(session.takes)
    assert not off.on_recognition(0, False)  # the option is off by default
