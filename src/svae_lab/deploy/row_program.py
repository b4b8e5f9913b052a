"""A bundle's graph compiled for one scan at a time: the streaming Detector's fast path.

    program = compile_graph(read_graph(model_bytes), {"ranges": 1080, "wheel_speeds": 2})
    program.inputs["ranges"][:] = scan;  program.run();  program.outputs["probs"]   # (1, C)

For one scan ONNX Runtime spends about a quarter of the SVAE's call on its own cost per run
and per operator, and its M = 1 product reads one weight row at a time (benchmarks/LATENCY.md). The
graphs `svae_lab.export` writes use fourteen operators on (1, n) rows (`row_steps.HANDLERS`;
the booleans of the authors' x_l flags are held as 0.0 / 1.0 until their Cast). This turns
them into steps of the C loop in `_rowkernel.c` (`row_steps.py`), lays their rows out in one
float32 buffer allocated once, and hands the steps to the loop, so that a scan costs the
products and nothing more. The arithmetic is the graph's, summed in another order: outputs
agree with ONNX Runtime's to float32 rounding (about 1e-7), which `Detector` checks on every
bundle it opens. A graph with anything else raises `UnsupportedGraph`, and `Detector` then runs
ONNX Runtime as before.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from svae_lab.deploy.onnx_reader import Graph, UnsupportedGraph
from svae_lab.deploy.row_steps import StepCompiler

try:  # built by `pip install -e .` where a C compiler is (setup.py)
    from svae_lab.deploy import _rowkernel
except ImportError:  # pragma: no cover - depends on the install
    _rowkernel = None

# The C struct `Step` of _rowkernel.c, field for field.
STEP_DTYPE = np.dtype(
    {
        "names": ["op", "n", "k", "relu", "a", "b", "c", "out"],
        "formats": ["<i4"] * 4 + ["<u8"] * 4,  # four int32, then four addresses
    }
)
ALIGN = 16  # floats: every buffer starts on a 64-byte line


def native_available() -> bool:
    """Whether this install built the C loop (else every scan runs through ONNX Runtime)."""
    return _rowkernel is not None and _rowkernel.STEP_SIZE == STEP_DTYPE.itemsize


@dataclass
class RowProgram:
    """The compiled graph: fill `inputs`, call `run()`, read `outputs` ((1, n) float32 each)."""

    inputs: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    run: Callable[[], None]  # keeps the C program, and so the buffers and constants, alive


def compile_graph(graph: Graph, input_widths: dict[str, int]) -> RowProgram:
    """The graph as a `RowProgram` for rows of the given input widths (raises UnsupportedGraph)."""
    if not native_available():
        raise UnsupportedGraph("this install built no one-scan loop (svae_lab.deploy._rowkernel)")
    compiler = StepCompiler(graph, input_widths)
    compiler.compile()
    offsets, size = {}, 0
    for name, width in compiler.widths.items():
        offsets[name] = size
        size += -(-width // ALIGN) * ALIGN
    arena = np.zeros(size, np.float32)
    base = arena.ctypes.data

    def address(ref) -> int:
        if ref is None:
            return 0
        if isinstance(ref, np.ndarray):
            return ref.ctypes.data
        name, start = ref if isinstance(ref, tuple) else (ref, 0)
        return base + 4 * (offsets[name] + start)

    steps = np.zeros(len(compiler.rows), STEP_DTYPE)
    for index, row in enumerate(compiler.rows):
        steps[index] = (row["op"], row["n"], row["k"], row["relu"], address(row["a"]),
                        address(row["b"]), address(row["c"]), address(row["out"]))  # fmt: skip
    program = _rowkernel.Program(steps.tobytes(), (arena, tuple(compiler.keep)))

    def view(name: str) -> np.ndarray:
        return arena[offsets[name] : offsets[name] + compiler.widths[name]][None]  # (1, n)

    return RowProgram(
        inputs={name: view(name) for name in input_widths},
        outputs={name: view(name) for name in graph.outputs},
        run=program.run,
    )
