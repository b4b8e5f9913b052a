"""One confusion matrix (rows = actual class) in the paper's layout (appendix A), in numpy.

    percent = percent_predicted_by_actual(counts)   # (C, C): columns actual, rows predicted

The scores of the same counts (kappa, average and per-class accuracy) are
`svae_lab.core.scores.scores`.
"""

from __future__ import annotations

import numpy as np


def percent_predicted_by_actual(counts: np.ndarray) -> np.ndarray:
    """(C, C) counts with rows = actual → percent with columns = actual, rows = predicted."""
    counts = np.asarray(counts, dtype=np.float64)
    totals = counts.sum(axis=1, keepdims=True)
    return (100.0 * counts / np.maximum(totals, 1.0)).T
