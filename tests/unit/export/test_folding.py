"""Export-time folds (deploy/folding.py): the scan's division by clip_m into the first layer, the
wheel speeds into the layer that reads x_l."""

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import load_robot
from svae_lab.export.bundle_writer import export_onnx
from svae_lab.export.folding import fold_scan_scale, fold_wheel_speeds, transpose_gemm_weights
from svae_lab.export.graph import DetectorGraph
from svae_lab.export.preprocessing import Preprocessing
from svae_lab.models.mlp.torch_model import MLPNetwork
from svae_lab.models.pca_mlr.torch_model import PCAMLRNetwork
from svae_lab.models.svae.torch_model import SVAENetwork
from svae_lab.models.svae_uni.torch_model import SVAEUniNetwork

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


def pca_mlr() -> PCAMLRNetwork:
    network = PCAMLRNetwork(ROBOT.n_beams, ROBOT.n_low_dim, ROBOT.n_classes, n_components=5)
    for buffer in network.buffers():  # fitted, not trained: zeros until then
        buffer.copy_(torch.randn_like(buffer) * 0.1)
    return network


SPEED_FOLDS = {  # network, x_l reading, whether the wheel speeds move
    "svae": (NETWORKS["svae"][0], "mean", True),
    "mlp": (NETWORKS["mlp"][0], "mean", True),
    "pca_mlr": (pca_mlr, "mean", True),
    "svae_uni": (NETWORKS["svae_uni"][0], "mean", False),  # x_l rescaled before its layer
    "svae, authors' flags": (NETWORKS["svae"][0], "authors_flags", False),  # Sub and Div
}


def exported_with_scale_folded(build, sector_features: str, tmp_path) -> tuple:
    """The seeded network behind the robot's preprocessing, and its exported graph after
    `fold_scan_scale`."""
    torch.manual_seed(0)
    stats = FeatureStats(mean=[0.2] * ROBOT.n_low_dim, std=[0.5] * ROBOT.n_low_dim)
    pre = Preprocessing.for_robot(ROBOT, stats, sector_features)
    graph = DetectorGraph(pre, build().eval()).eval()
    export_onnx(graph, tmp_path / "model.onnx", ROBOT.n_beams, graph.output_names)
    model = onnx.load(str(tmp_path / "model.onnx"))
    fold_scan_scale(model)
    return graph, model


def concats_of_the_speeds(model: onnx.ModelProto) -> int:
    return sum(
        node.op_type == "Concat" and "wheel_speeds" in node.input for node in model.graph.node
    )


@pytest.mark.parametrize("name", SPEED_FOLDS)
def test_the_wheel_speeds_move_into_the_layer_that_reads_x_l(name, tmp_path):
    build, sector_features, foldable = SPEED_FOLDS[name]
    graph, model = exported_with_scale_folded(build, sector_features, tmp_path)
    original = onnx.ModelProto()
    original.CopyFrom(model)
    assert fold_wheel_speeds(model) is foldable
    onnx.checker.check_model(model)
    if foldable:  # the Concat of the speeds and the ranges is gone; the layer's Concat has them
        assert len(model.graph.node) == len(original.graph.node) - 1
        assert concats_of_the_speeds(original) == 1 and concats_of_the_speeds(model) == 1
        assert all("Clip" not in name for node in model.graph.node
                   if "wheel_speeds" in node.input for name in node.input)  # fmt: skip
    else:
        assert model == original
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.0, 3.0, (64, ROBOT.n_beams)).astype(np.float32)
    ranges[:, ::7] = np.inf
    speeds = rng.uniform(-0.5, 0.5, (64, 2)).astype(np.float32)
    feeds = {"ranges": ranges, "wheel_speeds": speeds}
    sessions = [ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
                for m in (model, original)]  # fmt: skip
    (folded, *latent), (unfolded, *latent_before) = [s.run(None, feeds) for s in sessions]
    np.testing.assert_allclose(folded, unfolded, atol=1e-6)
    assert (folded.argmax(axis=1) == unfolded.argmax(axis=1)).all()
    for after, before in zip(latent, latent_before, strict=True):  # mu, log σ²: x_l not read
        np.testing.assert_array_equal(after, before)
    with torch.inference_mode():
        expected = graph(torch.from_numpy(ranges), torch.from_numpy(speeds))[0].numpy()
    np.testing.assert_allclose(folded, expected, atol=1e-6)


def gemms_by_constant(model: onnx.ModelProto) -> dict[str, int]:
    """Each Gemm whose weight is an initializer → its transB."""
    constants = {tensor.name for tensor in model.graph.initializer}
    return {
        node.name: next((a.i for a in node.attribute if a.name == "transB"), 0)
        for node in model.graph.node
        if node.op_type == "Gemm" and node.input[1] in constants
    }


@pytest.mark.parametrize("name", SPEED_FOLDS)
def test_every_gemm_weight_is_stored_for_the_one_row_kernel(name, tmp_path):
    """After the folds, every Gemm's weight is stored (N, K): the same values, so a prepacking
    session gives the same bits and the Detector's unpacked one the same to float32 rounding."""
    build, sector_features, _ = SPEED_FOLDS[name]
    _, model = exported_with_scale_folded(build, sector_features, tmp_path)
    fold_wheel_speeds(model)
    original = onnx.ModelProto()
    original.CopyFrom(model)
    untransposed = [gemm for gemm, trans_b in gemms_by_constant(original).items() if not trans_b]
    assert transpose_gemm_weights(model) is bool(untransposed)
    onnx.checker.check_model(model)
    assert gemms_by_constant(model) == dict.fromkeys(gemms_by_constant(original), 1)
    assert transpose_gemm_weights(model) is False  # nothing left to do
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.0, 3.0, (64, ROBOT.n_beams)).astype(np.float32)
    ranges[:, ::7] = np.inf
    speeds = rng.uniform(-0.5, 0.5, (64, 2)).astype(np.float32)
    feeds = {"ranges": ranges, "wheel_speeds": speeds}
    after, before = run(model, ranges, speeds), run(original, ranges, speeds)
    np.testing.assert_array_equal(after, before)
    unpacked = ort.SessionOptions()
    unpacked.add_session_config_entry("session.disable_prepacking", "1")
    session = ort.InferenceSession(
        model.SerializeToString(), unpacked, providers=["CPUExecutionProvider"]
    )
    rows = [{key: value[i : i + 1] for key, value in feeds.items()} for i in range(len(ranges))]
    one_by_one = np.concatenate([session.run(["probs"], row)[0] for row in rows])
    np.testing.assert_allclose(one_by_one, before, atol=1e-6)
    assert (one_by_one.argmax(axis=1) == before.argmax(axis=1)).all()
