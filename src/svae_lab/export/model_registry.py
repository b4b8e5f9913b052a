"""A bundle as an MLflow Model (ONNX flavour) of its run, registered under the robot's name.

    version = log_bundle(client, run_id, bundle, spec)   # called by `python -m svae_lab.export`

The run gets `detector/` (the MLflow Model: `model.onnx`, `MLmodel` with the ONNX flavour and the
graph's signature, `detector.json` as an extra file) and `bundle/` (the bundle folder exactly as
written, what `svae_lab.deploy.Detector` opens); the Model Registry gets a new version of the
model named after the robot, tagged with the method and the run.
"""

from __future__ import annotations

from pathlib import Path

import mlflow
import numpy as np
import onnx
from mlflow.models import ModelSignature
from mlflow.tracking import MlflowClient
from mlflow.types import Schema, TensorSpec

from svae_lab.deploy.bundle import ONNX_FILE, SPEC_FILE, DetectorSpec

ARTIFACT_MODEL = "detector"
ARTIFACT_BUNDLE = "bundle"


def signature(spec: DetectorSpec) -> ModelSignature:
    """The graph's tensors as an MLflow signature (float32, batch dimension -1)."""
    f32 = np.dtype(np.float32)
    inputs = Schema([TensorSpec(f32, (-1, d[1]), name) for name, d in spec.model.inputs.items()])
    outputs = Schema([TensorSpec(f32, (-1, d[1]), name) for name, d in spec.model.outputs.items()])
    return ModelSignature(inputs=inputs, outputs=outputs)


def log_bundle(client: MlflowClient, run_id: str, bundle: Path, spec: DetectorSpec) -> str:
    """Log the bundle to its run (MLflow Model and folder), register it; returns the version."""
    import onnxruntime

    client.log_artifacts(run_id, str(bundle), ARTIFACT_BUNDLE)
    mlflow.set_tracking_uri(client.tracking_uri)
    with mlflow.start_run(run_id=run_id):
        info = mlflow.onnx.log_model(
            onnx.load(str(bundle / ONNX_FILE)),
            name=ARTIFACT_MODEL,
            signature=signature(spec),
            registered_model_name=spec.robot.name,
            extra_files=[str(bundle / SPEC_FILE)],
            save_as_external_data=False,
            pip_requirements=[
                f"onnx=={onnx.__version__}",
                f"onnxruntime=={onnxruntime.__version__}",
            ],
            metadata={
                "method": spec.method,
                "robot": spec.robot.name,
                "class_names": spec.class_names,
            },
        )
    version = str(info.registered_model_version)
    for key, value in {"method": spec.method, "run_id": run_id, "robot": spec.robot.name}.items():
        client.set_model_version_tag(spec.robot.name, version, key, value)
    return version
