"""What the robot needs (issue 12): the deploy runtime and `svae_lab.predict` on a dataset run
with numpy, ONNX Runtime (and pyarrow for Parquet), never importing the training stack."""

import json
import subprocess
import sys

import pytest

from bundle_factory import make_toy_bundle
from svae_lab.robot import load_robot

TRAINING_STACK = ("torch", "lightning", "mlflow", "hydra", "omegaconf", "onnx")
"""Top-level packages the runtime must not load (`onnx`: the exporter's, not ONNX Runtime)."""

# Run in a fresh interpreter: the test process has imported torch itself. Prints the training
# packages it loaded, and what it computed, so a runtime that skips the work cannot pass.
STREAM = """
import json, sys
import numpy as np
import svae_lab.deploy
imported = [name for name in {stack} if name in sys.modules]
from svae_lab.deploy import Detector
detector = Detector(sys.argv[1])
outs = [detector.step(np.full(detector.n_beams, 0.3 + 0.1 * i), 0.3, 0.3, t=0.2 * i)
        for i in range(5)]
print(json.dumps({{"after_import": imported,
                   "after_steps": [name for name in {stack} if name in sys.modules],
                   "probs_sum": [float(out.probs.sum()) for out in outs]}}))
"""
PREDICT = """
import json, sys
from pathlib import Path
from svae_lab.predict import predict
summary = predict(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), 1, False)
print(json.dumps({{"imported": [name for name in {stack} if name in sys.modules],
                   "n_steps": summary["raw"]["n_steps"]}}))
"""


def run_fresh(script: str, *args: str) -> dict:
    command = [sys.executable, "-c", script.format(stack=TRAINING_STACK), *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def toy_bundle(tmp_path_factory):
    path = tmp_path_factory.mktemp("bundle") / "toy"
    make_toy_bundle(path, load_robot("terrasentia"))
    return path


def test_detector_runs_without_the_training_stack(toy_bundle):
    result = run_fresh(STREAM, str(toy_bundle))
    assert result["after_import"] == []
    assert result["after_steps"] == []
    assert result["probs_sum"] == pytest.approx([1.0] * 5, abs=1e-5)


def test_predict_on_a_dataset_runs_without_the_training_stack(toy_bundle, tiny_dataset, tmp_path):
    out = tmp_path / "preds.parquet"
    result = run_fresh(PREDICT, str(toy_bundle), str(tiny_dataset), str(out))
    assert result["imported"] == []
    assert result["n_steps"] > 0
    assert out.is_file()
