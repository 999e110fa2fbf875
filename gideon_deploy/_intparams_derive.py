"""derive_params for the linear kernel families (conv, fully connected, Affine, add/sub/mul).

The contract and the arithmetic are stated in intparams.py's docstring; the
remaining families (data movement, pooling, resize, tables, softmax, L2Norm)
live in _intparams_other.py. Floating point appears only here, at compile time.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .errors import BadInputError, UnsupportedModelError
from .fixedpoint import INT32_MAX, quantize_multiplier, quantize_multiplier_array
from .intparams import (LEFT_SHIFT_ADD, AddParams, ConvParams, MinMaxParams, MulParams, activation_bounds,
                        activation_quant, headroom, qrange, scale_of, shifted_multiplier, zp_of)
from .ir import Graph, Op, QuantInfo


def derive_op(g: Graph, op: Op) -> Any:
    from . import _intparams_other as other

    handlers = {
        "Max": derive_minmax, "Min": derive_minmax,
        "Conv": derive_conv, "ConvTranspose": derive_conv, "Gemm": derive_gemm, "MatMul": derive_gemm,
        "Affine": derive_affine, "Add": derive_binary, "Sub": derive_binary, "Mul": derive_binary,
        "Div": derive_binary,
    }
    handler = handlers.get(op.kind) or other.HANDLERS.get(op.kind)
    if handler is None:
        raise UnsupportedModelError(f"op {op.name!r}: {op.kind} has no int8 kernel "
                                    f"(supported: {', '.join(sorted(set(handlers) | set(other.HANDLERS)))})")
    return handler(g, op)


# ---- helpers -----------------------------------------------------------

def io_quant(g: Graph, op: Op) -> tuple[QuantInfo, QuantInfo]:
    return activation_quant(g, op.inputs[0]), activation_quant(g, op.outputs[0])


def weight_scales(g: Graph, op: Op, name: str, channels: int, axis: int) -> np.ndarray:
    t = g.tensor(name)
    if t.data is None or t.quant is None or t.data.dtype != np.int8:
        raise BadInputError(f"op {op.name!r}: weight {name!r} must be constant int8 data with quant "
                            "(symmetric per output channel): quantize the model first")
    if t.quant.per_channel and t.quant.axis % len(t.shape) != axis:
        raise BadInputError(f"op {op.name!r}: weight {name!r} is quantized along axis {t.quant.axis}, "
                            f"expected the output-channel axis {axis}")
    if np.any(np.asarray(t.quant.zero_point) != 0):
        raise BadInputError(f"op {op.name!r}: weight {name!r} must be symmetric (zero point 0)")
    scales = np.broadcast_to(np.asarray(t.quant.scale, dtype=np.float64).ravel(), (channels,))
    if np.any(scales <= 0):
        raise BadInputError(f"op {op.name!r}: weight {name!r} has a non-positive scale")
    return scales.copy()


def bias_values(g: Graph, op: Op, name: str | None, channels: int, acc_scale: np.ndarray) -> np.ndarray:
    """int32 biases on the accumulator's grid s_in * s_w[c]; a bias quantized on another grid
    (an imported QDQ file) is re-rounded onto it here, at compile time."""
    if not name:
        return np.zeros(channels, dtype=np.int32)
    t = g.tensor(name)
    if t.data is None or t.data.dtype != np.int32:
        raise BadInputError(f"op {op.name!r}: bias {name!r} must be constant int32 data "
                            "(scale s_in * s_w): quantize the model first")
    bias = np.broadcast_to(t.data.reshape(-1), (channels,)).astype(np.int64)
    if t.quant is not None:
        s_b = np.broadcast_to(np.asarray(t.quant.scale, dtype=np.float64).ravel(), (channels,))
        if np.any(np.abs(s_b - acc_scale) > 1e-6 * acc_scale):
            zp = np.broadcast_to(np.asarray(t.quant.zero_point, dtype=np.int64).ravel(), (channels,))
            bias = np.rint((bias - zp) * s_b / acc_scale).astype(np.int64)
    if np.abs(bias).max(initial=0) > INT32_MAX:
        raise UnsupportedModelError(f"op {op.name!r}: bias {name!r} does not fit int32 on the accumulator grid")
    return bias.astype(np.int32)


def check_accumulator(op: Op, weights: np.ndarray, bias: np.ndarray, groups: int = 1,
                      transpose: bool = False) -> None:
    """Prove the worst-case int32 accumulator: sum |w| * 255 + |bias| per output channel."""
    w = np.abs(weights.astype(np.int64))
    if transpose:  # (C_in, C_out/g, kH, kW): output channel gi * C_out/g + j sums group gi's inputs
        c_in, cog = w.shape[:2]
        per_out = w.reshape(groups, c_in // groups, cog, -1).sum(axis=(1, 3)).reshape(-1)
    else:
        per_out = w.reshape(w.shape[0], -1).sum(axis=1)
    worst = per_out * 255 + np.abs(bias.astype(np.int64))
    if int(worst.max(initial=0)) > INT32_MAX:
        raise UnsupportedModelError(f"op {op.name!r}: worst-case accumulator {int(worst.max())} "
                                    "does not fit int32 (weights too large for this kernel)")


def per_channel_multipliers(real: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return quantize_multiplier_array(np.asarray(real, dtype=np.float64))


def pads4(op: Op) -> tuple[int, int, int, int]:
    pads = list(op.attrs.get("pads", (0, 0, 0, 0)))
    if len(pads) != 4:
        raise UnsupportedModelError(f"op {op.name!r}: only 2-D spatial ops are supported (pads {pads})")
    return tuple(int(p) for p in pads)  # type: ignore[return-value]


def pair(op: Op, key: str, default: int = 1) -> tuple[int, int]:
    value = list(op.attrs.get(key, (default, default)))
    if len(value) != 2:
        raise UnsupportedModelError(f"op {op.name!r}: {key}={value}; only 2-D spatial ops are supported")
    return int(value[0]), int(value[1])


# ---- conv, gemm, affine --------------------------------------------------

def derive_conv(g: Graph, op: Op) -> ConvParams:
    qi, qo = io_quant(g, op)
    x = g.tensor(op.inputs[0])
    w = g.tensor(op.inputs[1])
    if len(w.shape) != 4 or len(x.shape) != 4:
        raise UnsupportedModelError(f"op {op.name!r}: only 2-D {op.kind} is supported (weights {w.shape})")
    groups = int(op.attrs.get("group", 1))
    transpose = op.kind == "ConvTranspose"
    c_out = w.shape[1] * groups if transpose else w.shape[0]
    if transpose:  # axis 1 holds C_out / groups scales; output channel o uses scale o % (C_out / groups)
        scales = np.tile(weight_scales(g, op, op.inputs[1], w.shape[1], 1), groups)
    else:
        scales = weight_scales(g, op, op.inputs[1], c_out, 0)
    bias = bias_values(g, op, op.inputs[2] if len(op.inputs) > 2 else None, c_out, scale_of(qi) * scales)
    weights = np.asarray(w.data, dtype=np.int8)
    check_accumulator(op, weights, bias, groups, transpose)
    m, s = per_channel_multipliers(scale_of(qi) * scales / scale_of(qo))
    lo, hi = activation_bounds(op, qo)
    c_in = x.shape[1]
    kind = "conv_transpose" if transpose else ("depthwise" if groups == c_in and groups > 1 else "conv")
    top, left, bottom, right = pads4(op)
    out_pad = pair(op, "output_padding", 0) if transpose else (0, 0)
    stride, dil = pair(op, "strides"), pair(op, "dilations")
    return ConvParams(kind=kind, input_offset=-zp_of(qi), output_offset=zp_of(qo), output_multiplier=m,
                      output_shift=s, activation_min=lo, activation_max=hi, weights=weights, bias=bias,
                      stride_h=stride[0], stride_w=stride[1], dilation_h=dil[0], dilation_w=dil[1],
                      pad_top=top, pad_left=left, pad_bottom=bottom, pad_right=right, groups=groups,
                      depth_multiplier=c_out // c_in if kind == "depthwise" else 1,
                      output_pad_h=out_pad[0], output_pad_w=out_pad[1])


def derive_gemm(g: Graph, op: Op) -> ConvParams:
    qi, qo = io_quant(g, op)
    w = g.tensor(op.inputs[1])
    if w.data is None or len(w.shape) != 2:
        raise UnsupportedModelError(f"op {op.name!r}: {op.kind} needs a constant 2-D second operand "
                                    f"(got {w.shape}, constant={w.is_const})")
    if op.kind == "Gemm":
        a = op.attrs
        if int(a.get("transA", 0)) or float(a.get("alpha", 1.0)) != 1.0 or float(a.get("beta", 1.0)) != 1.0:
            raise UnsupportedModelError(f"op {op.name!r}: Gemm with transA=1 or alpha/beta != 1 is not "
                                        "supported (fold them into the weights first)")
        trans_b = int(a.get("transB", 0))
    else:
        trans_b = 0
    weights = np.asarray(w.data, dtype=np.int8)
    weights = weights if trans_b else weights.T
    n = weights.shape[0]
    scales = weight_scales(g, op, op.inputs[1], n, 0 if trans_b else 1)
    bias = bias_values(g, op, op.inputs[2] if len(op.inputs) > 2 else None, n, scale_of(qi) * scales)
    check_accumulator(op, weights, bias)
    m, s = per_channel_multipliers(scale_of(qi) * scales / scale_of(qo))
    lo, hi = activation_bounds(op, qo)
    return ConvParams(kind="fully_connected", input_offset=-zp_of(qi), output_offset=zp_of(qo),
                      output_multiplier=m, output_shift=s, activation_min=lo, activation_max=hi,
                      weights=np.ascontiguousarray(weights), bias=bias)


def affine_params(op: Op, qi: QuantInfo, qo: QuantInfo, a: np.ndarray, b: np.ndarray) -> ConvParams:
    """y_c = a_c x + b_c as a depthwise 1x1 conv: w_c = round(a_c / s_w_c), bias_c = round(b_c / (s_in s_w_c))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    s_in = scale_of(qi)
    # s_w_c large enough that |w| <= 127 and |bias| <= 2^24 (keeps the accumulator far inside int32)
    s_w = np.maximum(np.abs(a) / 127.0, np.abs(b) / (s_in * 2.0 ** 24))
    s_w = np.where(s_w > 0, s_w, 1.0)
    w = np.clip(np.rint(a / s_w), -127, 127).astype(np.int8)
    bias = np.rint(b / (s_in * s_w)).astype(np.int64)
    m, s = per_channel_multipliers(s_in * s_w / scale_of(qo))
    lo, hi = activation_bounds(op, qo)
    return ConvParams(kind="depthwise", input_offset=-zp_of(qi), output_offset=zp_of(qo),
                      output_multiplier=m, output_shift=s, activation_min=lo, activation_max=hi,
                      weights=w.reshape(-1, 1, 1, 1), bias=bias.astype(np.int32),
                      groups=int(a.size), depth_multiplier=1)


