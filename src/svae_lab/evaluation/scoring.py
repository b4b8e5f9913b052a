"""Every score beyond the paper's of one detector on the test runs, from its logits.

    result = score_outputs(logits, test, class_names, EvaluationSettings())
    result.metrics["event/held/false_alarms_per_h"], result.curve, result.reliability

`test` is anything with the per-step arrays of the data module's `Split` (`y`, `t`,
`run_index`, `reset`). Metric names (logged with `test/` in front):

- `event/raw/…`: event-level scores (`svae_lab.evaluation.events`) of the argmax per step;
- `event/held/…`: the same of the held decisions (`svae_lab.deploy.decision`: the appendix-B
  reset hold and the k-of-n debounce of `EvaluationSettings.decision`), run by run;
- `anomaly/ap`: average precision of "any anomaly" scored by 1 − p(normal);
- `calibration/ece`, `calibration/brier`: of the probabilities softmax(logits / T), where
  T = `temperature` (1 unless the run fitted one, `model.calibrate=temperature`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from svae_lab.deploy.decision import DecisionSettings, decide
from svae_lab.evaluation.anomaly_pr import PrecisionRecall, anomaly_pr_curve
from svae_lab.evaluation.calibration import brier_score, expected_calibration_error
from svae_lab.evaluation.events import event_metrics
from svae_lab.evaluation.reliability import ReliabilityBins, reliability_bins


@dataclass(frozen=True)
class EvaluationSettings:
    """The `evaluation` node of the training config.

    Attributes:
        tolerance_s: how long after an episode's onset a detection still counts (1 s: five steps
            at the paper's 5 Hz, about the labels' onset jitter).
        decision: the held decision's reset hold and debounce (`DecisionSettings` fields).
    """

    tolerance_s: float = 1.0
    decision: dict[str, Any] = field(default_factory=dict)

    @property
    def decision_settings(self) -> DecisionSettings:
        return DecisionSettings(**dict(self.decision))


@dataclass
class Scores:
    metrics: dict[str, float]
    curve: PrecisionRecall | None
    reliability: ReliabilityBins
    held: np.ndarray  # (N,) the held decisions


def held_decisions(raw: np.ndarray, split, settings: DecisionSettings) -> np.ndarray:
    """(N,) `decide` applied run by run to the raw classes of the concatenated test runs."""
    held = np.empty(len(raw), np.int64)
    for run in np.unique(split.run_index):
        rows = np.flatnonzero(split.run_index == run)
        held[rows] = decide(raw[rows], split.t[rows], split.reset[rows], settings)
    return held


def probabilities(logits, temperature: float = 1.0) -> np.ndarray:
    """(N, C) softmax(logits / T) in float64."""
    logits = torch.as_tensor(np.asarray(logits), dtype=torch.float64)
    return torch.softmax(logits / temperature, dim=1).numpy()


def score_outputs(
    logits: np.ndarray,
    split,
    class_names: list[str],
    settings: EvaluationSettings,
    temperature: float = 1.0,
) -> Scores:
    """Event, operating-curve and calibration scores of (N, C) logits on the split's steps."""
    probs = probabilities(logits, temperature)
    y = np.asarray(split.y)
    raw = probs.argmax(axis=1)
    held = held_decisions(raw, split, settings.decision_settings)
    metrics = {}
    for name, decisions in (("raw", raw), ("held", held)):
        scores = event_metrics(
            y, decisions, split.t, split.run_index, class_names, split.reset, settings.tolerance_s
        )
        metrics |= {f"event/{name}/{key}": value for key, value in scores.items()}
    curve = None
    if (y == 0).any() and (y != 0).any():
        curve = anomaly_pr_curve(probs, y)
        metrics["anomaly/ap"] = curve.average_precision
    metrics["calibration/ece"] = expected_calibration_error(probs, y)
    metrics["calibration/brier"] = brier_score(probs, y)
    return Scores(metrics, curve, reliability_bins(probs, y), held)
