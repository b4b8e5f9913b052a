"""The steps of one split of the data module: held in memory, or over memory-mapped scans
(`data.storage=mmap`), where nothing of size (steps × beams) is held and batches are
materialised one at a time.

    split = memory_split(runs, robot, "mean")                     # x_h (N, H) float32 in memory
    split = mapped_split(scans, run_split.train, robot, "mean")   # x_h read lazily by row
    x_h = split.x_h[rows]                                         # (n, H) float32, computed now
    batch_of = balanced_batches(split, originals, copy_rows, noise, copy_x_l, stats, 0.1)

What `mapped_split` keeps per step: x_l (L float32), the label, time, reset and the step's row
in the scan cache, ≈ 50 bytes for TerraSentia against the 4 320 of its float32 x_h. The features
are those of `svae_lab.data.features`, in the same float32 arithmetic, so a batch is bit for bit
the in-memory path's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import RobotConfig
from svae_lab.data.balance import CopyNoise, noisy_scans
from svae_lab.data.batches import Batch
from svae_lab.data.features import run_features, scan_features
from svae_lab.data.runlog import RunLog
from svae_lab.data.scan_cache import ScanStore


@dataclass
class Split:
    """The steps of one split, features unstandardised: x_h (N, H), x_l (N, L), y (N,).

    x_h is an array, or with memory-mapped scans a `MappedScans` that computes the rows it is
    indexed with."""

    x_h: np.ndarray | MappedScans
    x_l: np.ndarray
    y: np.ndarray
    run_ids: list[str]
    run_index: np.ndarray  # (N,) index into run_ids
    t: np.ndarray  # (N,)
    reset: np.ndarray  # (N,)

    def __len__(self) -> int:
        return len(self.y)


class MappedScans:
    """(N, H) x_h of some steps of a scan cache, computed from the ranges when indexed.

    `x_h[rows]` (a slice, index array or mask) is an (n, H) float32 array;
    `np.asarray(x_h)` computes all N rows."""

    def __init__(self, scans: ScanStore, rows: np.ndarray, robot: RobotConfig):
        self.scans, self.rows, self.robot = scans, rows, robot  # rows: (N,) steps of the cache
        self.shape = (len(rows), scans.n_beams)
        self.dtype = np.dtype(np.float32)
        self.ndim = 2

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key) -> np.ndarray:
        if isinstance(key, (int, np.integer)):
            return self[np.array([key])][0]
        return scan_features(self.scans.ranges(self.rows[key]), self.robot)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        x_h = self[:]
        return x_h if dtype is None else x_h.astype(dtype)


def memory_split(runs: Sequence[RunLog], robot: RobotConfig, sector_features: str) -> Split:
    """The labelled steps of `runs`, run after run, with their features in memory."""
    parts = [run_features(run, robot, sector_features) for run in runs]
    labelled = [run.label >= 0 for run in runs]
    if not runs:
        return Split(
            np.zeros((0, robot.n_beams), np.float32),
            np.zeros((0, robot.n_low_dim), np.float32),
            np.zeros(0, np.int64),
            [],
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros(0, bool),
        )
    return Split(
        x_h=np.concatenate([x_h[m] for (x_h, _), m in zip(parts, labelled)]),
        x_l=np.concatenate([x_l[m] for (_, x_l), m in zip(parts, labelled)]),
        y=np.concatenate([run.label[m] for run, m in zip(runs, labelled)]).astype(np.int64),
        run_ids=[run.run_id for run in runs],
        run_index=np.concatenate([np.full(int(m.sum()), i) for i, m in enumerate(labelled)]).astype(
            np.int64
        ),
        t=np.concatenate([run.t[m] for run, m in zip(runs, labelled)]),
        reset=np.concatenate([run.reset[m] for run, m in zip(runs, labelled)]),
    )


def mapped_split(
    scans: ScanStore, run_ids: Sequence[str], robot: RobotConfig, sector_features: str
) -> Split:
    """The labelled steps of runs `run_ids`, run after run, as the in-memory split holds them;
    x_l is computed one run at a time from its ranges."""
    index = {run.run_id: i for i, run in enumerate(scans.runs)}
    rows, x_l, y, run_index, t, reset = [], [], [], [], [], []
    for position, run_id in enumerate(run_ids):
        run = scans.run_log(index[run_id])
        labelled = run.label >= 0
        x_l.append(run_features(run, robot, sector_features)[1][labelled])
        rows.append(scans.starts[index[run_id]] + np.flatnonzero(labelled))
        y.append(run.label[labelled])
        run_index.append(np.full(int(labelled.sum()), position))
        t.append(run.t[labelled])
        reset.append(run.reset[labelled])
    if not run_ids:
        rows, x_l = [np.zeros(0, np.int64)], [np.zeros((0, robot.n_low_dim), np.float32)]
        y, run_index, t, reset = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [[]], [[]]
    return Split(
        x_h=MappedScans(scans, np.concatenate(rows).astype(np.int64), robot),
        x_l=np.concatenate(x_l),
        y=np.concatenate(y).astype(np.int64),
        run_ids=list(run_ids),
        run_index=np.concatenate(run_index).astype(np.int64),
        t=np.concatenate(t).astype(np.float64),
        reset=np.concatenate(reset).astype(bool),
    )


def tensors(x_h: np.ndarray, x_l: np.ndarray, y: np.ndarray, stats: FeatureStats) -> Batch:
    """A batch: x_h as it is, x_l standardised, y as int64."""
    return {
        "x_h": torch.from_numpy(np.ascontiguousarray(x_h, dtype=np.float32)),
        "x_l": torch.from_numpy(stats.apply(x_l)),
        "y": torch.from_numpy(np.asarray(y, dtype=np.int64)),
    }


def split_batches(split: Split, stats: FeatureStats) -> Callable[[np.ndarray], Batch]:
    """(B,) positions in `split` → its batch (validation, test)."""
    return lambda rows: tensors(split.x_h[rows], split.x_l[rows], split.y[rows], stats)


def balanced_batches(
    split: Split,
    originals: np.ndarray,
    copy_rows: np.ndarray,
    noise: CopyNoise | None,
    copy_x_l: np.ndarray,
    stats: FeatureStats,
    range_noise: float,
) -> Callable[[np.ndarray], Batch]:
    """(B,) positions in one balanced epoch → its batch.

    The epoch's rows are the kept `originals` (rows of `split`), then one copy per entry of
    `copy_rows`; copy k's scan gets the range noise `noise([k])` (None: no noise) and its x_l
    is `copy_x_l[k]`, as `noisy_copies` makes them for the whole epoch at once.
    """

    def batch_of(positions: np.ndarray) -> Batch:
        is_copy = positions >= len(originals)
        copies = positions[is_copy] - len(originals)
        rows = np.empty(len(positions), np.int64)
        rows[~is_copy] = originals[positions[~is_copy]]
        rows[is_copy] = copy_rows[copies]
        x_h, x_l = split.x_h[rows], split.x_l[rows]
        if noise is not None and copies.size:
            x_h[is_copy] = noisy_scans(x_h[is_copy], noise(copies), range_noise)
        x_l[is_copy] = copy_x_l[copies]
        return tensors(x_h, x_l, split.y[rows], stats)

    return batch_of
