"""The LightningDataModule: run logs → split by run → balanced, augmented in-memory batches.

    dm = FieldDataModule(load_robot("terrasentia"), "logs/my_field_runs")  # a run-log directory
    dm.setup()
    batch = next(iter(dm.train_dataloader()))  # {"x_h": (B, H), "x_l": (B, L), "y": (B,)}

Balancing (paper §4.2) touches the training set only: each class keeps a fraction of its steps
(normal: 1 in 7) and gains `copies − 1` noisy copies (authors' code: 3× untraversable, 2× row
collision and traversable) with multiplicative Gaussian noise — ranges ×(1 + 0.1ε), sector means
×(1 + 0.4ε), clipped to [0, 1]. With `augmentation="fresh"` the noise is drawn anew every epoch;
`"fixed"` draws the copies once, as the authors' code does; `"none"` repeats them unchanged.

Storage (`data.storage`): `memory` reads every run into float32 arrays; `mmap` keeps per-step
x_l, labels and row numbers and gathers each batch's scans (and the copies' noise) from an Arrow
IPC cache of the run logs written once (`svae_lab.data.scan_cache`), memory-mapped; `auto`
maps once the float32 scans pass `mmap_threshold_gb`. Both give the same batches, bit for bit.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import RobotConfig
from svae_lab.data.balance import (
    CopyNoise,
    balance_plan,
    balance_rules,
    noisy_copies,
    noisy_sectors,
)
from svae_lab.data.batches import IndexedBatches, InMemoryBatches
from svae_lab.data.features import sector_columns
from svae_lab.data.runlog import Dataset, DatasetInfo, RunLog, read_dataset, read_info, read_runs
from svae_lab.data.scan_cache import ScanStore, ensure_scan_cache
from svae_lab.data.settings import DataSettings
from svae_lab.data.split_steps import (
    Split,
    balanced_batches,
    mapped_split,
    memory_split,
    split_batches,
)
from svae_lab.data.splits import RunSplit, split_runs


def storage_for(info: DatasetInfo, storage: str, mmap_threshold_gb: float) -> str:
    """`memory` or `mmap`: `auto` maps the scans when, as float32, they pass the threshold."""
    if storage != "auto":
        return storage
    scans_bytes = sum(info.runs.values()) * info.n_beams * np.dtype(np.float32).itemsize
    return "mmap" if scans_bytes > mmap_threshold_gb * 2**30 else "memory"


class FieldDataModule(L.LightningDataModule):
    """Run-based splits and the paper's training-set balancing, for any robot config.

    Args:
        robot: the robot whose logs these are (beam count and classes are checked on read).
        path: a run-log directory (`svae_lab.training.builders.dataset_path` resolves the config's,
            which may be the simulated benchmark).
        seed: seed of the shuffling and the augmentation noise.
        **settings: the fields of `DataSettings` (`split_seed`, `batch_size`, `balance`, …),
            kept as `settings`; `class_balance` is `balance` resolved for the robot's classes.

    After `setup`, `dataset` keeps the data's root and manifest but not its raw runs: the
    train/val/test splits hold the features, and the raw scans would double the memory.
    """

    def __init__(self, robot: RobotConfig, path: str | Path, seed: int = 0, **settings: Any):
        super().__init__()
        self.robot = robot
        self.path = Path(path)
        self.seed = seed
        self.settings = DataSettings(**settings)
        given = robot.balance if self.settings.balance is None else self.settings.balance
        self.class_balance = balance_rules(given, robot.class_names, f"robot '{robot.name}'")
        self.storage_used: str | None = None
        self.dataset: Dataset | None = None
        self.scans: ScanStore | None = None  # the scan cache, with memory-mapped storage

    def setup(self, stage: str | None = None) -> None:
        if self.dataset is not None:
            return
        settings = self.settings
        info = read_info(self.path)
        self.storage_used = storage_for(info, settings.storage, settings.mmap_threshold_gb)
        if self.storage_used == "mmap":
            scans = self.scans = ScanStore(ensure_scan_cache(self.path, self.robot))
            runs = scans.runs

            def gather(ids):
                return mapped_split(scans, ids, self.robot, settings.sector_features)
        else:
            runs = read_dataset(self.path, self.robot).runs
            by_id = {run.run_id: run for run in runs}

            def gather(ids):
                return memory_split([by_id[i] for i in ids], self.robot, settings.sector_features)

        self.run_split: RunSplit = split_runs(
            runs,
            self.robot.n_classes,
            settings.test_fraction,
            settings.val_fraction,
            settings.split_seed,
        )
        self.train_split = gather(self.run_split.train)
        self.val_split = gather(self.run_split.val)
        self.test_split = gather(self.run_split.test)
        self.dataset = Dataset(self.path, info, runs=[])  # see docstring
        x_l = self.train_split.x_l
        fit = FeatureStats.fit if settings.standardize_x_l else FeatureStats.identity
        self.stats = fit(x_l)
        self._balanced_originals, self._copy_rows = balance_plan(
            self.train_split.y, self.class_balance, settings.split_seed, settings.undersampling
        )
        if settings.augmentation != "fresh":  # drawn once; "fresh" draws them each epoch instead
            self._fixed_copies = self._copies(np.random.default_rng(self.seed))

    def _copies(self, rng: np.random.Generator) -> tuple:
        """The epoch's copies: in memory (x_h, x_l) arrays; memory-mapped the `CopyNoise` of
        their scans (None without noise) and their x_l, from the same draws."""
        settings = self.settings
        x_l = self.train_split.x_l[self._copy_rows]
        columns = sector_columns(self.robot, settings.sector_features)
        if self.storage_used == "mmap":
            if settings.augmentation == "none":
                return None, x_l.copy()
            noise = CopyNoise(rng, len(self._copy_rows), self.robot.n_beams)
            return noise, noisy_sectors(x_l, rng, settings.sector_noise, columns)
        x_h = self.train_split.x_h[self._copy_rows]
        if settings.augmentation == "none":
            return x_h, x_l.copy()
        return noisy_copies(x_h, x_l, rng, settings.range_noise, settings.sector_noise, columns)

    @property
    def n_train(self) -> int:
        """Size of the balanced training set (one epoch)."""
        return len(self._balanced_originals) + len(self._copy_rows)

    @property
    def n_train_batches(self) -> int:
        return math.ceil(self.n_train / self.settings.batch_size)

    def train_class_counts(self) -> dict[str, int]:
        labels = self.train_split.y[np.concatenate([self._balanced_originals, self._copy_rows])]
        counts = np.bincount(labels, minlength=self.robot.n_classes)
        return dict(zip(self.robot.class_names, counts.tolist()))

    def fingerprint(self) -> str:
        """A short hash of the dataset's manifest and the split: equal data → equal fingerprint."""
        assert self.dataset is not None, "call setup() first"
        manifest = (self.dataset.root / "dataset.json").read_text()
        digest = hashlib.sha256(manifest.encode())
        digest.update(repr(self.run_split).encode())
        return digest.hexdigest()[:12]

    def _tensors(self, x_h, x_l, y) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return (
            torch.from_numpy(np.ascontiguousarray(x_h, dtype=np.float32)),
            torch.from_numpy(self.stats.apply(x_l)),
            torch.from_numpy(np.asarray(y, dtype=np.int64)),
        )

    def _epoch_copies(self, epoch: int) -> tuple:
        if self.settings.augmentation == "fresh":
            return self._copies(np.random.default_rng([self.seed, epoch]))
        return self._fixed_copies

    def _train_epoch(self, epoch: int):
        copy_x_h, copy_x_l = self._epoch_copies(epoch)
        originals = self._balanced_originals
        split = self.train_split
        return self._tensors(
            np.concatenate([split.x_h[originals], copy_x_h]),
            np.concatenate([split.x_l[originals], copy_x_l]),
            np.concatenate([split.y[originals], split.y[self._copy_rows]]),
        )

    def _mapped_train_epoch(self, epoch: int):
        noise, copy_x_l = self._epoch_copies(epoch)
        originals, rows, stats = self._balanced_originals, self._copy_rows, self.stats
        split, range_noise = self.train_split, self.settings.range_noise
        return balanced_batches(split, originals, rows, noise, copy_x_l, stats, range_noise)

    def train_dataloader(self) -> InMemoryBatches:
        epoch, batches = self._train_epoch, InMemoryBatches
        if self.storage_used == "mmap":
            epoch, batches = self._mapped_train_epoch, IndexedBatches
        return batches(epoch, self.n_train, self.settings.batch_size, True, self.seed)

    def _eval_loader(self, split: Split) -> InMemoryBatches:
        size = self.settings.eval_batch_size
        if self.storage_used == "mmap":
            batch_of = split_batches(split, self.stats)
            return IndexedBatches(lambda _: batch_of, len(split), size, False, 0)
        tensors = self._tensors(split.x_h, split.x_l, split.y)
        return InMemoryBatches(lambda _: tensors, len(split), size, False, 0)

    def val_dataloader(self) -> InMemoryBatches:
        # Without validation runs, model selection falls back to the training runs (unbalanced).
        return self._eval_loader(self.val_split if len(self.val_split) else self.train_split)

    def test_dataloader(self) -> InMemoryBatches:
        return self._eval_loader(self.test_split)

    def test_logs(self) -> Iterator[RunLog]:
        """The raw test runs, whole, one at a time in the split's order: from the scan cache with
        mmap storage, else from their run files (the module keeps features, not raw scans)."""
        assert self.dataset is not None, "call setup() first"
        if self.scans is not None:
            return self.scans.run_logs(self.run_split.test)
        return read_runs(self.path, self.run_split.test, self.robot)

    def test_run(self, run_id: str | None = None) -> dict[str, np.ndarray]:
        """One whole test run as standardised arrays (for timelines); default: the test run
        with the most anomalous steps."""
        split = self.test_split
        if run_id is None:
            anomalies = np.bincount(split.run_index[split.y > 0], minlength=len(split.run_ids))
            index = int(np.argmax(anomalies))
        else:
            index = split.run_ids.index(run_id)
        rows = split.run_index == index
        return {
            "run_id": split.run_ids[index],
            "t": split.t[rows],
            "x_h": split.x_h[rows],
            "x_l": self.stats.apply(split.x_l[rows]),
            "y": split.y[rows],
            "reset": split.reset[rows],
        }
