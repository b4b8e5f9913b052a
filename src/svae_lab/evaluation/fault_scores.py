"""Score a trained detector again on test runs with a sensor fault, without retraining.

    outputs = faulty_outputs(logits_of, test_runs, robot, stats, "blocked_sector", 0.1,
                             sector_features="mean")
    metrics = score_faulty_outputs(outputs, class_names, settings)

The fault is applied to the raw run logs (`svae_lab.evaluation.corruptions`), then the features
are computed as in training (`svae_lab.data.features`) and standardised with the run's saved
training statistics, so the detector sees what it would see on the robot. The x_l reading must
be the one the detector was trained with (`data.sector_features`). The runs are read and scored
one at a time; only the logits and labels of every step are kept. The metrics are the
paper's (`kappa`, `avg_acc`, `acc/<class>`) and the event-level scores of
`svae_lab.evaluation.scoring`, over the labelled steps only, as in training.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from types import SimpleNamespace

import numpy as np

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import RobotConfig
from svae_lab.core.scores import scores
from svae_lab.data.features import run_features
from svae_lab.data.runlog import RunLog
from svae_lab.evaluation.corruptions import corrupt
from svae_lab.evaluation.scoring import EvaluationSettings, score_outputs

LogitsFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(N, H) x_h, (N, L) standardised x_l → (N, C) logits."""


def faulty_outputs(
    logits_of: LogitsFunction,
    runs: Iterable[RunLog],
    robot: RobotConfig,
    stats: FeatureStats,
    corruption: str,
    severity: float,
    seed: int = 0,
    sector_features: str = "mean",
) -> SimpleNamespace:
    """The detector's logits on the labelled steps of `runs` after the fault, with y, t,
    run_index and reset (the layout of the data module's `Split`, logits in place of x_h).

    One run at a time: only a run's features are held at once, so `runs` may be a generator
    over a dataset larger than memory. `sector_features` is the x_l reading the detector was
    trained with (`data.sector_features`).
    """
    parts: dict[str, list] = {key: [] for key in ("logits", "y", "t", "run_index", "reset")}
    for index, run in enumerate(runs):
        faulty = corrupt(run, corruption, severity, robot, seed)
        x_h, x_l = run_features(faulty, robot, sector_features)
        rows = faulty.label >= 0
        parts["logits"].append(logits_of(x_h[rows], stats.apply(x_l[rows])))
        parts["y"].append(faulty.label[rows].astype(np.int64))
        parts["t"].append(faulty.t[rows])
        parts["run_index"].append(np.full(int(rows.sum()), index))
        parts["reset"].append(faulty.reset[rows])
    if not parts["y"]:
        raise ValueError("no test runs to score")
    return SimpleNamespace(**{key: np.concatenate(value) for key, value in parts.items()})


def score_faulty_outputs(
    outputs: SimpleNamespace,
    class_names: list[str],
    settings: EvaluationSettings,
    temperature: float = 1.0,
) -> dict[str, float]:
    """Paper scores and event-level scores of one detector's `faulty_outputs`."""
    logits = outputs.logits
    n_classes = len(class_names)
    confusion = np.zeros((n_classes, n_classes), np.int64)
    np.add.at(confusion, (outputs.y, logits.argmax(axis=1)), 1)
    paper = scores(confusion)
    metrics = {"kappa": paper["kappa"], "avg_acc": paper["avg_acc"]}
    for name, recall in zip(class_names, paper["recall"].tolist(), strict=True):
        if recall == recall:  # NaN: the class has no step in these runs
            metrics[f"acc/{name}"] = recall
    metrics |= score_outputs(logits, outputs, class_names, settings, temperature).metrics
    return metrics
