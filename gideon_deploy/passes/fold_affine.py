"""fold_affine: chains of per-channel Mul/Add/Sub/Div by constants into one map, then fold it.

Each op of the chain maps x to s x + t per channel c (axis 1; a scalar constant
counts as the same value on every channel), and chains compose:

    Mul k: (s, t) -> (k s, k t)        Add k: (s, t) -> (s, t + k)
    Sub k (x - k): (s, t - k)          Sub k (k - x): (-s, k - t)
    Div k (x / k): (s / k, t / k)      (k / x is not affine and ends the chain)
    Affine(x, a, b): (a s, a t + b)

A chain is a run of such ops where each output has exactly one reader (the next
op) and is no graph output. The composed map (s, t) is folded like a BatchNorm
(see fold_batchnorm and ``_affine``): into the producing conv/Gemm (always
exact), else into the consuming conv(s) when that is exact (no padding, or
t == 0), else the chain becomes one ``Affine`` op named after its last op.
s == 1 and t == 0 removes the chain.

A map that cannot fold and is read only by a MaxPool moves past it when every
s >= 0:  MaxPool(s x + t) = s MaxPool(x) + t, since x -> s x + t is non-decreasing
(and so is its float rounding, so this is bit-exact; MaxPool's padding is -inf,
which both sides ignore). It then costs a quarter of the work behind a 2x2 pool,
and may meet a conv it can fold into.
"""
from __future__ import annotations

import numpy as np

from ..ir import Graph, Op, Tensor, unique_name
from ._affine import channel_map, fold_into_consumers, fold_into_producer_of, make_affine
from ._rewrite import bypass, replace_chain, rewrite, single_consumer


def fold_affine(graph: Graph) -> Graph:
    return rewrite(graph, _fold_chain)


def affine_chain(graph: Graph, head: Op) -> tuple[list[Op], str, np.ndarray, np.ndarray] | None:
    """The chain starting at ``head``: (ops, input, s, t); None when ``head`` starts none."""
    first = channel_map(graph, head)
    if first is None:
        return None
    x, s, t = first
    prev = graph.producer(x)
    if prev is not None and channel_map(graph, prev) is not None and single_consumer(graph, x) is not None:
        return None  # head is in the middle of a chain
    chain = [head]
    while True:
        nxt = single_consumer(graph, chain[-1].outputs[0])
        step = channel_map(graph, nxt) if nxt is not None else None
        if step is None or step[0] != chain[-1].outputs[0] or step[1].size != s.size:
            return chain, x, s, t
        s, t = step[1] * s, step[1] * t + step[2]
        chain.append(nxt)


def _fold_chain(graph: Graph, op: Op) -> Graph | None:
    found = affine_chain(graph, op)
    if found is None:
        return None
    chain, x, s, t = found
    if len(chain) == 1 and np.all(s == 1) and not np.any(t):
        return bypass(graph, op, x)
    for attempt in (fold_into_producer_of, fold_into_consumers):
        result = attempt(graph, chain, x, s, t)
        if result is not None:
            return result
    if len(chain) == 1 and op.kind == "Affine":
        return _sink_past_maxpool(graph, op, s)
    return make_affine(graph, chain, x, s, t)


def _sink_past_maxpool(graph: Graph, affine: Op, s: np.ndarray) -> Graph | None:
    """Affine -> MaxPool becomes MaxPool -> Affine (the Affine keeps writing the pool's output)."""
    pool = single_consumer(graph, affine.outputs[0])
    if pool is None or pool.kind != "MaxPool" or len(pool.outputs) != 1 or np.any(s < 0):
        return None
    out = graph.tensor(pool.outputs[0])
    pooled = Tensor(unique_name(graph.tensors, f"{out.name}.before_affine"), out.shape, out.dtype)
    new_pool = pool.replace(inputs=(affine.inputs[0],), outputs=(pooled.name,))
    new_affine = affine.replace(inputs=(pooled.name,) + affine.inputs[1:], outputs=pool.outputs)
    tensors = {k: v for k, v in graph.tensors.items() if k != affine.outputs[0]}
    return replace_chain(graph.replace(tensors=tensors), [affine, pool], [new_pool, new_affine], [pooled])
