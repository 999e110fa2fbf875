"""fold_affine: per-channel Mul/Add/Sub/Div chains into the neighbouring conv, else one Affine."""
from __future__ import annotations

import numpy as np
from onnx import helper

from gideon_deploy.passes import canonicalize, eliminate_identity, fold_affine, fuse_activation

from .builders import check_equivalent, conv_node, kinds, make_model


def _chan(rng, c, low=0.5, high=1.5):
    return rng.uniform(low, high, (1, c, 1, 1)).astype(np.float32)


def test_mul_add_after_conv_fold_into_weights_and_bias():
    rng = np.random.default_rng(0)
    inits = {"w": rng.normal(0, 0.3, (4, 3, 3, 3)).astype(np.float32), "b": rng.normal(0, 1, 4).astype(np.float32),
             "k": _chan(rng, 4), "c": _chan(rng, 4, -1, 1)}
    nodes = [conv_node("x", "w", "b", "c1"), helper.make_node("Mul", ["k", "c1"], ["m"], name="mul"),
             helper.make_node("Add", ["m", "c"], ["y"], name="add")]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 8, 8)}, ["y"], inits), [fold_affine])
    assert kinds(g) == ["Conv"] and g.ops[0].outputs == ("y",)


def test_sub_div_normalisation_before_an_unpadded_conv_folds_into_it():
    rng = np.random.default_rng(1)
    inits = {"mean": _chan(rng, 3, -1, 1), "std": _chan(rng, 3), "w": rng.normal(0, 0.3, (4, 3, 1, 1)).astype(np.float32)}
    nodes = [helper.make_node("Sub", ["x", "mean"], ["s"], name="sub"),
             helper.make_node("Div", ["s", "std"], ["d"], name="div"),
             conv_node("d", "w", None, "y", pads=(0, 0, 0, 0))]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 8, 8)}, ["y"], inits), [fold_affine])
    assert kinds(g) == ["Conv"] and g.ops[0].inputs[0] == "x"


def test_chain_before_a_padded_conv_becomes_one_affine():
    rng = np.random.default_rng(2)
    inits = {"mean": _chan(rng, 3, -1, 1), "std": _chan(rng, 3), "two": np.float32(2.0),
             "w": rng.normal(0, 0.3, (4, 3, 3, 3)).astype(np.float32)}
    nodes = [helper.make_node("Sub", ["mean", "x"], ["s"], name="sub"),  # mean - x: negative scale
             helper.make_node("Div", ["s", "std"], ["d"], name="div"),
             helper.make_node("Mul", ["d", "two"], ["e"], name="mul"),
             conv_node("e", "w", None, "y")]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 8, 8)}, ["y"], inits), [canonicalize, fold_affine])
    assert kinds(g) == ["Affine", "Conv"] and g.ops[0].outputs == ("e",)
    assert g.ops[0].name == "mul", "the Affine is named after the last op of its chain"


def test_affine_then_relu_is_fused():
    rng = np.random.default_rng(3)
    inits = {"k": _chan(rng, 3), "c": _chan(rng, 3, -1, 1)}
    nodes = [helper.make_node("Mul", ["x", "k"], ["m"], name="mul"), helper.make_node("Add", ["m", "c"], ["a"], name="add"),
             helper.make_node("Relu", ["a"], ["y"], name="relu")]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 4, 4)}, ["y"], inits), [fold_affine, fuse_activation])
    assert kinds(g) == ["Affine"] and g.ops[0].attrs["act"] == "Relu" and g.ops[0].outputs == ("y",)


def test_non_affine_and_spatial_constants_are_left_alone():
    rng = np.random.default_rng(4)
    inits = {"k": _chan(rng, 3), "sp": rng.uniform(1, 2, (1, 1, 4, 4)).astype(np.float32)}
    nodes = [helper.make_node("Div", ["k", "x"], ["d"], name="div"),       # k / x is not affine
             helper.make_node("Mul", ["d", "sp"], ["y"], name="mul")]      # varies over space
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 4, 4)}, ["y"], inits), [fold_affine])
    assert kinds(g) == ["Div", "Mul"]


def test_identity_chain_disappears():
    inits = {"two": np.full((1, 3, 1, 1), 2.0, np.float32), "half": np.float32(0.5)}
    nodes = [helper.make_node("Relu", ["x"], ["r"], name="relu"),
             helper.make_node("Mul", ["r", "two"], ["m"], name="mul"),
             helper.make_node("Mul", ["m", "half"], ["y"], name="mul2")]
    g = check_equivalent(make_model(nodes, {"x": (1, 3, 4, 4)}, ["y"], inits), [fold_affine, eliminate_identity])
    assert kinds(g) == ["Relu"] and g.ops[0].outputs == ("y",)


def test_bias_add_after_gemm_folds():
    rng = np.random.default_rng(5)
    inits = {"w": rng.normal(0, 1, (6, 5)).astype(np.float32), "c": rng.normal(0, 1, 5).astype(np.float32)}
    nodes = [helper.make_node("MatMul", ["a", "w"], ["m"], name="matmul"), helper.make_node("Add", ["m", "c"], ["y"], name="add")]
    g = check_equivalent(make_model(nodes, {"a": (3, 6)}, ["y"], inits), [canonicalize, fold_affine])
    assert kinds(g) == ["Gemm"]


def _relu_bn_pool_conv(negative_scale: bool):
    from .builders import bn_node
    rng = np.random.default_rng(6)
    inits = {"w": rng.normal(0, 0.3, (4, 4, 3, 3)).astype(np.float32)}
    nodes = [helper.make_node("Relu", ["x"], ["r"], name="relu"), bn_node("r", "bn", "n", inits, 4, rng),
             helper.make_node("MaxPool", ["n"], ["p"], name="pool", kernel_shape=[2, 2], strides=[2, 2]),
             conv_node("p", "w", None, "y")]
    if negative_scale:
        inits["bn_g"] = inits["bn_g"] * np.array([1, -1, 1, 1], np.float32)
    return make_model(nodes, {"x": (1, 4, 8, 8)}, ["y"], inits)


def test_affine_moves_past_a_maxpool_when_its_scale_is_not_negative():
    from gideon_deploy.passes import fold_batchnorm
    g = check_equivalent(_relu_bn_pool_conv(False), [fold_batchnorm, fold_affine])
    assert kinds(g) == ["Relu", "MaxPool", "Affine", "Conv"]
    assert g.ops[2].outputs == ("p",) and g.tensor(g.ops[1].outputs[0]).shape == (1, 4, 4, 4)
    g = check_equivalent(_relu_bn_pool_conv(True), [fold_batchnorm, fold_affine])
    assert kinds(g) == ["Relu", "Affine", "MaxPool", "Conv"], "max does not commute with a negative scale"
