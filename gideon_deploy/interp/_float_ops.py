"""The float reference's elementwise, data-movement and normalisation ops (ONNX semantics)."""
from __future__ import annotations

import numpy as np

from ..errors import UnsupportedModelError
from ..ir import Graph, Op
from ..opattrs import const_operand as _const, pad_spec
from ._kernels import depth_to_space, space_to_depth


def pad(graph: Graph, op: Op, x: np.ndarray) -> np.ndarray:
    rank = x.ndim
    pads, val, _ = pad_spec(graph, op, rank)
    begin, end = pads[:rank], pads[rank:]
    x = x[tuple(slice(max(-b, 0), x.shape[i] - max(-e, 0)) for i, (b, e) in enumerate(zip(begin, end)))]
    widths = [(max(b, 0), max(e, 0)) for b, e in zip(begin, end)]
    mode = str(op.attrs.get("mode", "constant"))
    if mode == "constant":
        return np.pad(x, widths, constant_values=val)
    return np.pad(x, widths, mode="reflect" if mode == "reflect" else "edge")


def slice_(graph: Graph, op: Op, x: np.ndarray) -> np.ndarray:
    starts, ends = _const(graph, op, 1, "starts"), _const(graph, op, 2, "ends")
    axes = _const(graph, op, 3, "axes")
    axes = range(len(starts)) if axes is None else axes
    steps = _const(graph, op, 4, "steps")
    steps = [1] * len(starts) if steps is None else steps
    index = [slice(None)] * x.ndim
    for s, e, a, st in zip(np.asarray(starts).tolist(), np.asarray(ends).tolist(),
                           np.asarray(list(axes)).tolist(), np.asarray(steps).tolist()):
        a = int(a) % x.ndim
        dim = x.shape[a]
        s, e = (s + dim if s < 0 else s), (e + dim if e < 0 else e)
        if st > 0:
            s, e = min(max(s, 0), dim), min(max(e, 0), dim)
        else:
            s, e = min(max(s, 0), dim - 1), min(max(e, -1), dim - 1)
        index[a] = slice(s, e if e >= 0 else None, st)
    return x[tuple(index)]


def softmax(x: np.ndarray, axis: int) -> np.ndarray:
    e = np.exp(x - x.max(axis=axis, keepdims=True))
    return e / e.sum(axis=axis, keepdims=True)


def run_simple(graph: Graph, op: Op, v: list, out_shape) -> list[np.ndarray]:
    k, a = op.kind, op.attrs
    x = v[0]
    if k == "Add":
        return [v[0] + v[1]]
    if k == "Sub":
        return [v[0] - v[1]]
    if k == "Mul":
        return [v[0] * v[1]]
    if k == "Div":
        return [v[0] / v[1]]
    if k == "Affine":
        shape = (1, -1) + (1,) * (x.ndim - 2)
        bias = v[2].reshape(shape) if len(v) > 2 and v[2] is not None else 0.0
        return [x * v[1].reshape(shape) + bias]
    if k == "Concat":
        return [np.concatenate(v, axis=int(a.get("axis", 1)))]
    if k in ("Reshape", "Flatten", "Squeeze", "Unsqueeze", "Identity"):
        return [x.reshape(out_shape)]
    if k == "Expand":
        shape = tuple(int(d) for d in _const(graph, op, 1, "shape"))
        return [np.broadcast_to(x, np.broadcast_shapes(x.shape, shape)).copy()]
    if k == "Tile":
        return [np.tile(x, [int(r) for r in _const(graph, op, 1, "repeats")])]
    if k in ("Max", "Min"):
        return [(np.maximum if k == "Max" else np.minimum)(v[0], v[1])]
    if k == "Transpose":
        return [x.transpose(a.get("perm", range(x.ndim - 1, -1, -1)))]
    if k == "DepthToSpace":
        return [depth_to_space(x, int(a["blocksize"]), str(a.get("mode", "DCR")))]
    if k == "SpaceToDepth":
        return [space_to_depth(x, int(a["blocksize"]))]
    if k == "Pad":
        return [pad(graph, op, x)]
    if k == "Slice":
        return [slice_(graph, op, x)]
    if k == "Gather":
        return [np.take(x, np.asarray(graph.const(op.inputs[1])).astype(np.int64), axis=int(a.get("axis", 0)))]
    if k == "Split":
        axis = int(a.get("axis", 0)) % x.ndim
        sizes = _const(graph, op, 1, "split")
        n = len(op.outputs)
        sizes = [int(v) for v in sizes] if sizes is not None else [x.shape[axis] // n] * n
        bounds = np.cumsum([0] + sizes)
        return [np.take(x, np.arange(bounds[i], bounds[i + 1]), axis=axis) for i in range(len(op.outputs))]
    if k == "GlobalAveragePool":
        return [x.mean(axis=tuple(range(2, x.ndim)), keepdims=True)]
    if k == "GlobalMaxPool":
        return [x.max(axis=tuple(range(2, x.ndim)), keepdims=True)]
    if k == "Clip":
        lo = v[1] if len(v) > 1 and v[1] is not None else a.get("min", -np.inf)
        hi = v[2] if len(v) > 2 and v[2] is not None else a.get("max", np.inf)
        lo, hi = (-np.inf if lo is None else lo), (np.inf if hi is None else hi)
        return [np.clip(x, lo, hi)]
    if k == "PRelu":
        slope = v[1]
        if slope.ndim == 1 and x.ndim > 2 and slope.size == x.shape[1] and slope.size > 1:
            slope = slope.reshape((1, -1) + (1,) * (x.ndim - 2))
        return [np.where(x >= 0, x, slope * x)]
    if k.startswith("Reduce") and k[6:] in ("Mean", "Sum", "Max", "Min"):
        axes_c = _const(graph, op, 1, "axes")
        axes = tuple(int(i) % x.ndim for i in (axes_c if axes_c is not None else range(x.ndim)))
        f = {"Mean": np.mean, "Sum": np.sum, "Max": np.max, "Min": np.min}[k[6:]]
        return [f(x, axis=axes, keepdims=bool(a.get("keepdims", 1)))]
    if k == "Pow":
        return [np.power(x, v[1])]
    if k == "Softmax":
        return [softmax(x, int(a.get("axis", -1)))]
    if k == "L2Norm":
        axis = int(a.get("axis", 1))
        norm = np.sqrt((x * x).sum(axis=axis, keepdims=True))
        return [x / np.maximum(norm, float(a.get("eps", 1e-12)))]
    raise UnsupportedModelError(f"op {op.name!r}: the float reference has no {k}")
