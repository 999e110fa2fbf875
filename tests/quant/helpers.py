"""Small float models for the quantization tests, built with onnx.helper (seeded weights)."""
from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper


def _conv(name, x, y, shape, rng, inits, pad=1, group=1):
    w = rng.normal(0, 0.4, shape).astype(np.float32)
    b = rng.normal(0, 0.1, shape[0]).astype(np.float32)
    inits += [numpy_helper.from_array(w, name + "_w"), numpy_helper.from_array(b, name + "_b")]
    k = shape[2]
    return helper.make_node("Conv", [x, name + "_w", name + "_b"], [y], name=name, kernel_shape=[k, k],
                            pads=[pad] * 4, group=group)


def small_model(channels: int = 1, h: int = 12, w: int = 16, seed: int = 0) -> onnx.ModelProto:
    """image -> conv relu -> maxpool -> {conv relu, conv} -> concat -> conv -> [sigmoid score, L2-normed desc]."""
    rng = np.random.default_rng(seed)
    inits: list = []
    nodes = [
        _conv("c1", "image", "c1o", (6, channels, 3, 3), rng, inits),
        helper.make_node("Relu", ["c1o"], ["r1"], name="relu1"),
        helper.make_node("MaxPool", ["r1"], ["p1"], name="pool1", kernel_shape=[2, 2], strides=[2, 2]),
        _conv("a", "p1", "ao", (4, 6, 3, 3), rng, inits),
        helper.make_node("Relu", ["ao"], ["ar"], name="relu_a"),
        _conv("b", "p1", "bo", (4, 6, 1, 1), rng, inits, pad=0),
        helper.make_node("Concat", ["ar", "bo"], ["cat"], name="concat", axis=1),
        _conv("head", "cat", "ho", (9, 8, 1, 1), rng, inits, pad=0),
        helper.make_node("Slice", ["ho", "s0", "s8", "ax1"], ["desc_raw"], name="slice"),
        helper.make_node("ReduceL2", ["desc_raw"], ["norm"], name="rl2", axes=[1], keepdims=1),
        helper.make_node("Clip", ["norm", "eps"], ["normc"], name="clip"),
        helper.make_node("Div", ["desc_raw", "normc"], ["desc"], name="div"),
        helper.make_node("Slice", ["ho", "s8", "s9", "ax1"], ["logit"], name="slice2"),
        helper.make_node("Sigmoid", ["logit"], ["score"], name="sigmoid"),
    ]
    for name, v in (("s0", 0), ("s8", 8), ("s9", 9), ("ax1", 1)):
        inits.append(numpy_helper.from_array(np.array([v], dtype=np.int64), name))
    inits.append(numpy_helper.from_array(np.array(1e-12, dtype=np.float32), "eps"))
    graph = helper.make_graph(
        nodes, "small", [helper.make_tensor_value_info("image", TensorProto.FLOAT, [1, channels, h, w])],
        [helper.make_tensor_value_info("score", TensorProto.FLOAT, None),
         helper.make_tensor_value_info("desc", TensorProto.FLOAT, None)], initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    return model


def write_arrays(folder, shape, n: int = 4, seed: int = 0) -> None:
    """n seeded .npy samples in [0, 1] of ``shape``."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        np.save(folder / f"sample{i}.npy", rng.uniform(0, 1, shape).astype(np.float32))
