"""The scores beyond the paper of one training run's test, and the files the report reads.

    metrics = test_scores(test_logits, test_split, class_names, settings, out_dir,
                          calibrate="temperature", val_logits=val_logits, val_y=val_split.y)

Returns the `test/…` metrics of `svae_lab.evaluation.scoring` and writes into `out_dir`:
`pr_curve.npz` (the anomaly precision–recall curve), `reliability.json` (the confidence bins),
and with `calibrate="temperature"` also `reliability_calibrated.json` and
`model/calibration.json` (the temperature T fitted on the validation runs). The calibrated
scores are logged as `test/calibrated/{temperature,ece,brier}`; the event-level scores do not
change with T (T keeps every step's argmax).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from svae_lab.evaluation.calibration import fit_temperature
from svae_lab.evaluation.scoring import EvaluationSettings, score_outputs

CALIBRATIONS = ("none", "temperature")


def test_scores(
    test_logits: np.ndarray,
    test_split,
    class_names: list[str],
    settings: EvaluationSettings,
    out_dir: Path | None,
    calibrate: str = "none",
    val_logits: np.ndarray | None = None,
    val_y: np.ndarray | None = None,
) -> dict[str, float]:
    """`test/…` metrics of (N, C) test logits; the artefacts go to `out_dir` unless None."""
    if calibrate not in CALIBRATIONS:
        raise ValueError(
            f"model.calibrate: must be one of {', '.join(CALIBRATIONS)}, got {calibrate!r}"
        )
    scores = score_outputs(test_logits, test_split, class_names, settings)
    metrics = {f"test/{key}": value for key, value in scores.metrics.items()}
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        if scores.curve is not None:
            np.savez_compressed(out_dir / "pr_curve.npz", **scores.curve.to_arrays())
        (out_dir / "reliability.json").write_text(json.dumps(scores.reliability.to_dict()))
    if calibrate == "temperature":
        if val_logits is None or val_y is None or not len(val_y):
            raise ValueError(
                "model.calibrate=temperature: needs validation runs (data.val_fraction > 0)"
            )
        temperature = fit_temperature(val_logits, val_y)
        calibrated = score_outputs(test_logits, test_split, class_names, settings, temperature)
        metrics["test/calibrated/temperature"] = temperature
        for key in ("ece", "brier"):
            metrics[f"test/calibrated/{key}"] = calibrated.metrics[f"calibration/{key}"]
        if out_dir is not None:
            (out_dir / "reliability_calibrated.json").write_text(
                json.dumps(calibrated.reliability.to_dict())
            )
            (out_dir / "model").mkdir(exist_ok=True)
            (out_dir / "model" / "calibration.json").write_text(
                json.dumps({"method": "temperature", "temperature": temperature}, indent=2) + "\n"
            )
    return metrics
