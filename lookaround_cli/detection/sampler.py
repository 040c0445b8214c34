"""A batch sampler that puts several views of the same instances in each (micro-)batch.

The triplet loss needs positives: proposals of one instance in *different* images of the batch.
Each batch starts from a random unused image, then adds unused images that share its instances
(round-robin over its instances, so several of them get a second view), then fills up with random
unused images. Every image is used once per epoch; the draw depends only on (seed, epoch).
Under DDP each rank takes every ``world_size``-th batch (the batch list is padded so that all ranks
run the same number of steps).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np


class InstanceGroupBatchSampler:
    """Batches of image indices grouped by shared instance ids.

    Args:
        instances: per image, the instance ids it shows.
        batch_size: images per batch (the micro-batch of one forward pass).
        seed: base seed.
        rank: this process's rank.
        world_size: number of processes.
        group: False gives plain shuffled batches (no grouping), for ablations.
    """

    def __init__(self, instances: list[frozenset[int]], batch_size: int, seed: int = 0, rank: int = 0,
                 world_size: int = 1, group: bool = True) -> None:
        if batch_size < 1:
            raise ValueError("batch_size must be >= 1")
        self.instances = [frozenset(s) for s in instances]
        self.batch_size = int(batch_size)
        self.seed = int(seed)
        self.rank = int(rank)
        self.world_size = int(world_size)
        self.group = group
        self.epoch = 0
        self.inverted: dict[int, list[int]] = {}
        for i, s in enumerate(self.instances):
            for k in s:
                self.inverted.setdefault(k, []).append(i)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def all_batches(self) -> list[list[int]]:
        """Every batch of the epoch (all ranks), padded to a multiple of ``world_size``."""
        n = len(self.instances)
        rng = np.random.default_rng([self.seed, self.epoch, 7919])
        order = rng.permutation(n).tolist()
        unused = np.ones(n, bool)
        batches: list[list[int]] = []
        pos = 0
        while True:
            while pos < n and not unused[order[pos]]:
                pos += 1
            if pos >= n:
                break
            a = order[pos]
            batch = [a]
            unused[a] = False
            if self.group and self.instances[a]:
                pools = []
                for k in rng.permutation(sorted(self.instances[a])).tolist():
                    cand = [j for j in self.inverted[k] if unused[j]]
                    if cand:
                        pools.append(rng.permutation(cand).tolist())
                while len(batch) < self.batch_size and any(pools):
                    for p in pools:
                        while p and not unused[p[-1]]:
                            p.pop()
                        if p and len(batch) < self.batch_size:
                            j = p.pop()
                            batch.append(j)
                            unused[j] = False
            q = pos + 1
            while len(batch) < self.batch_size and q < n:
                j = order[q]
                if unused[j]:
                    batch.append(j)
                    unused[j] = False
                q += 1
            batches.append(batch)
        if self.world_size > 1 and batches:
            extra = (-len(batches)) % self.world_size
            batches.extend(batches[:extra])
        return batches

    def __iter__(self) -> Iterator[list[int]]:
        yield from self.all_batches()[self.rank::self.world_size]

    def __len__(self) -> int:
        nb = math.ceil(len(self.instances) / self.batch_size)
        return math.ceil(nb / self.world_size) if self.world_size > 1 else nb
