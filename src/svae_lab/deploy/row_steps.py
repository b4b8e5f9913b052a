"""A bundle's graph as the steps of the one-scan loop (`_rowkernel.c`), by name.

    compiler = StepCompiler(graph, {"ranges": 1080, "wheel_speeds": 2});  compiler.compile()
    compiler.rows     # [{op, n, k, relu, a, b, c, out}]: a, b, c a row's name or a held constant
    compiler.widths   # {row name: its width}

Every tensor of the graph is a (1, n) float32 row or a constant. Each operator the loop runs
(`HANDLERS`) checks what it reads, the shapes, attributes and broadcasts it can run, and
raises `UnsupportedGraph`, naming what it cannot, for anything else; `row_program.compile_graph`
then lays the rows out in one buffer and hands the steps to the C loop.
"""

from __future__ import annotations

import numpy as np

from svae_lab.deploy.onnx_reader import Graph, Node, UnsupportedGraph

# The C loop's operations (OP_* of _rowkernel.c). A product is a Gemm's or a MatMul's; Concat,
# Slice and Cast are copies of a row.
OPCODES = {"Clip": 1, "Gemm": 2, "Relu": 3, "Add": 4, "Sub": 5, "Mul": 6, "Div": 7, "Copy": 8,
           "Softmax": 9, "ReduceMin": 10, "GreaterOrEqual": 11}  # fmt: skip