def real_const(t) -> np.ndarray | None:
    """The real value of a constant: float data as is, quantized integer data dequantized."""
    if t.data is None:
        return None
    data = np.asarray(t.data)
    if t.quant is None:
        return data.astype(np.float64) if data.dtype.kind == "f" else None
    scale = np.asarray(t.quant.scale, dtype=np.float64)
    zp = np.asarray(t.quant.zero_point, dtype=np.float64)
    if t.quant.axis is not None and scale.ndim == 1:
        shape = [1] * data.ndim
        shape[t.quant.axis % data.ndim] = -1
        scale, zp = scale.reshape(shape), np.broadcast_to(zp, scale.shape).reshape(shape)
    return (data.astype(np.float64) - zp) * scale


def channel_vector(g: Graph, op: Op, name: str) -> np.ndarray | None:
    """A constant (float, or quantized and dequantized here) that is scalar or varies only
    along axis 1 of the op's output, as a (C,) float64 vector; None otherwise."""
    data = real_const(g.tensor(name))
    out_shape = g.tensor(op.outputs[0]).shape
    if data is None or len(out_shape) < 2:
        return None
    c = out_shape[1]
    if data.size == 1:
        return np.full(c, float(data.reshape(())))
    full = (1,) * (len(out_shape) - data.ndim) + data.shape
    if len(full) != len(out_shape) or full[1] != c or any(d != 1 for i, d in enumerate(full) if i != 1):
        return None
    return data.reshape(c)


