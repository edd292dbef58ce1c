"""Background jobs: a worker from a JSON spec, events back, commands in, crashes reported."""

from __future__ import annotations

import gc
import time

import pytest

from touche.live import Job, JobError


def _until(job: Job, cond, timeout: float = 20.0) -> list[dict]:
    seen = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        seen += job.poll()
        if cond(seen):
            return seen
        time.sleep(0.01)
    raise AssertionError(f"timed out; events {seen[-5:]}, state {job.state}, stderr {job.stderr_tail()[-3:]}")


def test_events_result_and_subscribers():
    job = Job("touche.live.examples:count", {"n": 5, "print_too": True})
    heard = []
    job.subscribe(heard.append)
    job.start()
    events = _until(job, lambda ev: any(e["type"] == "exit" for e in ev))
    kinds = [e["type"] for e in events]
    assert kinds[0] == "started" and kinds.count("progress") == 5 and kinds[-2:] == ["result", "exit"]
    assert [e["step"] for e in events if e["type"] == "progress"] == [1, 2, 3, 4, 5]
    assert job.state == "finished" and job.result["counted"] == 5 and job.returncode == 0
    assert heard == events
    assert any("step 4" in line for line in job.stderr_tail())  # prints went to stderr
    with pytest.raises(JobError):
        job.start()


def test_pause_resume_and_cancel():
    job = Job("touche.live.examples:count", {"n": 100000, "interval_s": 0.005}).start()
    _until(job, lambda ev: any(e["type"] == "progress" for e in ev))
    assert job.pause()
    ev = _until(job, lambda ev: any(e["type"] == "paused" for e in ev))
    time.sleep(0.3)
    assert not [e for e in job.poll() if e["type"] == "progress"][1:]  # at most the step in flight
    job.resume()
    _until(job, lambda ev: any(e["type"] == "progress" for e in ev))
    job.cancel()
    ev = _until(job, lambda ev: any(e["type"] == "exit" for e in ev))
    assert job.state == "cancelled" and "cancelled" in [e["type"] for e in ev]
    assert not job.running


def test_one_line_errors_and_crashes_are_reported():
    bad = Job("touche.live.examples:fail", {"message": "x.h5: not HDF5"}).start()
    _until(bad, lambda ev: any(e["type"] == "exit" for e in ev))
    assert bad.state == "failed" and bad.error == "x.h5: not HDF5" and bad.returncode == 2
    crash = Job("touche.live.examples:die").start()
    _until(crash, lambda ev: any(e["type"] == "exit" for e in ev))
    assert crash.state == "failed" and "stopped unexpectedly (signal 11)" in crash.error


@pytest.mark.parametrize("target", ["os:system", "touche.live.job:Job", "touche.live.examples:nothing", "nonsense"])
def test_only_marked_project_functions_can_be_started(target):
    job = Job(target).start()
    _until(job, lambda ev: any(e["type"] == "exit" for e in ev))
    assert job.state == "failed" and "job target" in job.error


def test_a_dropped_handle_cancels_its_worker():
    job = Job("touche.live.examples:count", {"n": 100000, "interval_s": 0.01}).start()
    _until(job, lambda ev: any(e["type"] == "progress" for e in ev))
    proc = job._proc
    del job
    gc.collect()
    assert proc.wait(timeout=15) == 0  # stdin closed -> cancel -> a clean exit


def test_a_target_catches_the_cancel_its_context_raises():
    # the worker runs as __main__; the context a target gets must raise touche.live.Cancelled
    job = Job("touche.live.examples:count", {"n": 100000, "interval_s": 0.005, "catch_cancel": True}).start()
    _until(job, lambda ev: any(e["type"] == "progress" for e in ev))
    job.cancel()
    _until(job, lambda ev: any(e["type"] == "exit" for e in ev))
    assert job.state == "finished" and job.result["caught_cancel"] is True
