"""gd_requantize (templates/kernels/gd_common.h) against gideon_deploy.fixedpoint, bit for bit.

The C is built once with ASan/UBSan and fed (acc, m, shift) triples on stdin.
"""
from __future__ import annotations

import subprocess

import numpy as np
import pytest

from gideon_deploy import fixedpoint as fp
from gideon_deploy.codegen.toolchain import SANITIZER_ENV, compile_host
from gideon_deploy.paths import templates_dir

pytestmark = pytest.mark.cc
HERE = __import__("pathlib").Path(__file__).parent


@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    out = tmp_path_factory.mktemp("requant") / "requant"
    return compile_host([HERE / "requant_harness.c"], out, include=[templates_dir() / "kernels"])


def run_c(harness, acc, m, shift):
    text = "".join(f"{a} {b} {c}\n" for a, b, c in zip(acc, m, shift))
    env = dict(__import__("os").environ, **SANITIZER_ENV)
    proc = subprocess.run([str(harness)], input=text, capture_output=True, text=True, env=env, check=True)
    return np.array([[int(v) for v in line.split()] for line in proc.stdout.splitlines()], dtype=np.int64)


def python_columns(acc, m, shift):
    acc, m, shift = (np.asarray(v, dtype=np.int64) for v in (acc, m, shift))
    req = fp.requantize(acc, m, shift)
    srdhm = fp.saturating_rounding_doubling_high_mul(acc, m)
    rdp = fp.rounding_divide_by_pot(acc, np.abs(shift))
    return np.stack([req, srdhm, rdp], axis=1)


HAND = [  # acc, m, shift: ties, negative ties, big shifts, zero multiplier, extremes
    (5, 1 << 30, 0), (-5, 1 << 30, 0), (3, 1 << 30, -1), (-3, 1 << 30, -1),
    (1, 1 << 30, 0), (-1, 1 << 30, 0), (100, 1518500250, -7), (-100, 1518500250, -7),
    (fp.INT32_MAX, fp.INT32_MAX, 0), (fp.INT32_MIN, fp.INT32_MAX, 0), (fp.INT32_MIN, fp.INT32_MIN, 0),
    (12345, 0, 0), (7, 1 << 30, 3), (-7, 2 ** 31 - 1, 2), (fp.INT32_MIN, 1 << 30, -31),
    (fp.INT32_MAX, 1 << 30, -31), (-(2 ** 30), 1 << 30, -30), (2 ** 30, 1 << 30, -30),
]


def test_hand_values(harness):
    acc, m, shift = zip(*HAND)
    np.testing.assert_array_equal(run_c(harness, acc, m, shift), python_columns(acc, m, shift))


def test_hand_value_worked_out(harness):
    # 100 * 0.7071 * 2^-7 = 0.5524 -> 1 and -1. Double rounding shows at M = 0.25 (m = 2^30,
    # shift -1): SRDHM(5, 2^30) = round(2.5) = 3 (ties up), then 3 / 2 -> 2, so 1.25 -> 2;
    # SRDHM(-5, 2^30) = trunc(-2.9999) = -2, then -2 / 2 = -1.
    out = run_c(harness, [100, -100, 5, -5], [1518500250] * 2 + [1 << 30] * 2, [-7, -7, -1, -1])
    assert out[:, 0].tolist() == [1, -1, 2, -1]


def test_random_values(harness):
    rng = np.random.default_rng(6)
    n = 20000
    shift = rng.integers(-31, 31, n)
    m = rng.integers(1 << 30, 1 << 31, n)
    left = np.maximum(shift, 0)
    bound = (np.int64(1) << (31 - left)) - 1
    acc = (rng.uniform(-1, 1, n) * bound).astype(np.int64)
    acc[::7] = rng.integers(-300, 300, acc[::7].size)  # small accumulators: where ties happen
    acc = np.clip(acc, -bound, bound)
    np.testing.assert_array_equal(run_c(harness, acc, m, shift), python_columns(acc, m, shift))


def test_real_multipliers(harness):
    rng = np.random.default_rng(7)
    reals = np.exp(rng.uniform(np.log(1e-6), np.log(8.0), 2000))
    m, shift = fp.quantize_multiplier_array(reals)
    acc = rng.integers(-(1 << 20), 1 << 20, reals.size)
    got = run_c(harness, acc, m, shift)[:, 0]
    np.testing.assert_array_equal(got, fp.requantize(acc, m, shift))
    assert np.max(np.abs(got - np.round(acc * reals))) <= 1