def affine_vector(g: Graph, op: Op, name: str) -> np.ndarray | None:
    """Affine's scale/bias: C values along axis 1 (any shape holding C values) or a scalar."""
    data = real_const(g.tensor(name))
    c = g.tensor(op.outputs[0]).shape[1]
    if data is None or data.size not in (1, c):
        return None
    return np.broadcast_to(data.reshape(-1), (c,)).astype(np.float64)


def derive_affine(g: Graph, op: Op) -> ConvParams:
    qi, qo = io_quant(g, op)
    a = affine_vector(g, op, op.inputs[1])
    b = affine_vector(g, op, op.inputs[2]) if len(op.inputs) > 2 and op.inputs[2] else None
    if a is None:
        raise BadInputError(f"op {op.name!r}: Affine scale {op.inputs[1]!r} must be a per-channel constant")
    if b is None:
        b = np.zeros_like(a)
    return affine_params(op, qi, qo, a, b)


# ---- add, sub, mul, div ------------------------------------------------

def quantize_const(data: np.ndarray) -> tuple[np.ndarray, QuantInfo]:
    """Per-tensor symmetric int8 quantization of a float constant operand."""
    data = np.asarray(data, dtype=np.float64)
    peak = float(np.max(np.abs(data), initial=0.0))
    scale = peak / 127.0 if peak > 0 else 1.0
    q = np.clip(np.rint(data / scale), -127, 127).astype(np.int8)
    return q, QuantInfo(scale=np.array(scale, dtype=np.float32), zero_point=np.array(0, dtype=np.int8))


