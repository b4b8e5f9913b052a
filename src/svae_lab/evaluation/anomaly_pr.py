"""Anomaly vs normal operating curve: precision–recall of "any anomaly" from 1 − p(normal).

    curve = anomaly_pr_curve(probs, y_true)          # precision, recall, thresholds, AP
    curve.average_precision

Whatever class a detector names, an operator first wants to know that something is wrong; the
score of that is 1 − p(normal). Precision–recall rather than ROC because anomalies are a few
percent of the steps (NAB, Lavin & Ahmad 2015, make the same point for streams). Average
precision is scikit-learn's: Σ_n (R_n − R_{n−1}) P_n, no interpolation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from sklearn.metrics import average_precision_score, precision_recall_curve

from svae_lab.evaluation.events import NORMAL


@dataclass
class PrecisionRecall:
    """The curve of one detector on one test set (scikit-learn's orientation: recall falls)."""

    precision: np.ndarray  # (K + 1,)
    recall: np.ndarray  # (K + 1,)
    thresholds: np.ndarray  # (K,) on 1 − p(normal)
    average_precision: float
    prevalence: float  # share of anomalous steps: the precision of a detector that guesses

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "precision": self.precision,
            "recall": self.recall,
            "thresholds": self.thresholds,
            "average_precision": np.array(self.average_precision),
            "prevalence": np.array(self.prevalence),
        }

    @classmethod
    def from_arrays(cls, arrays) -> PrecisionRecall:
        return cls(
            np.asarray(arrays["precision"]),
            np.asarray(arrays["recall"]),
            np.asarray(arrays["thresholds"]),
            float(arrays["average_precision"]),
            float(arrays["prevalence"]),
        )


def anomaly_pr_curve(probs, y_true, normal: int = NORMAL) -> PrecisionRecall:
    """Precision–recall of `y_true != normal` scored by 1 − probs[:, normal].

    Args:
        probs: (N, C) class probabilities.
        y_true: (N,) actual classes; both normal and anomalous steps must occur.

    Raises:
        ValueError: wrong shapes, or only one of normal / anomaly in `y_true`.
    """
    probs, y_true = np.asarray(probs, dtype=np.float64), np.asarray(y_true)
    if probs.ndim != 2 or y_true.shape != probs.shape[:1]:
        raise ValueError(
            f"anomaly_pr_curve: expected probs (N, C) and y_true (N,), got {probs.shape} and "
            f"{y_true.shape}"
        )
    anomalous = y_true != normal
    if anomalous.all() or not anomalous.any():
        raise ValueError(
            "anomaly_pr_curve: y_true must hold both normal and anomalous steps, got "
            f"{int(anomalous.sum())} anomalous of {len(y_true)}"
        )
    score = 1.0 - probs[:, normal]
    precision, recall, thresholds = precision_recall_curve(anomalous, score)
    return PrecisionRecall(
        precision,
        recall,
        thresholds,
        float(average_precision_score(anomalous, score)),
        float(anomalous.mean()),
    )
