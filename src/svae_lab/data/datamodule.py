"""The LightningDataModule: run logs → split by run → balanced, augmented in-memory batches.

    dm = FieldDataModule(load_robot("terrasentia"), "logs/my_field_runs")  # a run-log directory
    dm.setup()
    batch = next(iter(dm.train_dataloader()))  # {"x_h": (B, H), "x_l": (B, L), "y": (B,)}

Balancing (paper §4.2) touches the training set only: each class keeps a fraction of its steps
(normal: 1 in 7) and gains `copies − 1` noisy copies (authors' code: 3× untraversable, 2× row
collision and traversable) with multiplicative Gaussian noise — ranges ×(1 + 0.1ε), sector means
×(1 + 0.4ε), clipped to [0, 1]. With `augmentation="fresh"` the noise is drawn anew every epoch;
`"fixed"` draws the copies once, as the authors' code does; `"none"` repeats them unchanged.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from hydra.core.config_store import ConfigStore

from svae_lab.config import ConfigError
from svae_lab.data.balance import ClassBalance, balance_plan, balance_rules, noisy_copies
from svae_lab.data.features import (
    FeatureStats,
    check_sector_features,
    run_features,
    sector_columns,
)
from svae_lab.data.runlog import Dataset, read_dataset
from svae_lab.data.splits import RunSplit, split_runs
from svae_lab.robot import RobotConfig

AUGMENTATION_MODES = ("fresh", "fixed", "none")


@dataclass
class DataConfig:
    """The schema of conf/data/*.yaml (`defaults: [base_data, _self_]`): the arguments of
    `FieldDataModule`, and `path` / `simulator` / `cache_dir`, which
    `svae_lab.builders.dataset_path` resolves to its `path`."""

    path: str | None = None
    simulator: Any = "default"
    cache_dir: str | None = None
    split_seed: int = 0
    test_fraction: float = 0.2
    val_fraction: float = 0.1
    batch_size: int = 64
    eval_batch_size: int = 1024
    balance: dict[str, ClassBalance] | None = None
    augmentation: str = "fresh"
    range_noise: float = 0.1
    sector_noise: float = 0.4
    sector_features: str = "mean"


ConfigStore.instance().store(group="data", name="base_data", node=DataConfig)


@dataclass
class Split:
    """The steps of one split, features unstandardised: x_h (N, H), x_l (N, L), y (N,)."""

    x_h: np.ndarray
    x_l: np.ndarray
    y: np.ndarray
    run_ids: list[str]
    run_index: np.ndarray  # (N,) index into run_ids
    t: np.ndarray  # (N,)
    reset: np.ndarray  # (N,)

    def __len__(self) -> int:
        return len(self.y)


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

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        x_h, x_l, y = self.make_epoch(self.epoch)
        self.epoch += 1
        if self.shuffle:
            # One gather per epoch; each batch is then a view, not a copy of its rows.
            order = torch.randperm(len(y), generator=self.generator)
            x_h, x_l, y = x_h[order], x_l[order], y[order]
        for start in range(0, len(y), self.batch_size):
            rows = slice(start, start + self.batch_size)
            yield {"x_h": x_h[rows], "x_l": x_l[rows], "y": y[rows]}


class FieldDataModule(L.LightningDataModule):
    """Run-based splits and the paper's training-set balancing, for any robot config.

    Args:
        robot: the robot whose logs these are (beam count and classes are checked on read).
        path: a run-log directory (`svae_lab.builders.dataset_path` resolves the config's,
            which may be the simulated benchmark).
        split_seed: seed of the run split and the under-sampling, fixed by default so that the
            training seed varies only the weights, as in the paper.
        seed: seed of the shuffling and the augmentation noise.
        balance: per class name `{keep, copies}`; None uses the robot config's `balance`.

    After `setup`, `dataset` keeps the data's root and manifest but not its raw runs: the
    train/val/test splits hold the features, and the raw scans would double the memory.
    """

    def __init__(
        self,
        robot: RobotConfig,
        path: str | Path,
        split_seed: int = 0,
        seed: int = 0,
        test_fraction: float = 0.2,
        val_fraction: float = 0.1,
        batch_size: int = 64,
        eval_batch_size: int = 1024,
        balance: dict[str, Any] | None = None,
        augmentation: str = "fresh",
        range_noise: float = 0.1,
        sector_noise: float = 0.4,
        sector_features: str = "mean",
    ):
        super().__init__()
        if augmentation not in AUGMENTATION_MODES:
            raise ConfigError(
                f"data.augmentation: must be one of {list(AUGMENTATION_MODES)}, "
                f"got {augmentation!r}"
            )
        check_sector_features(sector_features)
        if batch_size <= 0:
            raise ConfigError(f"data.batch_size: must be a positive integer, got {batch_size}")
        self.robot = robot
        self.path = Path(path)
        self.split_seed = split_seed
        self.seed = seed
        self.test_fraction = test_fraction
        self.val_fraction = val_fraction
        self.batch_size = batch_size
        self.eval_batch_size = eval_batch_size
        given = robot.balance if balance is None else balance
        self.balance = balance_rules(given, robot.class_names, f"robot '{robot.name}'")
        self.augmentation = augmentation
        self.range_noise = range_noise
        self.sector_noise = sector_noise
        self.sector_features = sector_features
        self.dataset: Dataset | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.dataset is not None:
            return
        self.dataset = read_dataset(self.path, self.robot)
        runs = self.dataset.runs
        self.run_split: RunSplit = split_runs(
            runs, self.robot.n_classes, self.test_fraction, self.val_fraction, self.split_seed
        )
        by_id = {run.run_id: run for run in runs}
        self.train_split = self._gather([by_id[i] for i in self.run_split.train])
        self.val_split = self._gather([by_id[i] for i in self.run_split.val])
        self.test_split = self._gather([by_id[i] for i in self.run_split.test])
        self.dataset = Dataset(self.dataset.root, self.dataset.info, runs=[])  # see docstring
        self.stats = FeatureStats.fit(self.train_split.x_l)
        self._balanced_originals, self._copy_rows = balance_plan(
            self.train_split.y, self.balance, self.split_seed
        )
        if self.augmentation != "fresh":  # drawn once; "fresh" draws them each epoch instead
            self._fixed_copies = self._noisy_copies(np.random.default_rng(self.seed))

    def _gather(self, runs: list) -> Split:
        parts = [run_features(run, self.robot, self.sector_features) for run in runs]
        labelled = [run.label >= 0 for run in runs]
        if not runs:
            return Split(
                np.zeros((0, self.robot.n_beams), np.float32),
                np.zeros((0, self.robot.n_low_dim), np.float32),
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
            run_index=np.concatenate(
                [np.full(int(m.sum()), i) for i, m in enumerate(labelled)]
            ).astype(np.int64),
            t=np.concatenate([run.t[m] for run, m in zip(runs, labelled)]),
            reset=np.concatenate([run.reset[m] for run, m in zip(runs, labelled)]),
        )

    def _noisy_copies(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        x_h, x_l = self.train_split.x_h[self._copy_rows], self.train_split.x_l[self._copy_rows]
        if self.augmentation == "none":
            return x_h, x_l.copy()
        columns = sector_columns(self.robot, self.sector_features)
        return noisy_copies(x_h, x_l, rng, self.range_noise, self.sector_noise, columns)

    @property
    def n_train(self) -> int:
        """Size of the balanced training set (one epoch)."""
        return len(self._balanced_originals) + len(self._copy_rows)

    @property
    def n_train_batches(self) -> int:
        return math.ceil(self.n_train / self.batch_size)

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

    def _train_epoch(self, epoch: int):
        if self.augmentation == "fresh":
            rng = np.random.default_rng([self.seed, epoch])
            copy_x_h, copy_x_l = self._noisy_copies(rng)
        else:
            copy_x_h, copy_x_l = self._fixed_copies
        originals = self._balanced_originals
        split = self.train_split
        return self._tensors(
            np.concatenate([split.x_h[originals], copy_x_h]),
            np.concatenate([split.x_l[originals], copy_x_l]),
            np.concatenate([split.y[originals], split.y[self._copy_rows]]),
        )

    def train_dataloader(self) -> InMemoryBatches:
        return InMemoryBatches(self._train_epoch, self.n_train, self.batch_size, True, self.seed)

    def _eval_loader(self, split: Split) -> InMemoryBatches:
        tensors = self._tensors(split.x_h, split.x_l, split.y)
        return InMemoryBatches(lambda _: tensors, len(split), self.eval_batch_size, False, 0)

    def val_dataloader(self) -> InMemoryBatches:
        # Without validation runs, model selection falls back to the training runs (unbalanced).
        return self._eval_loader(self.val_split if len(self.val_split) else self.train_split)

    def test_dataloader(self) -> InMemoryBatches:
        return self._eval_loader(self.test_split)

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
