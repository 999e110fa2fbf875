"""eliminate_identity: remove ops that return their input unchanged.

One rule per line, each an identity on values:

    Identity(x) -> x                Dropout(x) -> x   (inference; the front end
                                    already writes Dropout as Identity)
    Reshape(x) -> x                 when the output shape is x's shape
    Squeeze/Unsqueeze/Flatten/Expand(x) -> x   when the shape does not change
    Transpose(x, perm) -> x         when perm is 0, 1, ..., n-1
    Cast(x) -> x                    when the output dtype is x's dtype
    Slice(x) -> x                   when the shape does not change and all steps > 0
    Concat(x) -> x                  with a single input
    x * 1, 1 * x, x / 1 -> x        x + 0, 0 + x, x - 0 -> x   (constant of ones/zeros
                                    that does not broadcast x to a larger shape)
    Pad(x, 0) -> x                  when every pad is 0

The removed op's output name survives when it is a graph output (``bypass``).
"""
from __future__ import annotations

import numpy as np

from ..ir import Graph, Op
from ._rewrite import bypass, rewrite

SHAPE_OPS = ("Reshape", "Squeeze", "Unsqueeze", "Flatten", "Expand")


def eliminate_identity(graph: Graph) -> Graph:
    return rewrite(graph, _eliminate_one)


def identity_source(graph: Graph, op: Op) -> str | None:
    """The input that ``op`` passes through unchanged, or None."""
    if len(op.outputs) != 1 or not op.inputs or not op.inputs[0] or op.attrs.get("clamp") is not None:
        return None
    x = op.inputs[0]
    same_shape = graph.tensor(x).shape == graph.tensor(op.outputs[0]).shape
    if op.kind in ("Identity", "Dropout") or (op.kind in SHAPE_OPS and same_shape):
        return x
    if op.kind == "Transpose":
        perm = op.attrs.get("perm")
        return x if perm is None and len(graph.tensor(x).shape) <= 1 or \
            perm is not None and list(perm) == list(range(len(perm))) else None
    if op.kind == "Cast":
        return x if graph.tensor(x).dtype == graph.tensor(op.outputs[0]).dtype else None
    if op.kind == "Concat":
        return x if len(op.inputs) == 1 else None
    if op.kind == "Slice":
        return x if same_shape and all(int(s) > 0 for s in op.attrs.get("steps", (1,))) else None
    if op.kind == "Pad":
        return x if not any(int(p) for p in op.attrs.get("pads", (1,))) else None
    if op.kind in ("Mul", "Add", "Sub", "Div") and len(op.inputs) == 2:
        return _neutral_operand(graph, op)
    return None


def _neutral_operand(graph: Graph, op: Op) -> str | None:
    neutral = 1 if op.kind in ("Mul", "Div") else 0
    commutes = op.kind in ("Mul", "Add")
    for x, k in ((op.inputs[0], op.inputs[1]), (op.inputs[1], op.inputs[0])):
        value = graph.const(k)
        if (value is not None and graph.const(x) is None and np.all(value == neutral)
                and graph.tensor(x).shape == graph.tensor(op.outputs[0]).shape
                and graph.tensor(x).dtype == graph.tensor(op.outputs[0]).dtype):
            return x
        if not commutes:
            return None
    return None


def _eliminate_one(graph: Graph, op: Op) -> Graph | None:
    if op.kind == "Dropout" and len(op.outputs) > 1:
        if any(o and (graph.consumers(o) or o in graph.outputs) for o in op.outputs[1:]):
            return None
        op1 = op.replace(outputs=op.outputs[:1])
        graph = graph.replace(ops=[op1 if o.name == op.name else o for o in graph.ops])
        op = op1
    src = identity_source(graph, op)
    return None if src is None else bypass(graph, op, src)
