"""Integer kernels other than conv: elementwise, concat, data movement, pooling, resize,
tables, softmax and L2 normalisation. Each takes int8/uint8 arrays and a params
dataclass (intparams/contract.py) and uses integer numpy only.
"""
from __future__ import annotations

import numpy as np

from ..errors import BadInputError
from ..fixedpoint import check_int32
from ._fastfix import requantize  # == fixedpoint.requantize, fewer passes
from ..intparams import (AddParams, ConcatParams, GlobalPoolParams, L2NormParams, LutParams, MinMaxParams, MoveParams,
                         MulParams, PoolParams, ReduceParams, RequantParams, ResizeParams, SoftmaxParams, qrange)
from ._conv import output_size


def clamp_cast(y: np.ndarray, lo: int, hi: int, dtype: str) -> np.ndarray:
    return np.clip(y, lo, hi).astype(dtype)


def requant_array(x: np.ndarray, rp: RequantParams, dtype: str) -> np.ndarray:
    if rp.identity:
        return x.astype(dtype, copy=False)
    y = requantize((x.astype(np.int64) + rp.input_offset) << rp.left_shift, rp.multiplier, rp.shift)
    return clamp_cast(y + rp.output_offset, rp.activation_min, rp.activation_max, dtype)


# ---- elementwise ---------------------------------------------------------

def add(x1: np.ndarray, x2: np.ndarray, p: AddParams, dtype: str, where: str) -> np.ndarray:
    a1 = requantize((x1.astype(np.int64) + p.input1_offset) << p.left_shift, p.input1_multiplier, p.input1_shift)
    a2 = requantize((x2.astype(np.int64) + p.input2_offset) << p.left_shift, p.input2_multiplier, p.input2_shift)
    raw = a1 - a2 if p.subtract else a1 + a2
    check_int32(raw, where)
    y = requantize(raw, p.output_multiplier, p.output_shift) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)


def mul(x1: np.ndarray, x2: np.ndarray, p: MulParams, dtype: str, where: str) -> np.ndarray:
    acc = (x1.astype(np.int64) + p.input1_offset) * (x2.astype(np.int64) + p.input2_offset)
    check_int32(acc, where)
    y = requantize(acc << p.left_shift, p.output_multiplier, p.output_shift) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)


def minmax(x1: np.ndarray, x2: np.ndarray, p: MinMaxParams, dtype: str) -> np.ndarray:
    a, b = requant_array(x1, p.input1, dtype), requant_array(x2, p.input2, dtype)
    return np.maximum(a, b) if p.is_max else np.minimum(a, b)


def concat(xs: list[np.ndarray], p: ConcatParams, dtype: str) -> np.ndarray:
    return np.concatenate([requant_array(x, rp, dtype) for x, rp in zip(xs, p.inputs)], axis=p.axis)


# ---- data movement -------------------------------------------------------

