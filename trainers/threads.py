"""CPU threads of a training process: torch's and the BLAS library's that numpy uses.

Both trainers run numpy next to torch (the defence trainer rolls its model out with the numpy
runtime every few hundred steps; both validate and tune on it). numpy's OpenBLAS starts a
thread per core by default; on a busy 2-core machine those threads spin against torch's and
the other processes', and a batched rollout step runs ~20x slower than on one thread
(``bench/bench_training.py``). So training gives numpy the same thread budget as torch.

Torch-free (``threadpoolctl`` only), so that evaluation uses it too.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from threadpoolctl import threadpool_limits


@contextlib.contextmanager
def blas_threads(n: int | None) -> Iterator[None]:
    """numpy's BLAS limited to ``n`` threads inside the block (None: left as it is)."""
    if n is None:
        yield
        return
    with threadpool_limits(limits=max(1, int(n)), user_api="blas"):
        yield
