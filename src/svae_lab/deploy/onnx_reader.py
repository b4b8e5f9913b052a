"""An ONNX model's graph read from its protobuf bytes, without the `onnx` package.

    graph = read_graph(Path("bundles/svae/model.onnx").read_bytes())
    graph.nodes[0].op_type, graph.initializers["network.encoder.mu.weight"].shape

The robot's install has ONNX Runtime but not `onnx` (tests/test_deploy_imports.py), and the
one-scan loop (`row_program.py`) needs the graph's operators and weights, which ONNX Runtime does
not hand out. This reads the few messages of onnx.proto3 that a graph is made of, in the
protobuf wire format, and nothing else: nodes, initializers, the graph's inputs and outputs.
Tensors of float32 and int64 are read; any other type, external data or a sparse initializer
raises `UnsupportedGraph`, and so does a malformed file, so the caller can run ONNX Runtime
instead.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np


class UnsupportedGraph(ValueError):
    """What the one-scan loop cannot run; the message says which part of the graph."""


@dataclass
class Node:
    op_type: str
    domain: str
    inputs: list[str]
    outputs: list[str]
    attributes: dict[str, object] = field(default_factory=dict)


@dataclass
class Graph:
    nodes: list[Node]
    initializers: dict[str, np.ndarray]
    inputs: list[str]  # the graph's inputs that are not initializers
    outputs: list[str]


# Field numbers of onnx.proto3 (ModelProto.graph, GraphProto.*, NodeProto.*, ...).
MODEL_GRAPH = 7
GRAPH_NODE, GRAPH_INITIALIZER, GRAPH_INPUT, GRAPH_OUTPUT, GRAPH_SPARSE = 1, 5, 11, 12, 15
NODE_INPUT, NODE_OUTPUT, NODE_OP_TYPE, NODE_ATTRIBUTE, NODE_DOMAIN = 1, 2, 4, 5, 7
ATTR_NAME, ATTR_F, ATTR_I, ATTR_S, ATTR_T, ATTR_FLOATS, ATTR_INTS = 1, 2, 3, 4, 5, 7, 8
TENSOR_DIMS, TENSOR_TYPE, TENSOR_FLOATS, TENSOR_INT64S, TENSOR_NAME = 1, 2, 4, 7, 8
TENSOR_RAW, TENSOR_EXTERNAL, TENSOR_LOCATION = 9, 13, 14
VALUE_INFO_NAME = 1
TENSOR_DTYPES = {1: np.dtype("<f4"), 7: np.dtype("<i8")}  # TensorProto.FLOAT, INT64
VARINT, FIXED64, LENGTH, FIXED32 = 0, 1, 2, 5


def _varint(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= len(data) or shift > 63:
            raise UnsupportedGraph("truncated or malformed protobuf varint")
        byte = data[pos]
        value |= (byte & 0x7F) << shift
        pos += 1
        if byte < 0x80:
            return value, pos
        shift += 7


def _fields(data: memoryview):
    """(field number, wire type, value) of one message: ints, or memoryviews of `data` (no copy)
    for length-delimited and fixed-size fields."""
    pos = 0
    while pos < len(data):
        key, pos = _varint(data, pos)
        number, wire = key >> 3, key & 7
        if wire == VARINT:
            value, pos = _varint(data, pos)
            yield number, wire, value
            continue
        if wire == LENGTH:
            size, pos = _varint(data, pos)
        elif wire in (FIXED64, FIXED32):
            size = 8 if wire == FIXED64 else 4
        else:
            raise UnsupportedGraph(f"field {number}: protobuf wire type {wire} is not read")
        if pos + size > len(data):
            raise UnsupportedGraph(f"field {number}: truncated protobuf message")
        yield number, wire, data[pos : pos + size]
        pos += size


def _int64(value: int) -> int:
    return value - (1 << 64) if value >= 1 << 63 else value


def _ints(wire: int, value) -> list[int]:
    """A repeated int64 field's entries: one varint, or a packed run of them."""
    if wire == VARINT:
        return [_int64(value)]
    out, pos = [], 0
    while pos < len(value):
        item, pos = _varint(value, pos)
        out.append(_int64(item))
    return out


