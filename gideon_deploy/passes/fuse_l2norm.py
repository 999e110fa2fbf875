"""fuse_l2norm: the L2 normalisation patterns exporters emit -> one ``L2Norm(x){axis, eps}``.

    L2Norm(x)[i] = x[i] / max(||x||_axis, eps)

Recognised (each intermediate read only by the next op of the pattern):

    Div(x, Expand(Clip(ReduceL2(x, [a]), eps), shape))   PyTorch F.normalize (Expand to x's shape)
    Div(x, Clip(ReduceL2(x, [a]), eps))                   the same, broadcasting instead of Expand
    Div(x, Max(ReduceL2(x, [a]), eps))
    Div(x, ReduceL2(x, [a]))                              eps = 0
    with ReduceL2(x) also written Sqrt(ReduceSumSquare(x)) or Sqrt(ReduceSum(x * x)),
    and Sqrt(Clip(sum, e2)) = max(||x||, sqrt(e2)), so eps = sqrt(e2).

The reduction must keep its dimension (keepdims=1) over one axis, and the Clip
has a lower bound only.
"""
from __future__ import annotations

import math

import numpy as np

from ..ir import Graph, Op
from ._rewrite import replace_chain, rewrite, single_consumer


def fuse_l2norm(graph: Graph) -> Graph:
    return rewrite(graph, _fuse_one)


def _only_into(graph: Graph, name: str, reader: Op) -> Op | None:
    """The producer of ``name`` when ``reader`` is its only reader, else None."""
    only = single_consumer(graph, name)
    return graph.producer(name) if only is not None and only.name == reader.name else None


def _lower_bound(graph: Graph, op: Op) -> float | None:
    """The lower bound of Clip(v){min=lo} / Max(v, lo) with no upper bound, else None."""
    if op.kind == "Clip" and len(op.inputs) == 1 and op.attrs.get("max", math.inf) == math.inf:
        return float(op.attrs.get("min", -math.inf))
    if op.kind == "Max" and len(op.inputs) == 2 and graph.const(op.inputs[1]) is not None:
        lo = graph.const(op.inputs[1])
        return float(lo.reshape(-1)[0]) if lo.size == 1 else None
    return None


def _reduce_axis(graph: Graph, op: Op, x: str) -> int | None:
    """The single axis a keepdims reduction of ``x`` runs over, else None."""
    if op.inputs[0] != x or not op.attrs.get("keepdims", 1):
        return None
    axes = op.attrs.get("axes")
    if len(op.inputs) != 1 or axes is None or np.asarray(axes).size != 1:
        return None
    return int(np.asarray(axes).reshape(-1)[0]) % len(graph.tensor(x).shape)


def _norm(graph: Graph, op: Op, x: str) -> tuple[list[Op], int, float] | None:
    """(ops, axis, eps) when ``op`` computes max(||x||_axis, eps) with eps from inside a Sqrt."""
    if op.kind == "ReduceL2":
        axis = _reduce_axis(graph, op, x)
        return None if axis is None else ([op], axis, 0.0)
    if op.kind != "Sqrt":
        return None
    inner = _only_into(graph, op.inputs[0], op)
    eps = 0.0
    chain = [op]
    if inner is not None and _lower_bound(graph, inner) is not None:
        eps = math.sqrt(max(_lower_bound(graph, inner), 0.0))
        chain.append(inner)
        inner = _only_into(graph, inner.inputs[0], inner)
    if inner is None or inner.kind not in ("ReduceSumSquare", "ReduceSum"):
        return None
    chain.append(inner)
    if inner.kind == "ReduceSum":
        square = _only_into(graph, inner.inputs[0], inner)
        if square is None or not _is_square(graph, square, x):
            return None
        chain.append(square)
        axis = _reduce_axis(graph, inner.replace(inputs=(x,) + inner.inputs[1:]), x)
    else:
        axis = _reduce_axis(graph, inner, x)
    return None if axis is None else (chain, axis, eps)


def _is_square(graph: Graph, op: Op, x: str) -> bool:
    if op.kind == "Mul":
        return op.inputs == (x, x)
    exponent = graph.const(op.inputs[1]) if op.kind == "Pow" else None
    return exponent is not None and op.inputs[0] == x and exponent.size == 1 and float(exponent) == 2.0


def _fuse_one(graph: Graph, div: Op) -> Graph | None:
    if div.kind != "Div" or len(div.inputs) != 2:
        return None
    x, d = div.inputs
    chain = [div]
    node = _only_into(graph, d, div)
    if node is not None and node.kind == "Expand" and graph.tensor(node.outputs[0]).shape == graph.tensor(x).shape:
        chain.append(node)
        node = _only_into(graph, node.inputs[0], node)
    eps = 0.0
    if node is not None and _lower_bound(graph, node) is not None:
        eps = max(_lower_bound(graph, node), 0.0)
        chain.append(node)
        node = _only_into(graph, node.inputs[0], node)
    if node is None:
        return None
    found = _norm(graph, node, x)
    if found is None:
        return None
    ops, axis, inner_eps = found
    fused = Op("L2Norm", div.name, (x,), div.outputs, {"axis": axis, "eps": float(max(eps, inner_eps))})
    return replace_chain(graph, chain + ops, [fused])
