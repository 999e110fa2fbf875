"""Per-channel affine maps y = s * x + t (along axis 1) and folding them into convolutions.

Shared by fold_batchnorm and fold_affine. Notation: x has C channels on axis 1,
s and t have shape (C,).

Into the producing op (y = s * P(x) + t, P linear with output channel m):

- Conv W[m, c, k...], b[m]:      W'[m] = s[m] W[m],          b' = s b + t
- ConvTranspose W[c, j, k...] (output channel m = group(c) * M/g + j): W'[c, j] = s[m] W[c, j]
- Gemm Y = alpha A B + beta C:   columns of B scaled by s,   C' = s beta C + t, beta' = 1
- Affine(x, a, b):               a' = s a,                    b' = s b + t

Into the consuming op (Q(s * x + t), Q with input channel c):

- Conv:  W'[m, c] = W[m, c] s[c],   b'[m] = b[m] + sum_{c,k} W[m, c, k] t[c]
- Gemm (A = x, transA = 0):  rows of B scaled by s,  C' = beta C + alpha t B

The consumer rule is exact only when the conv reads no padding: ONNX pads the
*input* with zeros, and a zero of x is s * 0 + t = t of the original input,
not 0. So it is used only when every pad is 0, or when t == 0 everywhere
(then the padded zero maps to zero). Correcting the border would need a
per-pixel bias, which a conv cannot express; those maps stay as ``Affine``.
"""
from __future__ import annotations

import numpy as np

from ..ir import Graph, Op
from ._rewrite import add_const, replace_chain, single_consumer

FLOAT = ("float32", "float64")
ARITH = ("Mul", "Add", "Sub", "Div")


def as_channels(value: np.ndarray, x_shape: tuple[int, ...]) -> np.ndarray | None:
    """``value`` as a (C,) vector when it broadcasts against x only along axis 1, else None."""
    if len(x_shape) < 2 or value.ndim > len(x_shape):
        return None
    full = (1,) * (len(x_shape) - value.ndim) + tuple(value.shape)
    c = x_shape[1]
    if any(d != 1 for i, d in enumerate(full) if i != 1) or full[1] not in (1, c):
        return None
    return np.broadcast_to(value.reshape(-1).astype(np.float64), (c,)).copy()


def channel_map(graph: Graph, op: Op) -> tuple[str, np.ndarray, np.ndarray] | None:
    """(x, s, t) when ``op`` computes s * x + t per channel with constant s, t; else None."""
    if op.attrs.get("clamp") is not None:
        return None  # a fused activation makes the op non-linear
    if op.kind == "Affine":
        c = graph.tensor(op.inputs[0]).shape[1]
        s, t = (graph.const(n) for n in op.inputs[1:3])
        if s is None or t is None:
            return None
        return op.inputs[0], np.broadcast_to(s.astype(np.float64).reshape(-1), (c,)).copy(), \
            np.broadcast_to(t.astype(np.float64).reshape(-1), (c,)).copy()
    if op.kind not in ARITH or len(op.inputs) != 2:
        return None
    a, b = op.inputs
    const_first = graph.const(a) is not None
    x, k = (b, graph.const(a)) if const_first else (a, graph.const(b))
    if k is None or graph.const(x) is not None:
        return None
    xt, yt = graph.tensor(x), graph.tensor(op.outputs[0])
    if xt.dtype not in FLOAT or yt.shape != xt.shape:
        return None
    k = as_channels(k, xt.shape)
    if k is None:
        return None
    ones, zeros = np.ones_like(k), np.zeros_like(k)
    if op.kind == "Mul":
        return x, k, zeros
    if op.kind == "Add":
        return x, ones, k
    if op.kind == "Sub":
        return (x, -ones, k) if const_first else (x, ones, -k)
    if const_first or np.any(k == 0):
        return None  # c / x is not affine; x / 0 stays as written
    return x, 1.0 / k, zeros


