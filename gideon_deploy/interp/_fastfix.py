"""fixedpoint.requantize, computed with fewer numpy passes (same results, bit for bit).

With m >= 0 (quantize_multiplier never gives a negative m) the one saturating
case of SaturatingRoundingDoublingHighMul (both operands INT32_MIN) cannot
occur, and its "add the nudge, divide by 2^31 truncating toward zero" is
exactly ``(x*m + 2^30) >> 31`` (arithmetic shift): for x*m >= 0 the nudge is
2^30 and truncation is the floor; for t = x*m + 1 - 2^30 < 0, truncation is
ceil(t / 2^31) = floor((t + 2^31 - 1) / 2^31) = (x*m + 2^30) >> 31. So SRDHM is
round(x*m / 2^31) with ties toward +inf, in three passes instead of ten.
RoundingDivideByPOT is unchanged. tests/interp/test_interp_fastfix.py checks
equality with fixedpoint.requantize on random and edge values.
"""
from __future__ import annotations

import numpy as np

from ..errors import InternalError
from ..fixedpoint import INT32_MAX, INT32_MIN


def requantize(acc: np.ndarray, m, shift) -> np.ndarray:
    """fixedpoint.requantize(acc, m, shift) for m >= 0; int64 result."""
    acc = np.asarray(acc, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    shift = np.asarray(shift, dtype=np.int64)
    if m.size and int(m.min()) < 0:
        raise InternalError("requantize: negative multiplier")
    if shift.ndim == 0 or np.all(shift == shift.flat[0]):  # one shift: scalar shifts are cheaper
        s = int(shift.flat[0]) if shift.size else 0
        left, right = max(s, 0), max(-s, 0)
    else:
        left, right = np.maximum(shift, 0), np.maximum(-shift, 0)
    x = acc << left if np.any(left) else acc
    if x.size and (int(x.min()) < INT32_MIN or int(x.max()) > INT32_MAX):
        raise InternalError("requantize: accumulator times 2^left_shift overflows int32")
    high = (x * m + (1 << 30)) >> 31
    if np.ndim(right) == 0 and right == 0:
        return high
    mask = (np.int64(1) << right) - 1
    threshold = (mask >> 1) + (high < 0)
    return (high >> right) + ((high & mask) > threshold)
