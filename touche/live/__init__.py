"""Background work, Qt-free: worker processes started from JSON specs, and shared-memory rings.

Every page that runs something long (Record's sampler, Import, Train, Play) uses the same two
pieces: a :class:`Job` (a worker process that reports JSON-line events and takes commands) and,
where the worker streams frames faster than events should carry them, a :class:`SharedRing` of
fixed-layout rows that the model reads on its own timer.
"""

from touche.live.job import FINAL, Job, JobError
from touche.live.ring import RingError, RingLayout, SharedRing, new_ring_path, ring_dir
from touche.live.worker import Cancelled, JobContext, job_target

__all__ = ["FINAL", "Cancelled", "Job", "JobContext", "JobError", "RingError", "RingLayout", "SharedRing",
           "job_target", "new_ring_path", "ring_dir"]
