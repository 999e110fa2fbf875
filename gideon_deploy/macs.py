"""Multiply-accumulate and elementary-op counts per IR op (inspect and the latency model use them).

Convention (MACs count only multiply-accumulates of weight layers; everything
else is counted as "ops", one per elementary arithmetic operation):

- Conv: N * Cout * prod(out spatial) * (Cin / group) * prod(kernel)
- ConvTranspose: N * Cin * prod(in spatial) * (Cout / group) * prod(kernel)
  (each input pixel scatters one kernel per output channel of its group)
- Gemm: M * N * K;  MatMul: prod(output shape) * K
- anything else: 0 MACs.

Ops (``op_ops``): element-wise ops and activations 1 per output element (a fused
clamp adds none); BatchNormalization and Affine 2 (multiply, add); pools
prod(kernel) per output element; global pools and reductions 1 per input element;
Softmax 3 and L2Norm 2 per element; Resize 1 (nearest) or 2**k (linear over k
resized axes) per output element; pure data movement (Reshape, Transpose, Concat,
Slice, Pad, Q/DQ...) 0. The MAC-bearing layers also report 0 ops.
"""
from __future__ import annotations

import math

from .ir import Graph, Op

_MOVES = {"Reshape", "Flatten", "Transpose", "Squeeze", "Unsqueeze", "Slice", "Gather", "Pad", "Concat",
          "Expand", "Tile", "Split", "Identity", "Cast", "DepthToSpace", "SpaceToDepth", "QuantizeLinear",
          "DequantizeLinear", "Dropout"}


def op_macs(graph: Graph, op: Op) -> int:
    """Multiply-accumulates of one op (0 for ops without weights)."""
    shape = lambda i: graph.tensors[op.inputs[i]].shape  # noqa: E731
    out = graph.tensors[op.outputs[0]].shape if op.outputs else ()
    if op.kind == "Conv":
        w = shape(1)
        return out[0] * w[0] * math.prod(out[2:]) * w[1] * math.prod(w[2:])
    if op.kind == "ConvTranspose":
        x, w = shape(0), shape(1)
        return x[0] * x[1] * math.prod(x[2:]) * w[1] * math.prod(w[2:])
    if op.kind == "Gemm":
        a = shape(0)
        k = a[0] if op.attrs.get("transA", 0) else a[1]
        return math.prod(out) * k
    if op.kind == "MatMul":
        a = shape(0)
        return math.prod(out) * a[-1]
    return 0


def op_ops(graph: Graph, op: Op) -> int:
    """Elementary non-MAC arithmetic operations of one op (see the module docstring)."""
    if op_macs(graph, op) or op.kind in _MOVES or not op.outputs:
        return 0
    out = graph.tensors[op.outputs[0]]
    inp = graph.tensors[op.inputs[0]] if op.inputs else out
    kind = op.kind
    if kind in ("MaxPool", "AveragePool"):
        return out.size * math.prod(op.attrs["kernel_shape"])
    if kind.startswith("Global") or kind.startswith("Reduce"):
        return inp.size
    if kind in ("BatchNormalization", "Affine", "L2Norm"):
        return 2 * out.size
    if kind == "Softmax":
        return 3 * out.size
    if kind == "Resize":
        if op.attrs.get("mode") == "linear":
            resized = sum(1 for a, b in zip(inp.shape, out.shape) if a != b)
            return out.size * 2 ** resized
        return out.size
    return out.size


def graph_macs(graph: Graph) -> int:
    return sum(op_macs(graph, op) for op in graph.ops)


def graph_ops(graph: Graph) -> int:
    return sum(op_ops(graph, op) for op in graph.ops)
