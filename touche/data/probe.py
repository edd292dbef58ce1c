"""The first read of an HDF5 file happens in a child process that may hang or crash alone.

Some damage makes libhdf5 spin forever (a corrupt variable-length string length), crash, or
ask for more memory than the machine has; none of that can be caught inside the process
that reads, and a stuck C call cannot be interrupted. So the first time a process opens a file
that it did not write itself, one long-lived child (``python -m touche.data.probe``) opens it
under a memory cap, validates it as :meth:`Dataset.open` and :meth:`Dataset.check` do, and
reads every attribute and dataset (:func:`touche.data.h5checks.read_everything`). The caller
waits at most ``hdf5_timeout_s`` (+1 s per 5 MB); a child that times out, crashes or runs out
of memory is replaced, and the caller gets one :class:`DatasetError` line.

A file passes once per process and version: the verdict is kept under its real path with its
inode, size and times; a file this process committed itself (:func:`trust`) needs no child.
``TOUCHE_HDF5_ISOLATION=0`` reads in-process instead (trusted data only; docs/security.md).
"""

from __future__ import annotations

import atexit
import json
import os
import select
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

from touche.data.h5checks import DatasetError
from touche.data.limits import limit

_STARTUP_S = 60.0  # importing numpy and h5py on a busy machine
_BYTES_PER_EXTRA_SECOND = 5_000_000


def _signature(path: Path) -> tuple:
    st = os.stat(path)
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


# real path -> (signature, validated by the child as a dataset, the first problem of its values)
_verdicts: dict[str, tuple[tuple, bool, str | None]] = {}
_verdicts_lock = threading.Lock()


def trust(path: str | os.PathLike) -> None:
    """Record that ``path`` as it is now needs no isolated read (this process wrote it)."""
    path = Path(path)
    with _verdicts_lock:
        _verdicts[os.path.realpath(path)] = (_signature(path), False, None)


def _known(path: Path) -> tuple[tuple, bool, str | None] | None:
    with _verdicts_lock:
        return _verdicts.get(os.path.realpath(path))


def validated(path: str | os.PathLike) -> tuple[bool, str | None]:
    """(whether the isolated read validated ``path`` as it is now, the first problem it found in
    the values or ``None``). A file with bad values opens (QA and the Labeler show them);
    :meth:`Dataset.check` and the whole-stream reads refuse it."""
    path = Path(path)
    known = _known(path)
    try:
        if known and known[1] and known[0] == _signature(path):
            return True, known[2]
    except OSError:
        pass
    return False, None


def isolation_enabled() -> bool:
    return os.environ.get("TOUCHE_HDF5_ISOLATION", "1").strip().lower() not in ("0", "off", "no", "false")


def ensure_readable(path: str | os.PathLike, mode: str = "dataset") -> None:
    """Raise :class:`DatasetError` unless the isolated read of ``path`` succeeds.

    ``mode`` is ``"dataset"`` (validate as a schema-v1 file, values included) or ``"raw"``
    (any HDF5 layout this reader accepts, opened as a left-over live recording may need).
    """
    path = Path(path)
    if not isolation_enabled():
        return
    sig = _signature(path)
    known = _known(path)
    if known and known[0] == sig:
        return
    timeout = limit("hdf5_timeout_s") + sig[2] / _BYTES_PER_EXTRA_SECOND
    reply = _SERVER.ask({"path": str(path), "mode": mode}, timeout)
    verdict = reply.get("verdict")
    if verdict == "ok":
        if _signature(path) == sig:
            with _verdicts_lock:
                _verdicts[os.path.realpath(path)] = (sig, mode == "dataset", reply.get("values"))
        return
    raise DatasetError(path, _explain(reply, timeout))


def _explain(reply: dict[str, Any], timeout: float) -> str:
    verdict = reply.get("verdict")
    if verdict == "error":
        return str(reply.get("problem", "cannot be read"))
    if verdict == "timeout":
        return (f"the HDF5 library did not finish reading it within {timeout:.0f} s: damaged (it can make "
                "libhdf5 loop), or very large (set TOUCHE_HDF5_TIMEOUT_S to wait longer)")
    if verdict == "memory":
        return (f"reading it needs more than {limit('hdf5_memory_mb'):,} MB: damaged or hostile "
                "(set TOUCHE_HDF5_MEMORY_MB to allow more)")
    if verdict == "crash":
        return f"crashes the HDF5 library ({reply.get('signal', 'exit ' + str(reply.get('code')))}): the file is damaged"
    return f"the isolated HDF5 reader failed ({reply.get('problem', verdict)})"


