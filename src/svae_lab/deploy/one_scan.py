"""What runs a bundle's graph for one scan: the compiled row program, or ONNX Runtime.

    runner = open_runner("auto", graph_path, spec, session)
    runner.inputs["ranges"][0] = scan;  runner.run();  runner.outputs["probs"][0]    # (C,)

Both are buffers filled in place and a call of no arguments, made once per Detector:
- `native` (`row_program.py`): the graph's operators compiled for one row and run by the C
  loop of `_rowkernel.c`; for the SVAE about half of ONNX Runtime's call and 0.6 of its whole
  step (benchmarks/latency_parts.py). It is opened only after it gave ONNX Runtime's outputs, within
  `AGREEMENT`, on `N_PROBES` seeded scans; a bundle where it does not is refused.
- `onnxruntime`: the session's run on I/O buffers bound once.
`auto` takes `native` where this install built it and the graph uses only what it runs (every
bundle `svae_lab.export` writes), else `onnxruntime`.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort

from svae_lab.deploy.onnx_reader import UnsupportedGraph, read_graph
from svae_lab.deploy.row_program import compile_graph
from svae_lab.deploy.spec import BundleError, DetectorSpec

BACKENDS = ("auto", "native", "onnxruntime")
N_PROBES = 8
AGREEMENT = {"rtol": 1e-5, "atol": 1e-6}
"""Native against ONNX Runtime, every output: float32 rounding in another order is about 1e-7."""


@dataclass
class ScanRunner:
    """(1, n) float32 buffers: fill `inputs`, call `run()`, read `outputs`."""

    backend: str
    inputs: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    run: Callable[[], None]
    keep: object = None  # ONNX Runtime's OrtValues, which the bound buffers must outlive


def output_names(spec: DetectorSpec) -> list[str]:
    return ["probs", "mu", "log_var"] if spec.generative else ["probs"]


def open_runner(
    backend: str, path: Path, spec: DetectorSpec, session: ort.InferenceSession
) -> ScanRunner:
    """The runner `backend` names for the bundle's graph at `path`, which `session` loaded
    (see the module docstring)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "onnxruntime":
        return onnxruntime_runner(spec, session)
    # Read again, and hashed again, rather than read once for both: ONNX Runtime parses its own
    # copy, and holding the bytes while it did raised a svae_uni Detector's peak by 20 MiB.
    model = path.read_bytes()
    if hashlib.sha256(model).hexdigest() != spec.model.sha256:  # what open_session checked
        raise BundleError(f"{path}: changed while the bundle was being opened")
    try:
        graph = read_graph(model)
        program = compile_graph(graph, {"ranges": spec.robot.n_beams, "wheel_speeds": 2})
    except UnsupportedGraph as why:
        if backend == "native":
            raise BundleError(f"{path}: the native one-scan loop cannot run it: {why}") from None
        return onnxruntime_runner(spec, session)
    runner = ScanRunner("native", program.inputs, program.outputs, program.run)
    _check_against(runner, path, spec, session)
    return runner


def onnxruntime_runner(spec: DetectorSpec, session: ort.InferenceSession) -> ScanRunner:
    """The session's run on buffers bound once (ONNX Runtime I/O binding): no allocation per
    call, a few µs less than `session.run` (benchmarks/LATENCY.md)."""
    inputs = {"ranges": np.zeros((1, spec.robot.n_beams), np.float32),
              "wheel_speeds": np.zeros((1, 2), np.float32)}  # fmt: skip
    outputs = {name: np.zeros((1, spec.model.outputs[name][1]), np.float32)
               for name in output_names(spec)}  # fmt: skip
    binding = session.io_binding()
    bound = []  # the OrtValues share the arrays' memory and must outlive the binding
    for name, array in inputs.items():
        bound.append(ort.OrtValue.ortvalue_from_numpy(array))
        binding.bind_ortvalue_input(name, bound[-1])
    for name, array in outputs.items():
        bound.append(ort.OrtValue.ortvalue_from_numpy(array))
        binding.bind_ortvalue_output(name, bound[-1])
    return ScanRunner("onnxruntime", inputs, outputs, bound_run(session, binding), bound)


def bound_run(session: ort.InferenceSession, binding: ort.IOBinding) -> Callable[[], None]:
    """`session.run_with_iobinding(binding)` as a callable of no arguments, a few µs cheaper.

    onnxruntime's Python `run_with_iobinding` checks in Python what a CPU session never needs
    (WebGPU graph capture) and passes run_options=None to its pybind11 method, whose argument
    conversion then looks up an attribute of NoneType: an AttributeError raised, its message
    formatted and cleared on every call. The pybind11 method with one `RunOptions` made here runs
    the same graph on the same buffers (a default RunOptions is what None stands for). Where an
    onnxruntime keeps no such method, the public call.
    """
    inner, inner_binding = getattr(session, "_sess", None), getattr(binding, "_iobinding", None)
    if inner is None or inner_binding is None or not hasattr(inner, "run_with_iobinding"):
        return functools.partial(session.run_with_iobinding, binding)
    return functools.partial(inner.run_with_iobinding, inner_binding, ort.RunOptions())


def probe_scans(spec: DetectorSpec) -> tuple[np.ndarray, np.ndarray]:
    """Seeded scans over and past the clip range, with no-returns and too-close readings."""
    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.0, 2.0 * spec.robot.clip_m, (N_PROBES, spec.robot.n_beams))
    ranges[rng.random(ranges.shape) < 0.05] = np.inf
    ranges[rng.random(ranges.shape) < 0.01] = -np.inf
    speeds = rng.uniform(-1.0, 1.0, (N_PROBES, 2))
    return ranges.astype(np.float32), speeds.astype(np.float32)


def _check_against(
    runner: ScanRunner, path: Path, spec: DetectorSpec, session: ort.InferenceSession
) -> None:
    ranges, speeds = probe_scans(spec)
    names = output_names(spec)
    expected = dict(zip(names, session.run(names, {"ranges": ranges, "wheel_speeds": speeds})))
    for row in range(N_PROBES):
        runner.inputs["ranges"][0], runner.inputs["wheel_speeds"][0] = ranges[row], speeds[row]
        runner.run()
        for name in names:
            got, want = runner.outputs[name][0], expected[name][row]
            if not np.allclose(got, want, **AGREEMENT):
                raise BundleError(
                    f"{path}: the native one-scan loop gives '{name}' {got.tolist()} where ONNX "
                    f"Runtime gives {want.tolist()} (probe scan {row}); open the bundle with "
                    "backend='onnxruntime' and report it"
                )
