"""Every int8 op against the float64 reference (quantization error) and onnxruntime's QDQ run (<= 1 LSB)."""
from __future__ import annotations

import numpy as np
import pytest

from interp_cases import CASES, build_case
from interp_helpers import compare_all, quantized_case

# Each case carries a floor on the fraction of output elements identical to onnxruntime
# (0.9 unless the case says why); measured rates are printed by benchmarks/interp_agreement.py.


@pytest.mark.parametrize("name", sorted(CASES))
def test_op_matches_float_reference_and_onnxruntime(name):
    b, out, qkw, tol, min_exact = build_case(name)
    qg, params, q_inputs = quantized_case(b, out, **qkw)
    result = compare_all(qg, params, q_inputs)
    for tensor, r in result.items():
        assert r["max_ref"] <= tol, (name, tensor, r)
        assert r["max_ort"] <= 1, (name, tensor, r)
        assert r["exact_ort"] >= min_exact, (name, tensor, r)


def test_outputs_all_and_selected():
    b, out, qkw, _, _ = build_case("chain_conv_pool_concat_resize")
    qg, params, q_inputs = quantized_case(b, out, **qkw)
    from gideon_deploy.interp.int8 import run_int8
    everything = run_int8(qg, params, q_inputs, "all")
    assert set(everything) == {t.name for t in qg.activations()}
    only = run_int8(qg, params, q_inputs, ["c1"])
    np.testing.assert_array_equal(only["c1"], everything["c1"])
    assert all(v.dtype == np.int8 for v in everything.values())
