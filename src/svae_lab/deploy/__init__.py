"""On the robot: the streaming `Detector` over a bundle, and held decisions (`decision`).

    from svae_lab.deploy import Detector
    detector = Detector("bundles/svae")
    out = detector.step(ranges, v_left, v_right, t=t, reset=False)

`Detector` is imported on first use, so `svae_lab.deploy.decision` does not load ONNX Runtime.

The runtime (`detector`, `bundle`, `spec`, `spec_reader`, `decision`) needs numpy, ONNX Runtime
and pydantic (`detector.json`'s models) only: no torch, Lightning, MLflow, Hydra or OmegaConf
(tests/unit/deploy/test_deploy_imports.py; `Detector(robot=…)` reads a robot config with
OmegaConf). What writes a bundle (the torch preprocessing that becomes the graph's first
operators, the ONNX writer) is `svae_lab.export`, which needs torch and onnx; nothing here imports
it.
"""

from typing import Any

from svae_lab.deploy.decision import DecisionSettings, DecisionState, decide

__all__ = ["DecisionSettings", "DecisionState", "Detector", "decide"]


def __getattr__(name: str) -> Any:
    if name == "Detector":
        from svae_lab.deploy.detector import Detector

        return Detector
    raise AttributeError(f"module 'svae_lab.deploy' has no attribute {name!r}")
