"""Export-time folding of the scan's division by clip_m into the layers that read x_h.

    folded = fold_scan_scale(model)      # an exported onnx.ModelProto, changed in place

The graph computes x_h = clamp(ranges, 0, clip_m) / clip_m and, in the SVAE, the VAE+MLP and the
uni-modal SVAE, passes x_h only to the first layer of the encoder: a Gemm (or MatMul) with a
constant weight. There x_h · Wᵀ = clamp(ranges) · (W / clip_m)ᵀ, so the division, one operator
over the H ranges of every scan, can move into the weight once, at export. The same layer in real
arithmetic, rounded differently (float32 weights divided once instead of the ranges every scan).
Where x_h goes anywhere else (the MLP concatenates it with x_l, the PCA subtracts its mean), the
graph is left as it is.

    fold_wheel_speeds(model)             # the same model, one Concat fewer where it applies

With sector means, x_l = [v_left, v_right, clamped ranges] @ M + b is one Gemm over a Concat of
the wheel speeds and the clamped ranges (`deploy.preprocessing`), and x_l itself is read only by a
Concat that feeds one layer (the classifier of the SVAE and the VAE+MLP, the MLP's first layer,
the PCA+MLR's regression). The layer's x_l columns W_l see x_l · W_l = (r · M_r + b) · W_l +
speeds · (M_s · W_l): the Gemm reads the ranges alone (M_r, the rows of M after the two speeds')
and the speeds join the layer's Concat, with M_s · W_l (computed in float64) as two more weight
rows. The first Concat goes, one operator fewer per scan, and every output is the same in real
arithmetic: μ and log σ² bit for bit (they do not read x_l), the probabilities to float32
rounding. The authors' flags (x_l standardised by Sub and Div) and the uni-modal SVAE (x_l
rescaled before its layer) do not match and are left as they are.

    transpose_gemm_weights(model)        # every Gemm's constant weight stored (N, K), transB=1

For one scan (M = 1) the Detector's session takes ONNX Runtime's unpacked M = 1 kernels
(`deploy.detector.open_session`), which are fast for a weight stored (N, K), a dot product per
output, and slow for one stored (K, N) with few columns (x_l's (H, L) Gemm: L = 6). The layout
changes nothing else: the same values, the same products; a session that prepacks the weights
packs either layout into the same panels and gives the same bits.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import onnx
from onnx import numpy_helper, shape_inference


def fold_scan_scale(model: onnx.ModelProto, scan_input: str = "ranges") -> bool:
    """Move `Div(Clip(scan_input), c)` into the constant weights of the Gemm / MatMul nodes that
    read it, where those are its only readers; returns whether the graph changed."""
    graph = model.graph
    producers = {output: node for node in graph.node for output in node.output}
    readers = _readers(graph)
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


def _readers(graph: onnx.GraphProto) -> dict[str, list[tuple[onnx.NodeProto, int]]]:
    """Each tensor name → the (node, input position) pairs that read it."""
    readers: dict[str, list[tuple[onnx.NodeProto, int]]] = defaultdict(list)
    for node in graph.node:
        for position, name in enumerate(node.input):
            readers[name].append((node, position))
    return readers


def _constant(name: str, producers: dict, initializers: dict) -> np.ndarray | None:
    if name in initializers:
        return numpy_helper.to_array(initializers[name])
    node = producers.get(name)
    if node is not None and node.op_type == "Constant":
        return numpy_helper.to_array(node.attribute[0].t)
    return None


def _foldable(node: onnx.NodeProto, position: int, readers: dict, initializers: dict) -> bool:
    """x_h is the first factor of a product whose second is a weight no other node reads."""
    return position == 0 and _product_by_own_weight(node, readers, initializers)


def _product_by_own_weight(node: onnx.NodeProto, readers: dict, initializers: dict) -> bool:
    """A Gemm (no transA) or MatMul whose second factor is a weight no other node reads."""
    if node.op_type not in ("Gemm", "MatMul") or len(node.input) < 2:
        return False
    if any(a.name == "transA" and a.i for a in node.attribute):
        return False
    weight = node.input[1]
    return weight in initializers and len(readers[weight]) == 1


def fold_wheel_speeds(model: onnx.ModelProto, speeds_input: str = "wheel_speeds") -> bool:
    """Feed `speeds_input` to the layer that reads x_l instead of to x_l's Gemm (see the module
    docstring); returns whether the graph changed."""
    graph = model.graph
    readers = _readers(graph)
    initializers = {tensor.name: tensor for tensor in graph.initializer}
    outputs = {output.name for output in graph.output}
    joins = [node for node, position in readers[speeds_input]
             if _is_concat(node) and position == 0 and len(node.input) == 2]  # fmt: skip
    if len(joins) != 1:
        return False
    join = joins[0]
    low_dim, position = _only_reader(join.output[0], readers, outputs)
    if position != 0 or not _plain_product(low_dim, initializers, readers, transposed=False):
        return False
    concat, x_l_at = _only_reader(low_dim.output[0], readers, outputs)
    if concat is None or not _is_concat(concat):
        return False
    layer, position = _only_reader(concat.output[0], readers, outputs)
    transposed = layer is not None and any(a.name == "transB" and a.i for a in layer.attribute)
    if position != 0 or not _plain_product(layer, initializers, readers, transposed):
        return False
    widths = _widths(model, [*join.input, *concat.input])
    matrix = numpy_helper.to_array(initializers[low_dim.input[1]]).astype(np.float64)  # (2+H, L)
    if widths is None or matrix.shape[0] != widths[0] + widths[1]:
        return False
    n_speeds, concat_widths = widths[0], widths[2:]
    start = sum(concat_widths[:x_l_at])
    stop = start + concat_widths[x_l_at]
    weight = numpy_helper.to_array(initializers[layer.input[1]]).astype(np.float64)
    if transposed:  # (N, K): the speeds' columns go last
        weight = np.concatenate([weight, weight[:, start:stop] @ matrix[:n_speeds].T], axis=1)
    else:  # (K, N): their rows go last
        weight = np.concatenate([weight, matrix[:n_speeds] @ weight[start:stop]])
    for name, value in [(low_dim.input[1], matrix[n_speeds:]), (layer.input[1], weight)]:
        initializers[name].CopyFrom(numpy_helper.from_array(value.astype(np.float32), name))
    low_dim.input[0] = join.input[1]
    concat.input.append(speeds_input)
    graph.node.remove(join)
    return True


def transpose_gemm_weights(model: onnx.ModelProto) -> bool:
    """Store the weight of every plain Gemm with transB=0 (`_plain_product`: a 2-D weight no
    other node reads) as its transpose, with transB=1; returns whether the graph changed."""
    graph = model.graph
    readers = _readers(graph)
    initializers = {tensor.name: tensor for tensor in graph.initializer}
    changed = False
    for node in graph.node:
        if node.op_type != "Gemm" or not _plain_product(node, initializers, readers, False):
            continue
        weight = initializers[node.input[1]]
        value = numpy_helper.to_array(weight)
        weight.CopyFrom(numpy_helper.from_array(np.ascontiguousarray(value.T), weight.name))
        trans_b = next((a for a in node.attribute if a.name == "transB"), None)
        if trans_b is None:
            node.attribute.append(onnx.helper.make_attribute("transB", 1))
        else:
            trans_b.i = 1
        changed = True
    return changed


def _is_concat(node: onnx.NodeProto) -> bool:
    axis = next((a.i for a in node.attribute if a.name == "axis"), None)
    return node.op_type == "Concat" and axis in (1, -1)


def _only_reader(name: str, readers: dict, outputs: set[str]) -> tuple[onnx.NodeProto | None, int]:
    """The node reading `name` and the input it reads it as, where it is the only reader and
    `name` is no graph output; (None, -1) otherwise."""
    found = readers.get(name, [])
    if name in outputs or len(found) != 1:
        return None, -1
    return found[0]


def _plain_product(
    node: onnx.NodeProto | None, initializers: dict, readers: dict, transposed: bool
) -> bool:
    """A Gemm (alpha 1, transB as given) or a MatMul (`transposed` False) by a 2-D weight that
    no other node reads."""
    if node is None or not _product_by_own_weight(node, readers, initializers):
        return False
    attributes = {a.name: a for a in node.attribute}
    if node.op_type == "Gemm":
        if "alpha" in attributes and attributes["alpha"].f != 1.0:
            return False
        if bool("transB" in attributes and attributes["transB"].i) != transposed:
            return False
    elif transposed:
        return False
    return len(initializers[node.input[1]].dims) == 2


def _widths(model: onnx.ModelProto, names: list[str]) -> list[int] | None:
    """The static axis-1 sizes of the tensors `names` (shape inference), None if one is unknown."""
    inferred = shape_inference.infer_shapes(model).graph
    infos = {v.name: v for v in [*inferred.value_info, *inferred.input, *inferred.output]}
    widths = []
    for name in names:
        dims = infos[name].type.tensor_type.shape.dim if name in infos else []
        if len(dims) != 2 or not dims[1].HasField("dim_value"):
            return None
        widths.append(dims[1].dim_value)
    return widths
