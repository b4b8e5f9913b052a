"""Whether a probability of 0.9 means 90 %: ECE, Brier score, reliability bins, temperature.

    ece = expected_calibration_error(probs, y)                  # 15 bins (torchmetrics)
    bins = reliability_bins(probs, y)                           # for the reliability diagram
    temperature = fit_temperature(val_logits, val_y)            # then softmax(logits / T)

Confidence is the top class probability; a bin's accuracy is the share of its steps whose top
class is the actual one. ECE (Guo et al. 2017, "On calibration of modern neural networks") is the
step-weighted mean of |accuracy − confidence| over 15 equal-width bins; the Brier score (Brier
1950) is the mean over steps of Σ_c (p_c − [y = c])², 0 for perfect, 2 at worst. Temperature
scaling divides the logits by one T > 0 fitted on the validation runs by minimum negative
log-likelihood; the argmax, hence every per-step and event score, is unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BINS = 15


def _check(probs, y_true, what: str) -> tuple[np.ndarray, np.ndarray]:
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


def expected_calibration_error(probs, y_true, n_bins: int = N_BINS) -> float:
    """ECE of the top-class confidence over `n_bins` equal-width bins (torchmetrics, L1)."""
    # Only here and in fit_temperature: the report reads this module's bins and needs no torch,
    # seconds of its start (tests/test_architecture.py).
    import torch
    from torchmetrics.functional.classification import multiclass_calibration_error

    probs, y_true = _check(probs, y_true, "expected_calibration_error")
    return float(
        multiclass_calibration_error(
            torch.from_numpy(probs), torch.from_numpy(y_true), probs.shape[1], n_bins, "l1"
        )
    )


def brier_score(probs, y_true) -> float:
    """Mean over steps of Σ_c (p_c − [y = c])² (multi-class Brier score)."""
    probs, y_true = _check(probs, y_true, "brier_score")
    one_hot = np.eye(probs.shape[1])[y_true]
    return float(((probs - one_hot) ** 2).sum(axis=1).mean())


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
    probs, y_true = _check(probs, y_true, "reliability_bins")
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


def fit_temperature(logits, y_true, max_iter: int = 200) -> float:
    """T > 0 minimising the mean NLL of softmax(logits / T) on (validation) steps.

    Fitted over log T with L-BFGS, so T stays positive; T > 1 softens over-confident outputs.
    """
    import torch

    logits = torch.as_tensor(np.asarray(logits), dtype=torch.float64)
    y_true = torch.as_tensor(np.asarray(y_true), dtype=torch.int64)
    if logits.ndim != 2 or y_true.shape != logits.shape[:1] or not len(y_true):
        raise ValueError(
            f"fit_temperature: expected non-empty logits (N, C) and y_true (N,), got "
            f"{tuple(logits.shape)} and {tuple(y_true.shape)}"
        )
    log_t = torch.zeros((), dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.LBFGS([log_t], lr=0.5, max_iter=max_iter, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = torch.nn.functional.cross_entropy(logits / log_t.exp(), y_true)
        loss.backward()
        return loss

    optimizer.step(closure)
    return float(log_t.detach().exp())
