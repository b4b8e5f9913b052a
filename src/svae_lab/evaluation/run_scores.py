"""The scores beyond the paper of one training run's test, and the files the report reads.

    metrics = run_test_scores(network, datamodule, class_names, cfg.evaluation, out_dir,
                              calibrate=cfg.model.calibrate)       # what svae_lab.train calls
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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from svae_lab.deploy.spec import CALIBRATIONS
from svae_lab.evaluation.calibration import fit_temperature
from svae_lab.evaluation.scoring import EvaluationSettings, score_outputs

CALIBRATION_FILE = "calibration.json"
"""Beside the run's network in `model/`: {"method": "temperature", "temperature": T}."""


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
            (out_dir / "model" / CALIBRATION_FILE).write_text(
                json.dumps({"method": "temperature", "temperature": temperature}, indent=2) + "\n"
            )
    return metrics


def read_temperature(model_dir: Path) -> float:
    """The temperature a run fitted (its `model/calibration.json`); 1.0 if it fitted none.

    Raises:
        ValueError: naming the file and the key, for a file that does not hold a T > 0.
    """
    path = Path(model_dir) / CALIBRATION_FILE
    if not path.is_file():
        return 1.0
    try:
        saved = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: line {error.lineno}: not valid JSON ({error.msg})") from None
    if not isinstance(saved, dict) or saved.get("method") != "temperature":
        raise ValueError(f"{path}: key 'method': expected 'temperature', got {saved!r}")
    temperature = saved.get("temperature")
    if isinstance(temperature, bool) or not isinstance(temperature, int | float):
        raise ValueError(f"{path}: key 'temperature': expected a number, got {temperature!r}")
    if not (np.isfinite(temperature) and temperature > 0):
        raise ValueError(f"{path}: key 'temperature': must be finite and > 0, got {temperature}")
    return float(temperature)


@torch.no_grad()
def split_logits(network: nn.Module, split, stats, chunk: int = 4096) -> np.ndarray:
    """(N, C) float64 logits of `network` on a data-module split (x_l standardised by `stats`)."""
    network = network.eval()
    parameter = next(network.parameters(), None)
    device = parameter.device if parameter is not None else torch.device("cpu")
    outputs = []
    for start in range(0, len(split.y), chunk):
        x_h = torch.from_numpy(np.ascontiguousarray(split.x_h[start : start + chunk]))
        x_l = torch.from_numpy(stats.apply(split.x_l[start : start + chunk]))
        outputs.append(network(x_h.to(device), x_l.to(device)).double().cpu())
    return torch.cat(outputs).numpy() if outputs else np.zeros((0, 0))


def run_test_scores(
    network: nn.Module,
    datamodule,
    class_names: list[str],
    settings: EvaluationSettings | Mapping[str, Any],
    out_dir: Path | None,
    calibrate: str = "none",
) -> dict[str, float]:
    """`test_scores` of a trained network on the data module's test runs (validation runs for
    the temperature)."""
    if not isinstance(settings, EvaluationSettings):
        settings = EvaluationSettings(**dict(settings))
    test = datamodule.test_split
    val = datamodule.val_split
    val_logits = split_logits(network, val, datamodule.stats) if calibrate != "none" else None
    return test_scores(
        split_logits(network, test, datamodule.stats), test, class_names, settings, out_dir,
        calibrate, val_logits, val.y,
    )  # fmt: skip
