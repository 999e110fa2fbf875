"""fuse_activation: clamps into the producer, which takes the activation's output name."""
from __future__ import annotations

import math

import numpy as np
import pytest
from onnx import helper

from gideon_deploy.passes import fuse_activation

from .builders import check_equivalent, conv_node, kinds, make_model


@pytest.mark.parametrize("node, clamp, act", [
    (helper.make_node("Relu", ["c"], ["y"], name="act"), (0.0, math.inf), "Relu"),
    (helper.make_node("Clip", ["c", "lo", "hi"], ["y"], name="act"), (0.0, 6.0), "Relu6"),
    (helper.make_node("Clip", ["c", "lo", "hi"], ["y"], name="act"), (-1.0, 1.0), "HardTanh"),
    (helper.make_node("Clip", ["c", "lo"], ["y"], name="act"), (-0.5, math.inf), "Clip"),
])
def test_activation_fuses_into_conv_and_keeps_its_output_name(node, clamp, act):
    rng = np.random.default_rng(0)
    inits = {"w": rng.normal(0, 1, (4, 3, 3, 3)).astype(np.float32)}
    inits.update({k: np.float32(v) for k, v in zip(("lo", "hi"), clamp) if k in node.input})
    model = make_model([conv_node("x", "w", None, "c", name="conv"), node], {"x": (1, 3, 6, 6)}, ["y"], inits)
    g = check_equivalent(model, [fuse_activation])
    (op,) = g.ops
    assert (op.kind, op.name, op.outputs) == ("Conv", "conv", ("y",))
    assert op.attrs["clamp"] == clamp and op.attrs["act"] == act
    assert "c" not in g.tensors, "the pre-activation tensor is gone"


def test_relu_then_relu6_clamps_compose():
    inits_nodes = [helper.make_node("Relu", ["c"], ["r"], name="relu"),
                   helper.make_node("Clip", ["r", "lo", "hi"], ["y"], name="clip")]
    rng = np.random.default_rng(1)
    inits = {"w": rng.normal(0, 1, (4, 3, 3, 3)).astype(np.float32), "lo": np.float32(-3), "hi": np.float32(6)}
    model = make_model([conv_node("x", "w", None, "c", name="conv")] + inits_nodes, {"x": (1, 3, 6, 6)}, ["y"], inits)
    g = check_equivalent(model, [fuse_activation])
    assert kinds(g) == ["Conv"] and g.ops[0].attrs["clamp"] == (0.0, 6.0) and g.ops[0].attrs["act"] == "Relu6"


def test_not_fused_when_the_pre_activation_has_another_reader_or_is_an_output():
    rng = np.random.default_rng(2)
    inits = {"w": rng.normal(0, 1, (4, 3, 3, 3)).astype(np.float32)}
    nodes = [conv_node("x", "w", None, "c", name="conv"), helper.make_node("Relu", ["c"], ["y"], name="relu"),
             helper.make_node("Sigmoid", ["c"], ["z"], name="sig")]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 6, 6)}, ["y", "z"], inits), [fuse_activation])
    assert kinds(g) == ["Conv", "Relu", "Sigmoid"]
    nodes = [conv_node("x", "w", None, "c", name="conv"), helper.make_node("Relu", ["c"], ["y"], name="relu")]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 6, 6)}, ["y", "c"], inits), [fuse_activation])
    assert kinds(g) == ["Conv", "Relu"]


def test_residual_add_relu_fuses_but_maxpool_relu_does_not():
    nodes = [helper.make_node("Add", ["x", "x2"], ["a"], name="add"), helper.make_node("Relu", ["a"], ["y"], name="relu"),
             helper.make_node("MaxPool", ["x"], ["p"], name="pool", kernel_shape=[2, 2]),
             helper.make_node("Relu", ["p"], ["z"], name="relu2")]
    model = make_model(nodes, {"x": (1, 2, 4, 4), "x2": (1, 2, 4, 4)}, ["y", "z"])
    g = check_equivalent(model, [fuse_activation])
    assert kinds(g) == ["Add", "MaxPool", "Relu"] and g.ops[0].outputs == ("y",)


def test_hardsigmoid_after_conv_folds_its_affine_part_and_clamps_to_unit():
    rng = np.random.default_rng(3)
    inits = {"w": rng.normal(0, 1, (4, 3, 3, 3)).astype(np.float32), "b": rng.normal(0, 1, 4).astype(np.float32)}
    nodes = [conv_node("x", "w", "b", "c", name="conv"),
             helper.make_node("HardSigmoid", ["c"], ["h"], name="hs", alpha=1 / 6, beta=0.5),
             helper.make_node("HardSigmoid", ["x2"], ["y2"], name="hs2")]
    model = make_model(nodes, {"x": (1, 3, 6, 6), "x2": (1, 2, 3, 3)}, ["h", "y2"], inits)
    g = check_equivalent(model, [fuse_activation])
    assert kinds(g) == ["Conv", "HardSigmoid"]
    assert g.ops[0].outputs == ("h",) and g.ops[0].attrs["clamp"] == (0.0, 1.0)
    assert g.ops[0].attrs["act"] == "HardSigmoid"
