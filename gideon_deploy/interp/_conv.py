"""Integer conv, depthwise, transposed conv and fully connected kernels (the ConvParams family).

Exactness: the products w * (x + input_offset) are integers with
|w| <= 127 and |x + input_offset| <= 255, and derive_params proved that
sum |w| * 255 + |bias| < 2^31 for every output channel. Every partial sum is
therefore an integer of magnitude at most B = max_c sum |w_c| * 255 < 2^31 < 2^53,
so the float64 GEMMs (BLAS) below give exactly the integer result in any
summation order; when B < 2^24 (most real layers: trained weights are far from
all +-127) float32 is exact too and twice as fast (``gemm_dtype``). The bias is
added in float64 afterwards, and the final accumulator is checked to fit int32,
as the C kernel's int32 does.
"""
from __future__ import annotations

import numpy as np

from ..errors import BadInputError
from ..fixedpoint import check_int32
from ._fastfix import requantize  # == fixedpoint.requantize, fewer passes
from ..intparams import ConvParams

IM2COL_LIMIT = 48 * 2 ** 20  # bytes of float64 patches before switching to per-offset GEMMs


def gemm_dtype(weights: np.ndarray, channel_axis: int = 0) -> type:
    """float32 when every partial sum is an integer below 2^24 (exact in float32), else float64."""
    w = np.abs(weights.astype(np.int64))
    per_channel = np.moveaxis(w, channel_axis, 0).reshape(w.shape[channel_axis], -1).sum(axis=1)
    return np.float32 if int(per_channel.max(initial=0)) * 255 < 2 ** 24 else np.float64


def output_size(n: int, k: int, stride: int, dilation: int, pad_begin: int, pad_end: int) -> int:
    return (n + pad_begin + pad_end - (k - 1) * dilation - 1) // stride + 1


def finish(acc: np.ndarray, p: ConvParams, channel_axis: int, where: str, dtype: str) -> np.ndarray:
    """acc (float32/64, exact integers) + bias -> requantize per channel -> offset -> clamp."""
    shape = [1] * acc.ndim
    shape[channel_axis] = -1
    total = (acc.astype(np.float64, copy=False) + p.bias.astype(np.float64).reshape(shape)).astype(np.int64)  # exact
    check_int32(total, where)
    y = requantize(total, p.output_multiplier.reshape(shape), p.output_shift.reshape(shape))
    return np.clip(y + p.output_offset, p.activation_min, p.activation_max).astype(dtype)


def padded_input(x: np.ndarray, p: ConvParams, pads, dtype=np.float64) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """x + input_offset as float, zero-padded (zero = the real value 0 after the offset)."""
    top, left, bottom, right = pads if pads is not None else (p.pad_top, p.pad_left, p.pad_bottom, p.pad_right)
    xo = x.astype(dtype) + dtype(p.input_offset)
    if top or left or bottom or right:
        xo = np.pad(xo, ((0, 0), (0, 0), (top, bottom), (left, right)))
    return xo, (top, left, bottom, right)


