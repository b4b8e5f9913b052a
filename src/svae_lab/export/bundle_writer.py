"""Write a bundle: trace a detector graph to `model.onnx`, describe it in `detector.json`.

    graph = DetectorGraph(Preprocessing.for_robot(robot, stats), network)
    spec = write_bundle(graph, out, method="svae", robot=robot, source=source)

`graph` (`deploy.graph.DetectorGraph`) maps (ranges (B, H) metres, wheel_speeds (B, 2) m/s; a
LiDAR-only robot's graph the ranges alone) to class probabilities (B, C) and, for generative
networks, (mu, log_var) (B, d) each. The feature statistics written
to `detector.json` are the float32 values inside the graph, and so is its
temperature (`calibration`: method "temperature" where the graph divides the logits by T). The
bundle is written into a temporary sibling of `out`, opened there under ONNX Runtime, and only
then swapped in whole (`svae_lab.core.outputs.replace_folder`): a bundle that is written also loads,
and after any failure the bundle that was at `out` is intact, both files. `out` must be new, an
empty folder or a bundle (`BUNDLE`).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import onnx
import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.outputs import FolderKind, replace_folder
from svae_lab.core.robot import RobotConfig
from svae_lab.deploy.bundle import file_sha256, write_spec
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.deploy.detector import open_session
from svae_lab.deploy.spec import (
    METADATA_KEY,
    ONNX_FILE,
    SPEC_FILE,
    DetectorSpec,
    InputPolicy,
    Source,
)
from svae_lab.export.folding import fold_scan_scale, fold_wheel_speeds, transpose_gemm_weights
from svae_lab.export.graph import DetectorGraph
from svae_lab.export.preprocessing import Preprocessing

OPSET = 17
BUNDLE = FolderKind("a detector bundle", SPEC_FILE, frozenset({ONNX_FILE, SPEC_FILE}))
"""What a bundle folder holds; `detector.json`, written last, marks a complete one."""


def export_onnx(graph: DetectorGraph, path: Path, n_beams: int, outputs: list[str]) -> None:
    """Trace `graph` (eval mode) to ONNX with a dynamic batch dimension."""
    graph = graph.eval()
    inputs = graph.input_names
    example = (torch.full((2, n_beams), 1.0), torch.zeros(2, 2))[: len(inputs)]
    with warnings.catch_warnings():
        # The TorchScript exporter: the graph is static (no data-dependent control flow), and it
        # needs no onnxscript; torch 2.13 warns that it is the legacy path.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            graph,
            example,
            str(path),
            dynamo=False,
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={name: {0: "batch"} for name in [*inputs, *outputs]},
            opset_version=OPSET,
        )


def write_bundle(
    graph: DetectorGraph,
    out: str | Path,
    *,
    method: str,
    robot: RobotConfig,
    source: Source,
    decision: DecisionSettings | None = None,
    inputs: InputPolicy | None = None,
) -> DetectorSpec:
    """Export `graph` and its description into the folder `out`; returns the written spec."""
    pre = graph.preprocessing
    stats = FeatureStats(pre.mean.tolist(), pre.std.tolist())
    expected = Preprocessing.for_robot(robot, stats, pre.sector_features)
    mine = (pre.n_beams, pre.clip_m, pre.sector_beams, pre.wheel_speeds)
    if mine != (expected.n_beams, expected.clip_m, expected.sector_beams, expected.wheel_speeds):
        raise ValueError(f"the graph's preprocessing is not that of robot '{robot.name}'")
    spec = DetectorSpec.for_robot(
        robot,
        method=method,
        generative=graph.generative,
        latent_dim=graph.latent_dim,
        sector_features=pre.sector_features,
        feature_stats=stats,
        temperature=graph.temperature,
        opset=OPSET,
        source=source,
    )
    spec.decision, spec.inputs = decision or DecisionSettings(), inputs or InputPolicy()
    with replace_folder(Path(out), BUNDLE) as folder:
        path = folder / ONNX_FILE
        export_onnx(graph, path, robot.n_beams, graph.output_names)
        model = onnx.load(str(path))
        fold_scan_scale(model)  # one operator fewer per scan where x_h feeds only the first layer
        fold_wheel_speeds(model)  # and one Concat fewer where x_l feeds one layer's Concat
        transpose_gemm_weights(model)  # the layout of ONNX Runtime's fast one-scan kernel
        entry = model.metadata_props.add()
        entry.key, entry.value = METADATA_KEY, json.dumps(spec.graph_fields(), sort_keys=True)
        model.producer_name = "svae_lab"
        onnx.checker.check_model(model)
        onnx.save(model, str(path))
        spec.model.sha256 = file_sha256(path)
        write_spec(spec, folder)  # last: it marks the bundle complete
        open_session(folder)  # refuses what it would refuse on the robot, before `out` changes
    return spec
