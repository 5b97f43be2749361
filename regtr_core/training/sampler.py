"""Deterministic, resumable, rank-sharded index order for training epochs."""
from __future__ import annotations

from typing import Iterator

import numpy as np
from torch.utils.data import Sampler

__all__ = ["EpochSampler"]


class EpochSampler(Sampler[int]):
    """Indices of one epoch for one rank: a permutation fixed by ``(seed, epoch)``.

    The permutation (or ``range(n)`` when ``shuffle`` is False) is cut to a multiple of
    ``world_size * batch_size`` (drop-last), rank r takes every ``world_size``-th batch-sized block
    starting at block r, and the first ``start_batch`` batches of that shard are skipped — so a
    resumed run sees exactly the samples an uninterrupted run would.
    """

    def __init__(self, n: int, batch_size: int, *, seed: int, epoch: int, rank: int = 0, world_size: int = 1,
                 shuffle: bool = True, start_batch: int = 0) -> None:
        if n < batch_size * world_size:
            raise ValueError(f"dataset of {n} items is smaller than one global batch "
                             f"({batch_size} x {world_size} processes)")
        self.n, self.batch_size, self.seed, self.epoch = n, batch_size, seed, epoch
        self.rank, self.world_size, self.shuffle, self.start_batch = rank, world_size, shuffle, start_batch

    @property
    def batches_per_epoch(self) -> int:
        """Batches each rank draws in a full epoch."""
        return self.n // (self.batch_size * self.world_size)

    def __iter__(self) -> Iterator[int]:
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(self.n)
        else:
            order = np.arange(self.n)
        blocks = order[: self.batches_per_epoch * self.batch_size * self.world_size].reshape(-1, self.batch_size)
        mine = blocks[self.rank :: self.world_size][self.start_batch :]
        return iter(int(i) for i in mine.reshape(-1))

    def __len__(self) -> int:
        return (self.batches_per_epoch - self.start_batch) * self.batch_size
