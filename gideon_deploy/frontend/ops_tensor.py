"""Handlers for data-movement and shape ops.

Constant inputs that must be constant become attributes and the op keeps only
its data input:

- Reshape: shape (the resolved output shape: no 0 or -1 left), allowzero.
- Flatten: axis (non-negative). Transpose: perm.
- Squeeze / Unsqueeze: axes (sorted, non-negative, always explicit).
- Slice: starts, ends, axes, steps (one entry per sliced axis, clamped to the
  dims as ONNX specifies; an end of -1 with a negative step means "past the front").
- Pad: mode, pads (2 x rank, ONNX order), value (float).
- Expand: shape (the output shape). Tile: repeats. Concat: axis (non-negative).
- Split: axis (non-negative), split (the size of every output along axis).
- Gather: axis (non-negative); the indices stay a constant input.
- Cast: to (an IR dtype name such as "float32").
- Identity and Dropout (inference) both become Identity.

Shape, Size, ConstantOfShape and Range produce constants at import (all shapes are static).
"""
from __future__ import annotations

import math

import numpy as np
from onnx import helper

from .context import NodeCtx, Unsupported, broadcast_shapes, dtype_name
from .evaluate import MAX_GROWN_ELEMENTS


def reshape(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    if ctx.opset < 5 or "shape" in ctx.attrs:
        target = [int(v) for v in ctx.attr("shape")]
    else:
        target = [int(v) for v in ctx.require_const(1, "the target shape").reshape(-1)]
    allowzero = int(ctx.attr("allowzero", 0))
    out = [x[i] if (d == 0 and not allowzero) else d for i, d in enumerate(target)]
    if out.count(-1) > 1:
        raise Unsupported(f"shape {target} has more than one -1")
    if -1 in out:
        known = math.prod(d for d in out if d != -1)
        if known == 0 or math.prod(x) % known:
            raise Unsupported(f"cannot reshape {x} to {target}")
        out[out.index(-1)] = math.prod(x) // known
    if math.prod(out) != math.prod(x):
        raise Unsupported(f"cannot reshape {x} ({math.prod(x)} elements) to {target}")
    ctx.emit("Reshape", ctx.inputs[:1], dict(shape=tuple(out), allowzero=allowzero), [tuple(out)])


def flatten(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    axis = int(ctx.attr("axis", 1))
    axis = axis + len(x) if axis < 0 else axis
    if not 0 <= axis <= len(x):
        raise Unsupported(f"axis {axis} out of range for {x}")
    out = (math.prod(x[:axis]), math.prod(x[axis:]))
    ctx.emit("Flatten", ctx.inputs, dict(axis=axis), [out])


def transpose(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    perm = ctx.ints("perm", list(range(len(x)))[::-1])
    if sorted(perm) != list(range(len(x))):
        raise Unsupported(f"perm {perm} is not a permutation of {len(x)} axes")
    ctx.emit("Transpose", ctx.inputs, dict(perm=tuple(perm)), [tuple(x[p] for p in perm)])


def _axes_input(ctx: NodeCtx, what: str) -> list[int] | None:
    if ctx.opset >= 13:
        return [int(a) for a in ctx.require_const(1, what).reshape(-1)] if ctx.has(1) else None
    return ctx.ints("axes")


def squeeze(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    axes = _axes_input(ctx, "axes")
    axes = [i for i, d in enumerate(x) if d == 1] if axes is None else sorted({ctx.axis(a, len(x)) for a in axes})
    if any(x[a] != 1 for a in axes):
        raise Unsupported(f"cannot squeeze axes {axes} of {x}")
    out = tuple(d for i, d in enumerate(x) if i not in axes)
    ctx.emit("Squeeze", ctx.inputs[:1], dict(axes=tuple(axes)), [out])


def unsqueeze(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    axes = _axes_input(ctx, "axes")
    if not axes:
        raise Unsupported("Unsqueeze needs axes")
    rank = len(x) + len(axes)
    axes = sorted({ctx.axis(a, rank) for a in axes})
    out, it = [], iter(x)
    for i in range(rank):
        out.append(1 if i in axes else next(it))
    ctx.emit("Unsqueeze", ctx.inputs[:1], dict(axes=tuple(axes)), [tuple(out)])


def slice_(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    if ctx.opset < 10:
        starts, ends = ctx.ints("starts"), ctx.ints("ends")
        axes, steps = ctx.ints("axes"), None
    else:
        starts = [int(v) for v in ctx.require_const(1, "starts").reshape(-1)]
        ends = [int(v) for v in ctx.require_const(2, "ends").reshape(-1)]
        axes = [int(v) for v in ctx.require_const(3, "axes").reshape(-1)] if ctx.has(3) else None
        steps = [int(v) for v in ctx.require_const(4, "steps").reshape(-1)] if ctx.has(4) else None
    axes = list(range(len(starts))) if axes is None else [ctx.axis(a, len(x)) for a in axes]
    steps = [1] * len(starts) if steps is None else steps
    if not (len(starts) == len(ends) == len(axes) == len(steps)) or len(set(axes)) != len(axes):
        raise Unsupported(f"starts {starts}, ends {ends}, axes {axes}, steps {steps} are inconsistent")
    out = list(x)
    c_starts, c_ends = [], []
    for start, end, axis, step in zip(starts, ends, axes, steps):
        dim = x[axis]
        if step == 0:
            raise Unsupported("a Slice step of 0")
        start, end = _clamp_slice(start, end, step, dim)
        c_starts.append(start)
        c_ends.append(end)
        out[axis] = max(0, -(-(end - start) // step))
    order = sorted(range(len(axes)), key=lambda i: axes[i])
    attrs = dict(starts=tuple(c_starts[i] for i in order), ends=tuple(c_ends[i] for i in order),
                 axes=tuple(axes[i] for i in order), steps=tuple(steps[i] for i in order))
    ctx.emit("Slice", ctx.inputs[:1], attrs, [tuple(out)])


def _clamp_slice(start: int, end: int, step: int, dim: int) -> tuple[int, int]:
    start = start + dim if start < 0 else start
    end = end + dim if end < 0 else end
    if step > 0:
        return min(max(start, 0), dim), min(max(end, 0), dim)
    return min(max(start, 0), dim - 1), min(max(end, -1), dim - 1)


def gather(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    indices = ctx.require_const(1, "the indices")
    axis = ctx.axis(int(ctx.attr("axis", 0)), len(x))
    if indices.size and (indices.min() < -x[axis] or indices.max() >= x[axis]):
        raise Unsupported(f"indices {indices.reshape(-1)[:8].tolist()} out of range for axis {axis} of {x}")
    out = x[:axis] + tuple(indices.shape) + x[axis + 1:]
    ctx.emit("Gather", ctx.inputs, dict(axis=axis), [out], [ctx.dtype(0)])


def pad(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    mode = ctx.attr("mode", "constant")
    if mode not in ("constant", "reflect", "edge"):
        raise Unsupported(f"mode={mode!r} (supported: constant, reflect, edge)")
    if ctx.opset < 11:
        pads, value = ctx.ints("pads"), float(ctx.attr("value", 0.0))
        axes = None
    else:
        pads = [int(v) for v in ctx.require_const(1, "pads").reshape(-1)]
        value = float(ctx.require_const(2, "constant_value").reshape(())) if ctx.has(2) else 0.0
        axes = [int(a) for a in ctx.require_const(3, "axes").reshape(-1)] if ctx.has(3) else None
    rank = len(x)
    if axes is not None:
        full = [0] * (2 * rank)
        for j, a in enumerate(ctx.axis(a, rank) for a in axes):
            full[a], full[rank + a] = pads[j], pads[len(axes) + j]
        pads = full
    if len(pads) != 2 * rank or any(p < 0 for p in pads):
        raise Unsupported(f"pads {pads} (need {2 * rank} non-negative values)")
    out = tuple(d + pads[i] + pads[rank + i] for i, d in enumerate(x))
    ctx.emit("Pad", ctx.inputs[:1], dict(mode=mode, pads=tuple(pads), value=value), [out])


def concat(ctx: NodeCtx) -> None:
    shapes = [ctx.shape(i) for i in range(len(ctx.inputs))]
    rank = len(shapes[0])
    axis = ctx.axis(int(ctx.attr("axis")), rank)
    for s in shapes:
        if len(s) != rank or any(a != b for i, (a, b) in enumerate(zip(s, shapes[0])) if i != axis):
            raise Unsupported(f"input shapes {shapes} do not concatenate along axis {axis}")
    out = list(shapes[0])
    out[axis] = sum(s[axis] for s in shapes)
    ctx.emit("Concat", ctx.inputs, dict(axis=axis), [tuple(out)])


def split(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    axis = ctx.axis(int(ctx.attr("axis", 0)), len(x))
    n = len(ctx.outputs)
    if ctx.opset >= 13:
        sizes = [int(v) for v in ctx.require_const(1, "split").reshape(-1)] if ctx.has(1) else None
    else:
        sizes = ctx.ints("split")
    if sizes is None:
        parts = int(ctx.attr("num_outputs", n))
        chunk = -(-x[axis] // parts)  # opset 18: the last chunk may be smaller
        sizes = [min(chunk, x[axis] - i * chunk) for i in range(parts)]
    if len(sizes) != n or sum(sizes) != x[axis] or any(v <= 0 for v in sizes):
        raise Unsupported(f"split sizes {sizes} do not divide axis {axis} of {x} into {n} outputs")
    shapes = [x[:axis] + (v,) + x[axis + 1:] for v in sizes]
    ctx.emit("Split", ctx.inputs[:1], dict(axis=axis, split=tuple(sizes)), shapes, [ctx.dtype(0)] * n)


def expand(ctx: NodeCtx) -> None:
    target = tuple(int(v) for v in ctx.require_const(1, "the shape").reshape(-1))
    out = broadcast_shapes(ctx.shape(0), target)
    ctx.emit("Expand", ctx.inputs[:1], dict(shape=out), [out])


def tile(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    repeats = [int(v) for v in ctx.require_const(1, "repeats").reshape(-1)]
    if len(repeats) != len(x) or any(r <= 0 for r in repeats):
        raise Unsupported(f"repeats {repeats} do not fit {x}")
    ctx.emit("Tile", ctx.inputs[:1], dict(repeats=tuple(repeats)), [tuple(d * r for d, r in zip(x, repeats))])


def cast(ctx: NodeCtx) -> None:
    to = helper.tensor_dtype_to_np_dtype(int(ctx.attr("to")))
    ctx.emit("Cast", ctx.inputs, dict(to=dtype_name(to)), [ctx.shape(0)], [dtype_name(to)])


def identity(ctx: NodeCtx) -> None:
    if ctx.node.op_type == "Dropout" and len(ctx.outputs) > 1 and ctx.outputs[1]:
        raise Unsupported("the mask output of Dropout is not supported")
    if ctx.node.op_type == "Dropout" and ctx.has(2):
        training = ctx.require_const(2, "training_mode")
        if bool(training.reshape(-1)[0]):
            raise Unsupported("training_mode=True Dropout is not supported")
    ctx.emit("Identity", ctx.inputs[:1], {}, [ctx.shape(0)], [ctx.dtype(0)])


def shape(ctx: NodeCtx) -> None:
    dims = list(ctx.shape(0))
    start, end = int(ctx.attr("start", 0)), ctx.attr("end")
    ctx.emit_const(np.array(dims[start:None if end is None else int(end)], dtype=np.int64))


def size(ctx: NodeCtx) -> None:
    ctx.emit_const(np.array(math.prod(ctx.shape(0)), dtype=np.int64))


def constant_of_shape(ctx: NodeCtx) -> None:
    dims = [int(v) for v in ctx.require_const(0, "the shape").reshape(-1)]
    value = ctx.attr("value")
    value = np.zeros(1, np.float32) if value is None else np.asarray(value).reshape(-1)
    if any(d < 0 for d in dims):
        raise Unsupported(f"ConstantOfShape {dims} has a negative dimension")
    if math.prod(dims) <= MAX_GROWN_ELEMENTS:
        ctx.emit_const(np.full(dims, value[0], dtype=value.dtype))
        return
    scalar = ctx.temp("value")  # a large fill stays an Expand of one value, not a huge constant
    ctx.emit_const(value[:1].reshape(()), output=scalar)
    ctx.emit("Expand", [scalar], dict(shape=tuple(dims)), [tuple(dims)], [dtype_name(value.dtype)])


def range_(ctx: NodeCtx) -> None:
    start, limit, delta = (ctx.require_const(i, "Range operand") for i in range(3))
    if float(delta) == 0:
        raise Unsupported("Range with delta 0")
    n = max(int(math.ceil((float(limit) - float(start)) / float(delta))), 0)
    if n > (1 << 24):
        raise Unsupported(f"Range of {n} elements is too large")
    ctx.emit_const((start + delta * np.arange(n)).astype(start.dtype))


HANDLERS = {
    "Reshape": reshape, "Flatten": flatten, "Transpose": transpose, "Squeeze": squeeze,
    "Unsqueeze": unsqueeze, "Slice": slice_, "Gather": gather, "Pad": pad, "Concat": concat,
    "Split": split, "Expand": expand, "Tile": tile, "Cast": cast, "Identity": identity, "Dropout": identity,
    "Shape": shape, "Size": size, "ConstantOfShape": constant_of_shape, "Range": range_,
}
