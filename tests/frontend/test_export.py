"""export_onnx of the IR's own conventions (clamp, Affine, L2Norm) and of the zoo models."""
from __future__ import annotations

import math

import numpy as np
import onnx
import pytest

from gideon_deploy.frontend import export_onnx, run_float
from gideon_deploy.ir import Graph, Op, Tensor
from tests.frontend.onnx_build import check_round_trip

RNG = np.random.default_rng(11)


def _graph(ops, tensors, inputs=("x",), outputs=("y",)):
    return Graph(tensors={t.name: t for t in tensors}, ops=tuple(ops), inputs=inputs, outputs=outputs).verify()


def _x(shape=(1, 3, 5, 6)):
    return RNG.standard_normal(shape).astype(np.float32)


@pytest.mark.parametrize("clamp,expect", [((0.0, math.inf), "Relu"), ((0.0, 6.0), "Clip"),
                                          ((-math.inf, 0.5), "Clip"), ((-1.0, 1.0), "Clip")])
def test_clamp_on_conv(clamp, expect):
    weight = RNG.standard_normal((4, 3, 3, 3)).astype(np.float32)
    conv = Op("Conv", "conv", ("x", "w"), ("y",), dict(kernel_shape=(3, 3), strides=(1, 1), dilations=(1, 1),
                                                     pads=(1, 1, 1, 1), group=1, clamp=clamp, act=expect))
    graph = _graph([conv], [Tensor("x", (1, 3, 5, 6)), Tensor("w", weight.shape, data=weight),
                            Tensor("y", (1, 4, 5, 6))])
    model = export_onnx(graph)
    onnx.checker.check_model(model, full_check=True)
    assert [n.op_type for n in model.graph.node] == ["Conv", expect]
    assert model.graph.node[1].output == ["y"] and model.graph.node[0].output[0] != "y"
    x = _x()
    raw = run_float(_graph([conv.replace(attrs={k: v for k, v in conv.attrs.items() if k != "clamp"})],
                           list(graph.tensors.values())), {"x": x})["y"]
    got = run_float(graph, {"x": x})["y"]
    np.testing.assert_array_equal(got, np.clip(raw, clamp[0], clamp[1]))


def test_affine():
    scale, bias = RNG.standard_normal(3).astype(np.float32), RNG.standard_normal(3).astype(np.float32)
    op = Op("Affine", "aff", ("x", "s", "b"), ("y",), {})
    graph = _graph([op], [Tensor("x", (1, 3, 5, 6)), Tensor("s", (3,), data=scale), Tensor("b", (3,), data=bias),
                          Tensor("y", (1, 3, 5, 6))])
    onnx.checker.check_model(export_onnx(graph), full_check=True)
    x = _x()
    want = x * scale.reshape(1, 3, 1, 1) + bias.reshape(1, 3, 1, 1)
    np.testing.assert_allclose(run_float(graph, {"x": x})["y"], want, rtol=1e-6, atol=1e-6)


def test_l2norm_with_clamp():
    op = Op("L2Norm", "l2", ("x",), ("y",), dict(axis=1, eps=1e-12))
    tensors = [Tensor("x", (1, 3, 5, 6)), Tensor("y", (1, 3, 5, 6))]
    graph = _graph([op], tensors)
    onnx.checker.check_model(export_onnx(graph), full_check=True)
    x = _x()
    x[0, :, 0, 0] = 0.0  # the eps clamp keeps a zero vector finite
    want = x / np.maximum(np.sqrt((x.astype(np.float64) ** 2).sum(axis=1, keepdims=True)), 1e-12)
    got = run_float(graph, {"x": x})["y"]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    assert np.all(got[0, :, 0, 0] == 0)
    clamped = _graph([op.replace(attrs=dict(axis=1, eps=1e-12, clamp=(-0.5, 0.5)))], tensors)
    np.testing.assert_allclose(run_float(clamped, {"x": x})["y"], np.clip(want, -0.5, 0.5), rtol=1e-5, atol=1e-6)


def test_run_float_caches_sessions_per_graph():
    from gideon_deploy.frontend import runtime
    op = Op("Relu", "r", ("x",), ("y",), {})
    graph = _graph([op], [Tensor("x", (2, 3)), Tensor("y", (2, 3))])
    run_float(graph, {"x": np.ones((2, 3), np.float32)})
    session = runtime._SESSIONS[graph][("y",)]
    run_float(graph, {"x": np.zeros((2, 3), np.float32)})
    assert runtime._SESSIONS[graph][("y",)] is session


@pytest.mark.torch
@pytest.mark.slow
@pytest.mark.parametrize("name,options", [("gideon", {}), ("gideon", {"norm": "batchnorm", "act": "pwl"}),
                                          ("superpoint", {})])
def test_zoo_models_round_trip(name, options):
    from gideon_deploy import zoo
    data, figures = zoo.onnx_model(name, **options)
    model = onnx.load_from_string(data)
    graph = check_round_trip(model)
    if name == "superpoint":
        from gideon_deploy.macs import graph_macs
        assert graph_macs(graph) == 4_168_286_208


def test_clamp_on_clip_narrows_bounds():
    op = Op("Clip", "c", ("x",), ("y",), dict(min=-1.0, max=math.inf, clamp=(0.0, 6.0)))
    graph = _graph([op], [Tensor("x", (2, 3)), Tensor("y", (2, 3))])
    x = np.array([[-3, -0.5, 0.5], [5, 7, 100]], np.float32)
    np.testing.assert_array_equal(run_float(graph, {"x": x})["y"], np.clip(x, 0, 6))
