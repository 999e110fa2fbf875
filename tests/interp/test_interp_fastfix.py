"""The interpreter's requantize equals fixedpoint.requantize bit for bit."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gideon_deploy.fixedpoint import INT32_MAX, INT32_MIN, quantize_multiplier, requantize
from gideon_deploy.interp._fastfix import requantize as fast


@settings(max_examples=50, deadline=None)
@given(log_m=st.floats(-32, 8), seed=st.integers(0, 2 ** 16))
def test_fast_requantize_equals_reference(log_m, seed):
    m, s = quantize_multiplier(2.0 ** log_m)
    rng = np.random.default_rng(seed)
    bound = max(1, (INT32_MAX >> max(s, 0)))
    acc = rng.integers(-bound, bound, size=2000, dtype=np.int64)
    acc[:4] = [0, 1, -1, bound - 1]
    np.testing.assert_array_equal(fast(acc, m, s), requantize(acc, m, s))


def test_fast_requantize_per_channel_and_edges():
    rng = np.random.default_rng(0)
    reals = 2.0 ** rng.uniform(-20, 2, size=7)
    pairs = [quantize_multiplier(r) for r in reals]
    m = np.array([p[0] for p in pairs]).reshape(1, 7, 1)
    s = np.array([p[1] for p in pairs]).reshape(1, 7, 1)
    acc = rng.integers(-(2 ** 28), 2 ** 28, size=(3, 7, 50))
    np.testing.assert_array_equal(fast(acc, m, s), requantize(acc, m, s))
    ties = np.arange(-64, 65, dtype=np.int64)  # every tie of M = 1/2, 1/4, 1/8
    for shift in (0, -1, -2):
        np.testing.assert_array_equal(fast(ties, 1 << 30, shift), requantize(ties, 1 << 30, shift))
    edge = np.array([INT32_MIN, INT32_MAX, INT32_MIN + 1], dtype=np.int64)
    np.testing.assert_array_equal(fast(edge, INT32_MAX, 0), requantize(edge, INT32_MAX, 0))
    np.testing.assert_array_equal(fast(edge, 0, 0), requantize(edge, 0, 0))
