"""The scan's division by clip_m folded into the first layer at export (deploy/folding.py)."""

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from svae_lab.data.features import FeatureStats
from svae_lab.deploy.folding import fold_scan_scale
from svae_lab.deploy.graph import DetectorGraph
from svae_lab.deploy.preprocessing import Preprocessing
from svae_lab.deploy.writer import export_onnx
from svae_lab.models.mlp.torch_model import MLPNetwork
from svae_lab.models.svae.torch_model import SVAENetwork
from svae_lab.models.svae_uni.torch_model import SVAEUniNetwork
from svae_lab.robot import load_robot

ROBOT = load_robot("orchard_scout")  # 720 beams: small graphs
SMALL = {"latent_dim": 2, "encoder_hidden": [16], "decoder_hidden": [16], "classifier_hidden": [8]}
NETWORKS = {
    "svae": (lambda: SVAENetwork(ROBOT.n_beams, ROBOT.n_low_dim, ROBOT.n_classes, **SMALL), True),
    "svae_uni": (
        lambda: SVAEUniNetwork(
            ROBOT.n_beams, ROBOT.n_low_dim, ROBOT.n_classes, fold_repeated_input=True, **SMALL
        ),
        True,
    ),
    # x_h is concatenated with x_l before the first layer: nothing to fold into
    "mlp": (lambda: MLPNetwork(ROBOT.n_beams, ROBOT.n_low_dim, ROBOT.n_classes, [16]), False),
}


def run(model: onnx.ModelProto, ranges: np.ndarray, speeds: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    return session.run(["probs"], {"ranges": ranges, "wheel_speeds": speeds})[0]


def divisions_of_the_scan(model: onnx.ModelProto) -> int:
    clip = next(node for node in model.graph.node if node.op_type == "Clip")
    return sum(node.op_type == "Div" and clip.output[0] in node.input for node in model.graph.node)


@pytest.mark.parametrize("name", NETWORKS)
def test_the_division_moves_into_the_first_layer_where_only_it_reads_x_h(name, tmp_path):
    build, foldable = NETWORKS[name]
    torch.manual_seed(0)
    stats = FeatureStats(mean=[0.2] * ROBOT.n_low_dim, std=[0.5] * ROBOT.n_low_dim)
    graph = DetectorGraph(Preprocessing.for_robot(ROBOT, stats), build().eval()).eval()
    export_onnx(graph, tmp_path / "model.onnx", ROBOT.n_beams, graph.output_names)
    model = onnx.load(str(tmp_path / "model.onnx"))
    original = onnx.ModelProto()
    original.CopyFrom(model)
    assert divisions_of_the_scan(model) == 1
    assert fold_scan_scale(model) is foldable
    onnx.checker.check_model(model)
    assert divisions_of_the_scan(model) == (0 if foldable else 1)
    assert len(model.graph.node) < len(original.graph.node) if foldable else model == original
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.0, 3.0, (64, ROBOT.n_beams)).astype(np.float32)
    ranges[:, ::7] = np.inf  # no return: clamped to clip_m before the (folded) layer
    speeds = rng.uniform(-0.5, 0.5, (64, 2)).astype(np.float32)
    folded, unfolded = run(model, ranges, speeds), run(original, ranges, speeds)
    np.testing.assert_allclose(folded, unfolded, atol=1e-6)
    assert (folded.argmax(axis=1) == unfolded.argmax(axis=1)).all()
    with torch.inference_mode():
        expected = graph(torch.from_numpy(ranges), torch.from_numpy(speeds))[0].numpy()
    np.testing.assert_allclose(folded, expected, atol=1e-6)
