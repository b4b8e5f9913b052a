"""Score a trained detector again on test runs with a sensor fault, without retraining.

    metrics = score_under_fault(logits_of, test_runs, robot, stats, "blocked_sector", 0.1,
                                class_names, settings)

The fault is applied to the raw run logs (`svae_lab.evaluation.corruptions`), then the features
are computed as in training (`svae_lab.data.features`) and standardised with the run's saved
training statistics, so the detector sees what it would see on the robot. The metrics are the
paper's (`kappa`, `avg_acc`, `acc/<class>`) and the event-level scores of
`svae_lab.evaluation.scoring`, over the labelled steps only, as in training.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import SimpleNamespace

import numpy as np
import torch

from svae_lab.data.features import FeatureStats, run_features
from svae_lab.data.runlog import RunLog
from svae_lab.evaluation.corruptions import corrupt
from svae_lab.evaluation.scoring import EvaluationSettings, score_outputs
from svae_lab.models.metrics import scores
from svae_lab.robot import RobotConfig

LogitsFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(N, H) x_h, (N, L) standardised x_l → (N, C) logits."""


def faulty_split(
    runs: Sequence[RunLog],
    robot: RobotConfig,
    stats: FeatureStats,
    corruption: str,
    severity: float,
    seed: int = 0,
) -> SimpleNamespace:
    """The labelled steps of `runs` after the fault: x_h, standardised x_l, y, t, run_index,
    reset (the layout of the data module's `Split`)."""
    parts = {key: [] for key in ("x_h", "x_l", "y", "t", "run_index", "reset")}
    for index, run in enumerate(runs):
        faulty = corrupt(run, corruption, severity, robot, seed)
        x_h, x_l = run_features(faulty, robot)
        rows = faulty.label >= 0
        parts["x_h"].append(x_h[rows])
        parts["x_l"].append(stats.apply(x_l[rows]))
        parts["y"].append(faulty.label[rows].astype(np.int64))
        parts["t"].append(faulty.t[rows])
        parts["run_index"].append(np.full(int(rows.sum()), index))
        parts["reset"].append(faulty.reset[rows])
    return SimpleNamespace(**{key: np.concatenate(value) for key, value in parts.items()})


def score_under_fault(
    logits_of: LogitsFunction,
    runs: Sequence[RunLog],
    robot: RobotConfig,
    stats: FeatureStats,
    corruption: str,
    severity: float,
    class_names: list[str],
    settings: EvaluationSettings,
    seed: int = 0,
    temperature: float = 1.0,
) -> dict[str, float]:
    """Paper scores and event-level scores of one detector on the faulty test runs."""
    split = faulty_split(runs, robot, stats, corruption, severity, seed)
    logits = logits_of(split.x_h, split.x_l)
    n_classes = len(class_names)
    confusion = np.zeros((n_classes, n_classes), np.int64)
    np.add.at(confusion, (split.y, logits.argmax(axis=1)), 1)
    paper = scores(torch.from_numpy(confusion))
    metrics = {"kappa": float(paper["kappa"]), "avg_acc": float(paper["avg_acc"])}
    for name, recall in zip(class_names, paper["recall"].tolist(), strict=True):
        if recall == recall:  # NaN: the class has no step in these runs
            metrics[f"acc/{name}"] = recall
    metrics |= score_outputs(logits, split, class_names, settings, temperature).metrics
    return metrics
