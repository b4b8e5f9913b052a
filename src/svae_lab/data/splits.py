"""Run-based train/validation/test splits (paper §4.2: train and test come from independent runs).

A split assigns whole runs, never single steps. Among many seeded random assignments it keeps the
one whose test set is closest to the wanted fraction of steps *for every class*, and requires each
class to appear in the test set (and in training), so that per-class accuracy is defined.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from svae_lab.data.runlog import RunLog

N_CANDIDATES = 400


class SplitError(ValueError):
    """The runs cannot be split as asked (e.g. a class occurs in a single run)."""


@dataclass(frozen=True)
class RunSplit:
    train: tuple[str, ...]
    val: tuple[str, ...]
    test: tuple[str, ...]


def _class_counts(runs: list[RunLog], n_classes: int) -> np.ndarray:
    """(R, C) labelled steps of each class in each run."""
    counts = np.zeros((len(runs), n_classes), dtype=np.int64)
    for i, run in enumerate(runs):
        labels = run.label[run.label >= 0].astype(np.int64)
        counts[i] = np.bincount(labels, minlength=n_classes)[:n_classes]
    return counts


def _pick(
    counts: np.ndarray, fraction: float, rng: np.random.Generator, require_all: bool
) -> np.ndarray:
    """Indices of the runs (rows of `counts`) that best hold `fraction` of each class."""
    n_runs = len(counts)
    totals = counts.sum(axis=0)
    present = totals > 0
    steps = counts.sum(axis=1)
    best, best_score = None, np.inf
    for _ in range(N_CANDIDATES):
        order = rng.permutation(n_runs)
        cumulative = np.cumsum(steps[order])
        n_take = int(np.searchsorted(cumulative, fraction * steps.sum())) + 1
        n_take = min(max(n_take, 1), n_runs - 1)
        chosen = order[:n_take]
        share = counts[chosen].sum(axis=0)[present] / totals[present]
        rest = totals[present] - counts[chosen].sum(axis=0)[present]
        missing = int((share == 0).sum() + (rest == 0).sum())
        if require_all and missing:
            continue
        score = np.abs(share - fraction).mean() + abs(steps[chosen].sum() / steps.sum() - fraction)
        score += missing  # without require_all, prefer splits that still cover every class
        if score < best_score:
            best, best_score = chosen, score
    if best is None:
        short = [c for c in np.flatnonzero(present) if (counts[:, c] > 0).sum() < 2]
        raise SplitError(
            f"no run split puts every class in both parts; class index(es) {short} occur in "
            f"fewer than two runs (needs more runs or a smaller split fraction)"
        )
    return np.sort(best)


def split_runs(
    runs: list[RunLog],
    n_classes: int,
    test_fraction: float = 0.2,
    val_fraction: float = 0.1,
    seed: int = 0,
) -> RunSplit:
    """Split runs into train/val/test, each a tuple of run ids.

    Args:
        test_fraction: share of labelled steps in the test runs; every class must be present there.
        val_fraction: share of all steps carved from the remaining runs for model selection.
        seed: the split seed (fixed by default, so that training seeds vary only the weights).
    """
    if not 0 < test_fraction < 1 or not 0 <= val_fraction < 1 - test_fraction:
        raise SplitError(
            f"data.test_fraction={test_fraction} and data.val_fraction={val_fraction} must be "
            f"in (0, 1) with test + val < 1"
        )
    if len(runs) < 3:
        raise SplitError(f"need at least 3 runs to split by run, got {len(runs)}")
    rng = np.random.default_rng(seed)
    counts = _class_counts(runs, n_classes)
    test = _pick(counts, test_fraction, rng, require_all=True)
    remaining = np.setdiff1d(np.arange(len(runs)), test)
    val = np.array([], dtype=np.int64)
    if val_fraction > 0 and len(remaining) >= 3:
        share = val_fraction / (1 - test_fraction)
        val = remaining[_pick(counts[remaining], share, rng, require_all=False)]
    train = np.setdiff1d(remaining, val)
    ids = [run.run_id for run in runs]
    return RunSplit(
        train=tuple(ids[i] for i in train),
        val=tuple(ids[i] for i in val),
        test=tuple(ids[i] for i in test),
    )
