"""The native one-scan loop (deploy/onnx_reader.py, row_program.py, one_scan.py, _rowkernel.c):
the graph it reads is the onnx package's, its outputs are ONNX Runtime's, and what it cannot run
goes to ONNX Runtime or is refused, never run wrongly."""

import shutil

import numpy as np
import onnx
import pytest
import torch
from onnx import TensorProto, helper, numpy_helper

from svae_lab.builders import build_model
from svae_lab.data.features import FeatureStats
from svae_lab.deploy import Detector, one_scan, row_program
from svae_lab.deploy.graph import DetectorGraph
from svae_lab.deploy.onnx_reader import UnsupportedGraph, read_graph
from svae_lab.deploy.preprocessing import Preprocessing
from svae_lab.deploy.spec import BundleError, Source
from svae_lab.deploy.writer import write_bundle
from svae_lab.models.base import TaskSpec
from svae_lab.paths import CONF_DIR
from svae_lab.robot import load_robot
from svae_lab.train import compose_config

ROBOT = load_robot("orchard_scout")  # 720 beams: small graphs
METHODS = sorted(path.stem for path in (CONF_DIR / "model").glob("*.yaml"))
SMALL = {"svae_uni": ["model.encoder_hidden=[64,32]", "model.decoder_hidden=[32,64]"]}
# Where a C compiler is, `pip install -e .` builds the loop and these tests must run.
needs_native = pytest.mark.skipif(
    shutil.which("cc") is None and not row_program.native_available(),
    reason="no C compiler on this machine, so svae_lab.deploy._rowkernel could not be built",
)


@pytest.fixture(scope="module")
def bundles(tmp_path_factory):
    """Every method's network at its config's sizes (svae_uni smaller), seeded, as export
    writes it."""
    root = tmp_path_factory.mktemp("row_bundles")
    stats = FeatureStats(mean=[0.2] * ROBOT.n_low_dim, std=[0.5] * ROBOT.n_low_dim)
    for method in METHODS:
        cfg = compose_config([f"model={method}", "robot=orchard_scout", *SMALL.get(method, [])])
        torch.manual_seed(0)
        task = TaskSpec.for_robot(ROBOT, n_train=1, n_train_batches=1)
        network = build_model(cfg, task).network.eval()
        graph = DetectorGraph(Preprocessing.for_robot(ROBOT, stats), network).eval()
        source = Source(run_id=None, git_commit="test", dataset_fingerprint=None)
        write_bundle(graph, root / method, method=method, robot=ROBOT, source=source)
    return root


def scans(n, seed=0):
    rng = np.random.default_rng(seed)
    ranges = rng.uniform(0.0, 1.5 * ROBOT.clip_m, (n, ROBOT.n_beams)).astype(np.float32)
    ranges[rng.random(ranges.shape) < 0.05] = np.inf
    return ranges, rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)


@pytest.mark.parametrize("method", METHODS)
def test_the_reader_gives_the_onnx_packages_graph(bundles, method):
    path = bundles / method / "model.onnx"
    model, graph = onnx.load(str(path)), read_graph(path.read_bytes())
    assert graph.inputs == [value.name for value in model.graph.input]
    assert graph.outputs == [value.name for value in model.graph.output]
    assert len(graph.nodes) == len(model.graph.node)
    for mine, theirs in zip(graph.nodes, model.graph.node):
        assert (mine.op_type, mine.domain) == (theirs.op_type, theirs.domain)
        assert (mine.inputs, mine.outputs) == (list(theirs.input), list(theirs.output))
        expected = {a.name: helper.get_attribute_value(a) for a in theirs.attribute}
        assert set(mine.attributes) == set(expected)
        for name, value in expected.items():
            if isinstance(value, onnx.TensorProto):
                np.testing.assert_array_equal(mine.attributes[name], numpy_helper.to_array(value))
            else:
                assert mine.attributes[name] == value
    expected = {tensor.name: numpy_helper.to_array(tensor) for tensor in model.graph.initializer}
    assert set(graph.initializers) == set(expected)
    for name, array in expected.items():
        assert graph.initializers[name].dtype == array.dtype
        np.testing.assert_array_equal(graph.initializers[name], array)


