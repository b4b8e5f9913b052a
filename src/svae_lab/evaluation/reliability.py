"""Reliability bins: the steps binned by top-class confidence, for the reliability diagram and
the ECE of several seeds or runs at once; numpy only, so the report reads them without torch.

    bins = reliability_bins(probs, y)           # 15 equal-width bins, as torchmetrics bins them
    (bins_a + bins_b).ece()                     # the ECE of both sets of steps

`svae_lab.evaluation.calibration` computes the ECE itself, the Brier score and temperature.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BINS = 15


def checked_probs(probs, y_true, what: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, C) float64 probabilities and (N,) int64 labels, or a `ValueError` naming `what`."""
    probs, y_true = np.asarray(probs, dtype=np.float64), np.asarray(y_true)
    if probs.ndim != 2 or y_true.shape != probs.shape[:1]:
        raise ValueError(
            f"{what}: expected probs (N, C) and y_true (N,), got {probs.shape} and {y_true.shape}"
        )
    if len(y_true) and (y_true.min() < 0 or y_true.max() >= probs.shape[1]):
        raise ValueError(
            f"{what}: y_true must hold labels in [0, {probs.shape[1] - 1}], "
            f"got {y_true.min()} … {y_true.max()}"
        )
    return probs, y_true.astype(np.int64)


@dataclass
class ReliabilityBins:
    """Per confidence bin: steps, steps whose top class was right, summed confidence.

    Counts rather than means, so bins of several seeds or runs add up (`+`) before plotting.
    """

    edges: np.ndarray  # (B + 1,) from 0 to 1
    count: np.ndarray  # (B,)
    correct: np.ndarray  # (B,)
    confidence_sum: np.ndarray  # (B,)

    def __add__(self, other: ReliabilityBins) -> ReliabilityBins:
        if not np.array_equal(self.edges, other.edges):
            raise ValueError("ReliabilityBins: cannot add bins with different edges")
        return ReliabilityBins(
            self.edges,
            self.count + other.count,
            self.correct + other.correct,
            self.confidence_sum + other.confidence_sum,
        )

    @property
    def accuracy(self) -> np.ndarray:
        """(B,) share right per bin; NaN for empty bins."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.correct / self.count

    @property
    def confidence(self) -> np.ndarray:
        """(B,) mean confidence per bin; NaN for empty bins."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.confidence_sum / self.count

    def ece(self) -> float:
        """ECE from the bins (equals `expected_calibration_error` on the same steps)."""
        full = self.count > 0
        gap = np.abs(self.accuracy[full] - self.confidence[full])
        return float((gap * self.count[full]).sum() / self.count.sum())

    def to_dict(self) -> dict[str, list[float]]:
        return {key: getattr(self, key).tolist() for key in ("edges", "count", "correct",
                                                             "confidence_sum")}  # fmt: skip

    @classmethod
    def from_dict(cls, data: dict) -> ReliabilityBins:
        return cls(*(np.asarray(data[key], dtype=np.float64) for key in
                     ("edges", "count", "correct", "confidence_sum")))  # fmt: skip


def reliability_bins(probs, y_true, n_bins: int = N_BINS) -> ReliabilityBins:
    """Bin the steps by top-class confidence as torchmetrics does (right-closed bins)."""
    probs, y_true = checked_probs(probs, y_true, "reliability_bins")
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    confidence = probs.max(axis=1)
    correct = (probs.argmax(axis=1) == y_true).astype(np.float64)
    index = np.clip(np.searchsorted(edges, confidence, side="left") - 1, 0, n_bins - 1)
    return ReliabilityBins(
        edges,
        np.bincount(index, minlength=n_bins).astype(np.float64),
        np.bincount(index, weights=correct, minlength=n_bins),
        np.bincount(index, weights=confidence, minlength=n_bins),
    )