def operand(g: Graph, op: Op, name: str) -> tuple[QuantInfo, np.ndarray | None]:
    t = g.tensor(name)
    if t.data is None:
        return activation_quant(g, name), None
    if t.quant is not None and not t.quant.per_channel and t.data.dtype in (np.int8, np.uint8):
        return activation_quant(g, name), np.asarray(t.data)
    real = real_const(t)
    if real is None:
        raise BadInputError(f"op {op.name!r}: constant operand {name!r} must be float or quantized int8")
    q, quant = quantize_const(real)
    return quant, q


def derive_binary(g: Graph, op: Op) -> Any:
    qo = activation_quant(g, op.outputs[0])
    consts = [g.tensor(n).data is not None for n in op.inputs]
    if all(consts):
        raise UnsupportedModelError(f"op {op.name!r}: both operands are constant (fold it first)")
    if any(consts):
        lowered = lower_to_affine(g, op, consts.index(True))
        if lowered is not None:
            return lowered
    if op.kind == "Div":
        raise UnsupportedModelError(f"op {op.name!r}: Div is supported only by a scalar or per-channel constant")
    (q1, c1), (q2, c2) = operand(g, op, op.inputs[0]), operand(g, op, op.inputs[1])
    lo, hi = activation_bounds(op, qo)
    s1, s2, so = scale_of(q1), scale_of(q2), scale_of(qo)
    if op.kind == "Mul":
        left = headroom(255 * 255)
        m, s = shifted_multiplier(s1 * s2 / so, left)
        return MulParams(left_shift=left, input1_offset=-zp_of(q1), input2_offset=-zp_of(q2), output_offset=zp_of(qo),
                         output_multiplier=m, output_shift=s, activation_min=lo, activation_max=hi,
                         input1_const=c1, input2_const=c2)
    twice_max = 2.0 * max(s1, s2)
    m1, sh1 = quantize_multiplier(s1 / twice_max)
    m2, sh2 = quantize_multiplier(s2 / twice_max)
    mo, sho = quantize_multiplier(twice_max / ((1 << LEFT_SHIFT_ADD) * so))
    return AddParams(subtract=op.kind == "Sub", left_shift=LEFT_SHIFT_ADD,
                     input1_offset=-zp_of(q1), input1_multiplier=m1, input1_shift=sh1,
                     input2_offset=-zp_of(q2), input2_multiplier=m2, input2_shift=sh2,
                     output_offset=zp_of(qo), output_multiplier=mo, output_shift=sho,
                     activation_min=lo, activation_max=hi, input1_const=c1, input2_const=c2)


def derive_minmax(g: Graph, op: Op) -> MinMaxParams:
    """Max/Min of two operands: both requantized to the output grid (monotone), then compared."""
    from ._intparams_other import requant_params

    if len(op.inputs) != 2:
        raise UnsupportedModelError(f"op {op.name!r}: {op.kind} of {len(op.inputs)} operands (2 supported)")
    qo = activation_quant(g, op.outputs[0])
    (q1, c1), (q2, c2) = operand(g, op, op.inputs[0]), operand(g, op, op.inputs[1])
    return MinMaxParams(is_max=op.kind == "Max", input1=requant_params(op, q1, qo),
                        input2=requant_params(op, q2, qo), input1_const=c1, input2_const=c2)


def lower_to_affine(g: Graph, op: Op, const_index: int) -> ConvParams | None:
    """x*c, x/c, x+c, x-c, c-x, c+x, c*x with a per-channel/scalar float c as y = a x + b."""
    c = channel_vector(g, op, op.inputs[const_index])
    x_name = op.inputs[1 - const_index]
    if c is None or tuple(g.tensor(x_name).shape) != tuple(g.tensor(op.outputs[0]).shape):
        return None
    one, zero = np.ones_like(c), np.zeros_like(c)
    if op.kind == "Mul":
        a, b = c, zero
    elif op.kind == "Div":
        if const_index == 0 or np.any(c == 0):
            return None
        a, b = 1.0 / c, zero
    elif op.kind == "Add":
        a, b = one, c
    else:  # Sub
        a, b = (one, -c) if const_index == 1 else (-one, c)
    return affine_params(op, activation_quant(g, x_name), activation_quant(g, op.outputs[0]), a, b)


def storage_range(q: QuantInfo) -> tuple[int, int]:
    return qrange(q.dtype)