def test_the_reader_refuses_a_damaged_file(bundles):
    model = (bundles / "svae" / "model.onnx").read_bytes()
    with pytest.raises(UnsupportedGraph, match="truncated"):
        read_graph(model[: len(model) // 2])
    with pytest.raises(UnsupportedGraph, match="no graph"):
        read_graph(b"")


@needs_native
@pytest.mark.parametrize("method", METHODS)
def test_native_steps_give_onnxruntimes_outputs(bundles, method):
    native = Detector(bundles / method, backend="native")
    reference = Detector(bundles / method, backend="onnxruntime")
    assert (native.backend, reference.backend) == ("native", "onnxruntime")
    assert Detector(bundles / method).backend == "native"  # auto takes it for every method
    ranges, speeds = scans(40, seed=1)
    batch = native.predict_proba(ranges, speeds)
    for row in range(len(ranges)):
        mine = native.step(ranges[row], *speeds[row], t=0.2 * row)
        theirs = reference.step(ranges[row], *speeds[row], t=0.2 * row)
        np.testing.assert_allclose(mine.probs, theirs.probs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(mine.probs, batch["probs"][row], rtol=1e-5, atol=1e-6)
        assert (mine.raw_class, mine.decision) == (theirs.raw_class, theirs.decision)
        if native.spec.generative:
            np.testing.assert_allclose(mine.mu, theirs.mu, rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(mine.log_var, theirs.log_var, rtol=1e-5, atol=1e-6)


def tiny_model(nodes, initializers, width=4, outputs=("y",), integers=None):
    """A one-row graph over input x of `width` floats; `integers` are int64 initializers."""
    tensors = [numpy_helper.from_array(np.asarray(value, np.float32), name)
               for name, value in initializers.items()]  # fmt: skip
    tensors += [numpy_helper.from_array(np.asarray(value, np.int64), name)
                for name, value in (integers or {}).items()]  # fmt: skip
    graph = helper.make_graph(
        nodes, "tiny", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [None, width])],
        [helper.make_tensor_value_info(name, TensorProto.FLOAT, None) for name in outputs],
        tensors,
    )  # fmt: skip
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8  # what the pinned onnxruntime reads (onnx writes a newer one)
    return model


def run_both(model, x):
    import onnxruntime as ort

    session = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    expected = session.run(None, {"x": x[None]})
    program = row_program.compile_graph(read_graph(model.SerializeToString()), {"x": x.size})
    program.inputs["x"][0] = x
    program.run()
    return [program.outputs[name][0] for name in program.outputs], [e[0] for e in expected]


@needs_native
def test_every_operator_of_the_subset_against_onnxruntime():
    """Each operator, its broadcasts and negative axes, in one graph; ReLU on a shared product."""
    w = np.arange(12, dtype=np.float32).reshape(3, 4) / 7 - 0.5
    nodes = [
        helper.make_node("Clip", ["x", "low", "high"], ["c"]),
        helper.make_node("Gemm", ["c", "w", "b"], ["g"], transB=1),  # (3, 4) stored (N, K)
        helper.make_node("Gemm", ["c", "wt"], ["g2"]),  # stored (K, N), no bias
        helper.make_node("Relu", ["g"], ["r"]),
        helper.make_node("MatMul", ["c", "wt"], ["m"]),
        helper.make_node("Sub", ["m", "g"], ["s"]),  # two rows
        helper.make_node("Mul", ["two", "s"], ["p"]),  # constant first
        helper.make_node("Div", ["p", "three"], ["d"]),  # a vector
        helper.make_node("Add", ["d", "half"], ["a"]),  # a scalar
        helper.make_node("Concat", ["a", "r", "row", "g2"], ["cat"], axis=-1),
        helper.make_node("Softmax", ["cat"], ["y"], axis=-1),
    ]
    constants = {"low": [0.0], "high": [2.0], "w": w, "b": [0.1, -0.2, 0.3], "wt": w.T,
                 "two": [2.0], "three": [3.0, -1.5, 0.5], "half": 0.5,
                 "row": [[1.0, -1.0]]}  # fmt: skip
    model = tiny_model(nodes, constants, outputs=("y", "g"))
    for x in [np.float32([0.5, 3.0, np.inf, -np.inf]), np.float32([0.1, 0.2, 0.3, 1.9])]:
        mine, theirs = run_both(model, x)
        for got, want in zip(mine, theirs):
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)


@needs_native
def test_the_authors_flags_operators_against_onnxruntime():
    """Slice, ReduceMin, GreaterOrEqual and Cast, as the `authors_flags` x_l reading exports them
    (a flag per sector: every beam of it at 25 cm or more), with negative and clamped slice ends."""
    sectors = [(0, 2), (2, -1), (-3, 99)]  # [start, end) of each, as Slice reads them
    nodes, integers = [], {"axis": [1], "one": [1]}
    for k, (start, end) in enumerate(sectors):
        nodes += [
            helper.make_node("Slice", ["x", f"s{k}", f"e{k}", "axis", "one"], [f"sl{k}"]),
            helper.make_node("ReduceMin", [f"sl{k}"], [f"min{k}"], axes=[1], keepdims=1),
            helper.make_node("GreaterOrEqual", [f"min{k}", "clearance"], [f"ge{k}"]),
            helper.make_node("Cast", [f"ge{k}"], [f"flag{k}"], to=TensorProto.FLOAT),
        ]
        integers |= {f"s{k}": [start], f"e{k}": [end]}
    flags = [f"flag{k}" for k in range(len(sectors))]
    nodes.append(helper.make_node("Concat", [*flags, "x"], ["y"], axis=1))
    model = tiny_model(nodes, {"clearance": 0.25}, integers=integers)
    for x in [np.float32([0.3, 0.25, 0.1, 2.0]), np.float32([np.inf, 0.5, 0.26, -np.inf])]:
        (mine,), (theirs,) = run_both(model, x)
        np.testing.assert_array_equal(mine, theirs)
    assert theirs[:3].tolist() == [1.0, 1.0, 0.0]


@needs_native
@pytest.mark.parametrize(
    "node, constants, message",
    [
        (helper.make_node("Tanh", ["x"], ["y"]), {}, "operator Tanh"),
        (helper.make_node("Gemm", ["x", "w"], ["y"], alpha=2.0, transB=1), {"w": np.ones((2, 4))},
         "only alpha = beta = 1"),
        (helper.make_node("Add", ["x", "column"], ["y"]), {"column": np.ones((4, 1))},
         "shape \\(4, 1\\) against a row of 4"),  # broadcasts to (4, 4), not a row
        (helper.make_node("Concat", ["x", "x"], ["y"], axis=0), {}, "Concat on axis 0"),
        (helper.make_node("Sub", ["one", "x"], ["y"]), {"one": [1.0]}, "not a computed row"),
        (helper.make_node("MatMul", ["x", "w"], ["y"]), {"w": np.ones((3, 2))},
         "input of 4, weight 3"),
        (helper.make_node("Cast", ["x"], ["y"], to=TensorProto.INT64), {}, "element type 7"),
        (helper.make_node("ReduceMin", ["x"], ["y"], axes=[1], keepdims=0), {}, "keepdims"),
        (helper.make_node("Slice", ["x", "two", "one"], ["y"]), {}, "must be an integer"),
        (helper.make_node("Slice", ["x"], ["y"], starts=[0], ends=[2]), {}, "Slice \\['y'\\]"),
    ],
)  # fmt: skip
def test_what_the_loop_cannot_run_is_named(node, constants, message):
    model = tiny_model([node], constants)
    with pytest.raises(UnsupportedGraph, match=message):
        row_program.compile_graph(read_graph(model.SerializeToString()), {"x": 4})


def test_auto_runs_onnxruntime_where_the_loop_cannot(bundles, monkeypatch):
    def cannot(graph, widths):
        raise UnsupportedGraph("operator Tanh")

    monkeypatch.setattr(one_scan, "compile_graph", cannot)
    assert Detector(bundles / "svae").backend == "onnxruntime"
    with pytest.raises(BundleError, match="model.onnx: the native one-scan loop cannot run it: "
                                          "operator Tanh"):  # fmt: skip
        Detector(bundles / "svae", backend="native")
    with pytest.raises(ValueError, match="backend must be one of auto, native, onnxruntime"):
        Detector(bundles / "svae", backend="cuda")


@needs_native
def test_a_loop_that_disagrees_with_onnxruntime_is_refused(bundles, monkeypatch):
    compile_graph = row_program.compile_graph

    def off_by_a_little(graph, widths):
        program = compile_graph(graph, widths)
        run = program.run

        def wrong():
            run()
            program.outputs["probs"][0, 0] += 1e-4

        program.run = wrong
        return program

    monkeypatch.setattr(one_scan, "compile_graph", off_by_a_little)
    with pytest.raises(BundleError, match="native one-scan loop gives 'probs'.*probe scan 0"):
        Detector(bundles / "svae")


@needs_native
def test_the_kernel_refuses_steps_it_cannot_run():
    from svae_lab.deploy import _rowkernel

    with pytest.raises(ValueError, match="not a whole number"):
        _rowkernel.Program(b"\0" * (row_program.STEP_DTYPE.itemsize - 1), ())
    with pytest.raises(ValueError, match="step 0: op 0"):
        _rowkernel.Program(np.zeros(1, row_program.STEP_DTYPE).tobytes(), ())
