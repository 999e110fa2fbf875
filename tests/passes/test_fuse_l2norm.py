"""fuse_l2norm: PyTorch's F.normalize pattern and the sqrt(sum(x^2)) spellings become L2Norm."""
from __future__ import annotations

import numpy as np
from onnx import helper

from gideon_deploy.passes import fold_constants, fuse_l2norm

from .builders import check_equivalent, kinds, make_model


def _reduce_sum(x, y, name):
    return helper.make_node("ReduceSum", [x, "axes"], [y], name=name, keepdims=1)


def test_torch_normalize_pattern_becomes_one_l2norm():
    inits = {"eps": np.float32(1e-3)}
    nodes = [helper.make_node("Relu", ["x"], ["r"], name="relu"),
             helper.make_node("ReduceL2", ["r"], ["n"], name="l2", axes=[1], keepdims=1),
             helper.make_node("Clip", ["n", "eps"], ["c"], name="clip"),
             helper.make_node("Shape", ["r"], ["s"], name="shape"),
             helper.make_node("Expand", ["c", "s"], ["e"], name="expand"),
             helper.make_node("Div", ["r", "e"], ["y"], name="div")]
    model = make_model(nodes, {"x": (1, 8, 3, 4)}, ["y"], inits)
    g = check_equivalent(model, [fold_constants, fuse_l2norm])
    assert kinds(g) == ["Relu", "L2Norm"]
    op = g.ops[1]
    assert op.outputs == ("y",) and op.attrs["axis"] == 1 and np.isclose(op.attrs["eps"], 1e-3)


def test_sqrt_of_sum_of_squares_with_eps_inside():
    inits = {"axes": np.array([1], np.int64), "e2": np.float32(1e-4)}
    nodes = [helper.make_node("Mul", ["x", "x"], ["sq"], name="sq"), _reduce_sum("sq", "s", "sum"),
             helper.make_node("Clip", ["s", "e2"], ["c"], name="clip"),
             helper.make_node("Sqrt", ["c"], ["n"], name="sqrt"), helper.make_node("Div", ["x", "n"], ["y"], name="div")]
    g = check_equivalent(make_model(nodes, {"x": (1, 5, 2, 3)}, ["y"], inits), [fuse_l2norm])
    assert kinds(g) == ["L2Norm"] and np.isclose(g.ops[0].attrs["eps"], 1e-2)


def test_norm_with_another_reader_is_left_alone():
    nodes = [helper.make_node("ReduceL2", ["x"], ["n"], name="l2", axes=[1], keepdims=1),
             helper.make_node("Div", ["x", "n"], ["y"], name="div")]
    g = check_equivalent(make_model(nodes, {"x": (1, 5, 2, 3)}, ["y", "n"]), [fuse_l2norm])
    assert kinds(g) == ["ReduceL2", "Div"]
    nodes = [helper.make_node("ReduceL2", ["x"], ["n"], name="l2", axes=[1, 2], keepdims=1),
             helper.make_node("Div", ["x", "n"], ["y"], name="div")]
    g = check_equivalent(make_model(nodes, {"x": (1, 5, 2, 3)}, ["y"]), [fuse_l2norm])
    assert kinds(g) == ["ReduceL2", "Div"], "two axes are not one L2Norm"
