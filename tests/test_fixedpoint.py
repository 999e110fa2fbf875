"""Hand-worked values of the requantization rule (fixedpoint.py), including every rounding tie."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.errors import InternalError
from gideon_deploy.fixedpoint import (INT32_MAX, INT32_MIN, check_int32, quantize_multiplier,
                                      quantize_multiplier_array, requantize, rounding_divide_by_pot,
                                      saturating_rounding_doubling_high_mul)

HALF = 1 << 30  # m for a mantissa of exactly 0.5


@pytest.mark.parametrize("real, expected", [
    (0.5, (HALF, 0)),                     # 0.5 = 2^30 * 2^(0-31)
    (1.0, (HALF, 1)),                     # frexp(1) = (0.5, 1)
    (2.0, (HALF, 2)),
    (0.75, (1610612736, 0)),              # 0.75 * 2^31
    (0.1, (1717986918, -3)),              # 0.8 * 2^31 = 1717986918.4 -> 1717986918
    (0.0, (0, 0)),
    (1.0 - 2.0 ** -40, (HALF, 1)),        # mantissa rounds up to 2^31: renormalised
    (2.0 ** -40, (0, 0)),                 # below 2^-32: everything rounds to 0
])
def test_quantize_multiplier_hand_values(real, expected):
    assert quantize_multiplier(real) == expected


def test_quantize_multiplier_rejects_negative_and_huge():
    with pytest.raises(InternalError):
        quantize_multiplier(-0.5)
    with pytest.raises(InternalError):
        quantize_multiplier(float("nan"))
    with pytest.raises(InternalError):
        quantize_multiplier(2.0 ** 31)


def test_quantize_multiplier_array_matches_scalar():
    reals = np.array([[0.5, 0.1], [0.75, 2.0]])
    m, s = quantize_multiplier_array(reals)
    assert m.dtype == np.int32 and m.shape == (2, 2)
    assert m.tolist() == [[HALF, 1717986918], [1610612736, HALF]]
    assert s.tolist() == [[0, -3], [0, 2]]


# SRDHM rounds half toward +inf: with m = 2^30 it computes round(a / 2) ties up.
@pytest.mark.parametrize("a, expected", [(1, 1), (3, 2), (-1, 0), (-3, -1), (2, 1), (-2, -1), (0, 0)])
def test_srdhm_ties_toward_plus_infinity(a, expected):
    assert int(saturating_rounding_doubling_high_mul(np.int64(a), np.int64(HALF))) == expected


def test_srdhm_saturates_the_one_overflow_case():
    assert int(saturating_rounding_doubling_high_mul(INT32_MIN, INT32_MIN)) == INT32_MAX


# RoundingDivideByPOT rounds half away from zero.
@pytest.mark.parametrize("x, e, expected", [
    (1, 1, 1), (-1, 1, -1), (3, 1, 2), (-3, 1, -2), (5, 2, 1), (6, 2, 2), (-6, 2, -2), (-5, 2, -1),
    (7, 0, 7), (-7, 0, -7), (0, 5, 0),
])
def test_rounding_divide_by_pot_half_away_from_zero(x, e, expected):
    assert int(rounding_divide_by_pot(np.int64(x), np.int64(e))) == expected


@pytest.mark.parametrize("acc, m, shift, expected", [
    (3, HALF, 0, 2),            # 1.5 -> 2
    (1, HALF, 0, 1),            # 0.5 -> 1 (tie toward +inf in SRDHM)
    (-1, HALF, 0, 0),           # -0.5 -> 0 (tie toward +inf)
    (-3, HALF, 0, -1),          # -1.5 -> -1
    (2, HALF, -1, 1),           # 0.5: high = 1, 1/2 -> 1 (away from zero)
    (-2, HALF, -1, -1),         # -0.5: high = -1, -1/2 -> -1 (away from zero)
    (6, HALF, -1, 2),           # 1.5
    (-6, HALF, -1, -2),         # -1.5
    (1, HALF, -1, 1),           # 0.25 -> 1: double rounding (high rounds 0.5 up, then 0.5 away)
    (5, HALF, -1, 2),           # 1.25 -> 2: double rounding again
    (-1, HALF, -1, 0),          # -0.25 -> 0
    (3, HALF, 2, 6),            # M = 2: left shift by 2 then * 0.5
    (100, 1717986918, -3, 10),  # M = 0.1
    (-25, 1717986918, -3, -3),  # -2.5 -> -3: high = -20, -20/8 away from zero
    (0, 0, 0, 0),
])
def test_requantize_hand_values(acc, m, shift, expected):
    assert int(requantize(np.int64(acc), m, shift)) == expected


def test_requantize_broadcasts_per_channel():
    acc = np.array([[3, 3], [-6, 100]], dtype=np.int64)
    m = np.array([HALF, 1717986918])
    s = np.array([0, -3])
    assert requantize(acc, m, s).tolist() == [[2, 0], [-3, 10]]


def test_requantize_left_shift_overflow_is_caught():
    with pytest.raises(InternalError):
        requantize(np.int64(1 << 30), HALF, 2)


def test_check_int32():
    check_int32(np.array([INT32_MIN, INT32_MAX], dtype=np.int64), "ok")
    with pytest.raises(InternalError, match="conv1"):
        check_int32(np.array([INT32_MAX + 1], dtype=np.int64), "conv1")
