"""fold_constants: an op whose inputs are all constants becomes the constant it computes.

The values come from numpy, through the front end's evaluator of canonical ops
(``frontend.evaluate``: data movement, shape arithmetic, element-wise math; never
Conv/Gemm or QuantizeLinear/DequantizeLinear, which later stages must see).
Shape and Size read the static shape of their input, so they fold even when the
input is computed at run time. Each result must have the shape and dtype the IR
gives the output; an op the evaluator does not know stays as it is. A result
much larger than its inputs (a broadcast fill) stays an op, so weights do not grow.
"""
from __future__ import annotations

import numpy as np

from ..frontend.evaluate import evaluate as evaluate_canonical
from ..ir import Graph, Op, Tensor

MAX_GROWTH = 1 << 16  # a folded result may exceed its inputs by this many elements


def fold_constants(graph: Graph) -> Graph:
    """One sweep suffices: ops are in topological order, so a folded value is seen by its readers."""
    tensors = dict(graph.tensors)
    ops: list[Op] = []
    for op in graph.ops:
        value = _evaluate(graph.replace(tensors=tensors), op)
        if value is None:
            ops.append(op)
            continue
        out = tensors[op.outputs[0]]
        tensors[out.name] = Tensor(out.name, out.shape, out.dtype, data=value)
    return graph.replace(tensors=tensors, ops=ops)


def _evaluate(graph: Graph, op: Op) -> np.ndarray | None:
    """The constant value of the op's single output, or None when it does not fold."""
    if len(op.outputs) != 1 or op.attrs.get("clamp") is not None:
        return None
    out = graph.tensor(op.outputs[0])
    names = [n for n in op.inputs if n]
    if op.kind == "Shape" and names:
        shape = graph.tensor(names[0]).shape
        value = np.array(shape, np.int64)[op.attrs.get("start", 0):op.attrs.get("end", None)]
    elif op.kind == "Size" and names:
        value = np.array(graph.tensor(names[0]).size, np.int64)
    elif not names or any(graph.const(n) is None for n in names):
        return None
    else:
        results = evaluate_canonical(op, [graph.const(n) for n in op.inputs if n])
        if results is None or len(results) != 1:
            return None
        value = results[0]
    value = np.ascontiguousarray(np.asarray(value).astype(out.dtype))
    grown = value.size - sum(graph.tensor(n).size for n in names if graph.const(n) is not None)
    if tuple(value.shape) != tuple(out.shape) or grown > MAX_GROWTH:
        return None
    return value
