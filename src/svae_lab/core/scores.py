"""The paper's scores of one confusion matrix (rows = actual class), in numpy.

    result = scores(counts)                 # counts: (C, C) int, rows actual, columns predicted
    result["kappa"], result["avg_acc"], result["recall"]      # float, float, (C,)

The one implementation of these scores. Training applies it to the counts of its torchmetrics
`MulticlassConfusionMatrix` (`svae_lab.models.base`); `python -m svae_lab.predict`, which runs
without torch, the evaluation under sensor faults (`svae_lab.evaluation.fault_scores`) and the
export's parity check (`svae_lab.export.parity`) to the counts they make. It sits below the models,
which log it, and imports numpy only (tests/unit/models/test_metrics.py checks it against
scikit-learn and torchmetrics).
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
