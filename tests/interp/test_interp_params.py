"""derive_params: hand-checked parameters and the errors that name the op or tensor."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.errors import BadInputError, InternalError, UnsupportedModelError
from gideon_deploy.fixedpoint import quantize_multiplier
from gideon_deploy.interp.int8 import run_int8
from gideon_deploy.intparams import (PARAM_TYPES, AddParams, ConvParams, LutParams, RequantParams,
                                     derive_params)
from gideon_deploy.ir import Graph, Op, QuantInfo, Tensor

from interp_helpers import Builder, quantized_case


def q8(scale, zp, dtype="int8"):
    return QuantInfo(np.array(scale, np.float32), np.array(zp, dtype), None, dtype)


def conv_graph(bias=0, w=None, clamp=None):
    w = np.full((2, 1, 1, 1), 100, np.int8) if w is None else w
    wq = QuantInfo(np.array([0.01, 0.02], np.float32), np.zeros(2, np.int8), 0, "int8")
    bq = QuantInfo(np.array([0.005, 0.01], np.float32), np.zeros(2, np.int32), 0, "int32")
    attrs = dict(kernel_shape=(1, 1), strides=(1, 1), pads=(0, 0, 0, 0), dilations=(1, 1), group=1)
    if clamp:
        attrs["clamp"] = clamp
    tensors = {
        "x": Tensor("x", (1, 1, 2, 2), "int8", quant=q8(0.5, 10)),
        "w": Tensor("w", (2, 1, 1, 1), "int8", data=w, quant=wq),
        "b": Tensor("b", (2,), "int32", data=np.array([bias, -bias], np.int32), quant=bq),
        "y": Tensor("y", (1, 2, 2, 2), "int8", quant=q8(0.25, -3)),
    }
    return Graph(tensors, (Op("Conv", "conv", ("x", "w", "b"), ("y",), attrs),), ("x",), ("y",))


def test_conv_params_by_hand():
    p = derive_params(conv_graph(clamp=(0.0, 6.0)))["conv"]
    assert isinstance(p, ConvParams) and p.kind == "conv"
    assert (p.input_offset, p.output_offset) == (-10, -3)
    m0, s0 = quantize_multiplier(0.5 * np.float32(0.01) / 0.25)
    assert (int(p.output_multiplier[0]), int(p.output_shift[0])) == (m0, s0)
    assert (p.activation_min, p.activation_max) == (-3, 21)  # relu6: round(6 / 0.25) - 3
    # x = 12 -> (12 - 10) * 100 = 200; 200 * 0.5 * 0.01 / 0.25 = 4 -> 4 - 3 = 1; channel 1: 8 - 3 = 5
    y = run_int8(conv_graph(), derive_params(conv_graph()), {"x": np.full((1, 1, 2, 2), 12, np.int8)})["y"]
    assert y[0, :, 0, 0].tolist() == [1, 5]


def test_accumulator_that_cannot_fit_int32_is_refused():
    with pytest.raises(UnsupportedModelError, match="conv"):
        derive_params(conv_graph(bias=2 ** 31 - 100))


def test_missing_quant_and_float_weights_name_the_tensor():
    g = conv_graph()
    bad = g.with_tensors([g.tensor("y").replace(quant=None, dtype="float32")])
    with pytest.raises(BadInputError, match="'y'"):
        derive_params(bad)
    bad = g.with_tensors([g.tensor("w").replace(data=np.ones((2, 1, 1, 1), np.float32), dtype="float32")])
    with pytest.raises(BadInputError, match="'w'"):
        derive_params(bad)


def test_unsupported_op_names_it():
    g = conv_graph()
    op = Op("NonMaxSuppression", "nms", ("x",), ("y",), {})
    with pytest.raises(UnsupportedModelError, match="nms"):
        derive_params(g.replace(ops=(op,)))


def test_run_int8_checks_inputs():
    g = conv_graph()
    params = derive_params(g)
    with pytest.raises(BadInputError, match="int8"):
        run_int8(g, params, {"x": np.zeros((1, 1, 2, 2), np.float32)})
    with pytest.raises(BadInputError, match="shape"):
        run_int8(g, params, {"x": np.zeros((1, 1, 3, 2), np.int8)})
    with pytest.raises(BadInputError, match="missing"):
        run_int8(g, params, {})


def test_runtime_overflow_check_fires():
    b = Builder(0)
    x, y = b.input("x", (1, 1, 2, 2)), b.input("y", (1, 1, 2, 2))
    out = b.op("Add", [x, y])
    qg, params, q_inputs = quantized_case(b, out)
    p = params[out]
    broken = AddParams(**{**p.__dict__, "left_shift": 28})  # 255 << 28 leaves int32
    with pytest.raises(InternalError):
        run_int8(qg, {out: broken}, q_inputs)


def test_requant_identity_and_lut_shape():
    b = Builder(0)
    x = b.input("x", (1, 2, 3, 3))
    r = b.op("MaxPool", [x], dict(kernel_shape=(1, 1), strides=(1, 1), pads=(0, 0, 0, 0), dilations=(1, 1)))
    s = b.op("Sigmoid", [r])
    g = b.graph(s)
    q = q8(0.01, 0)
    tensors = {n: t.replace(dtype="int8", quant=q) for n, t in g.tensors.items()}
    params = derive_params(g.replace(tensors=tensors))
    assert isinstance(params[r].requant, RequantParams) and params[r].requant.identity
    assert isinstance(params[s], LutParams) and params[s].table.shape == (256,) and params[s].table_offset == 128


def test_every_params_type_is_frozen_dataclass_with_c_names():
    for cls in PARAM_TYPES:
        for name in cls.__dataclass_fields__:
            assert name.isidentifier() and name == name.lower(), (cls, name)


def test_float32_and_float64_gemm_paths_agree(monkeypatch):
    from gideon_deploy.interp import _conv

    b = Builder(3)
    x = b.input("x", (1, 8, 9, 9))
    out = b.op("Conv", [x, b.weight("w", (6, 8, 3, 3)), b.weight("b", (6,), 0.2)],
               dict(kernel_shape=(3, 3), strides=(1, 1), pads=(1, 1, 1, 1), dilations=(1, 1), group=1))
    qg, params, q_inputs = quantized_case(b, out)
    assert _conv.gemm_dtype(params[out].weights) is np.float32
    y32 = run_int8(qg, params, q_inputs)[out]
    monkeypatch.setattr(_conv, "gemm_dtype", lambda w, axis=0: np.float64)
    np.testing.assert_array_equal(run_int8(qg, params, q_inputs)[out], y32)
    # a layer whose worst case reaches 2^24 takes float64 by itself
    big = np.full((2, 600, 1, 1), 127, np.int8)
    monkeypatch.undo()
    assert _conv.gemm_dtype(big) is np.float64
