"""Handlers for the layer ops: convolutions, dense, normalisation, pooling, resampling.

Canonical attributes (every one explicit, ONNX defaults filled in):

- Conv: kernel_shape, strides, dilations, pads (ONNX order: all begins, then all
  ends; for 2-D [top, left, bottom, right]), group. auto_pad is resolved into pads.
- ConvTranspose: as Conv plus output_padding; output_shape and auto_pad resolved into pads.
- MaxPool: kernel_shape, strides, pads, dilations, ceil_mode, storage_order.
- AveragePool: kernel_shape, strides, pads, ceil_mode, count_include_pad.
- Gemm: alpha, beta, transA, transB. MatMul: none. BatchNormalization: epsilon, momentum.
- Resize (Upsample becomes Resize): mode, coordinate_transformation_mode, nearest_mode,
  cubic_coeff_a, exclude_outside, extrapolation_value, scales (one float per dim, the
  ones the computation uses) and sizes (the output shape); the only input is X.
- DepthToSpace: blocksize, mode. SpaceToDepth: blocksize. Softmax: axis (opset-13
  meaning: one axis; older models are rewritten Reshape/Softmax/Reshape).
- ReduceL2/Mean/Sum/Max/Min: axes (sorted, non-negative), keepdims.
- QuantizeLinear/DequantizeLinear: axis (non-negative); scale and zero point stay inputs.
"""
from __future__ import annotations

import math

import numpy as np

from .context import NodeCtx, Unsupported, resolve_pads, window_out, dtype_name


def _spatial_attrs(ctx: NodeCtx, kernel: list[int]) -> tuple[list[int], list[int], list[int]]:
    n = len(kernel)
    strides = ctx.ints("strides", [1] * n)
    dilations = ctx.ints("dilations", [1] * n)
    if len(strides) != n or len(dilations) != n:
        raise Unsupported(f"strides {strides} / dilations {dilations} should have {n} values")
    if any(v <= 0 for v in strides + dilations + kernel):
        raise Unsupported(f"non-positive kernel {kernel}, strides {strides} or dilations {dilations}")
    pads = resolve_pads(ctx, ctx.shape(0)[2:], kernel, strides, dilations)
    return strides, dilations, pads


def _require_nd(ctx: NodeCtx, min_rank: int = 3) -> tuple[int, ...]:
    shape = ctx.shape(0)
    if len(shape) < min_rank:
        raise Unsupported(f"input rank {len(shape)} is too small (need N, C and spatial dims)")
    return shape


def conv(ctx: NodeCtx) -> None:
    x = _require_nd(ctx)
    ctx.require_static(1, "the weight")
    w = ctx.shape(1)
    group = int(ctx.attr("group", 1))
    kernel = ctx.ints("kernel_shape", list(w[2:]))
    if len(w) != len(x) or kernel != list(w[2:]):
        raise Unsupported(f"weight shape {w} does not match input {x} / kernel_shape {kernel}")
    if group <= 0 or x[1] != w[1] * group or w[0] % group:
        raise Unsupported(f"input channels {x[1]}, weight {w} and group {group} are inconsistent")
    if ctx.has(2):
        ctx.require_static(2, "the bias")
        if ctx.shape(2) != (w[0],):
            raise Unsupported(f"bias shape {ctx.shape(2)} should be ({w[0]},)")
    strides, dilations, pads = _spatial_attrs(ctx, kernel)
    n = len(kernel)
    out = [window_out(x[2 + i], kernel[i], strides[i], dilations[i], pads[i] + pads[n + i])
           for i in range(n)]
    attrs = dict(kernel_shape=tuple(kernel), strides=tuple(strides), dilations=tuple(dilations),
                 pads=tuple(pads), group=group)
    ctx.emit("Conv", ctx.inputs, attrs, [(x[0], w[0], *out)])


