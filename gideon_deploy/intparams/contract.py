"""Integer-only op parameters: the contract between quantization, the int8 interpreter and C.

The bottom of the intparams package: the dataclasses (their fields are the C
struct fields) and the constants of the arithmetic. Nothing here imports the
rest of the package.

The quantized graph (what quant/ produces and ``derive_params`` reads)
----------------------------------------------------------------------
- The same ops as the folded float IR (see ir.py): ONNX kinds with explicit
  attrs, ``clamp=(lo, hi)`` for a fused activation, ``Affine`` and ``L2Norm``.
- Every activation tensor (graph inputs and op outputs) has
  ``quant=QuantInfo(scale shape (), zero_point shape (), axis=None,
  dtype='int8'|'uint8')`` and ``tensor.dtype == quant.dtype``.
- Conv / ConvTranspose / Gemm / MatMul weights: constant int8 data, symmetric
  per output channel in [-127, 127]; QuantInfo axis = the output-channel axis
  (Conv 0, ConvTranspose 1, Gemm 0 with transB=1 else 1, MatMul 1), zp 0.
  Biases: int32 data, scale s_in * s_w per channel, zp 0 (taken as they are;
  a bias whose QuantInfo puts it on another grid is re-rounded onto s_in * s_w
  by ``derive_params``, so ``ConvParams.bias`` is always on the accumulator grid).
- Affine scale/bias, PRelu slopes, and constant operands of Add/Sub/Mul/Div/
  Min/Max/Concat: either float32 constants (no quant) or int8/uint8 data with
  a per-tensor QuantInfo (what quant/ produces). A per-channel (along axis 1)
  or scalar Affine/Mul/Add/Sub/Div constant is taken at its real value (float
  as is, quantized ones dequantized) and the op becomes a depthwise 1x1
  ``ConvParams`` (per channel: int8 weight w_c = round(a_c / s_w_c), int32
  bias); PRelu slopes become tables. Any other constant operand runs through
  the binary kernel: a quantized one as given, a float one quantized here per
  tensor (int8 symmetric, scale max|c| / 127).
- A fused ``clamp=(lo, hi)`` becomes integer bounds on the output:
  ``activation_min = sat(round_half_even(lo / s_out) + zp_out)`` (``-inf`` ->
  the storage minimum), likewise ``activation_max``.

Arithmetic (all integer at run time; see fixedpoint.py for ``requantize``)
-----------------------------------------------------------------------
- conv / depthwise / grouped / transpose / fully connected / Affine:
  ``acc = bias[c] + sum w * (x + input_offset)`` (int32; padding contributes
  nothing because padded x equals the zero point), then
  ``y = clamp(requantize(acc, output_multiplier[c], output_shift[c]) +
  output_offset, activation_min, activation_max)`` with
  M_c = s_in * s_w[c] / s_out. ``derive_params`` proves the worst-case
  accumulator fits int32 (sum |w| * 255 + |bias|).
- add / sub (TFLite): ``a_i = requantize((x_i + input_i_offset) << left_shift,
  input_i_multiplier, input_i_shift)``, ``raw = a_1 +/- a_2``, ``y =
  clamp(requantize(raw, output_multiplier, output_shift) + output_offset)``;
  left_shift = 20, M_i = s_i / (2 max(s_1, s_2)), M_out = 2 max(s_1, s_2) /
  (2^20 s_out).
- small accumulators get headroom: where an accumulator is at most A (a
  requant input 255, a product 255^2, a pool sum 255 n), ``left_shift = 30 -
  bit_length(A)`` and the multiplier is that of M / 2^left_shift; the kernel
  computes ``requantize(acc << left_shift, multiplier, shift)``. Without it the
  first rounding of the double rounding (SRDHM) would land on a coarse grid
  when M is not small; with it the result is round(acc * M) except within
  2^-20 LSB of a tie. Conv/FC accumulators are large and M small: no shift.
- mul: ``acc = (x_1 + input1_offset) * (x_2 + input2_offset)``, M = s_1 s_2 / s_out.
- min / max: both operands requantized to the output grid (as below), then compared.
- requant (concat inputs, pass-through ops, max pool): ``y = clamp(
  requantize((x + input_offset) << left_shift, multiplier, shift) + output_offset)``,
  M = s_in / s_out; ``identity`` when scales and zero points are equal (a copy).
- average pool: ``acc = sum (x + input_offset)`` over the window's real
  elements, ``y = requantize(acc << left_shift, count_multiplier[n],
  count_shift[n]) + output_offset`` with n the divisor (window size, or the real
  elements when count_include_pad=0), M_n = s_in / (n s_out): one rounding.
  Max pool: window max (padding never wins), then the requant. pad_bottom /
  pad_right include the extension that ceil_mode needs.
- resize linear: per axis ``index0, index1`` and ``weight1`` in Q10 (weight0 =
  1024 - weight1), computed in Python from the ONNX coordinate transform;
  ``acc = sum_{a,b} (x[a,b] + input_offset) wy_a wx_b`` (done separably, exact),
  ``y = requantize(acc << left_shift, multiplier, shift) + output_offset``,
  M = s_in / (s_out 2^20). Nearest: source indices (index0_h/_w) computed in
  Python, then the requant.
- ReduceMean/Sum/Max/Min over constant axes: as the global pools, count =
  number of reduced elements, M = s_in / (count s_out) for the mean.
- unary non-linear ops (Sigmoid, Tanh, HardSigmoid, HardSwish, LeakyRelu,
  PRelu, Relu, Clip, Elu, Abs, Neg, Exp, Log, Sqrt, Reciprocal, Floor, Ceil,
  Pow by a constant, Erf, Softplus): a 256-entry table
  ``table[x - qmin_in]`` computed once in float64 Python as
  ``sat(round_half_even(f(s_in (x - zp_in)) / s_out) + zp_out)`` clamped to the
  activation bounds; PRelu with per-channel slopes has one table per channel.
- softmax: ``d = max - x`` in [0, 255]; ``e = exp_table[d] =
  round(exp(-s_in d) 2^exp_bits)`` (int32, exp_bits chosen so N 2^exp_bits <
  2^31); ``sum = sum e`` (int32); then one reciprocal per vector,
  ``(m, sh) = recip(sum)``, and ``y = output_offset + requantize(e, m, sh)``,
  clamp. No 64-bit division anywhere (the reciprocal takes two 32-bit ones).
- L2 normalisation: ``v = x + input_offset``, ``ss = sum v^2`` (int32); ss
  normalised by an even shift, ``ss_n = ss << 2t`` in [2^30, 2^32), ``r =
  max(isqrt(ss_n) << (16 - t), min_norm)`` (a 16-bit exact square root: r is
  sqrt(ss) 2^16 to 16 significant bits; r = min_norm when ss = 0, min_norm =
  max(1, round(eps / s_in 2^16))), ``(m, sh) = recip(r)``, ``y = output_offset
  + sign(v) requantize(|v|, m, sh)``, clamp.
- ``recip(r)`` for 1 <= r < 2^32 (both ops): ``b = bitlen(r)``, ``d16`` = the
  top 16 bits of r (``r >> (b - 16)``, or ``r << (16 - b)`` when b < 16), ``m
  = floor(inv_norm 2^16 / d16)`` in (2^29, 2^31) (two 32-bit divisions: ``q1 =
  inv_norm / d16``, then the remainder's 16 bits), ``sh = min(recip_shift - b,
  23)``; ``inv_norm`` = inv_output_scale = round(2^16 / s_out) shifted to
  [2^29, 2^30) (exactly: a left shift by 30 - c, c = bitlen(inv_output_scale)
  <= 30), ``recip_shift`` = c - 15 (softmax: then sh <= 0 since sum >=
  2^exp_bits, which needs c <= exp_bits + 16) or c + 1 (L2; the cap 23 keeps
  255 << sh in int32 and only touches values that saturate anyway). The real
  multiplier is inv_output_scale / (sum 2^16), resp. inv_output_scale / r.

Every params dataclass below is frozen; field names are the C struct field
names. Arrays are numpy int32 (multipliers, shifts, biases, resize indices and
weights, the softmax exp table), int8/uint8 (weights, lookup tables, constant
operands) or int64 (Gather indices); everything else is a Python int/bool/str
or a tuple of ints. Every intermediate fits int32 (products inside the
requantize are int64 multiplications, never divisions).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


LEFT_SHIFT_ADD = 20


RESIZE_WEIGHT_BITS = 10


INV_SCALE_BITS = 16


L2_NORM_FRAC_BITS = 16


@dataclass(frozen=True, eq=False)
class RequantParams:
    """y = clamp(requantize((x + input_offset) << left_shift, multiplier, shift) + output_offset)."""

    input_offset: int
    left_shift: int
    output_offset: int
    multiplier: int
    shift: int
    activation_min: int
    activation_max: int
    identity: bool


@dataclass(frozen=True, eq=False)
class ConvParams:
    """Conv, depthwise, grouped and transposed conv, fully connected, Affine.

    kind: 'conv' | 'depthwise' | 'conv_transpose' | 'fully_connected'.
    weights (ONNX layout, int8): conv/depthwise (C_out, C_in/groups, kH, kW);
    conv_transpose (C_in, C_out/groups, kH, kW); fully_connected (N, K).
    pad_* are ONNX pads [top, left, bottom, right]; output_pad_* only for
    conv_transpose. depth_multiplier = C_out / C_in for depthwise.
    Affine, and Mul/Add/Sub/Div by a scalar or per-channel constant, also give a
    ConvParams: kind 'depthwise', weights (C, 1, 1, 1), groups C, applied along
    axis 1 of a tensor of any rank; the activation operand is the op's
    non-constant input (inputs[1] for ``c - x`` or ``c * x``).
    """

    kind: str
    input_offset: int
    output_offset: int
    output_multiplier: np.ndarray
    output_shift: np.ndarray
    activation_min: int
    activation_max: int
    weights: np.ndarray
    bias: np.ndarray
    stride_h: int = 1
    stride_w: int = 1
    dilation_h: int = 1
    dilation_w: int = 1
    pad_top: int = 0
    pad_left: int = 0
    pad_bottom: int = 0
    pad_right: int = 0
    groups: int = 1
    depth_multiplier: int = 1
    output_pad_h: int = 0
    output_pad_w: int = 0


@dataclass(frozen=True, eq=False)
class AddParams:
    """Add (subtract=False) or Sub (subtract=True), TFLite rescaling; inputN_const = int8 constant operand."""

    subtract: bool
    left_shift: int
    input1_offset: int
    input1_multiplier: int
    input1_shift: int
    input2_offset: int
    input2_multiplier: int
    input2_shift: int
    output_offset: int
    output_multiplier: int
    output_shift: int
    activation_min: int
    activation_max: int
    input1_const: np.ndarray | None = None
    input2_const: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class MulParams:
    """Elementwise Mul of two int8 operands (broadcasting): requantize(acc << left_shift, ...)."""

    left_shift: int
    input1_offset: int
    input2_offset: int
    output_offset: int
    output_multiplier: int
    output_shift: int
    activation_min: int
    activation_max: int
    input1_const: np.ndarray | None = None
    input2_const: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class MinMaxParams:
    """Elementwise Max (is_max) or Min: each operand requantized to the output grid, then compared."""

    is_max: bool
    input1: RequantParams
    input2: RequantParams
    input1_const: np.ndarray | None = None
    input2_const: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class ConcatParams:
    """Concat along axis; inputs[i] requantizes input i to the output's scale.

    activation_min/max: the output's clamp bounds, already applied by each input's requant.
    """

    axis: int
    inputs: tuple[RequantParams, ...]
    input_consts: tuple[np.ndarray | None, ...]
    activation_min: int
    activation_max: int


@dataclass(frozen=True, eq=False)
class MoveParams:
    """Data movement (no arithmetic beyond the requant).

    kind: 'reshape' (output_shape) | 'transpose' (perm) | 'depth_to_space' /
    'space_to_depth' (blocksize, mode 'DCR'|'CRD') | 'pad' (pads in ONNX order
    [x1_begin.., x1_end..], pad_mode 'constant'|'reflect'|'edge', pad_value in
    the input's integer domain) | 'slice' (starts, ends, steps per axis of the
    input, normalised: 0 <= start, end may be -1 for a negative step) |
    'gather' (axis, indices) | 'split' (axis, split sizes; one requant per output) |
    'expand' / 'tile' (output_shape; tile repeats = output_shape / input shape).
    """

    kind: str
    requant: tuple[RequantParams, ...]
    output_shape: tuple[int, ...] = ()
    perm: tuple[int, ...] = ()
    blocksize: int = 0
    mode: str = ""
    pads: tuple[int, ...] = ()
    pad_mode: str = "constant"
    pad_value: int = 0
    starts: tuple[int, ...] = ()
    ends: tuple[int, ...] = ()
    steps: tuple[int, ...] = ()
    axis: int = 0
    indices: np.ndarray | None = None
    split: tuple[int, ...] = ()


@dataclass(frozen=True, eq=False)
class PoolParams:
    """MaxPool (kind 'max', then requant) or AveragePool ('average', count tables)."""

    kind: str
    kernel_h: int
    kernel_w: int
    stride_h: int
    stride_w: int
    dilation_h: int
    dilation_w: int
    pad_top: int
    pad_left: int
    pad_bottom: int
    pad_right: int
    count_include_pad: bool
    left_shift: int
    input_offset: int
    output_offset: int
    activation_min: int
    activation_max: int
    requant: RequantParams | None = None
    count_multiplier: np.ndarray | None = None
    count_shift: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class GlobalPoolParams:
    """GlobalAveragePool ('average': sum over H*W then one requantize) or GlobalMaxPool ('max')."""

    kind: str
    count: int
    left_shift: int
    input_offset: int
    output_offset: int
    multiplier: int
    shift: int
    activation_min: int
    activation_max: int


@dataclass(frozen=True, eq=False)
class ReduceParams:
    """ReduceMean/Sum ('mean'/'sum': requantize(sum(x + input_offset) << left_shift)) or
    ReduceMax/Min ('max'/'min': reduce, then requantize(x + input_offset)) over ``axes``."""

    kind: str
    axes: tuple[int, ...]
    keepdims: bool
    count: int
    left_shift: int
    input_offset: int
    output_offset: int
    multiplier: int
    shift: int
    activation_min: int
    activation_max: int


@dataclass(frozen=True, eq=False)
class ResizeParams:
    """Resize of H and W. mode 'nearest': index_h/index_w; 'linear': index0/1 and Q10 weight1 per axis."""

    mode: str
    left_shift: int
    input_offset: int
    output_offset: int
    multiplier: int
    shift: int
    activation_min: int
    activation_max: int
    weight_bits: int
    index0_h: np.ndarray
    index1_h: np.ndarray
    weight1_h: np.ndarray
    index0_w: np.ndarray
    index1_w: np.ndarray
    weight1_w: np.ndarray
    requant: RequantParams | None = None


@dataclass(frozen=True, eq=False)
class LutParams:
    """y = table[x + table_offset] (table (256,)), or table[c, x + table_offset] with channel_axis=1."""

    table: np.ndarray
    table_offset: int
    channel_axis: int | None = None


def softmax_exp_bits(n: int) -> int:
    """Fraction bits of the softmax exp table for n terms: the largest b <= 30 with n 2^b < 2^31."""
    return min(30, int(math.floor(math.log2((2 ** 31 - 1) / max(1, n)))))


def softmax_support(n: int) -> float:
    """exp(-t) 2^b rounds to 0 for every t above this ((b + 1) ln 2): the table's support in logits."""
    return (softmax_exp_bits(n) + 1) * math.log(2.0)


@dataclass(frozen=True, eq=False)
class SoftmaxParams:
    axis: int
    exp_table: np.ndarray
    exp_bits: int
    inv_output_scale: int
    inv_scale_bits: int
    inv_norm: int
    recip_shift: int
    output_offset: int
    activation_min: int
    activation_max: int


@dataclass(frozen=True, eq=False)
class L2NormParams:
    axis: int
    input_offset: int
    min_norm: int
    norm_frac_bits: int
    inv_output_scale: int
    inv_scale_bits: int
    inv_norm: int
    recip_shift: int
    output_offset: int
    activation_min: int
    activation_max: int


PARAM_TYPES = (RequantParams, ConvParams, AddParams, MulParams, MinMaxParams, ConcatParams, MoveParams,
               PoolParams, GlobalPoolParams, ReduceParams, ResizeParams, LutParams, SoftmaxParams, L2NormParams)