def depth_to_space(x: np.ndarray, b: int, mode: str) -> np.ndarray:
    n, c, h, w = x.shape
    if mode == "DCR":
        y = x.reshape(n, b, b, c // (b * b), h, w).transpose(0, 3, 4, 1, 5, 2)
    else:
        y = x.reshape(n, c // (b * b), b, b, h, w).transpose(0, 1, 4, 2, 5, 3)
    return y.reshape(n, c // (b * b), h * b, w * b)


def space_to_depth(x: np.ndarray, b: int) -> np.ndarray:
    n, c, h, w = x.shape
    y = x.reshape(n, c, h // b, b, w // b, b).transpose(0, 3, 5, 1, 2, 4)
    return y.reshape(n, c * b * b, h // b, w // b)


def pad(x: np.ndarray, p: MoveParams) -> np.ndarray:
    rank = x.ndim
    begin, end = p.pads[:rank], p.pads[rank:]
    crop = tuple(slice(max(-b, 0), x.shape[i] - max(-e, 0)) for i, (b, e) in enumerate(zip(begin, end)))
    x = x[crop]
    widths = [(max(b, 0), max(e, 0)) for b, e in zip(begin, end)]
    if p.pad_mode == "constant":
        return np.pad(x, widths, mode="constant", constant_values=p.pad_value)
    return np.pad(x, widths, mode="reflect" if p.pad_mode == "reflect" else "edge")


def move(x: np.ndarray, p: MoveParams, dtype: str, where: str) -> np.ndarray:
    k = p.kind
    if k == "reshape":
        if x.size != int(np.prod(p.output_shape)):
            raise BadInputError(f"{where}: cannot reshape {x.shape} to {p.output_shape}")
        y = x.reshape(p.output_shape)
    elif k == "expand":
        y = np.broadcast_to(x, np.broadcast_shapes(x.shape, p.output_shape))
    elif k == "tile":
        y = np.tile(x, [o // i for o, i in zip(p.output_shape, x.shape)])
    elif k == "transpose":
        y = x.transpose(p.perm)
    elif k == "depth_to_space":
        y = depth_to_space(x, p.blocksize, p.mode)
    elif k == "space_to_depth":
        y = space_to_depth(x, p.blocksize)
    elif k == "pad":
        y = pad(x, p)
    elif k == "slice":
        y = x[tuple(slice(s, e if e >= 0 else None, st) for s, e, st in zip(p.starts, p.ends, p.steps))]
    elif k == "gather":
        y = np.take(x, p.indices, axis=p.axis)
    else:
        raise BadInputError(f"{where}: unknown move kind {k!r}")
    return requant_array(np.ascontiguousarray(y), p.requant[0], dtype)


def split(x: np.ndarray, p: MoveParams, dtypes: list[str]) -> list[np.ndarray]:
    bounds = np.cumsum((0,) + p.split)
    parts = [np.take(x, np.arange(bounds[i], bounds[i + 1]), axis=p.axis) for i in range(len(p.split))]
    return [requant_array(y, rp, dt) for y, rp, dt in zip(parts, p.requant, dtypes)]


# ---- pooling -------------------------------------------------------------

def windows(xp: np.ndarray, p: PoolParams, oh: int, ow: int):
    for i in range(p.kernel_h):
        for j in range(p.kernel_w):
            r, c = i * p.dilation_h, j * p.dilation_w
            yield xp[:, :, r:r + (oh - 1) * p.stride_h + 1:p.stride_h, c:c + (ow - 1) * p.stride_w + 1:p.stride_w]


def pool(x: np.ndarray, p: PoolParams, dtype: str, where: str, pads=None) -> np.ndarray:
    top, left, bottom, right = pads if pads is not None else (p.pad_top, p.pad_left, p.pad_bottom, p.pad_right)
    h, w = x.shape[2:]
    oh = output_size(h, p.kernel_h, p.stride_h, p.dilation_h, top, bottom)
    ow = output_size(w, p.kernel_w, p.stride_w, p.dilation_w, left, right)
    widths = ((0, 0), (0, 0), (top, bottom), (left, right))
    if p.kind == "max":
        xp = np.pad(x, widths, constant_values=qrange(str(x.dtype))[0])
        y = np.max(np.stack(list(windows(xp, p, oh, ow))), axis=0)
        return requant_array(y, p.requant, dtype)
    xp = np.pad(x.astype(np.int64) + p.input_offset, widths)
    acc = sum(windows(xp, p, oh, ow))
    check_int32(acc, where)
    if p.count_include_pad:
        counts = np.full(acc.shape, p.kernel_h * p.kernel_w, dtype=np.int64)
    else:
        ones = np.pad(np.ones((1, 1, h, w), dtype=np.int64), widths)
        counts = np.broadcast_to(sum(windows(ones, p, oh, ow)), acc.shape)
    y = requantize(acc << p.left_shift, p.count_multiplier[counts], p.count_shift[counts]) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)


def global_pool(x: np.ndarray, p: GlobalPoolParams, dtype: str, where: str) -> np.ndarray:
    axes = tuple(range(2, x.ndim))
    if p.kind == "max":
        acc = x.max(axis=axes, keepdims=True).astype(np.int64) + p.input_offset
    else:
        acc = (x.astype(np.int64) + p.input_offset).sum(axis=axes, keepdims=True)
        check_int32(acc, where)
    y = requantize(acc << p.left_shift, p.multiplier, p.shift) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)


def reduce(x: np.ndarray, p: ReduceParams, dtype: str, where: str) -> np.ndarray:
    if p.kind in ("max", "min"):
        red = x.max(axis=p.axes, keepdims=p.keepdims) if p.kind == "max" else x.min(axis=p.axes, keepdims=p.keepdims)
        acc = red.astype(np.int64) + p.input_offset
    else:
        acc = (x.astype(np.int64) + p.input_offset).sum(axis=p.axes, keepdims=p.keepdims)
        check_int32(acc, where)
    y = requantize(acc << p.left_shift, p.multiplier, p.shift) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)


# ---- resize --------------------------------------------------------------

def resize(x: np.ndarray, p: ResizeParams, dtype: str, where: str) -> np.ndarray:
    if p.mode == "nearest":
        y = x[:, :, p.index0_h][:, :, :, p.index0_w]
        return requant_array(y, p.requant, dtype)
    one = 1 << p.weight_bits
    xo = x.astype(np.int64) + p.input_offset
    wh1 = p.weight1_h.astype(np.int64)[:, None]
    t = xo[:, :, p.index0_h] * (one - wh1) + xo[:, :, p.index1_h] * wh1
    ww1 = p.weight1_w.astype(np.int64)
    acc = t[..., p.index0_w] * (one - ww1) + t[..., p.index1_w] * ww1
    check_int32(acc, where)
    y = requantize(acc << p.left_shift, p.multiplier, p.shift) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)


# ---- tables, softmax, L2 ---------------------------------------------------

def lut(x: np.ndarray, p: LutParams) -> np.ndarray:
    idx = x.astype(np.int64) + p.table_offset
    if p.channel_axis is None:
        return p.table[idx]
    shape = [1] * x.ndim
    shape[p.channel_axis] = -1
    chan = np.arange(p.table.shape[0]).reshape(shape)
    return p.table[chan, idx]


def bit_length(x: np.ndarray) -> np.ndarray:
    """Bit length of every value of an int64 array in [0, 2^32] (0 for 0)."""
    powers = np.int64(1) << np.arange(34, dtype=np.int64)
    return np.searchsorted(powers, np.asarray(x, dtype=np.int64), side="right").astype(np.int64)


def reciprocal(r: np.ndarray, inv_norm: int, recip_shift: int) -> tuple[np.ndarray, np.ndarray]:
    """contract.py's recip(r) for 1 <= r < 2^32: (m, sh) with m 2^(sh-31) ~ inv_output_scale 2^-16 ... / r."""
    r = np.asarray(r, dtype=np.int64)
    b = bit_length(r)
    d16 = np.where(b > 16, r >> np.maximum(b - 16, 0), r << np.maximum(16 - b, 0))
    m = (np.int64(inv_norm) << 16) // d16
    return m, np.minimum(recip_shift - b, 23)


def softmax(x: np.ndarray, p: SoftmaxParams, dtype: str, where: str) -> np.ndarray:
    xi = x.astype(np.int64)
    d = xi.max(axis=p.axis, keepdims=True) - xi
    e = p.exp_table.astype(np.int64)[d]
    total = e.sum(axis=p.axis, keepdims=True)
    check_int32(total, where)
    m, sh = reciprocal(total, p.inv_norm, p.recip_shift)
    y = requantize(e, m, sh)
    return clamp_cast(y + p.output_offset, p.activation_min, p.activation_max, dtype)


def isqrt(n: np.ndarray) -> np.ndarray:
    """Exact floor(sqrt(n)) for int64 0 <= n < 2^62."""
    r = np.floor(np.sqrt(n.astype(np.float64))).astype(np.int64)
    for _ in range(2):
        r = np.where(r * r > n, r - 1, r)
        r = np.where((r + 1) * (r + 1) <= n, r + 1, r)
    return r


def l2norm(x: np.ndarray, p: L2NormParams, dtype: str, where: str) -> np.ndarray:
    v = x.astype(np.int64) + p.input_offset
    ss = (v * v).sum(axis=p.axis, keepdims=True)
    check_int32(ss, where)
    t = (32 - bit_length(ss)) // 2        # ss << 2t in [2^30, 2^32)
    r = np.maximum(isqrt(ss << (2 * t)) << (p.norm_frac_bits - t), p.min_norm)
    m, sh = reciprocal(r, p.inv_norm, p.recip_shift)
    q = requantize(np.abs(v), m, sh)
    y = np.where(v < 0, -q, q) + p.output_offset
    return clamp_cast(y, p.activation_min, p.activation_max, dtype)
