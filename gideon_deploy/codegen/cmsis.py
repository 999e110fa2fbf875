"""The CMSIS-NN back end: ops whose integer semantics equal CMSIS-NN's call it, the rest our kernels.

Same integers, checked function by function against interp/int8.py (tests/codegen/
test_cmsis_kernels.py runs every family on the host and on QEMU's Cortex-M55, bit for bit):

- requantization: CMSIS-NN's ``arm_nn_requantize`` (default double rounding) is
  fixedpoint.requantize: SRDHM rounding half up (gemmlowp's nudge with C's truncating
  division rounds negative ties up too) then RoundingDivideByPOT half away from zero; the
  Helium path (vqrdmulh, then the fix-up and vrshl) gives the same integers.
- Conv (groups 1 or grouped): ``arm_convolve_1x1_s8_fast`` (1x1, stride 1, no padding),
  ``arm_convolve_1x1_s8`` (1x1, no padding), else ``arm_convolve_s8`` (any stride,
  dilation, padding; taps outside the input are skipped, = our zero-point padding). Our
  accumulator is CMSIS-NN's: bias + sum (x + input_offset) w, per-channel multiplier and
  shift, + output_offset, clamp. Weights OHWI.
- depthwise (groups = in_c, Affine included): ``arm_depthwise_conv_s8_opt`` (channel
  multiplier 1, no dilation), else ``arm_depthwise_conv_s8``. Weights 1HWO.
- fully connected: ``arm_fully_connected_per_channel_s8``; its Helium path reads the
  kernel sums bias + input_offset * sum_k w from ``ctx.buf``: computed here, a constant.

Kept on our kernels, and why:

- Add and MaxPool: ``arm_elementwise_add_s8`` (TFLite's add: ((x + offset) << left_shift)
  requantized per input, summed, requantized, + offset, clamp) and ``arm_max_pool_s8`` (max over
  the window's real taps) give our integers, but our Helium kernels are faster on the
  Cortex-M55 (Gideon, -O2: Add 7.25 against 13.75 instructions per output element, MaxPool
  6.3-6.7 against 11.2-12.2; docs/firmware.md), so both stay ours.

- Mul: our product is shifted left by ``left_shift`` (headroom) before the requantize;
  ``arm_elementwise_mul_s8`` requantizes the bare product, whose first rounding (SRDHM)
  lands on a coarser grid: different integers.
- AveragePool: ``arm_avgpool_s8`` divides the raw int8 sum by the count with rounding half
  away from zero and has no input/output offset or rescale; ours requantizes
  sum (x - zp_in) with a multiplier for s_in / (n s_out): not the same integers in general.
- Softmax: ``arm_softmax_s8`` computes exp in gemmlowp fixed point; ours uses a 256-entry
  exp table and one division (intparams/): different integers.
- everything else (concat, resize, table lookups, L2 norm, data movement): no CMSIS-NN
  function with our semantics (or none at all).
- a convolution of a one-channel input (a grey-scale stem): CMSIS-NN's integers are ours, but
  it runs it as a depthwise conv with a channel multiplier (``arm_depthwise_conv_s8``, 7.3
  instructions per MAC on Gideon's stem); our kernel's Helium path (16 output channels per
  pass) is several times faster (docs/firmware.md).

Every CMSIS-NN call is wrapped in GD_CHECK_CMSIS (a status other than success stops the
run); where a call needs scratch memory, the planner placed its step's ``<step>@scratch`` in the arena
(``Call.scratch`` bytes: the larger of CMSIS-NN's portable and Helium formulas, so the same
C runs on the host and the Cortex-M55) and a debug build checks the library's own
``*_get_buffer_size`` against it at every call. Arrays CMSIS-NN's Helium code may read up
to 3 elements past (depthwise bias, multipliers, shifts, weights) get 16 bytes of zeros
after them.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..intparams import ConvParams
from ..ir import Graph, Op
from ..layout import row_major_equivalent
from . import portable
from .ctext import Call, Namer, Struct
from .shapes import nchw

CH_IN_BLOCK_MVE = 124   # arm_nnsupportfunctions.h: channels per block of the Helium depthwise kernel
TAIL_BYTES = 16
CTX_NONE = "&(const cmsis_nn_context){NULL, 0}"
CTX_SCRATCH = "&(const cmsis_nn_context){{scratch}, {scratch_size}}"


def padded(values: np.ndarray) -> np.ndarray:
    """The array with TAIL_BYTES of zeros after it (Helium loads may read past the end)."""
    flat = np.ascontiguousarray(values).reshape(-1)
    extra = -(-TAIL_BYTES // flat.dtype.itemsize)
    return np.concatenate([flat, np.zeros(extra, dtype=flat.dtype)])


def dims(n, h, w, c) -> str:
    return f"&(const cmsis_nn_dims){{{n}, {h}, {w}, {c}}}"


def quant_struct(p: ConvParams, namer: Namer) -> str:
    """The per-channel multipliers and shifts (CMSIS-NN's struct takes non-const pointers)."""
    mult = namer.array("output_multiplier", padded(p.output_multiplier.astype(np.int32)))
    shift = namer.array("output_shift", padded(p.output_shift.astype(np.int32)))
    namer.structs.append(Struct("cmsis_nn_per_channel_quant_params", f"{namer.prefix}_pq",
                                [("multiplier", f"(int32_t *){mult}"), ("shift", f"(int32_t *){shift}")]))
    return "&{pq}"


def conv_scratch(in_c: int, kh: int, kw: int) -> int:
    """arm_convolve_s8_get_buffer_size: portable 2*align4(cols)*sizeof(int16), Helium 4*ceil16(cols)."""
    cols = in_c * kh * kw
    portable_bytes = 2 * (-(-cols // 4) * 4) * 2
    helium_bytes = 4 * (-(-cols // 16) * 16)
    return max(portable_bytes, helium_bytes)


def bind_conv(g: Graph, op: Op, p: ConvParams, namer: Namer) -> Call | None:
    if p.kind == "fully_connected":
        return bind_fully_connected(g, op, p, namer)
    if p.kind not in ("conv", "depthwise") or len(g.tensor(op.outputs[0]).shape) not in (2, 4):
        return None
    x, _, groups, macs = portable.conv_geometry(g, op, p)
    _, c, h, w = nchw(g.tensor(x).shape)
    _, oc, oh, ow = nchw(g.tensor(op.outputs[0]).shape)
    kh, kw = p.weights.shape[2:] if p.weights.ndim == 4 else (1, 1)
    if max(c, h, w, oc, oh, ow) >= 1 << 16:
        return None   # CMSIS-NN keeps dimensions in uint16_t
    if c == 1 and groups == 1:
        return None   # one input channel: our Helium kernel (module docstring)
    depthwise = groups == c and p.weights.shape[1] == 1
    mult = oc // c if depthwise else 1
    window = (p.stride_h, p.pad_top)
    act = f"{{{p.activation_min}, {p.activation_max}}}"
    geometry = (f"{{{p.stride_w}, {p.stride_h}}}, {{{p.pad_left}, {{pad_top}}}}, "
                f"{{{p.dilation_w}, {p.dilation_h}}}, {act}")
    weights4 = p.weights if p.weights.ndim == 4 else p.weights.reshape(p.weights.shape[0], -1, 1, 1)
    bias = namer.array("bias", padded(p.bias.astype(np.int32)))
    q = quant_struct(p, namer)
    in_dims, out_dims = dims(1, "{in_h}", w, c), dims(1, "{out_h}", ow, oc)
    no_pad = not any((p.pad_top, p.pad_left, p.pad_bottom, p.pad_right))
    scratch, checks = 0, []
    if depthwise:
        weights = namer.array("weights", padded(np.transpose(weights4, (1, 2, 3, 0))))
        filt = dims(1, kh, kw, oc)
        opt = mult == 1 and p.dilation_h == 1 and p.dilation_w == 1
        function = "arm_depthwise_conv_s8_opt" if opt else "arm_depthwise_conv_s8"
        params = f"&(const cmsis_nn_dw_conv_params){{{p.input_offset}, {p.output_offset}, {mult}, {geometry}}}"
        if opt:
            scratch = 4 * CH_IN_BLOCK_MVE * kh * kw
            checks = [f"arm_depthwise_conv_s8_opt_get_buffer_size({in_dims}, {filt}) <= {{scratch_size}}"]
    else:
        weights = namer.array("weights", portable.ohwi(weights4).reshape(-1))
        filt = dims(oc, kh, kw, c // groups)
        params = f"&(const cmsis_nn_conv_params){{{p.input_offset}, {p.output_offset}, {geometry}}}"
        pointwise = kh == 1 and kw == 1 and no_pad and p.dilation_h == 1 and p.dilation_w == 1 and groups == 1
        if pointwise:
            function = "arm_convolve_1x1_s8_fast" if p.stride_h == 1 and p.stride_w == 1 else "arm_convolve_1x1_s8"
        else:
            function = "arm_convolve_s8"
            scratch = conv_scratch(c, kh, kw)
            checks = [f"arm_convolve_s8_get_buffer_size({in_dims}, {filt}) <= {{scratch_size}}"]
    args = [CTX_SCRATCH if scratch else CTX_NONE, params, q, in_dims, f"{{t:{op.inputs.index(x)}}}", filt, weights,
            dims(1, 1, 1, oc), bias] + (["NULL"] if function == "arm_convolve_s8" else []) + [out_dims, "{o:0}"]
    return Call(op.name, op.kind, function, args, reads=[x], writes=[op.outputs[0]], macs=macs,
                banded=len(g.tensor(x).shape) == 4, window=window, scratch=scratch, wrap="GD_CHECK_CMSIS",
                checks=checks, library="cmsis-nn")


def bind_fully_connected(g: Graph, op: Op, p: ConvParams, namer: Namer) -> Call | None:
    x = portable.activation_input(g, op)
    if not all(row_major_equivalent(g.tensor(t).shape) for t in (x, op.outputs[0])):
        return None
    n, k = p.weights.shape
    rows = g.tensor(x).size // k
    sums = p.bias.astype(np.int64) + p.input_offset * p.weights.astype(np.int64).sum(axis=1)
    kernel_sum = namer.array("kernel_sum", padded(sums.astype(np.int32)))
    weights = namer.array("weights", p.weights.astype(np.int8).reshape(-1))
    bias = namer.array("bias", p.bias.astype(np.int32))
    q = quant_struct(p, namer)
    params = (f"&(const cmsis_nn_fc_params){{{p.input_offset}, 0, {p.output_offset}, "
              f"{{{p.activation_min}, {p.activation_max}}}}}")
    args = [f"&(const cmsis_nn_context){{(void *){kernel_sum}, {4 * n}}}", params, q, dims(rows, 1, 1, k),
            f"{{t:{op.inputs.index(x)}}}", dims(k, 1, 1, n), weights, dims(1, 1, 1, n), bias, dims(rows, 1, 1, n), "{o:0}"]
    return Call(op.name, op.kind, "arm_fully_connected_per_channel_s8", args, reads=[x], writes=[op.outputs[0]],
                macs=rows * n * k, wrap="GD_CHECK_CMSIS", library="cmsis-nn")


BINDERS = {ConvParams: bind_conv}


def bind(g: Graph, op: Op, params: Any, namer: Namer) -> list[Call]:
    """CMSIS-NN where its integers are ours (module docstring), else our own kernels."""
    binder = BINDERS.get(type(params))
    call = binder(g, op, params, namer) if binder is not None else None
    if call is None:
        namer.arrays.clear()
        namer.structs.clear()
        return portable.bind(g, op, params, namer)
    return [call]


def functions_of(calls) -> list[str]:
    """The CMSIS-NN functions a list of calls needs (calls and their debug checks)."""
    import re

    names = {c.function for c in calls if c.library == "cmsis-nn"}
    for c in calls:
        for check in c.checks:
            names.update(re.findall(r"\b(arm_\w+)\s*\(", check))
    return sorted(names)