class _Server:
    """The long-lived child, restarted after a timeout or a crash; one request at a time."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._owner = 0
        self._lock = threading.Lock()

    def ask(self, request: dict[str, Any], timeout: float) -> dict[str, Any]:
        with self._lock:
            proc = self._running()
            if proc is None:
                return {"verdict": "failed", "problem": "could not start python -m touche.data.probe"}
            try:
                proc.stdin.write(json.dumps(request) + "\n")
                proc.stdin.flush()
            except (BrokenPipeError, OSError):
                return self._ended(proc)
            line = self._readline(proc, timeout)
            if line is None:
                self._stop()
                return {"verdict": "timeout"}
            if not line:
                return self._ended(proc)
            return json.loads(line)

    def _running(self) -> subprocess.Popen | None:
        proc = self._proc
        if proc is not None and self._owner == os.getpid() and proc.poll() is None:
            return proc
        if proc is not None and self._owner == os.getpid():
            self._stop()
        self._proc = None  # a forked child never shares its parent's server
        package_root = str(Path(__file__).resolve().parents[2])
        # the child reads in-process (no child of its own), single-threaded, without plugins
        env = dict(os.environ, TOUCHE_HDF5_ISOLATION="0", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   HDF5_PLUGIN_PRELOAD="::",
                   PYTHONPATH=os.pathsep.join([package_root, os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
        try:
            proc = subprocess.Popen(
                [sys.executable, "-m", "touche.data.probe", str(limit("hdf5_memory_mb"))],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
                close_fds=True,
            )
        except OSError:
            return None
        if self._readline(proc, _STARTUP_S) != "ready\n":
            proc.kill()
            proc.wait()
            return None
        if not self._owner:
            atexit.register(self.close)  # the child must not outlive an orderly exit
        self._proc, self._owner = proc, os.getpid()
        return proc

    @staticmethod
    def _readline(proc: subprocess.Popen, timeout: float) -> str | None:
        ready, _, _ = select.select([proc.stdout], [], [], timeout)
        return proc.stdout.readline() if ready else None

    def _ended(self, proc: subprocess.Popen) -> dict[str, Any]:
        code = proc.wait()
        self._stop()
        if code < 0:
            return {"verdict": "crash", "signal": signal.Signals(-code).name}
        return {"verdict": "crash", "code": code}

    def close(self) -> None:
        with self._lock:
            if self._owner == os.getpid():
                self._stop()

    def _stop(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        for stream in (proc.stdin, proc.stdout):
            try:
                stream.close()
            except OSError:
                pass


_SERVER = _Server()
_MEMORY_EXIT = 75  # the child's exit after a MemoryError (its next file gets a fresh heap)


# --- the child ----------------------------------------------------------------------------------
def _cap_memory(megabytes: int) -> None:
    import resource

    with open("/proc/self/status") as f:
        size_kb = next(int(line.split()[1]) for line in f if line.startswith("VmSize:"))
    cap = size_kb * 1024 + megabytes * (1 << 20)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)  # a parent that runs under a cap of its own
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


def peak_rss_kb(reset: bool = True) -> int:
    """This process's peak resident memory since the last reset (Linux), in kB; 0 elsewhere."""
    try:
        with open("/proc/self/status") as f:
            peak = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
        if reset:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
        return peak
    except (OSError, StopIteration):
        return 0


def _job(request: dict[str, Any]) -> dict[str, Any]:
    from touche.data.live import open_left_over
    from touche.data.store import Dataset

    path = Path(request["path"])
    try:
        if request.get("mode") == "raw":
            from touche.data.store import refuse_layout

            with open_left_over(path) as f:
                refuse_layout(f, path, left_over=True)
                _read_all(f, path)
        else:
            with Dataset.open(path) as ds:
                _read_all(ds.h5, path)
                try:
                    ds.check()
                except DatasetError as e:
                    return {"verdict": "ok", "values": e.problem}
    except DatasetError as e:
        return {"verdict": "error", "problem": e.problem}
    except MemoryError:
        return {"verdict": "memory"}
    return {"verdict": "ok"}


def _read_all(f, path: Path) -> None:
    from touche.data.h5checks import hdf5_errors, read_everything

    with hdf5_errors(path):
        read_everything(f)


def main(argv: list[str]) -> int:
    _cap_memory(int(argv[0]) if argv else int(limit("hdf5_memory_mb")))
    out = os.fdopen(os.dup(1), "w")  # replies only: anything a library prints goes to stderr
    os.dup2(2, 1)
    print("ready", file=out, flush=True)
    for line in sys.stdin:
        reply = _job(json.loads(line))
        reply["peak_kb"] = peak_rss_kb()
        print(json.dumps(reply), file=out, flush=True)
        if reply["verdict"] == "memory":
            return _MEMORY_EXIT  # a fresh child for the next file: this heap may be fragmented
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
