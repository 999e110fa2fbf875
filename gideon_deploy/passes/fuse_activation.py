"""fuse_activation: Relu / Clip (Relu6, HardTanh) and HardSigmoid into the op producing their input.

Each activation here is a clamp, and clamps compose by intersecting intervals:

    Relu(x)           = clamp(x, 0, inf)
    Clip(x, lo, hi)   = clamp(x, lo, hi)       (constant bounds; Relu6 = (0, 6), HardTanh = (-1, 1))
    clamp(clamp(x, a, b), c, d) = clamp(x, max(a, c), min(b, d))   when the intervals meet

HardSigmoid (the paper's piecewise-linear activation) is a clamp after an affine map,

    HardSigmoid(x) = clamp(alpha x + beta, 0, 1)

so after a Conv / ConvTranspose / Gemm / Affine P it folds (alpha, beta) into P's
weights and bias (``_affine``: W' = alpha W, b' = alpha b + beta) and fuses the
clamp (0, 1) with act="HardSigmoid". After other ops (a residual Add) it stays.

``P(...) -> act`` becomes ``P(...){clamp=(lo, hi), act=NAME}`` when P is one of
FUSABLE and the activation is the only reader of P's output (which is no graph
output). The fused op writes the activation's output name (the last op of the
chain keeps its name) and keeps P's op name.
"""
from __future__ import annotations

import math

import numpy as np

from ..ir import Graph, Op
from ._affine import fold_into_producer_of
from ._rewrite import replace_chain, rewrite, single_consumer

FUSABLE = ("Conv", "ConvTranspose", "Gemm", "MatMul", "Add", "Sub", "Mul", "Affine")
LINEAR = ("Conv", "ConvTranspose", "Gemm", "Affine")  # HardSigmoid's affine part folds into these
NAMED = {(0.0, 6.0): "Relu6", (-1.0, 1.0): "HardTanh", (0.0, math.inf): "Relu"}


def fuse_activation(graph: Graph) -> Graph:
    return rewrite(graph, _fuse_one)


def clamp_of(graph: Graph, op: Op) -> tuple[float, float] | None:
    """The interval an activation op clamps to, or None when it is not a constant clamp."""
    if op.kind == "Relu":
        return 0.0, math.inf
    if op.kind != "Clip":
        return None
    bounds = []
    for slot, attr, default in ((1, "min", -math.inf), (2, "max", math.inf)):
        name = op.inputs[slot] if len(op.inputs) > slot else ""
        if name:
            value = graph.const(name)
            if value is None or value.size != 1:
                return None
            bounds.append(float(value.reshape(-1)[0]))
        else:
            bounds.append(float(op.attrs.get(attr, default)))
    return bounds[0], bounds[1]


def _fuse_hardsigmoid(graph: Graph, act: Op) -> Graph | None:
    """Fold HardSigmoid's alpha x + beta into a linear producer, then clamp its output to [0, 1]."""
    prod = graph.producer(act.inputs[0])
    if prod is None or prod.kind not in LINEAR or graph.tensor(act.inputs[0]).dtype not in ("float32", "float64"):
        return None
    c = graph.tensor(act.inputs[0]).shape[1]
    s = np.full(c, float(act.attrs.get("alpha", 0.2)))
    t = np.full(c, float(act.attrs.get("beta", 0.5)))
    folded = fold_into_producer_of(graph, [act], act.inputs[0], s, t)
    if folded is None:
        return None
    out = act.outputs[0]
    ops = [op.replace(attrs={**op.attrs, "clamp": (0.0, 1.0), "act": "HardSigmoid"}) if out in op.outputs else op
           for op in folded.ops]
    return folded.replace(ops=ops)


def _fuse_one(graph: Graph, act: Op) -> Graph | None:
    if act.kind == "HardSigmoid" and len(act.inputs) == 1:
        return _fuse_hardsigmoid(graph, act)
    bounds = clamp_of(graph, act)
    if bounds is None or not act.inputs:
        return None
    x = act.inputs[0]
    prod = graph.producer(x)
    reader = single_consumer(graph, x)
    if (prod is None or prod.kind not in FUSABLE or len(prod.outputs) != 1 or reader is None
            or reader.name != act.name or graph.tensor(x).dtype not in ("float32", "float64")):
        return None
    old = prod.attrs.get("clamp")
    lo, hi = bounds if old is None else (max(bounds[0], old[0]), min(bounds[1], old[1]))
    if lo > hi:
        return None  # disjoint clamps give a constant; leave them as written
    name = NAMED.get((lo, hi), "Clip")
    fused = prod.replace(outputs=act.outputs, attrs={**prod.attrs, "clamp": (float(lo), float(hi)), "act": name})
    tensors = {k: v for k, v in graph.tensors.items() if k != x}
    return replace_chain(graph.replace(tensors=tensors), [prod, act], [fused])

