"""Parity of a bundle with the platform's own test predictions for its run.

python -m svae_lab.export RUN --out DIR --verify          # prints the figures below
parity = verify_parity(client, run_id, bundle)            # {"argmax_agreement": 1.0, …}
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import torch
from mlflow.tracking import MlflowClient
from omegaconf import OmegaConf
from tqdm import tqdm

from svae_lab.core.robot import load_robot
from svae_lab.core.scores import scores
from svae_lab.deploy.detector import Detector
from svae_lab.evaluation.run_scores import read_temperature
from svae_lab.evaluation.scoring import probabilities
from svae_lab.models.networks import read_network
from svae_lab.training.builders import build_datamodule


def verify_parity(client: MlflowClient, run_id: str, bundle: Path) -> dict[str, float]:
    """Compare the bundle under ONNX Runtime with the platform's own test predictions.

    The platform side is the run's network (`model/`) on its data module's test split, rebuilt
    from the run's `config.yaml` (same data, same split), as `train` tests it, with the
    temperature the run fitted (`model.calibrate=temperature`) as its calibrated scores apply
    it; the bundle side takes the raw ranges and wheel speeds (none for a LiDAR-only robot) of
    the same test steps. The test
    runs are read and compared one at a time (`FieldDataModule.test_logs`).

    Returns:
        n_steps, argmax_agreement (fraction of steps), max_abs_diff of the probabilities, the
        temperature, the bundle's kappa on the test split and the `test/kappa` the run logged.
    """
    with tempfile.TemporaryDirectory(prefix="svae_lab-verify-") as tmp:
        cfg = OmegaConf.load(client.download_artifacts(run_id, "config.yaml", tmp))
        model_dir = client.download_artifacts(run_id, "model", tmp)
        network = read_network(model_dir)
        temperature = read_temperature(Path(model_dir))
    robot = load_robot(cfg.robot)
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    test = datamodule.test_split
    detector = Detector(bundle, robot=robot)
    starts = np.searchsorted(test.run_index, np.arange(len(test.run_ids) + 1))  # run after run
    platform, probs = [], []  # (n, C) per test run
    bar = {"desc": "[svae_lab] verify", "unit": "run", "disable": None}  # None: on a terminal
    logs = tqdm(datamodule.test_logs(), total=len(test.run_ids), **bar)
    for index, log in enumerate(logs):  # one run's scans at a time
        steps = slice(starts[index], starts[index + 1])
        rows = log.label >= 0  # the data module keeps the labelled steps
        if rows.sum() != steps.stop - steps.start:
            raise ValueError(
                f"run {run_id}: test run {log.run_id} has {rows.sum()} labelled steps in its "
                f"log, {steps.stop - steps.start} in the split"
            )
        x_h = torch.from_numpy(np.asarray(test.x_h[steps]))
        x_l = torch.from_numpy(datamodule.stats.apply(test.x_l[steps]))
        with torch.no_grad():
            logits = network(x_h, x_l).numpy()  # (n, C)
        platform.append(probabilities(logits, temperature))  # softmax(logits / T)
        speeds = np.stack([log.v_left, log.v_right], axis=1)[rows]
        if not robot.has_wheel_speeds:
            speeds = None  # a LiDAR-only robot's bundle takes the ranges alone
        probs.append(detector.predict_proba(log.ranges[rows], speeds)["probs"])
    platform, probs = np.concatenate(platform), np.concatenate(probs)  # (N, C)
    counts = np.zeros((robot.n_classes, robot.n_classes), np.int64)
    np.add.at(counts, (test.y, probs.argmax(axis=1)), 1)
    return {
        "n_steps": len(probs),
        "argmax_agreement": float((probs.argmax(axis=1) == platform.argmax(axis=1)).mean()),
        "max_abs_diff": float(np.abs(probs - platform).max()),
        "temperature": temperature,
        "kappa": scores(counts)["kappa"],
        "logged_kappa": float(client.get_run(run_id).data.metrics.get("test/kappa", np.nan)),
    }
