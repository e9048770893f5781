"""Data-parallel training on PyTorch's own engine (torchrun + DistributedDataParallel).

``torchrun --nproc_per_node=N -m spectralmesh train ...`` (or ``spectralmesh train --nproc N``,
which launches exactly that) runs N processes; several machines join with torchrun's usual
``--nnodes / --node_rank / --rdzv_backend / --rdzv_endpoint`` flags. Backend: gloo on CPUs,
NCCL on CUDA devices (one per local rank).

What stays exactly as in one process (``tests/train/test_distributed.py``):

* **The global batch.** Every rank draws the same permutation of the training meshes (same seeded
  generator), takes the same batch of ``batch_size`` meshes and keeps its share: rows
  ``r, r + W, r + 2W, ...`` of the batch (per-rank batch = batch / world size). Its loss is scaled
  by ``n_r W / n`` (``n_r`` its rows, ``n`` the batch), so DDP's gradient *average* over ranks is
  the gradient of the mean over the whole batch, also for a last batch that does not split evenly.
  A rank left without a row runs its first sample with weight 0 (every rank must join the
  all-reduce).
* **The noise.** The reparameterisation noise and the conditioning masks are drawn for the whole
  batch on every rank (same generator state) and each rank takes its rows
  (:meth:`spectralmesh.nn.model.SpectralMeshVAE.forward`, ``rows=``).
* **Checkpoints and logs** are written by rank 0 alone, under the run directory lock; every rank
  restores the same checkpoint when resuming, so a run killed under DDP resumes under DDP (or in
  one process) where it stopped.

The result equals one process's to float tolerance (the all-reduce sums gradients in another
order), not bit for bit.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import torch

from ..errors import SpectralMeshError


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world: int = 1
    local_rank: int = 0
    local_world: int = 1
    backend: str | None = None

    @property
    def enabled(self) -> bool:
        return self.world > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


SINGLE = DistInfo()


def launched() -> bool:
    """Whether this process was started by torchrun (or another launcher setting WORLD_SIZE)."""
    return int(os.environ.get("WORLD_SIZE", "1")) > 1


def init(device: torch.device) -> DistInfo:
    """Join the process group torchrun set up (no-op in a single process)."""
    if not launched():
        return SINGLE
    import torch.distributed as dist

    info = DistInfo(rank=int(os.environ["RANK"]), world=int(os.environ["WORLD_SIZE"]),
                    local_rank=int(os.environ.get("LOCAL_RANK", "0")),
                    local_world=int(os.environ.get("LOCAL_WORLD_SIZE", "1")),
                    backend="nccl" if device.type == "cuda" else "gloo")
    if not dist.is_initialized():
        dist.init_process_group(backend=info.backend)
    return info


def device_for(info: DistInfo, name: str) -> str:
    """Under torchrun with CUDA, each local rank takes its own GPU."""
    if info.enabled and name in ("auto", "cuda") and torch.cuda.is_available():
        torch.cuda.set_device(info.local_rank)
        return f"cuda:{info.local_rank}"
    return name


def shard(n_batch: int, info: DistInfo) -> tuple[torch.Tensor, float]:
    """(rows of the batch this rank computes, loss weight) — see the module docstring."""
    if not info.enabled:
        return torch.arange(n_batch), 1.0
    rows = torch.arange(info.rank, n_batch, info.world)
    if len(rows) == 0:
        return torch.zeros(1, dtype=torch.long), 0.0
    return rows, len(rows) * info.world / n_batch


def wrap(model: torch.nn.Module, info: DistInfo, device: torch.device) -> torch.nn.Module:
    """``DistributedDataParallel`` around the model when running in several processes."""
    if not info.enabled:
        return model
    from torch.nn.parallel import DistributedDataParallel as DDP

    return DDP(model, device_ids=[device.index] if device.type == "cuda" else None, broadcast_buffers=False)


def barrier(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        dist.barrier()


def broadcast_error(info: DistInfo, message: str | None) -> None:
    """Raise on every rank when any rank failed a check (so none waits forever in a collective)."""
    if not info.enabled:
        if message:
            raise SpectralMeshError(message)
        return
    import torch.distributed as dist

    box = [message]
    dist.broadcast_object_list(box, src=0)
    if box[0]:
        raise SpectralMeshError(box[0])


def finish(info: DistInfo) -> None:
    if info.enabled:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()


def cores_for_process(info: DistInfo) -> int:
    """CPU cores this process may use: its affinity mask, shared by the local ranks (the
    training itself shares them dynamically with :class:`~spectralmesh.train.cores.CoreShare`)."""
    from ..cpus import core_count

    return max(1, core_count() // max(1, info.local_world))


def machine_line() -> str:
    """``x86_64, 2 cores``: the machine and the cores this process may use, as results files record it."""
    import platform

    return f"{platform.machine()}, {cores_for_process(SINGLE)} cores"


def launch(argv: list[str], nproc: int) -> int:
    """Run ``spectralmesh <argv>`` under ``torchrun --standalone --nproc_per_node nproc``."""
    import subprocess
    import sys

    if nproc < 2:
        raise SpectralMeshError(f"--nproc {nproc}: use 2 or more (or leave it out for one process)")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc_per_node={nproc}",
           "-m", "spectralmesh", *argv]
    return subprocess.call(cmd)
