"""A whole model with an in-place concat and an in-place element-wise op, compiled to C and run on the host.

The model (onnx.helper, seeded weights): image -> conv3x3+relu r -> two branches a
(conv3x3+relu) and b (conv1x1+relu) -> y = Concat(a, b) along H -> s = Sigmoid(y) ->
conv1x1 out. In NHWC, a concat along H is two contiguous byte ranges, so the planner
lets conv a write rows 0..11 of y and conv b rows 12..23, and the Sigmoid overwrites y,
which dies there. Two sources: the float model (compile calibrates it and gives the concat's
inputs y's grid) and a QDQ export of it with b on twice y's scale (the concat then
requantizes b's rows in place, element by element). Peak by
hand: r + y = 1536 + 3072 = 4608 B, against a + b + y = 6144 B when copying.

Oracle: `compile --verify host` runs the generated C (arena offsets as planned, so a,
b, y and s share bytes) against the int8 interpreter (which shares nothing): bit-exact.
The plan must record the in-place placements, so the test fails if they are turned off.
"""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from gideon_deploy.frontend import load_model
from gideon_deploy.pipeline import compile_model
from gideon_deploy.quant import export_qdq, import_qdq
from tests.codegen.tiny import conv_node

pytestmark = pytest.mark.cc

H, W, C = 12, 16, 8


def inplace_model(seed: int = 7) -> onnx.ModelProto:
    rng = np.random.default_rng(seed)
    inits: list = []
    nodes = [
        conv_node("c0", "image", "c0o", (C, 3, 3, 3), rng, inits),
        helper.make_node("Relu", ["c0o"], ["r"], name="relu0"),
        conv_node("ca", "r", "cao", (C, C, 3, 3), rng, inits),
        helper.make_node("Relu", ["cao"], ["a"], name="relu_a"),
        conv_node("cb", "r", "cbo", (C, C, 1, 1), rng, inits, pad=0),
        helper.make_node("Relu", ["cbo"], ["b"], name="relu_b"),
        helper.make_node("Concat", ["a", "b"], ["y"], name="concat", axis=2),
        helper.make_node("Sigmoid", ["y"], ["s"], name="sigmoid"),
        conv_node("co", "s", "out", (4, C, 1, 1), rng, inits, pad=0),
    ]
    graph = helper.make_graph(nodes, "inplace_concat",
                              [helper.make_tensor_value_info("image", TensorProto.FLOAT, (1, 3, H, W))],
                              [helper.make_tensor_value_info("out", TensorProto.FLOAT, (1, 4, 2 * H, W))], inits)
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])


def qdq_with_own_grids(tmp_path) -> Path:
    """The model quantized and exported as QDQ with b on twice y's scale: the concat requantizes b."""
    from gideon_deploy.passes import fold_model
    from tests.codegen.tiny import quantize_for_test

    onnx.save(inplace_model(), str(tmp_path / "float.onnx"))
    qgraph, _ = quantize_for_test(fold_model(load_model(str(tmp_path / "float.onnx"))))
    b = qgraph.tensors["b"]
    wider = replace(b.quant, scale=(b.quant.scale * 2).astype(np.float32))
    qgraph = qgraph.replace(tensors={**qgraph.tensors, "b": b.replace(quant=wider)})
    path = tmp_path / "inplace.qdq.onnx"
    onnx.save(export_qdq(qgraph), str(path))
    return path


@pytest.mark.parametrize("source", ["float", "qdq"], ids=["float_calibrated", "qdq_own_grids"])
def test_inplace_concat_and_sigmoid_compile_bit_exact_on_the_host(tmp_path, source):
    path = tmp_path / "inplace.onnx"
    if source == "float":
        onnx.save(inplace_model(), str(path))
    else:
        path = qdq_with_own_grids(tmp_path)
    summary = compile_model(path, tmp_path / "build", samples=4, tile="off", verify_on="host", log=lambda s: None)
    assert summary["verification"]["identical"] is True
    if source == "float":
        grids = json.loads((tmp_path / "build" / "quant_report.json").read_text())["tensors"]
        assert grids["b"]["scale"] == grids["y"]["scale"]
    else:   # what compile imported (the import keeps every grid)
        imported = import_qdq(load_model(str(path))).tensors
        assert float(imported["b"].quant.scale) == pytest.approx(2 * float(imported["y"].quant.scale), rel=1e-6)

    plan = json.loads((tmp_path / "build" / "plan.json").read_text())
    notes, tensors = plan["notes"], plan["tensors"]
    assert notes["inplace_concat_inputs"] == ["a", "b"]
    assert notes["inplace_elementwise_outputs"] == ["s"]
    y = tensors["y"]
    assert tensors["a"]["alias_of"] == "y" and tensors["a"]["offset"] == y["offset"]
    assert tensors["b"]["alias_of"] == "y" and tensors["b"]["offset"] == y["offset"] + H * W * C
    assert tensors["s"]["offset"] == y["offset"] and tensors["s"]["alias_of"] is not None
    assert plan["activations_peak_bytes"] == (H * W * C) + 2 * (H * W * C)   # r + y, by hand