def _tensor(data: memoryview) -> tuple[str, np.ndarray]:
    dims, dtype_code, name, raw, floats, int64s = [], None, "", None, [], []
    for number, wire, value in _fields(data):
        if number == TENSOR_DIMS:
            dims += _ints(wire, value)
        elif number == TENSOR_TYPE:
            dtype_code = value
        elif number == TENSOR_NAME:
            name = str(value, "utf-8")
        elif number == TENSOR_RAW:
            raw = value
        elif number == TENSOR_FLOATS:
            floats.append(np.frombuffer(value, "<f4") if wire == LENGTH else
                          np.frombuffer(value, "<f4", 1))  # fmt: skip
        elif number == TENSOR_INT64S:
            int64s += _ints(wire, value)
        elif number in (TENSOR_EXTERNAL, TENSOR_LOCATION) and value:
            raise UnsupportedGraph(f"tensor '{name}': data stored outside the model file")
    if dtype_code not in TENSOR_DTYPES:
        raise UnsupportedGraph(f"tensor '{name}': element type {dtype_code} (only float32, int64)")
    dtype = TENSOR_DTYPES[dtype_code]
    if raw is not None:
        array = np.frombuffer(raw, dtype)
    elif dtype.kind == "f":
        array = np.concatenate(floats) if floats else np.zeros(0, dtype)
    else:
        array = np.asarray(int64s, dtype)
    if array.size != int(np.prod(dims, dtype=np.int64)):
        raise UnsupportedGraph(f"tensor '{name}': {array.size} values for dims {dims}")
    if not dtype.isnative:
        array = array.astype(dtype.newbyteorder("="))
    return name, array.reshape(dims)  # read-only, and a view of the model's bytes where it can


def _attribute(data: memoryview) -> tuple[str, object]:
    name, value = "", None
    for number, wire, item in _fields(data):
        if number == ATTR_NAME:
            name = str(item, "utf-8")
        elif number == ATTR_F:
            value = struct.unpack("<f", item)[0]
        elif number == ATTR_I:
            value = _int64(item)
        elif number == ATTR_S:
            value = bytes(item)
        elif number == ATTR_T:
            value = _tensor(item)[1]
        elif number == ATTR_FLOATS:
            value = [*(value or []), *np.frombuffer(item, "<f4").tolist()]
        elif number == ATTR_INTS:
            value = [*(value or []), *_ints(wire, item)]
    return name, value


def _node(data: memoryview) -> Node:
    node = Node(op_type="", domain="", inputs=[], outputs=[])
    for number, _, value in _fields(data):
        if number == NODE_INPUT:
            node.inputs.append(str(value, "utf-8"))
        elif number == NODE_OUTPUT:
            node.outputs.append(str(value, "utf-8"))
        elif number == NODE_OP_TYPE:
            node.op_type = str(value, "utf-8")
        elif number == NODE_DOMAIN:
            node.domain = str(value, "utf-8")
        elif number == NODE_ATTRIBUTE:
            name, attribute = _attribute(value)
            node.attributes[name] = attribute
    return node


def _value_name(data: memoryview) -> str:
    return next((str(v, "utf-8") for n, _, v in _fields(data) if n == VALUE_INFO_NAME), "")


def read_graph(model: bytes) -> Graph:
    """The graph of a serialised ONNX ModelProto (raises UnsupportedGraph, see the module).

    The initializers are read-only views of `model` where their bytes allow it: reading a
    graph holds no second copy of its weights."""
    graph_bytes = [value for number, wire, value in _fields(memoryview(model))
                   if number == MODEL_GRAPH and wire == LENGTH]  # fmt: skip
    if not graph_bytes:
        raise UnsupportedGraph("the model holds no graph")
    graph = Graph(nodes=[], initializers={}, inputs=[], outputs=[])
    for number, _, value in _fields(graph_bytes[-1]):
        if number == GRAPH_NODE:
            graph.nodes.append(_node(value))
        elif number == GRAPH_INITIALIZER:
            name, array = _tensor(value)
            graph.initializers[name] = array
        elif number == GRAPH_INPUT:
            graph.inputs.append(_value_name(value))
        elif number == GRAPH_OUTPUT:
            graph.outputs.append(_value_name(value))
        elif number == GRAPH_SPARSE:
            raise UnsupportedGraph("the graph has a sparse initializer")
    graph.inputs = [name for name in graph.inputs if name not in graph.initializers]
    return graph