def conv_transpose(ctx: NodeCtx) -> None:
    x = _require_nd(ctx)
    ctx.require_static(1, "the weight")
    w = ctx.shape(1)
    group = int(ctx.attr("group", 1))
    kernel = ctx.ints("kernel_shape", list(w[2:]))
    if len(w) != len(x) or kernel != list(w[2:]) or x[1] != w[0] or w[0] % group:
        raise Unsupported(f"weight shape {w}, input {x} and group {group} are inconsistent")
    cout = w[1] * group
    if ctx.has(2):
        ctx.require_static(2, "the bias")
    n = len(kernel)
    strides = ctx.ints("strides", [1] * n)
    dilations = ctx.ints("dilations", [1] * n)
    out_pad = ctx.ints("output_padding", [0] * n)
    auto_pad = ctx.attr("auto_pad", "NOTSET")
    out_shape = ctx.ints("output_shape")
    full = [strides[i] * (x[2 + i] - 1) + out_pad[i] + (kernel[i] - 1) * dilations[i] + 1 for i in range(n)]
    if out_shape is not None or auto_pad in ("SAME_UPPER", "SAME_LOWER"):
        target = out_shape[-n:] if out_shape is not None else [x[2 + i] * strides[i] for i in range(n)]
        begins, ends = [], []
        for i in range(n):
            total = full[i] - target[i]
            if out_shape is None:
                total = max(total, 0)  # as onnxruntime: SAME never pads negatively
            if total < 0:
                raise Unsupported(f"output_shape {out_shape} needs negative padding")
            if auto_pad == "SAME_UPPER":
                begins.append(total // 2); ends.append(total - total // 2)
            else:
                begins.append(total - total // 2); ends.append(total // 2)
        pads = begins + ends
    elif auto_pad == "VALID":
        pads = [0] * (2 * n)
    else:
        pads = ctx.ints("pads", [0] * (2 * n))
    out = [full[i] - pads[i] - pads[n + i] for i in range(n)]
    attrs = dict(kernel_shape=tuple(kernel), strides=tuple(strides), dilations=tuple(dilations),
                 pads=tuple(pads), group=group, output_padding=tuple(out_pad))
    ctx.emit("ConvTranspose", ctx.inputs, attrs, [(x[0], cout, *out)])


def _pool(ctx: NodeCtx, kind: str) -> None:
    x = _require_nd(ctx)
    if len(ctx.outputs) > 1 and ctx.outputs[1]:
        raise Unsupported("the Indices output of MaxPool is not supported")
    kernel = ctx.ints("kernel_shape")
    if not kernel or len(kernel) != len(x) - 2:
        raise Unsupported(f"kernel_shape {kernel} does not match input rank {len(x)}")
    strides, dilations, pads = _spatial_attrs(ctx, kernel)
    ceil_mode = int(ctx.attr("ceil_mode", 0))
    n = len(kernel)
    if any(pads[i] >= kernel[i] or pads[n + i] >= kernel[i] for i in range(n)):
        raise Unsupported(f"pads {pads} must be smaller than the kernel {kernel}")
    out = [window_out(x[2 + i], kernel[i], strides[i], dilations[i], pads[i] + pads[n + i], ceil_mode, pads[i])
           for i in range(n)]
    if kind == "AveragePool" and ceil_mode and int(ctx.attr("count_include_pad", 0)):
        floor_out = [window_out(x[2 + i], kernel[i], strides[i], 1, pads[i] + pads[n + i]) for i in range(n)]
        if any(o != f and (o - 1) * strides[i] + kernel[i] > x[2 + i] + pads[i] + pads[n + i]
               for i, (o, f) in enumerate(zip(out, floor_out))):
            raise Unsupported("ceil_mode=1 with count_include_pad=1 and a window past the padding")
    attrs = dict(kernel_shape=tuple(kernel), strides=tuple(strides), pads=tuple(pads), ceil_mode=ceil_mode)
    if kind == "MaxPool":
        attrs.update(dilations=tuple(dilations), storage_order=int(ctx.attr("storage_order", 0)))
    else:
        if any(d != 1 for d in dilations):
            raise Unsupported(f"AveragePool dilations {dilations} are not supported")
        attrs["count_include_pad"] = int(ctx.attr("count_include_pad", 0))
    ctx.emit(kind, ctx.inputs[:1], attrs, [(x[0], x[1], *out)])


def max_pool(ctx: NodeCtx) -> None:
    _pool(ctx, "MaxPool")


def average_pool(ctx: NodeCtx) -> None:
    _pool(ctx, "AveragePool")


def global_pool(ctx: NodeCtx) -> None:
    x = _require_nd(ctx)
    ctx.emit(ctx.node.op_type, ctx.inputs, {}, [(x[0], x[1]) + (1,) * (len(x) - 2)])


def gemm(ctx: NodeCtx) -> None:
    a, b = ctx.shape(0), ctx.shape(1)
    if len(a) != 2 or len(b) != 2:
        raise Unsupported(f"Gemm operands must be 2-D, got {a} and {b}")
    if not (ctx.is_static(1) or ctx.is_static(0)):
        raise Unsupported("Gemm needs a constant operand")
    ta, tb = int(ctx.attr("transA", 0)), int(ctx.attr("transB", 0))
    m, k = (a[1], a[0]) if ta else a
    k2, n = (b[1], b[0]) if tb else b
    if k != k2:
        raise Unsupported(f"Gemm inner dimensions differ: {a} x {b}")
    if ctx.has(2):
        np.broadcast_shapes(ctx.shape(2), (m, n))
    attrs = dict(alpha=float(ctx.attr("alpha", 1.0)), beta=float(ctx.attr("beta", 1.0)), transA=ta, transB=tb)
    ctx.emit("Gemm", ctx.inputs, attrs, [(m, n)])


def matmul_shape(a: tuple[int, ...], b: tuple[int, ...]) -> tuple[int, ...]:
    """numpy.matmul output shape (1-D operands promoted and the added dim dropped)."""
    a2 = (1,) + a if len(a) == 1 else a
    b2 = b + (1,) if len(b) == 1 else b
    if a2[-1] != b2[-2]:
        raise Unsupported(f"MatMul inner dimensions differ: {a} x {b}")
    try:
        batch = np.broadcast_shapes(a2[:-2], b2[:-2])
    except ValueError:
        raise Unsupported(f"MatMul batch dimensions do not broadcast: {a} x {b}") from None
    out = tuple(batch) + (a2[-2], b2[-1])
    if len(a) == 1:
        out = out[:-2] + out[-1:]
    if len(b) == 1:
        out = out[:-1]
    return out


def matmul(ctx: NodeCtx) -> None:
    if not (ctx.is_static(0) or ctx.is_static(1)):
        raise Unsupported("MatMul between two activations is not supported (one operand must be constant)")
    ctx.emit("MatMul", ctx.inputs, {}, [matmul_shape(ctx.shape(0), ctx.shape(1))])


def batch_norm(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    if len(x) < 2:
        raise Unsupported(f"input rank {len(x)} is too small")
    if int(ctx.attr("training_mode", 0)) or (len(ctx.outputs) > 1 and any(ctx.outputs[1:])):
        raise Unsupported("training-mode BatchNormalization is not supported")
    for i, what in enumerate(("scale", "bias", "mean", "var"), start=1):
        ctx.require_static(i, what)
        if ctx.shape(i) != (x[1],):
            raise Unsupported(f"{what} shape {ctx.shape(i)} should be ({x[1]},)")
    attrs = dict(epsilon=float(ctx.attr("epsilon", 1e-5)), momentum=float(ctx.attr("momentum", 0.9)))
    ctx.emit("BatchNormalization", ctx.inputs, attrs, [x])


RESIZE_MODES = ("nearest", "linear")
COORD_MODES = ("half_pixel", "pytorch_half_pixel", "align_corners", "asymmetric", "tf_half_pixel_for_nn")
NEAREST_MODES = ("round_prefer_floor", "round_prefer_ceil", "floor", "ceil")


def _resize_emit(ctx: NodeCtx, scales: list[float] | None, sizes: list[int] | None, coord: str,
                 mode: str, nearest_mode: str) -> None:
    x = ctx.shape(0)
    if mode not in RESIZE_MODES:
        raise Unsupported(f"mode={mode!r} (supported: {list(RESIZE_MODES)})")
    if coord not in COORD_MODES:
        raise Unsupported(f"coordinate_transformation_mode={coord!r} (supported: {list(COORD_MODES)})")
    if nearest_mode not in NEAREST_MODES:
        raise Unsupported(f"nearest_mode={nearest_mode!r}")
    if sizes is None:
        if scales is None or len(scales) != len(x) or any(s <= 0 for s in scales):
            raise Unsupported(f"scales {scales} do not match input rank {len(x)}")
        sizes = [int(math.floor(np.float32(d) * np.float32(s))) for d, s in zip(x, scales)]
    else:
        if len(sizes) != len(x):
            raise Unsupported(f"sizes {sizes} do not match input rank {len(x)}")
        scales = [float(np.float32(o) / np.float32(d)) for o, d in zip(sizes, x)]
    if len(x) < 3 or sizes[0] != x[0] or sizes[1] != x[1]:
        raise Unsupported(f"only spatial resizing is supported (input {x}, output {sizes})")
    attrs = dict(mode=mode, coordinate_transformation_mode=coord, nearest_mode=nearest_mode,
                 cubic_coeff_a=float(ctx.attr("cubic_coeff_a", -0.75)),
                 exclude_outside=int(ctx.attr("exclude_outside", 0)),
                 extrapolation_value=float(ctx.attr("extrapolation_value", 0.0)),
                 scales=tuple(float(s) for s in scales), sizes=tuple(int(s) for s in sizes))
    ctx.emit("Resize", ctx.inputs[:1], attrs, [tuple(sizes)])


def resize(ctx: NodeCtx) -> None:
    rank = ctx.rank(0)
    if int(ctx.attr("antialias", 0)):
        raise Unsupported("antialias=1 is not supported")
    ctx.reject_attr("keep_aspect_ratio_policy", ["stretch"])
    if ctx.opset < 11:  # opset 10: (X, scales)
        scales, sizes = ctx.require_const(1, "scales"), None
    else:
        scales = ctx.const(2) if ctx.has(2) else None
        sizes = ctx.const(3) if ctx.has(3) else None
        if ctx.has(3) and sizes is None or ctx.has(2) and scales is None:
            raise Unsupported("Resize scales/sizes must be constant (after shape folding)")
        if scales is not None and scales.size == 0:
            scales = None
        if sizes is not None and sizes.size == 0:
            sizes = None
    axes = ctx.ints("axes")
    full_scales = None if scales is None else [float(s) for s in scales.reshape(-1)]
    full_sizes = None if sizes is None else [int(s) for s in sizes.reshape(-1)]
    if axes is not None:  # opset 18: scales/sizes for the listed axes only
        axes = [ctx.axis(a, rank) for a in axes]
        if full_scales is not None:
            s = [1.0] * rank
            for a, v in zip(axes, full_scales):
                s[a] = v
            full_scales = s
        if full_sizes is not None:
            s = list(ctx.shape(0))
            for a, v in zip(axes, full_sizes):
                s[a] = v
            full_sizes = s
    _resize_emit(ctx, full_scales, full_sizes, ctx.attr("coordinate_transformation_mode", "half_pixel"),
                 ctx.attr("mode", "nearest"), ctx.attr("nearest_mode", "round_prefer_floor"))


def upsample(ctx: NodeCtx) -> None:
    """Upsample (deprecated) is Resize with asymmetric coordinates and floor rounding."""
    scales = ctx.attr("scales")
    if scales is None:
        scales = [float(s) for s in ctx.require_const(1, "scales").reshape(-1)]
    _resize_emit(ctx, [float(s) for s in scales], None, "asymmetric", ctx.attr("mode", "nearest"), "floor")


def depth_to_space(ctx: NodeCtx) -> None:
    n, c, h, w = _require_4d(ctx)
    b = int(ctx.attr("blocksize"))
    mode = ctx.attr("mode", "DCR")
    if mode not in ("DCR", "CRD") or b <= 0 or c % (b * b):
        raise Unsupported(f"blocksize {b} / mode {mode!r} do not fit {c} channels")
    ctx.emit("DepthToSpace", ctx.inputs, dict(blocksize=b, mode=mode), [(n, c // (b * b), h * b, w * b)])


def space_to_depth(ctx: NodeCtx) -> None:
    n, c, h, w = _require_4d(ctx)
    b = int(ctx.attr("blocksize"))
    if b <= 0 or h % b or w % b:
        raise Unsupported(f"blocksize {b} does not divide {h}x{w}")
    ctx.emit("SpaceToDepth", ctx.inputs, dict(blocksize=b), [(n, c * b * b, h // b, w // b)])


def _require_4d(ctx: NodeCtx) -> tuple[int, ...]:
    if ctx.rank(0) != 4:
        raise Unsupported(f"input must be 4-D, got {ctx.shape(0)}")
    return ctx.shape(0)


def softmax(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    rank = len(x)
    axis = ctx.axis(int(ctx.attr("axis", -1 if ctx.opset >= 13 else 1)), rank)
    if ctx.opset >= 13 or axis == rank - 1:
        ctx.emit("Softmax", ctx.inputs, dict(axis=axis), [x])
        return
    # opset < 13: softmax over the flattened trailing dims [axis:]
    flat = (math.prod(x[:axis]), math.prod(x[axis:]))
    t1, t2 = ctx.temp("flat"), ctx.temp("softmax")
    ctx.emit("Reshape", ctx.inputs, dict(shape=flat, allowzero=0), [flat], outputs=[t1])
    ctx.emit("Softmax", [t1], dict(axis=1), [flat], outputs=[t2])
    ctx.emit("Reshape", [t2], dict(shape=tuple(x), allowzero=0), [x])


def reduce(ctx: NodeCtx) -> None:
    x = ctx.shape(0)
    kind = ctx.node.op_type
    axes_as_input = ctx.opset >= 18 or (kind == "ReduceSum" and ctx.opset >= 13)
    if axes_as_input:
        axes = [int(a) for a in ctx.require_const(1, "axes").reshape(-1)] if ctx.has(1) else []
    else:
        axes = ctx.ints("axes", [])
    keepdims = int(ctx.attr("keepdims", 1))
    if not axes:
        if int(ctx.attr("noop_with_empty_axes", 0)):
            ctx.emit("Identity", ctx.inputs[:1], {}, [x])
            return
        axes = list(range(len(x)))
    axes = sorted({ctx.axis(a, len(x)) for a in axes})
    out = tuple(1 if i in axes else d for i, d in enumerate(x)) if keepdims else \
        tuple(d for i, d in enumerate(x) if i not in axes)
    ctx.emit(kind, ctx.inputs[:1], dict(axes=tuple(axes), keepdims=keepdims), [out])


def _qdq_axis(ctx: NodeCtx) -> int:
    if int(ctx.attr("block_size", 0)):
        raise Unsupported("blocked quantization (block_size) is not supported")
    scale = ctx.require_const(1, "the scale")
    if ctx.has(2):
        ctx.require_const(2, "the zero point")
    axis = int(ctx.attr("axis", 1))
    if scale.size == 1 and scale.ndim <= 1:
        return axis if -ctx.rank(0) <= axis < ctx.rank(0) and axis >= 0 else 1  # per-tensor: unused
    return ctx.axis(axis, ctx.rank(0))


def quantize_linear(ctx: NodeCtx) -> None:
    axis = _qdq_axis(ctx)
    if ctx.has(2):
        dtype = ctx.dtype(2)
    else:
        dtype = {3: "int8", 2: "uint8", 5: "int16", 0: "uint8"}.get(int(ctx.attr("output_dtype", 0)), None)
    if dtype not in ("int8", "uint8", "int16"):
        raise Unsupported(f"quantized type {dtype} is not supported (int8/uint8/int16)")
    ctx.emit("QuantizeLinear", ctx.inputs, dict(axis=axis), [ctx.shape(0)], [dtype])


def dequantize_linear(ctx: NodeCtx) -> None:
    axis = _qdq_axis(ctx)
    ctx.emit("DequantizeLinear", ctx.inputs, dict(axis=axis), [ctx.shape(0)], [dtype_name(ctx.const(1).dtype)])


HANDLERS = {
    "Conv": conv, "ConvTranspose": conv_transpose, "MaxPool": max_pool, "AveragePool": average_pool,
    "GlobalAveragePool": global_pool, "GlobalMaxPool": global_pool, "Gemm": gemm, "MatMul": matmul,
    "BatchNormalization": batch_norm, "Resize": resize, "Upsample": upsample,
    "DepthToSpace": depth_to_space, "SpaceToDepth": space_to_depth, "Softmax": softmax,
    "ReduceL2": reduce, "ReduceMean": reduce, "ReduceSum": reduce, "ReduceMax": reduce, "ReduceMin": reduce,
    "QuantizeLinear": quantize_linear, "DequantizeLinear": dequantize_linear,
}