class StepCompiler:
    """Walks the graph's nodes in order, giving every row tensor its own slice of one arena."""

    def __init__(self, graph: Graph, input_widths: dict[str, int]) -> None:
        self.graph = graph
        self.constants = dict(graph.initializers)
        self.widths: dict[str, int] = {}
        self.rows: list[dict] = []  # steps, with the tensors they read and write by name
        self.keep: list[np.ndarray] = []  # constants in the layout the steps read
        self.booleans: set[str] = set()  # rows of 0.0 / 1.0 that stand for a comparison's bools
        self.consumers: dict[str, int] = {}
        for node in graph.nodes:
            for name in node.inputs:
                self.consumers[name] = self.consumers.get(name, 0) + 1
        for name in graph.outputs:
            self.consumers[name] = self.consumers.get(name, 0) + 1
        if sorted(graph.inputs) != sorted(input_widths):
            raise UnsupportedGraph(f"graph inputs {graph.inputs}, expected {list(input_widths)}")
        self.widths.update(input_widths)

    def constant(self, node: Node, name: str) -> np.ndarray:
        if name not in self.constants:
            raise UnsupportedGraph(f"{node.op_type}: input '{name}' must be a constant")
        value = self.constants[name]
        if value.dtype != np.float32:
            raise UnsupportedGraph(f"{node.op_type}: constant '{name}' is {value.dtype}")
        return value

    def row_constant(self, node: Node, name: str, n: int) -> np.ndarray:
        """A constant that broadcasts against a (1, n) row: a scalar or n values along it."""
        value = self.constant(node, name)
        along_the_row = value.shape[-1:] in ((), (value.size,))  # not (n, 1): that makes (n, n)
        if value.ndim > 2 or value.size not in (1, n) or not along_the_row:
            raise UnsupportedGraph(f"{node.op_type}: constant '{name}' of shape {value.shape} "
                                   f"against a row of {n}")  # fmt: skip
        return value.reshape(-1)

    def row(self, node: Node, name: str) -> int:
        if name not in self.widths:
            raise UnsupportedGraph(f"{node.op_type}: input '{name}' is not a computed row")
        if name in self.booleans and node.op_type != "Cast":
            raise UnsupportedGraph(f"{node.op_type}: input '{name}' is boolean")
        return self.widths[name]

    def integers(self, node: Node, name: str) -> list[int]:
        value = self.constants.get(name)
        if value is None or value.dtype.kind != "i":
            raise UnsupportedGraph(f"{node.op_type}: input '{name}' must be an integer constant")
        return value.reshape(-1).tolist()

    def hold(self, array: np.ndarray) -> np.ndarray:
        self.keep.append(np.ascontiguousarray(array, np.float32))
        return self.keep[-1]

    def step(self, op: str, n: int, out: str, a, b=None, c=None, k: int = 0, relu: bool = False):
        """One step; a, b, c are a row's name, a held constant, or None."""
        self.rows.append(dict(op=OPCODES[op], n=n, k=k, relu=int(relu), a=a, b=b, c=c, out=out))

    def compile(self) -> None:
        for node in self.graph.nodes:
            if node.domain not in ("", "ai.onnx"):
                raise UnsupportedGraph(f"operator {node.domain}.{node.op_type}")
            if node.op_type not in HANDLERS:
                raise UnsupportedGraph(f"operator {node.op_type}")
            try:
                getattr(self, HANDLERS[node.op_type])(node)
            except (IndexError, KeyError, TypeError, ValueError) as error:
                if isinstance(error, UnsupportedGraph):
                    raise
                # a node of another opset's form (attributes for inputs, inputs missing)
                raise UnsupportedGraph(f"{node.op_type} {node.outputs}: {error!r}") from None
        for name in self.graph.outputs:
            if name not in self.widths or name in self.booleans:
                raise UnsupportedGraph(f"graph output '{name}' is not a computed float row")

    def _constant(self, node: Node) -> None:
        value = node.attributes.get("value")
        if not isinstance(value, np.ndarray) or len(node.attributes) != 1:
            raise UnsupportedGraph("Constant: only a 'value' tensor is read")
        self.constants[node.outputs[0]] = value

    def _clip(self, node: Node) -> None:
        n = self.row(node, node.inputs[0])
        if node.attributes:
            raise UnsupportedGraph("Clip: bounds must be inputs (opset 11 or later)")
        low, high = (
            self.hold(self.row_constant(node, name, 1) if name else np.float32([sign * np.inf]))
            for name, sign in zip([*node.inputs[1:], "", ""][:2], (-1, 1))
        )
        self.widths[node.outputs[0]] = n
        self.step("Clip", n, node.outputs[0], node.inputs[0], low, high)

    def _gemm(self, node: Node) -> None:
        attributes = {"alpha": 1.0, "beta": 1.0, "transA": 0, "transB": 0, **node.attributes}
        if attributes["alpha"] != 1.0 or attributes["beta"] != 1.0 or attributes["transA"]:
            raise UnsupportedGraph(f"Gemm with {node.attributes}: only alpha = beta = 1, no transA")
        weight = self.constant(node, node.inputs[1])
        if weight.ndim != 2:
            raise UnsupportedGraph(f"Gemm: weight of shape {weight.shape}")
        weight = weight if attributes["transB"] else weight.T  # (N, K)
        bias = None
        if len(node.inputs) > 2 and node.inputs[2]:
            bias = self.row_constant(node, node.inputs[2], weight.shape[0])
            bias = np.broadcast_to(bias, weight.shape[0])
        self._product(node, weight, bias)

    def _matmul(self, node: Node) -> None:
        weight = self.constant(node, node.inputs[1])
        if weight.ndim != 2:
            raise UnsupportedGraph(f"MatMul: right operand of shape {weight.shape}")
        self._product(node, weight.T, None)

    def _product(self, node: Node, weight: np.ndarray, bias: np.ndarray | None) -> None:
        n_out, k = weight.shape
        if self.row(node, node.inputs[0]) != k:
            width = self.widths[node.inputs[0]]
            raise UnsupportedGraph(f"{node.op_type}: input of {width}, weight {k}")
        self.widths[node.outputs[0]] = n_out
        bias = None if bias is None else self.hold(bias)
        self.step("Gemm", n_out, node.outputs[0], node.inputs[0], self.hold(weight), bias, k=k)

    def _relu(self, node: Node) -> None:
        source = node.inputs[0]
        n = self.row(node, source)
        self.widths[node.outputs[0]] = n
        last = self.rows[-1] if self.rows else None
        if last and last["out"] == source and last["op"] == OPCODES["Gemm"] and not last["relu"] \
                and self.consumers.get(source) == 1:  # fmt: skip
            # fused: no one else reads the product's row
            last.update(relu=1, out=node.outputs[0])
            del self.widths[source]
            return
        self.step("Relu", n, node.outputs[0], source)

    def _elementwise(self, node: Node) -> None:
        first, second = node.inputs
        if first in self.constants and node.op_type in ("Add", "Mul"):
            first, second = second, first  # commutative: the row first
        n = self.row(node, first)
        if second in self.widths:
            if self.widths[second] != n:
                raise UnsupportedGraph(f"{node.op_type}: rows of {n} and {self.widths[second]}")
            operand, stride = second, 1
        else:
            value = self.row_constant(node, second, n)
            operand, stride = self.hold(value), int(value.size > 1)
        self.widths[node.outputs[0]] = n
        self.step(node.op_type, n, node.outputs[0], first, operand, k=stride)

    def _concat(self, node: Node) -> None:
        if node.attributes.get("axis") not in (1, -1):
            raise UnsupportedGraph(f"Concat on axis {node.attributes.get('axis')}")
        offset, pieces = 0, []
        for name in node.inputs:
            if name in self.widths:
                source, width = name, self.widths[name]
            else:
                value = self.constant(node, name)
                if value.ndim != 2 or value.shape[0] != 1:
                    raise UnsupportedGraph(f"Concat: constant '{name}' of shape {value.shape}")
                source, width = self.hold(value), value.shape[1]
            pieces.append((source, width, offset))
            offset += width
        self.widths[node.outputs[0]] = offset
        for source, width, start in pieces:
            self.step("Copy", width, (node.outputs[0], start), source)

    def _slice(self, node: Node) -> None:
        n = self.row(node, node.inputs[0])
        starts, ends = (self.integers(node, name) for name in node.inputs[1:3])
        axes = self.integers(node, node.inputs[3]) if len(node.inputs) > 3 else [0]
        steps = self.integers(node, node.inputs[4]) if len(node.inputs) > 4 else [1]
        if not (len(starts) == len(ends) == 1 and axes in ([1], [-1]) and steps == [1]):
            raise UnsupportedGraph("Slice: one range along the row, step 1")
        start, end = (min(max(i + n if i < 0 else i, 0), n) for i in (starts[0], ends[0]))
        if end <= start:
            raise UnsupportedGraph(f"Slice: empty range [{starts[0]}, {ends[0]}) of a row of {n}")
        self.widths[node.outputs[0]] = end - start
        self.step("Copy", end - start, node.outputs[0], (node.inputs[0], start))

    def _reducemin(self, node: Node) -> None:
        n = self.row(node, node.inputs[0])
        axes = node.attributes.get("axes")  # opset < 18; an input from opset 18
        if len(node.inputs) > 1:
            axes = self.integers(node, node.inputs[1])
        if axes not in ([1], [-1]) or node.attributes.get("keepdims", 1) != 1:
            raise UnsupportedGraph(f"ReduceMin over axes {axes}: only along the row, keepdims")
        self.widths[node.outputs[0]] = 1
        self.step("ReduceMin", n, node.outputs[0], node.inputs[0])

    def _greaterorequal(self, node: Node) -> None:
        self._elementwise(node)
        self.booleans.add(node.outputs[0])

    def _cast(self, node: Node) -> None:
        if node.attributes.get("to") != 1:  # TensorProto.FLOAT
            raise UnsupportedGraph(f"Cast to element type {node.attributes.get('to')}")
        n = self.row(node, node.inputs[0])  # a float row, or a comparison's 0.0 / 1.0
        self.widths[node.outputs[0]] = n
        self.step("Copy", n, node.outputs[0], node.inputs[0])

    def _softmax(self, node: Node) -> None:
        if node.attributes.get("axis", -1) not in (1, -1):
            raise UnsupportedGraph(f"Softmax on axis {node.attributes['axis']}")
        n = self.row(node, node.inputs[0])
        self.widths[node.outputs[0]] = n
        self.step("Softmax", n, node.outputs[0], node.inputs[0])


HANDLERS = {"Constant": "_constant", "Clip": "_clip", "Gemm": "_gemm", "MatMul": "_matmul",
            "Relu": "_relu", "Add": "_elementwise", "Sub": "_elementwise", "Mul": "_elementwise",
            "Div": "_elementwise", "Concat": "_concat", "Softmax": "_softmax", "Slice": "_slice",
            "ReduceMin": "_reducemin", "GreaterOrEqual": "_greaterorequal",
            "Cast": "_cast"}  # fmt: skip
