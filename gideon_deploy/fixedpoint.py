"""Requantization arithmetic: the one rounding rule every int8 op uses.

A real multiplier M > 0 (e.g. s_in * s_w / s_out) is represented as

    M = m * 2^(shift - 31),   m an int32 in [2^30, 2^31),  shift an int

(``quantize_multiplier``). ``requantize(acc, m, shift)`` computes round(acc * M)
for an int32 accumulator with TFLite / CMSIS-NN's "double rounding":

    left  = max(shift, 0),  right = max(-shift, 0)
    x     = acc * 2^left                                  (must fit int32)
    high  = SaturatingRoundingDoublingHighMul(x, m)       (round to nearest, ties toward +inf)
          = saturate((x * m + nudge) / 2^31 truncated),   nudge = 2^30 if x*m >= 0 else 1 - 2^30
    out   = RoundingDivideByPOT(high, right)              (round half away from zero)
          = (high >> right) + (remainder > threshold)
            with mask = 2^right - 1, remainder = high & mask,
            threshold = (mask >> 1) + (1 if high < 0 else 0)

Exactly this sequence runs in templates/kernels (gd_requantize) and must stay
in sync: both are tested against the same hand-worked values. Only integer
numpy operations on int64 are used, so the results do not depend on the
platform's floating point.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import InternalError

INT32_MIN = -(2 ** 31)
INT32_MAX = 2 ** 31 - 1


def quantize_multiplier(real: float) -> tuple[int, int]:
    """Split a positive real multiplier into (m, shift) with M = m * 2^(shift-31).

    m is in [2^30, 2^31). Zero maps to (0, 0). Negative multipliers are rejected:
    the NPU format has positive scales only.
    """
    real = float(real)
    if real < 0 or not math.isfinite(real):
        raise InternalError(f"requantization multiplier must be finite and >= 0, got {real}")
    if real == 0.0:
        return 0, 0
    mantissa, exponent = math.frexp(real)  # real = mantissa * 2^exponent, mantissa in [0.5, 1)
    m = int(round(mantissa * (1 << 31)))
    if m == (1 << 31):
        m //= 2
        exponent += 1
    if exponent < -31:  # too small to matter: everything rounds to 0
        return 0, 0
    if exponent > 30:
        raise InternalError(f"requantization multiplier {real} is too large")
    return m, exponent


def quantize_multiplier_array(reals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """quantize_multiplier over an array; returns int32 arrays (m, shift)."""
    pairs = [quantize_multiplier(float(r)) for r in np.asarray(reals, dtype=np.float64).ravel()]
    m = np.array([p[0] for p in pairs], dtype=np.int32).reshape(np.shape(reals))
    s = np.array([p[1] for p in pairs], dtype=np.int32).reshape(np.shape(reals))
    return m, s


def saturating_rounding_doubling_high_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """TFLite's SaturatingRoundingDoublingHighMul on int32 values (as int64 arrays)."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    overflow = (a == INT32_MIN) & (b == INT32_MIN)
    ab = a * b
    nudge = np.where(ab >= 0, 1 << 30, 1 - (1 << 30))
    total = ab + nudge
    # C's int64 division by 2^31 truncates toward zero.
    high = np.where(total >= 0, total >> 31, -((-total) >> 31))
    return np.where(overflow, INT32_MAX, high).astype(np.int64)


def rounding_divide_by_pot(x: np.ndarray, exponent: np.ndarray) -> np.ndarray:
    """TFLite's RoundingDivideByPOT: x / 2^exponent rounded half away from zero."""
    x = np.asarray(x, dtype=np.int64)
    exponent = np.asarray(exponent, dtype=np.int64)
    mask = (np.int64(1) << exponent) - 1
    remainder = x & mask
    threshold = (mask >> 1) + (x < 0).astype(np.int64)
    return (x >> exponent) + (remainder > threshold).astype(np.int64)


def requantize(acc: np.ndarray, m: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """round(acc * m * 2^(shift-31)) with double rounding; acc, m, shift broadcast.

    Returns int64 values (not yet offset or clamped). Raises if acc << left
    would leave int32, which the C kernel could not represent.
    """
    acc = np.asarray(acc, dtype=np.int64)
    shift = np.asarray(shift, dtype=np.int64)
    left = np.maximum(shift, 0)
    right = np.maximum(-shift, 0)
    x = acc << left
    if x.size and (x.min() < INT32_MIN or x.max() > INT32_MAX):
        raise InternalError("requantize: accumulator times 2^left_shift overflows int32")
    high = saturating_rounding_doubling_high_mul(x, np.asarray(m, dtype=np.int64))
    return rounding_divide_by_pot(high, right)


def check_int32(acc: np.ndarray, where: str) -> None:
    """Raise InternalError when an accumulator does not fit int32 (the C kernels' type)."""
    if acc.size and (int(acc.min()) < INT32_MIN or int(acc.max()) > INT32_MAX):
        raise InternalError(f"{where}: int32 accumulator overflow "
                            f"(range {int(acc.min())}..{int(acc.max())})")
