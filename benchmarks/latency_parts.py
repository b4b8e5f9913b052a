"""Where one scan's time goes: the step's parts, and the graph cut after each operator.

    python benchmarks/latency_parts.py [--method svae] [--calls 4000] [--rounds 5]

It writes the method's bundle as `benchmarks/latency.py` does (seeded weights, the config's
sizes) and times on one thread, each part `--calls` times per round over `--rounds` rounds
taken in turn, the median of the rounds' medians in µs of wall-clock time:
- `Detector.step` whole, with the graph run by the native one-scan loop (the default) and by
  ONNX Runtime; each of those calls alone (the run `step` makes); the step with the call
  replaced by a no-op (the Python around it); the decision state alone;
- the bundle's graph cut after each of its operators (in the order ONNX Runtime runs them,
  outputs bound once, unused nodes left to ONNX Runtime to drop), so the rise from one cut to
  the next is roughly what that operator adds;
- the graph's largest weight as a numpy (OpenBLAS) matrix-vector product, and a chain of 1 and
  of 25 ReLUs on four numbers: ONNX Runtime's cost per run and per operator.
The parts do not add up to the whole step: alone, each runs on caches the others do not evict.
"""

from __future__ import annotations

import argparse
import functools
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
from latency import cpu_name, seeded_bundle, simulated_scans  # benchmarks/latency.py
from onnx import TensorProto, helper, numpy_helper
from threadpoolctl import threadpool_limits

from svae_lab.deploy import Detector
from svae_lab.deploy.decision import DecisionState
from svae_lab.robot import load_robot

BACKENDS = ("native", "onnxruntime")


def bound_session(model: onnx.ModelProto, inputs: dict[str, np.ndarray]):
    """A callable of no arguments running `model` on `inputs`, outputs bound once, as `Detector`
    runs its graph (one thread, prepacking off)."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.log_severity_level = 3
    options.add_session_config_entry("session.disable_prepacking", "1")
    session = ort.InferenceSession(model.SerializeToString(), options, ["CPUExecutionProvider"])
    binding, keep = session.io_binding(), []
    for name in [arg.name for arg in session.get_inputs()]:
        keep.append(ort.OrtValue.ortvalue_from_numpy(inputs[name]))
        binding.bind_ortvalue_input(name, keep[-1])
    for arg in session.get_outputs():
        binding.bind_output(arg.name)
    run = session._sess.run_with_iobinding  # what deploy.detector.bound_run calls
    options_run = ort.RunOptions()
    inner = binding._iobinding
    return lambda: (keep, run(inner, options_run))


def cut_after(model: onnx.ModelProto, k: int) -> onnx.ModelProto:
    """The graph of the first k nodes, with the k-th node's first output as its only output."""
    nodes = list(model.graph.node)[:k]
    output = helper.make_tensor_value_info(nodes[-1].output[0], TensorProto.FLOAT, None)
    graph = helper.make_graph(nodes, "cut", list(model.graph.input), [output],
                              list(model.graph.initializer))  # fmt: skip
    return helper.make_model(graph, opset_imports=model.opset_import, ir_version=model.ir_version)


def relu_chain(n: int) -> onnx.ModelProto:
    nodes = [helper.make_node("Relu", [f"x{i}"], [f"x{i + 1}"]) for i in range(n)]
    graph = helper.make_graph(
        nodes, "relus", [helper.make_tensor_value_info("x0", TensorProto.FLOAT, [1, 4])],
        [helper.make_tensor_value_info(f"x{n}", TensorProto.FLOAT, [1, 4])],
    )  # fmt: skip
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], ir_version=9)


def median_us(call, calls: int) -> float:
    times = np.empty(calls)
    wall = time.perf_counter_ns
    for i in range(calls):
        start = wall()
        call()
        times[i] = wall() - start
    return float(np.median(times)) / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--method", default="svae")
    parser.add_argument("--calls", type=int, default=4000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    threadpool_limits(1)

    robot = load_robot("terrasentia")
    runs, ranges, speeds = simulated_scans(robot)
    print(f"CPU: {cpu_name()}; onnxruntime {ort.__version__}; "
          f"load average before {os.getloadavg()[0]:.1f}")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="svae_lab-parts-") as tmp:
        bundle, _ = seeded_bundle(args.method, robot.name, runs, Path(tmp) / args.method)
        detectors = {backend: Detector(bundle, backend=backend) for backend in BACKENDS}
        state = DecisionState(detectors["native"].spec.decision, period_s=1 / robot.system_rate_hz)
        step_count = [0]
        model = onnx.load(str(bundle / "model.onnx"))

    def step(detector: Detector) -> None:
        k = step_count[0] = step_count[0] + 1
        j = k % len(ranges)
        detector.step(ranges[j], float(speeds[j, 0]), float(speeds[j, 1]), t=k * 0.025)

    def python_only() -> None:
        detector = detectors["native"]
        bound, detector._run = detector._run, lambda: None
        step(detector)
        detector._run = bound

    def decision() -> None:
        step_count[0] += 1
        state.step(1, step_count[0] * 0.025)

    inputs = {"ranges": ranges[:1].copy(), "wheel_speeds": speeds[:1].astype(np.float32)}
    parts = {f"Detector.step, {backend}": functools.partial(step, detector)
             for backend, detector in detectors.items()}  # fmt: skip
    parts |= {f"the {backend} call": detector._run for backend, detector in detectors.items()}
    parts |= {"Python around it": python_only, "decision state": decision}
    # Constant nodes become initializers when the session loads: no cut ends on one.
    ops = [(k, node) for k, node in enumerate(model.graph.node, 1) if node.op_type != "Constant"]
    for k, node in ops:
        parts[f"graph to {k}: {node.op_type} → {node.output[0]}"] = bound_session(
            cut_after(model, k), inputs
        )
    largest = max(model.graph.initializer, key=lambda init: np.prod(init.dims))
    weight = numpy_helper.to_array(largest)
    vector = np.ones(weight.shape[1], np.float32)
    parts[f"numpy {largest.name} {tuple(weight.shape)} @ x"] = lambda: weight @ vector
    for n in (1, 25):
        parts[f"{n} ReLU(s) on 4 numbers"] = bound_session(
            relu_chain(n), {"x0": np.ones((1, 4), np.float32)}
        )
    for call in parts.values():  # warm-up
        for _ in range(300):
            call()
    medians = {name: [] for name in parts}
    names = list(parts)
    for turn in range(args.rounds):
        for name in names[turn % len(names) :] + names[: turn % len(names)]:
            medians[name].append(median_us(parts[name], args.calls))
    print(f"\n{args.method}: median of {args.rounds} rounds' medians of {args.calls} calls, µs; "
          f"load average after {os.getloadavg()[0]:.1f}\n")  # fmt: skip
    print("| part | µs |")
    print("|---|---|")
    for name, values in medians.items():
        print(f"| {name} | {np.median(values):.2f} |")


if __name__ == "__main__":
    main()
