"""The paper's scores of one confusion matrix (rows = actual class), and the matrix in the
paper's layout (appendix A), in numpy.

    result = scores(counts)                 # counts: (C, C) int, rows actual, columns predicted
    result["kappa"], result["avg_acc"], result["recall"]      # float, float, (C,)
    percent = percent_predicted_by_actual(counts)   # (C, C): columns actual, rows predicted

The same formulas as `svae_lab.models.metrics`, which training computes on torch tensors, for
`python -m svae_lab.predict`, which runs without torch (tests/unit/models/test_metrics.py checks
them equal).
"""

from __future__ import annotations

import numpy as np


def scores(counts: np.ndarray) -> dict[str, float | np.ndarray]:
    """`kappa` (Cohen's), `avg_acc` (mean recall over the classes present) and `recall` (C,).

    A class absent from the actual labels has no defined recall: NaN, left out of `avg_acc`.
    """
    confusion = np.asarray(counts, dtype=np.float64)
    if confusion.ndim != 2 or confusion.shape[0] != confusion.shape[1]:
        raise ValueError(f"counts: expected a (C, C) matrix, got shape {confusion.shape}")
    actual, predicted = confusion.sum(axis=1), confusion.sum(axis=0)  # (C,) each
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = confusion.diagonal() / actual  # (C,)
    total = confusion.sum()
    observed = confusion.diagonal().sum() / total
    expected = (actual * predicted).sum() / total**2
    present = ~np.isnan(recall)
    return {
        "kappa": float((observed - expected) / (1.0 - expected)),
        "avg_acc": float(recall[present].mean()) if present.any() else float("nan"),
        "recall": recall,
    }


def percent_predicted_by_actual(counts: np.ndarray) -> np.ndarray:
    """(C, C) counts with rows = actual → percent with columns = actual, rows = predicted."""
    counts = np.asarray(counts, dtype=np.float64)
    totals = counts.sum(axis=1, keepdims=True)
    return (100.0 * counts / np.maximum(totals, 1.0)).T