def conv2d(x: np.ndarray, p: ConvParams, out_dtype: str, where: str, pads=None) -> np.ndarray:
    if p.kind == "depthwise":
        return depthwise2d(x, p, out_dtype, where, pads)
    n, c_in, h, w = x.shape
    c_out, cig, kh, kw = p.weights.shape
    g = p.groups
    if cig * g != c_in:
        raise BadInputError(f"{where}: input has {c_in} channels, weights expect {cig * g}")
    ft = gemm_dtype(p.weights)
    xp, (top, left, bottom, right) = padded_input(x, p, pads, ft)
    oh = output_size(h, kh, p.stride_h, p.dilation_h, top, bottom)
    ow = output_size(w, kw, p.stride_w, p.dilation_w, left, right)
    cog = c_out // g
    wf = p.weights.astype(ft)
    acc = np.empty((n, c_out, oh * ow), dtype=ft)
    im2col = cig * kh * kw * oh * ow * np.dtype(ft).itemsize <= IM2COL_LIMIT
    for b in range(n):
        for gi in range(g):
            xs = xp[b, gi * cig:(gi + 1) * cig]
            wg = wf[gi * cog:(gi + 1) * cog]
            taps = [xs[:, i * p.dilation_h:i * p.dilation_h + (oh - 1) * p.stride_h + 1:p.stride_h,
                       j * p.dilation_w:j * p.dilation_w + (ow - 1) * p.stride_w + 1:p.stride_w]
                    for i in range(kh) for j in range(kw)]
            if im2col:
                cols = np.stack(taps, axis=1).reshape(cig * kh * kw, oh * ow)
                acc[b, gi * cog:(gi + 1) * cog] = wg.reshape(cog, -1) @ cols
            else:
                part = np.zeros((cog, oh * ow), dtype=ft)
                for t, tap in enumerate(taps):
                    part += wg[:, :, t // kw, t % kw] @ tap.reshape(cig, oh * ow)
                acc[b, gi * cog:(gi + 1) * cog] = part
    return finish(acc.reshape(n, c_out, oh, ow), p, 1, where, out_dtype)


def depthwise2d(x: np.ndarray, p: ConvParams, out_dtype: str, where: str, pads=None) -> np.ndarray:
    n, c_in, h, w = x.shape
    c_out, _, kh, kw = p.weights.shape
    mult = p.depth_multiplier
    if c_in * mult != c_out:
        raise BadInputError(f"{where}: input has {c_in} channels, depthwise weights expect {c_out // mult}")
    ft = gemm_dtype(p.weights)
    xp, (top, left, bottom, right) = padded_input(x, p, pads, ft)
    if mult > 1:
        xp = np.repeat(xp, mult, axis=1)  # output channel c reads input channel c // mult
    oh = output_size(h, kh, p.stride_h, p.dilation_h, top, bottom)
    ow = output_size(w, kw, p.stride_w, p.dilation_w, left, right)
    wf = p.weights.astype(ft)
    acc = np.zeros((n, c_out, oh, ow), dtype=ft)
    for i in range(kh):
        for j in range(kw):
            tap = xp[:, :, i * p.dilation_h:i * p.dilation_h + (oh - 1) * p.stride_h + 1:p.stride_h,
                     j * p.dilation_w:j * p.dilation_w + (ow - 1) * p.stride_w + 1:p.stride_w]
            acc += wf[None, :, 0, i, j, None, None] * tap
    return finish(acc, p, 1, where, out_dtype)


def channelwise(x: np.ndarray, p: ConvParams, out_dtype: str, where: str) -> np.ndarray:
    """A 1x1 depthwise conv (Affine, per-channel Mul/Add) on a tensor of any rank, channels on axis 1."""
    c = p.weights.shape[0]
    if x.ndim < 2 or x.shape[1] != c:
        raise BadInputError(f"{where}: expected {c} channels on axis 1, got shape {x.shape}")
    shape = (1, c) + (1,) * (x.ndim - 2)
    acc = (x.astype(np.int64) + p.input_offset) * p.weights.reshape(shape).astype(np.int64)
    return finish(acc.astype(np.float64), p, 1, where, out_dtype)


def conv_transpose2d(x: np.ndarray, p: ConvParams, out_dtype: str, where: str, out_hw) -> np.ndarray:
    n, c_in, h, w = x.shape
    _, cog, kh, kw = p.weights.shape
    g = p.groups
    cig = c_in // g
    c_out = cog * g
    oh, ow = out_hw
    full_h = max((h - 1) * p.stride_h + (kh - 1) * p.dilation_h + 1, p.pad_top + oh)
    full_w = max((w - 1) * p.stride_w + (kw - 1) * p.dilation_w + 1, p.pad_left + ow)
    ft = gemm_dtype(p.weights, 1) if g == 1 else np.float64  # output channel c sums over all inputs
    xo = x.astype(ft) + ft(p.input_offset)
    wf = p.weights.astype(ft)
    buf = np.zeros((n, c_out, full_h, full_w), dtype=ft)
    for b in range(n):
        for gi in range(g):
            xs = xo[b, gi * cig:(gi + 1) * cig].reshape(cig, h * w)
            for i in range(kh):
                for j in range(kw):
                    contrib = wf[gi * cig:(gi + 1) * cig, :, i, j].T @ xs
                    r0, c0 = i * p.dilation_h, j * p.dilation_w
                    buf[b, gi * cog:(gi + 1) * cog, r0:r0 + (h - 1) * p.stride_h + 1:p.stride_h,
                        c0:c0 + (w - 1) * p.stride_w + 1:p.stride_w] += contrib.reshape(cog, h, w)
    acc = buf[:, :, p.pad_top:p.pad_top + oh, p.pad_left:p.pad_left + ow]
    return finish(acc, p, 1, where, out_dtype)


def fully_connected(x: np.ndarray, p: ConvParams, out_dtype: str, where: str) -> np.ndarray:
    k = p.weights.shape[1]
    if x.shape[-1] != k:
        raise BadInputError(f"{where}: input's last dimension is {x.shape[-1]}, weights expect {k}")
    ft = gemm_dtype(p.weights)
    xo = x.reshape(-1, k).astype(ft) + ft(p.input_offset)
    acc = xo @ p.weights.astype(ft).T
    y = finish(acc, p, 1, where, out_dtype)
    return y.reshape(x.shape[:-1] + (p.weights.shape[0],))
