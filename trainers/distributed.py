"""One training process or several: the device, DistributedDataParallel, sharded batches.

``torchrun`` starts one process per GPU (or per machine, or several CPU processes) and gives
each ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` and the rendezvous in its environment;
:func:`setup` reads them and joins the process group (``nccl`` on GPUs, ``gloo`` on CPUs).
A plain ``python`` process is rank 0 of a world of 1, and nothing here changes what it does.

The rules every trainer follows with a :class:`Dist`:

- **one global batch**: the batch of step ``s`` is drawn from ``(seed, s)`` as in one process
  and each rank computes the rows :meth:`Dist.shard` gives it; DDP averages the gradients, so
  a step is the step of one process over the whole batch (exactly, when the batch divides by
  the world size and the loss is a mean over examples; shards differ by at most one row);
- **only rank 0 writes**: the log, checkpoints, the bundle, the reports; it alone validates;
- **checkpoints hold the plain module** (no DDP wrapper) and the step, so a run resumes with
  any world size: the batches of the remaining steps are the same global batches;
- **mixed precision** (bfloat16 autocast) on CUDA devices that support it; fp32 on CPUs.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.distributed as torch_dist

from touche import ToucheError

DEVICES = ("cpu", "cuda")


def resolve_device(name: str | None, local_rank: int = 0) -> torch.device:
    """The torch device of ``--device`` (None: cpu); cuda without a GPU is a one-line error."""
    name = (name or "cpu").lower()
    if name not in DEVICES:
        raise ToucheError(f"--device must be {' or '.join(DEVICES)}, not {name!r}")
    if name == "cuda":
        if not torch.cuda.is_available():
            raise ToucheError("--device cuda: torch sees no CUDA GPU here (torch.cuda.is_available() is false)")
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    return torch.device("cpu")


@dataclass(frozen=True)
class Dist:
    """This process's place in the run: its rank, the world size and its device."""

    rank: int = 0
    world: int = 1
    local_rank: int = 0
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def main(self) -> bool:
        """Rank 0: the one process that writes and validates."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world > 1

    def shard(self, batch: int) -> np.ndarray:
        """The rows of a global batch of ``batch`` this rank computes (contiguous, sizes within one)."""
        return np.array_split(np.arange(batch), self.world)[self.rank]

    def wrap(self, module: torch.nn.Module) -> torch.nn.Module:
        """``module`` in DistributedDataParallel when there are several processes."""
        if not self.distributed:
            return module
        from torch.nn.parallel import DistributedDataParallel

        ids = [self.device.index] if self.device.type == "cuda" else None
        return DistributedDataParallel(module, device_ids=ids)

    def mean(self, values: dict[str, float]) -> dict[str, float]:
        """The mean of every value over the ranks (the same keys on every rank)."""
        if not self.distributed or not values:
            return values
        keys = sorted(values)
        t = torch.tensor([float(values[k]) for k in keys], dtype=torch.float64, device=self.device)
        torch_dist.all_reduce(t)
        return {k: float(v) / self.world for k, v in zip(keys, t.tolist())}

    def barrier(self) -> None:
        if self.distributed:
            torch_dist.barrier()

    def broadcast(self, obj: Any) -> Any:
        """Rank 0's ``obj`` on every rank: a JSON value, sent as JSON bytes (never pickled)."""
        if not self.distributed:
            return obj
        data = json.dumps(obj).encode() if self.main else b""
        n = torch.tensor([len(data)], dtype=torch.int64, device=self.device)
        torch_dist.broadcast(n, src=0)
        buf = (torch.frombuffer(bytearray(data), dtype=torch.uint8).to(self.device) if self.main
               else torch.empty(int(n.item()), dtype=torch.uint8, device=self.device))
        torch_dist.broadcast(buf, src=0)
        return json.loads(bytes(buf.cpu().tolist()).decode())

    def autocast(self) -> contextlib.AbstractContextManager:
        """bfloat16 autocast on a CUDA device that has it; nothing on CPUs."""
        if self.device.type == "cuda" and torch.cuda.is_bf16_supported():
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def describe(self) -> dict[str, Any]:
        return {"world_size": self.world, "device": str(self.device),
                "backend": torch_dist.get_backend() if self.distributed else None,
                "mixed_precision": "bfloat16" if self.device.type == "cuda" and torch.cuda.is_bf16_supported() else None}


def world_from_env() -> tuple[int, int, int]:
    """(rank, world size, local rank) that torchrun set, or (0, 1, 0)."""
    env = os.environ
    return int(env.get("RANK", "0")), int(env.get("WORLD_SIZE", "1")), int(env.get("LOCAL_RANK", "0"))


def setup(device: str | None = None) -> Dist:
    """This process's :class:`Dist`, joining torchrun's process group the first time."""
    rank, world, local = world_from_env()
    dev = resolve_device(device, local)
    if world > 1 and not torch_dist.is_initialized():
        if dev.type == "cuda":
            torch.cuda.set_device(dev)
        torch_dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo")
    return Dist(rank, world, local, dev)


def teardown() -> None:
    """Leave the process group (the end of a torchrun process)."""
    if torch_dist.is_available() and torch_dist.is_initialized():
        torch_dist.destroy_process_group()
