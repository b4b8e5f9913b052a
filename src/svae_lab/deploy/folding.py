"""Export-time folding of the scan's division by clip_m into the layers that read x_h.

    folded = fold_scan_scale(model)      # an exported onnx.ModelProto, changed in place

The graph computes x_h = clamp(ranges, 0, clip_m) / clip_m and, in the SVAE, the VAE+MLP and the
uni-modal SVAE, passes x_h only to the first layer of the encoder: a Gemm (or MatMul) with a
constant weight. There x_h · Wᵀ = clamp(ranges) · (W / clip_m)ᵀ, so the division, one operator
over the H ranges of every scan, can move into the weight once, at export. The same layer in real
arithmetic, rounded differently (float32 weights divided once instead of the ranges every scan).
Where x_h goes anywhere else (the MLP concatenates it with x_l, the PCA subtracts its mean), the
graph is left as it is.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import onnx
from onnx import numpy_helper


def fold_scan_scale(model: onnx.ModelProto, scan_input: str = "ranges") -> bool:
    """Move `Div(Clip(scan_input), c)` into the constant weights of the Gemm / MatMul nodes that
    read it, where those are its only readers; returns whether the graph changed."""
    graph = model.graph
    producers = {output: node for node in graph.node for output in node.output}
    readers: dict[str, list[tuple[onnx.NodeProto, int]]] = defaultdict(list)
    for node in graph.node:
        for position, name in enumerate(node.input):
            readers[name].append((node, position))
    initializers = {tensor.name: tensor for tensor in graph.initializer}
    clips = [node for node, _ in readers[scan_input] if node.op_type == "Clip"]
    divisions = [node for clip in clips for node, position in readers[clip.output[0]]
                 if node.op_type == "Div" and position == 0]  # fmt: skip
    if len(divisions) != 1:
        return False
    division = divisions[0]
    divisor = _constant(division.input[1], producers, initializers)
    if divisor is None or divisor.size != 1:
        return False
    layers = readers[division.output[0]]
    if not layers or not all(_foldable(node, position, readers, initializers)
                             for node, position in layers):  # fmt: skip
        return False
    for node, _ in layers:
        weight = initializers[node.input[1]]
        folded = numpy_helper.to_array(weight).astype(np.float64) / float(divisor.item())
        weight.CopyFrom(numpy_helper.from_array(folded.astype(np.float32), weight.name))
        node.input[0] = division.input[0]
    graph.node.remove(division)
    constant = producers.get(division.input[1])
    if (
        constant is not None
        and constant.op_type == "Constant"
        and len(readers[constant.output[0]]) == 1
    ):
        graph.node.remove(constant)
    return True


def _constant(name: str, producers: dict, initializers: dict) -> np.ndarray | None:
    if name in initializers:
        return numpy_helper.to_array(initializers[name])
    node = producers.get(name)
    if node is not None and node.op_type == "Constant":
        return numpy_helper.to_array(node.attribute[0].t)
    return None


def _foldable(node: onnx.NodeProto, position: int, readers: dict, initializers: dict) -> bool:
    """x_h is the first factor of a product whose second is a weight no other node reads."""
    if node.op_type not in ("Gemm", "MatMul") or position != 0 or len(node.input) < 2:
        return False
    if any(a.name == "transA" and a.i for a in node.attribute):
        return False
    weight = node.input[1]
    return weight in initializers and len(readers[weight]) == 1
