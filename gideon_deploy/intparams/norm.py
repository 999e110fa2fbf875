"""derive_params for Softmax (exp table) and L2 normalisation (16-bit isqrt), each with one
fixed-point reciprocal per vector (contract.py: recip); no 64-bit division.
"""
from __future__ import annotations

import numpy as np

from ..errors import UnsupportedModelError
from ..fixedpoint import INT32_MAX
from ..ir import Graph, Op
from .common import activation_bounds, io_quant, scale_of, zp_of
from .contract import INV_SCALE_BITS, L2_NORM_FRAC_BITS, L2NormParams, SoftmaxParams, softmax_exp_bits


def derive_softmax(g: Graph, op: Op) -> SoftmaxParams:
    qi, qo = io_quant(g, op)
    shape = g.tensor(op.inputs[0]).shape
    axis = int(op.attrs.get("axis", -1)) % len(shape)
    n = shape[axis]
    exp_bits = softmax_exp_bits(n)
    d = np.arange(256, dtype=np.float64)
    table = np.floor(np.exp(-scale_of(qi) * d) * (1 << exp_bits) + 0.5).astype(np.int64)
    lo, hi = activation_bounds(op, qo)
    inv = int(round((1 << INV_SCALE_BITS) / scale_of(qo)))
    c = inv.bit_length()
    if c > min(30, exp_bits + INV_SCALE_BITS):
        raise UnsupportedModelError(f"op {op.name!r}: output scale {scale_of(qo)} too small for Softmax over {n} "
                                    f"elements (the reciprocal needs 2^16 / scale < 2^{min(30, exp_bits + 16)})")
    if c < 15:
        raise UnsupportedModelError(f"op {op.name!r}: output scale {scale_of(qo)} too large for Softmax (above 4)")
    return SoftmaxParams(axis=axis, exp_table=table.astype(np.int32), exp_bits=exp_bits,
                         inv_output_scale=inv, inv_scale_bits=INV_SCALE_BITS, inv_norm=inv << (30 - c),
                         recip_shift=c - 15, output_offset=zp_of(qo), activation_min=lo, activation_max=hi)


def derive_l2norm(g: Graph, op: Op) -> L2NormParams:
    qi, qo = io_quant(g, op)
    shape = g.tensor(op.inputs[0]).shape
    axis = int(op.attrs.get("axis", 1)) % len(shape)
    if shape[axis] * 255 * 255 > INT32_MAX:
        raise UnsupportedModelError(f"op {op.name!r}: L2Norm over {shape[axis]} elements overflows int32")
    eps = float(op.attrs.get("eps", 1e-12))
    min_norm = max(1, int(round(eps / scale_of(qi) * (1 << L2_NORM_FRAC_BITS))))
    inv = int(round((1 << INV_SCALE_BITS) / scale_of(qo)))
    if not 1 <= inv < 2 ** 30:
        raise UnsupportedModelError(f"op {op.name!r}: output scale {scale_of(qo)} out of range for L2Norm "
                                    "(2^16 / scale must be in [1, 2^30))")
    if min_norm >= 2 ** 31:
        raise UnsupportedModelError(f"op {op.name!r}: eps {eps} too large for the input scale of L2Norm")
    c = inv.bit_length()
    lo, hi = activation_bounds(op, qo)
    return L2NormParams(axis=axis, input_offset=-zp_of(qi), min_norm=min_norm,
                        norm_frac_bits=L2_NORM_FRAC_BITS, inv_output_scale=inv,
                        inv_scale_bits=INV_SCALE_BITS, inv_norm=inv << (30 - c), recip_shift=c + 1,
                        output_offset=zp_of(qo),
                        activation_min=lo, activation_max=hi)
