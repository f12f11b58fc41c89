"""Process-group set-up for ``torchrun`` (single- and multi-node) and a resumable distributed sampler.

``torchrun`` sets ``RANK``, ``WORLD_SIZE``, ``LOCAL_RANK`` (and ``MASTER_ADDR``/``MASTER_PORT`` or a
rendezvous endpoint); without them everything here degrades to a single process. Backend: NCCL
when training on CUDA, gloo on the CPU. Rank 0 alone writes checkpoints, logs and weights.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch.utils.data import Sampler


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1


def env_info() -> DistInfo:
    """Rank / world size / local rank from the ``torchrun`` environment (1 process if unset)."""
    try:
        return DistInfo(int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)),
                        int(os.environ.get("LOCAL_RANK", 0)))
    except ValueError as exc:
        raise ValueError(f"bad torchrun environment (RANK/WORLD_SIZE/LOCAL_RANK): {exc}") from None


def init_distributed(device_type: str) -> DistInfo:
    """Join the process group when launched by ``torchrun`` (``device_type``: ``"cuda"`` or ``"cpu"``).

    On CUDA each process takes GPU ``LOCAL_RANK``. Returns the process's :class:`DistInfo`.
    """
    info = env_info()
    if not info.enabled:
        return info
    if device_type == "cuda":
        torch.cuda.set_device(info.local_rank)
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device_type == "cuda" else "gloo")
    return info


def cleanup() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def barrier() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.barrier()


def all_reduce_mean(values: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` over all ranks (identity in a single process)."""
    if dist.is_available() and dist.is_initialized():
        values = values.clone()
        dist.all_reduce(values, op=dist.ReduceOp.SUM)
        values /= dist.get_world_size()
    return values


def all_gather_object(obj) -> list:
    """``[obj of rank 0, obj of rank 1, ...]`` (``[obj]`` in a single process)."""
    if dist.is_available() and dist.is_initialized():
        out = [None] * dist.get_world_size()
        dist.all_gather_object(out, obj)
        return out
    return [obj]


def all_reduce_max(value: float, device: torch.device) -> float:
    if dist.is_available() and dist.is_initialized():
        t = torch.tensor([float(value)], device=device)
        dist.all_reduce(t, op=dist.ReduceOp.MAX)
        return float(t.item())
    return float(value)


def wrap_model(model: torch.nn.Module, info: DistInfo, device: torch.device, sync_bn: bool = False) -> torch.nn.Module:
    """``DistributedDataParallel`` around ``model`` (already on ``device``) when running distributed.

    DDP broadcasts rank 0's parameters at construction, so every rank starts identical.
    """
    if not info.enabled:
        return model
    from torch.nn.parallel import DistributedDataParallel as DDP

    if sync_bn:
        model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
    if device.type == "cuda":
        return DDP(model, device_ids=[device.index], output_device=device.index)
    return DDP(model)


def unwrap(model: torch.nn.Module) -> torch.nn.Module:
    return model.module if hasattr(model, "module") and isinstance(model, torch.nn.parallel.DistributedDataParallel) else model


class ResumableSampler(Sampler[int]):
    """Epoch-seeded shuffling split across ranks, which can start part-way through an epoch.

    Epoch ``e`` uses the permutation drawn from ``torch.Generator().manual_seed(seed + e)``, padded
    (by wrapping) to a multiple of ``world_size``; rank ``r`` takes every ``world_size``-th index from
    ``r`` (the :class:`torch.utils.data.DistributedSampler` scheme). ``set_position(epoch, start)``
    skips the first ``start`` of this rank's indices, which is how a resumed run continues from the
    exact sample where it stopped without loading the skipped ones.
    """

    def __init__(self, length: int, rank: int = 0, world_size: int = 1, seed: int = 0, shuffle: bool = True):
        if length < 1:
            raise ValueError(f"dataset is empty (length {length})")
        self.length, self.rank, self.world_size = int(length), int(rank), int(world_size)
        self.seed, self.shuffle = int(seed), shuffle
        self.per_rank = math.ceil(self.length / self.world_size)
        self.epoch, self.start = 0, 0

    def set_position(self, epoch: int, start: int = 0) -> None:
        self.epoch, self.start = int(epoch), int(start)

    def indices(self) -> list[int]:
        if self.shuffle:
            g = torch.Generator().manual_seed(self.seed + self.epoch)
            order = torch.randperm(self.length, generator=g).tolist()
        else:
            order = list(range(self.length))
        total = self.per_rank * self.world_size
        order = (order * math.ceil(total / len(order)))[:total]
        return order[self.rank::self.world_size]

    def __iter__(self):
        return iter(self.indices()[self.start:])

    def __len__(self) -> int:
        return self.per_rank - self.start