def _set_inputs(graph: Graph, op: Op, weight: np.ndarray, bias: np.ndarray, bias_slot: int) -> tuple[Graph, Op]:
    """``op`` reading new constants for its weight (input 1) and bias (input ``bias_slot``)."""
    wdtype = graph.tensor(op.inputs[1]).dtype
    graph, w = add_const(graph, f"{op.name}.weight_folded", weight.astype(wdtype))
    graph, b = add_const(graph, f"{op.name}.bias_folded", bias.astype(wdtype))
    inputs = list(op.inputs) + [""] * (bias_slot + 1 - len(op.inputs))
    inputs[1], inputs[bias_slot] = w, b
    return graph, op.replace(inputs=tuple(inputs))


def _bias(graph: Graph, op: Op, slot: int, n: int) -> np.ndarray:
    value = graph.const(op.inputs[slot]) if len(op.inputs) > slot and op.inputs[slot] else None
    return np.zeros(n) if value is None else value.astype(np.float64)


def _constant_params(graph: Graph, op: Op) -> bool:
    return all(graph.const(n) is not None for n in op.inputs[1:] if n)


def _fold_producer(graph: Graph, prod: Op, chain: list[Op], s: np.ndarray, t: np.ndarray) -> Graph | None:
    w = graph.const(prod.inputs[1]).astype(np.float64)
    if prod.kind == "Conv" and w.shape[0] == s.size:
        w2 = w * s.reshape((-1,) + (1,) * (w.ndim - 1))
        b2 = _bias(graph, prod, 2, s.size) * s + t
        graph, new = _set_inputs(graph, prod, w2, b2, 2)
    elif prod.kind == "ConvTranspose":
        g = int(prod.attrs.get("group", 1))
        per_out = w.shape[1]
        if g * per_out != s.size:
            return None
        s_w = np.repeat(s.reshape(g, per_out), w.shape[0] // g, axis=0)
        w2 = w * s_w.reshape(s_w.shape + (1,) * (w.ndim - 2))
        b2 = _bias(graph, prod, 2, s.size) * s + t
        graph, new = _set_inputs(graph, prod, w2, b2, 2)
    elif prod.kind == "Affine" and w.size == s.size:
        b = graph.const(prod.inputs[2]).astype(np.float64).reshape(-1)
        dtype = graph.tensor(prod.inputs[1]).dtype
        graph, sname = add_const(graph, f"{prod.name}.scale_folded", (w.reshape(-1) * s).astype(dtype))
        graph, tname = add_const(graph, f"{prod.name}.bias_folded", (b * s + t).astype(dtype))
        new = prod.replace(inputs=(prod.inputs[0], sname, tname))
    elif prod.kind == "Gemm" and w.ndim == 2:
        w2 = w * (s[:, None] if prod.attrs.get("transB", 0) else s[None, :])
        b2 = float(prod.attrs.get("beta", 1.0)) * _bias(graph, prod, 2, s.size) * s + t
        graph, new = _set_inputs(graph, prod, w2, b2, 2)
        new = new.replace(attrs={**new.attrs, "beta": 1.0})
    else:
        return None
    return replace_chain(graph, [prod] + chain, [new.replace(outputs=(chain[-1].outputs[0],))])


def _unpadded(op: Op) -> bool:
    auto_pad = op.attrs.get("auto_pad", "NOTSET")
    auto_pad = auto_pad.decode() if isinstance(auto_pad, bytes) else auto_pad
    return auto_pad in ("NOTSET", "VALID") and not any(int(p) for p in op.attrs.get("pads", ()))


def _fold_consumer(graph: Graph, op: Op, x: str, s: np.ndarray, t: np.ndarray) -> tuple[Graph, Op] | None:
    if (op.kind not in ("Conv", "Gemm") or len(op.inputs) < 2 or not _constant_params(graph, op)
            or op.inputs.count(op.inputs[0]) != 1 or op.attrs.get("clamp") is not None):
        return None
    w = graph.const(op.inputs[1]).astype(np.float64)
    exact_border = _unpadded(op) or not np.any(t)
    if op.kind == "Conv" and exact_border:
        g = int(op.attrs.get("group", 1))
        m, per_in = w.shape[0], w.shape[1]
        if g * per_in != s.size:
            return None
        s_w = np.repeat(s.reshape(g, per_in), m // g, axis=0)
        t_w = np.repeat(t.reshape(g, per_in), m // g, axis=0)
        spatial = (1,) * (w.ndim - 2)
        w2 = w * s_w.reshape(s_w.shape + spatial)
        b2 = _bias(graph, op, 2, m) + (w * t_w.reshape(t_w.shape + spatial)).reshape(m, -1).sum(axis=1)
        graph, new = _set_inputs(graph, op, w2, b2, 2)
    elif op.kind == "Gemm" and not op.attrs.get("transA", 0):
        alpha, beta = float(op.attrs.get("alpha", 1.0)), float(op.attrs.get("beta", 1.0))
        b_kn = w.T if op.attrs.get("transB", 0) else w
        w2 = w * (s[None, :] if op.attrs.get("transB", 0) else s[:, None])
        c_old = _bias(graph, op, 2, b_kn.shape[1])
        b2 = beta * c_old + alpha * (t @ b_kn)
        graph, new = _set_inputs(graph, op, w2, b2, 2)
        new = new.replace(attrs={**new.attrs, "beta": 1.0})
    else:
        return None
    inputs = (x,) + new.inputs[1:]
    return graph, new.replace(inputs=inputs)


def fold_into_consumers(graph: Graph, chain: list[Op], x: str, s: np.ndarray, t: np.ndarray) -> Graph | None:
    """Fold the map into every op reading its output (all must take it exactly); None if not."""
    out = chain[-1].outputs[0]
    readers = graph.consumers(out)
    if out in graph.outputs or not readers or any(r.inputs[0] != out for r in readers):
        return None
    folded: dict[str, Op] = {}
    for reader in readers:
        result = _fold_consumer(graph, reader, x, s, t)
        if result is None:
            return None
        graph, folded[reader.name] = result
    gone = {op.name for op in chain}
    ops = [folded.get(op.name, op) for op in graph.ops if op.name not in gone]
    tensors = {k: v for k, v in graph.tensors.items() if k != out}
    return graph.replace(ops=ops, tensors=tensors)


def make_affine(graph: Graph, chain: list[Op], x: str, s: np.ndarray, t: np.ndarray) -> Graph:
    """Replace ``chain`` by one ``Affine(x, scale, bias)`` op writing the chain's last output."""
    dtype = graph.tensor(x).dtype
    name = chain[-1].name
    graph, sname = add_const(graph, f"{name}.scale", s.astype(dtype))
    graph, tname = add_const(graph, f"{name}.bias", t.astype(dtype))
    op = Op("Affine", name, (x, sname, tname), (chain[-1].outputs[0],), {"axis": 1})
    return replace_chain(graph, chain, [op])


def fold_map(graph: Graph, chain: list[Op], x: str, s: np.ndarray, t: np.ndarray) -> Graph:
    """Fold into the producer, else into the consumers, else keep one Affine op."""
    for attempt in (fold_into_producer_of, fold_into_consumers):
        result = attempt(graph, chain, x, s, t)
        if result is not None:
            return result
    return make_affine(graph, chain, x, s, t)


def fold_into_producer_of(graph: Graph, chain: list[Op], x: str, s: np.ndarray, t: np.ndarray) -> Graph | None:
    """Fold the map into the op producing ``x`` when the chain is its only reader; None if not."""
    prod = graph.producer(x)
    reader = single_consumer(graph, x)
    if (prod is None or reader is None or reader.name != chain[0].name or len(prod.outputs) != 1
            or len(prod.inputs) < 2 or prod.attrs.get("clamp") is not None
            or not _constant_params(graph, prod)):
        return None
    return _fold_producer(graph, prod, chain, s, t)
