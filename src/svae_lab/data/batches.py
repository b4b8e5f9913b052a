"""The data module's loaders: batches sliced from tensors in memory, or gathered by index.

    loader = InMemoryBatches(make_epoch, n_rows, batch_size=64, shuffle=True, seed=0)
    loader = IndexedBatches(make_epoch, n_rows, batch_size=64, shuffle=True, seed=0)

Both shuffle with the same generator calls, so for the same rows they give the same batches in
the same order: `InMemoryBatches` gathers the epoch's rows once and slices views from them
(fast while everything fits in memory); `IndexedBatches` materialises one batch at a time
(memory-mapped scans, `data.storage=mmap`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import torch

Batch = dict[str, torch.Tensor]


class InMemoryBatches:
    """Batches sliced from tensors held in memory (no per-sample `__getitem__` + collate).

    `make_epoch(epoch)` supplies the epoch's (x_h, x_l, y) tensors, so augmentation can be
    drawn afresh each time the loader is iterated.
    """

    def __init__(self, make_epoch, n_rows: int, batch_size: int, shuffle: bool, seed: int):
        self.make_epoch = make_epoch
        self.n_rows = n_rows
        self.batch_size = batch_size
        self.shuffle = shuffle
        self.generator = torch.Generator().manual_seed(seed)
        self.epoch = 0

    def __len__(self) -> int:
        return math.ceil(self.n_rows / self.batch_size)

    def __iter__(self) -> Iterator[Batch]:
        x_h, x_l, y = self.make_epoch(self.epoch)
        self.epoch += 1
        if self.shuffle:
            # One gather per epoch; each batch is then a view, not a copy of its rows.
            order = torch.randperm(len(y), generator=self.generator)
            x_h, x_l, y = x_h[order], x_l[order], y[order]
        for start in range(0, len(y), self.batch_size):
            rows = slice(start, start + self.batch_size)
            yield {"x_h": x_h[rows], "x_l": x_l[rows], "y": y[rows]}


class IndexedBatches(InMemoryBatches):
    """Batches gathered one at a time: `make_epoch(epoch)` supplies the function that turns
    (B,) positions among the epoch's `n_rows` rows into a batch; only that batch is
    materialised."""

    make_epoch: Callable[[int], Callable[[np.ndarray], Batch]]

    def __iter__(self) -> Iterator[Batch]:
        batch_of = self.make_epoch(self.epoch)
        self.epoch += 1
        if self.shuffle:
            order = torch.randperm(self.n_rows, generator=self.generator).numpy()
        else:
            order = np.arange(self.n_rows)
        for start in range(0, self.n_rows, self.batch_size):
            yield batch_of(order[start : start + self.batch_size])
