"""The fuzz worker: a long-lived process that runs one case at a time under resource limits.

``python -m tests.fuzz.worker RSS_MB CPU_S`` imports every reader, warms each target up on a
valid seed (numba's first compile is not a case), then caps its address space at its size so
far plus RSS_MB (``RLIMIT_AS``). For each request line ``{"target", "path"}`` it sets a CPU
limit of CPU_S seconds beyond what it has used (``RLIMIT_CPU``: a spinning case is killed by
SIGXCPU), runs the target and answers one JSON line: the outcome (``ok``, ``error`` for the
reader's documented one-line error, ``invalid`` for data accepted although invalid,
``traceback``, ``memory``), the seconds taken and the peak resident memory of the case (this
process and the isolated HDF5 reader together; Linux ``VmHWM``, reset before each case).
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time
import traceback
from pathlib import Path


def _status_kb(pid: int | str, key: str) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith(key + ":"))
    except (OSError, StopIteration):
        return 0


def _reset_peak(pid: int | str) -> None:
    try:
        with open(f"/proc/{pid}/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _probe_pid() -> int | None:
    from touche.data import probe

    proc = probe._SERVER._proc  # the isolated HDF5 reader of this process, if started
    return proc.pid if proc is not None and proc.poll() is None else None


def peak_kb() -> int:
    """Peak RSS of this process plus its HDF5 reader since the last :func:`reset`."""
    child = _probe_pid()
    return _status_kb("self", "VmHWM") + (_status_kb(child, "VmHWM") if child else 0)


def reset() -> None:
    _reset_peak("self")
    child = _probe_pid()
    if child:
        _reset_peak(child)


def run_one(target: str, path: Path) -> dict:
    from tests.fuzz.targets import ERRORS, TARGETS, Invalid

    try:
        TARGETS[target](path)
        return {"outcome": "ok"}
    except MemoryError:
        return {"outcome": "memory", "message": "MemoryError"}
    except Invalid as e:
        return {"outcome": "invalid", "message": str(e)}
    except ERRORS[target] as e:
        text = str(e)
        if "\n" in text or str(path) not in text:
            return {"outcome": "traceback", "message": f"an error that is not one line naming the file: {text!r}"}
        return {"outcome": "error", "message": text}
    except Exception as e:  # any other exception is the failure being looked for
        tb = traceback.extract_tb(e.__traceback__)[-1]
        return {"outcome": "traceback", "message": f"{type(e).__name__}: {str(e)[:300]} ({Path(tb.filename).name}:{tb.lineno})"}


def _warm_up(seeds: dict) -> None:
    for target, paths in seeds.items():
        for p in paths:
            result = run_one(target, Path(p))
            if result["outcome"] != "ok":
                raise SystemExit(f"seed {p} of {target} is not read cleanly: {result}")


def main(argv: list[str]) -> int:
    rss_mb, cpu_s = int(argv[0]), float(argv[1])
    seeds = json.loads(argv[2])
    out = os.fdopen(os.dup(1), "w")  # replies only; whatever a library prints goes to stderr
    os.dup2(2, 1)
    _warm_up(seeds)
    cap = _status_kb("self", "VmSize") * 1024 + rss_mb * (1 << 20)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    print(json.dumps({"ready": True}), file=out, flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        used = sum(resource.getrusage(resource.RUSAGE_SELF)[:2])
        resource.setrlimit(resource.RLIMIT_CPU, (int(used + cpu_s) + 1, resource.RLIM_INFINITY))
        reset()
        t0 = time.perf_counter()
        reply = run_one(req["target"], Path(req["path"]))
        reply["seconds"] = time.perf_counter() - t0
        reply["peak_kb"] = peak_kb()
        print(json.dumps(reply), file=out, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
