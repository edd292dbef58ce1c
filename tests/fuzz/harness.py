"""The fuzz harness: builds cases, runs them in the worker, keeps the counts per reader.

:class:`Harness` owns one worker process (``tests/fuzz/worker.py``) under an address-space cap
(``rss_mb``), a CPU limit and a wall-clock limit per case. A worker that dies is restarted;
its case counts as ``crash`` (killed by a signal: a native crash, or SIGXCPU for a case that
spun past the CPU limit), ``hang`` (no answer within ``wall_s``) or ``memory``.
:class:`Stats` holds what the closing note reports per reader: cases, clean errors,
successes, failures by kind and the slowest case's time and memory.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from tests.fuzz import mutations as M
from tests.fuzz.seeds import build_seeds

ROOT = Path(__file__).resolve().parents[2]
GOOD = ("ok", "error")


@dataclass
class Stats:
    cases: int = 0
    errors: int = 0
    successes: int = 0
    failures: dict[str, int] = field(default_factory=dict)
    slowest_s: float = 0.0
    slowest_kb: int = 0
    peak_kb: int = 0
    first_failures: list[str] = field(default_factory=list)
    kinds: dict[str, int] = field(default_factory=dict)  # failure message (paths left out) -> cases

    def add(self, reply: dict, case: str) -> None:
        self.cases += 1
        outcome = reply["outcome"]
        if outcome == "ok":
            self.successes += 1
        elif outcome == "error":
            self.errors += 1
        else:
            self.failures[outcome] = self.failures.get(outcome, 0) + 1
            kind = f"{outcome}: {_without_paths(reply.get('message', ''))}"[:160]
            self.kinds[kind] = self.kinds.get(kind, 0) + 1
            if len(self.first_failures) < 5:
                self.first_failures.append(f"{outcome}: {reply.get('message', '')} [{case}]")
        seconds, kb = reply.get("seconds", 0.0), reply.get("peak_kb", 0)
        if seconds >= self.slowest_s:
            self.slowest_s, self.slowest_kb = seconds, kb
        self.peak_kb = max(self.peak_kb, kb)

    @property
    def failed(self) -> int:
        return sum(self.failures.values())


def _without_paths(message: str) -> str:
    """A failure message with case paths cut out, so that equal failures count together."""
    return " ".join("<file>" if "touche-fuzz-" in w else w for w in message.split())


class Harness:
    def __init__(self, rss_mb: int = 2048, cpu_s: float = 20.0, wall_s: float = 40.0, keep: Path | None = None) -> None:
        self.rss_mb, self.cpu_s, self.wall_s = rss_mb, cpu_s, wall_s
        self.dir = Path(tempfile.mkdtemp(prefix="touche-fuzz-"))
        self.seeds = build_seeds(self.dir / "seeds")
        self.keep = keep  # where failing cases are copied (None: not kept)
        self.stats: dict[str, Stats] = {}
        self._proc: subprocess.Popen | None = None
        self._n = 0

    # --- the worker -------------------------------------------------------------------------------
    def _start(self) -> subprocess.Popen:
        env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   NUMBA_NUM_THREADS="1", TOUCHE_HDF5_TIMEOUT_S="5", TOUCHE_HDF5_MEMORY_MB=str(self.rss_mb))
        seeds = json.dumps({k: [str(p) for p in v] for k, v in self.seeds.items()})
        proc = subprocess.Popen([sys.executable, "-m", "tests.fuzz.worker", str(self.rss_mb), str(self.cpu_s), seeds],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                cwd=ROOT, env=env)
        ready, _, _ = select.select([proc.stdout], [], [], 300)
        line = proc.stdout.readline() if ready else ""
        if not line.startswith('{"ready"'):
            proc.kill()
            proc.stdin.close()
            proc.stdout.close()
            raise RuntimeError(f"the fuzz worker did not start (exit {proc.wait()}): a seed may not read cleanly")
        return proc

    def _ask(self, target: str, path: Path) -> dict:
        if self._proc is None or self._proc.poll() is not None:
            self._kill()
            self._proc = self._start()
        proc = self._proc
        try:
            proc.stdin.write(json.dumps({"target": target, "path": str(path)}) + "\n")
            proc.stdin.flush()
        except BrokenPipeError:  # the worker died between cases: this case gets a fresh one
            self._kill()
            return self._ask(target, path)
        ready, _, _ = select.select([proc.stdout], [], [], self.wall_s)
        if not ready:
            self._kill()
            return {"outcome": "hang", "message": f"no answer within {self.wall_s:.0f} s", "seconds": self.wall_s}
        line = proc.stdout.readline()
        if line:
            return json.loads(line)
        code = proc.wait()
        self._kill()
        name = signal.Signals(-code).name if code < 0 else f"exit {code}"
        outcome = "hang" if name == "SIGXCPU" else "crash"
        return {"outcome": outcome, "message": f"the worker died ({name})"}

    def _kill(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            proc.stdin.close()
            proc.stdout.close()

    def close(self) -> None:
        self._kill()
        shutil.rmtree(self.dir, ignore_errors=True)

    # --- cases ----------------------------------------------------------------------------------------
    def _case_path(self, seed: Path) -> Path:
        self._n += 1
        return self.dir / f"case{self._n}" / seed.name

    def run(self, reader: str, seed_index: int, kind: str, ops: list) -> dict:
        """Build one case from seed ``seed_index`` of ``reader`` with ``ops`` and run it."""
        seeds = self.seeds[reader]
        seed = seeds[seed_index % len(seeds)]
        case = self._case_path(seed)
        case.parent.mkdir(parents=True)
        build(kind, seed, case, ops)
        reply = self._ask(reader, case)
        self.stats.setdefault(reader, Stats()).add(reply, f"{seed.name} {kind} {ops!r}"[:400])
        if reply["outcome"] not in GOOD and self.keep is not None:
            dest = self.keep / reader / case.parent.name
            shutil.copytree(case.parent, dest, dirs_exist_ok=True)
            (dest / "ops.txt").write_text(f"{kind} {ops!r}\n{reply}\n")
        shutil.rmtree(case.parent, ignore_errors=True)
        return reply


def build(kind: str, seed: Path, case: Path, ops: list) -> None:
    """Write the case: the seed damaged by ``ops`` of mutation ``kind``."""
    if kind == "h5":
        M.apply_h5(seed, case, ops)
    elif kind == "bundle":
        M.apply_bundle(seed, case, ops)
    elif kind in ("bvh_text", "csv_text"):
        case.write_bytes(M.apply_text(seed.read_bytes(), ops, None if kind == "bvh_text" else ","))
    elif seed.is_dir():  # a run folder: damage the weights file's bytes
        shutil.copytree(seed, case, copy_function=shutil.copyfile)  # writable copies of read-only seeds
        weights = next(case.glob("*.safetensors"))
        weights.write_bytes(M.apply_bytes(weights.read_bytes(), ops))
    else:
        case.write_bytes(M.apply_bytes(seed.read_bytes(), ops))


def describe(reply: dict) -> str:
    return f"{reply['outcome']}: {reply.get('message', '')}"
