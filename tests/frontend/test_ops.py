"""One-node (or few-node) ONNX models per op handler: shapes and attrs, then ORT(original) == ORT(export)."""
from __future__ import annotations

import numpy as np
import pytest
from onnx import TensorProto, helper

from tests.frontend.onnx_build import check_round_trip, make_model

N = helper.make_node
RNG = np.random.default_rng(7)


def w(*shape):
    return RNG.standard_normal(shape).astype(np.float32)


def i64(*values):
    return np.array(values, dtype=np.int64)


X4 = [("x", [1, 4, 9, 11])]
CASES = {
    # name: (nodes, inputs, inits, opset)
    "conv_pad": ([N("Conv", ["x", "w", "b"], ["y"], pads=[1, 1, 1, 1])], X4, {"w": w(6, 4, 3, 3), "b": w(6)}, 17),
    "conv_stride_dilation": ([N("Conv", ["x", "w"], ["y"], strides=[2, 1], dilations=[2, 2], pads=[0, 1, 2, 1])],
                             X4, {"w": w(5, 4, 3, 3)}, 17),
    "conv_group": ([N("Conv", ["x", "w"], ["y"], group=2, pads=[1, 1, 1, 1])], X4, {"w": w(6, 2, 3, 3)}, 17),
    "conv_depthwise": ([N("Conv", ["x", "w"], ["y"], group=4, strides=[2, 2])], X4, {"w": w(4, 1, 3, 3)}, 17),
    "conv_same_upper": ([N("Conv", ["x", "w"], ["y"], auto_pad="SAME_UPPER", strides=[2, 2])], X4,
                        {"w": w(3, 4, 4, 4)}, 17),
    "conv_same_lower": ([N("Conv", ["x", "w"], ["y"], auto_pad="SAME_LOWER", strides=[2, 2])], X4,
                        {"w": w(3, 4, 4, 4)}, 11),
    "conv_valid": ([N("Conv", ["x", "w"], ["y"], auto_pad="VALID")], X4, {"w": w(3, 4, 2, 3)}, 21),
    "conv1d": ([N("Conv", ["x", "w"], ["y"], pads=[1, 1])], [("x", [1, 3, 10])], {"w": w(2, 3, 3)}, 17),
    "convtranspose": ([N("ConvTranspose", ["x", "w", "b"], ["y"], strides=[2, 2], pads=[1, 1, 1, 1],
                         output_padding=[1, 1])], X4, {"w": w(4, 3, 3, 3), "b": w(3)}, 17),
    "convtranspose_group": ([N("ConvTranspose", ["x", "w"], ["y"], strides=[2, 2], group=2)], X4,
                            {"w": w(4, 2, 2, 2)}, 17),
    "convtranspose_output_shape": ([N("ConvTranspose", ["x", "w"], ["y"], strides=[2, 2], output_shape=[18, 22])],
                                   X4, {"w": w(4, 3, 3, 3)}, 17),
    "gemm": ([N("Gemm", ["x", "w", "c"], ["y"], transB=1, alpha=0.5, beta=2.0)], [("x", [2, 8])],
             {"w": w(5, 8), "c": w(5)}, 17),
    "matmul": ([N("MatMul", ["x", "w"], ["y"])], [("x", [2, 3, 8])], {"w": w(8, 4)}, 17),
    "batchnorm": ([N("BatchNormalization", ["x", "s", "b", "m", "v"], ["y"], epsilon=1e-3)], X4,
                  {"s": w(4), "b": w(4), "m": w(4), "v": np.abs(w(4)) + 0.1}, 17),
    "mul_channel": ([N("Mul", ["x", "s"], ["y"])], X4, {"s": w(1, 4, 1, 1)}, 17),
    "add_channel": ([N("Add", ["x", "s"], ["y"])], X4, {"s": w(4, 1, 1)}, 17),
    "sub_const": ([N("Sub", ["s", "x"], ["y"])], X4, {"s": w(11)}, 17),
    "div_const": ([N("Div", ["x", "s"], ["y"])], X4, {"s": np.abs(w(4, 1, 1)) + 0.5}, 17),
    "add_broadcast_acts": ([N("Add", ["x", "z"], ["y"])], [("x", [1, 4, 9, 11]), ("z", [1, 1, 9, 1])], {}, 17),
    "mul_acts": ([N("Mul", ["x", "z"], ["y"])], [("x", [1, 4, 9, 11]), ("z", [1, 4, 9, 11])], {}, 17),
    "relu": ([N("Relu", ["x"], ["y"])], X4, {}, 17),
    "clip_inputs": ([N("Clip", ["x", "lo", "hi"], ["y"])], X4,
                    {"lo": np.array(-0.5, np.float32), "hi": np.array(0.7, np.float32)}, 13),
    "clip_max_only": ([N("Clip", ["x", "", "hi"], ["y"])], X4, {"hi": np.array(0.2, np.float32)}, 17),
    "leaky_relu": ([N("LeakyRelu", ["x"], ["y"], alpha=0.2)], X4, {}, 17),
    "prelu": ([N("PRelu", ["x", "s"], ["y"])], X4, {"s": w(4, 1, 1)}, 17),
    "sigmoid": ([N("Sigmoid", ["x"], ["y"])], X4, {}, 17),
    "hard_sigmoid": ([N("HardSigmoid", ["x"], ["y"], alpha=0.25)], X4, {}, 17),
    "hard_swish": ([N("HardSwish", ["x"], ["y"])], X4, {}, 17),
    "tanh": ([N("Tanh", ["x"], ["y"])], X4, {}, 17),
    "sqrt": ([N("Abs", ["x"], ["a"]), N("Sqrt", ["a"], ["y"])], X4, {}, 17),
    "maxpool": ([N("MaxPool", ["x"], ["y"], kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1])], X4, {}, 17),
    "maxpool_ceil": ([N("MaxPool", ["x"], ["y"], kernel_shape=[2, 2], strides=[2, 2], ceil_mode=1)], X4, {}, 17),
    "maxpool_dilated": ([N("MaxPool", ["x"], ["y"], kernel_shape=[2, 2], dilations=[2, 2])], X4, {}, 17),
    "maxpool_same": ([N("MaxPool", ["x"], ["y"], kernel_shape=[3, 3], strides=[2, 2], auto_pad="SAME_UPPER")],
                     X4, {}, 17),
    "avgpool": ([N("AveragePool", ["x"], ["y"], kernel_shape=[3, 3], pads=[1, 1, 1, 1])], X4, {}, 17),
    "avgpool_include_pad": ([N("AveragePool", ["x"], ["y"], kernel_shape=[3, 3], strides=[2, 2], pads=[1, 1, 1, 1],
                               count_include_pad=1, ceil_mode=1)], X4, {}, 17),
    "global_avgpool": ([N("GlobalAveragePool", ["x"], ["y"])], X4, {}, 17),
    "concat": ([N("Concat", ["x", "z"], ["y"], axis=1)], [("x", [1, 4, 9, 11]), ("z", [1, 2, 9, 11])], {}, 17),
    "concat_const": ([N("Concat", ["x", "c"], ["y"], axis=-1)], X4, {"c": w(1, 4, 9, 2)}, 17),
    "depth_to_space_dcr": ([N("DepthToSpace", ["x"], ["y"], blocksize=2)], [("x", [1, 8, 3, 5])], {}, 17),
    "depth_to_space_crd": ([N("DepthToSpace", ["x"], ["y"], blocksize=2, mode="CRD")], [("x", [1, 8, 3, 5])], {}, 17),
    "space_to_depth": ([N("SpaceToDepth", ["x"], ["y"], blocksize=2)], [("x", [1, 3, 4, 6])], {}, 17),
    "softmax": ([N("Softmax", ["x"], ["y"], axis=1)], X4, {}, 17),
    "softmax_opset11_flatten": ([N("Softmax", ["x"], ["y"], axis=1)], X4, {}, 11),
    "softmax_opset11_last": ([N("Softmax", ["x"], ["y"], axis=-1)], X4, {}, 11),
    "reduce_l2": ([N("ReduceL2", ["x"], ["y"], axes=[1], keepdims=1)], X4, {}, 17),
    "reduce_mean_18": ([N("ReduceMean", ["x", "a"], ["y"], keepdims=0)], X4, {"a": i64(2, 3)}, 18),
    "reduce_sum": ([N("ReduceSum", ["x", "a"], ["y"])], X4, {"a": i64(-1)}, 13),
    "reduce_max_all": ([N("ReduceMax", ["x"], ["y"], keepdims=0)], X4, {}, 11),
    "reshape": ([N("Reshape", ["x", "s"], ["y"])], X4, {"s": i64(0, -1, 11)}, 17),
    "flatten": ([N("Flatten", ["x"], ["y"], axis=2)], X4, {}, 17),
    "transpose": ([N("Transpose", ["x"], ["y"], perm=[0, 2, 3, 1])], X4, {}, 17),
    "transpose_default": ([N("Transpose", ["x"], ["y"])], X4, {}, 17),
    "squeeze_13": ([N("Squeeze", ["x", "a"], ["y"])], [("x", [1, 4, 1, 11])], {"a": i64(2)}, 13),
    "squeeze_11_all": ([N("Squeeze", ["x"], ["y"])], [("x", [1, 4, 1, 11])], {}, 11),
    "unsqueeze_13": ([N("Unsqueeze", ["x", "a"], ["y"])], X4, {"a": i64(0, -1)}, 13),
    "unsqueeze_11": ([N("Unsqueeze", ["x"], ["y"], axes=[1])], X4, {}, 11),
    "slice": ([N("Slice", ["x", "s", "e", "a", "t"], ["y"])], X4,
              {"s": i64(1, -8), "e": i64(100, -1), "a": i64(1, 3), "t": i64(1, 2)}, 17),
    "slice_negative_step": ([N("Slice", ["x", "s", "e", "a", "t"], ["y"])], X4,
                            {"s": i64(-1), "e": i64(-1000), "a": i64(2), "t": i64(-2)}, 17),
    "gather_scalar": ([N("Gather", ["x", "i"], ["y"], axis=1)], X4, {"i": np.array(-1, np.int64)}, 17),
    "gather_vector": ([N("Gather", ["x", "i"], ["y"], axis=3)], X4, {"i": i64(0, 5, 2)}, 17),
    "pad_constant": ([N("Pad", ["x", "p", "v"], ["y"])], X4, {"p": i64(0, 0, 1, 2, 0, 0, 3, 0),
                                                             "v": np.array(1.5, np.float32)}, 17),
    "pad_reflect": ([N("Pad", ["x", "p"], ["y"], mode="reflect")], X4, {"p": i64(0, 0, 1, 2, 0, 0, 2, 1)}, 13),
    "pad_edge_axes_18": ([N("Pad", ["x", "p", "", "a"], ["y"], mode="edge")], X4,
                         {"p": i64(1, 2, 3, 0), "a": i64(2, 3)}, 18),
    "identity": ([N("Identity", ["x"], ["y"])], X4, {}, 17),
    "dropout": ([N("Dropout", ["x"], ["y"])], X4, {}, 17),
    "expand": ([N("Expand", ["x", "s"], ["y"])], [("x", [1, 1, 9, 11])], {"s": i64(2, 4, 1, 1)}, 17),
    "split_13": ([N("Split", ["x", "s"], ["a", "b"], axis=1), N("Mul", ["a", "b"], ["y"])], X4,
                 {"s": i64(2, 2)}, 13),
    "tile": ([N("Tile", ["x", "r"], ["y"])], X4, {"r": i64(1, 2, 1, 3)}, 17),
    "cast": ([N("Cast", ["x"], ["c"], to=TensorProto.INT32), N("Cast", ["c"], ["y"], to=TensorProto.FLOAT)],
             X4, {}, 17),
    "resize_nearest_scales": ([N("Resize", ["x", "", "s"], ["y"], mode="nearest")], X4,
                              {"s": np.array([1, 1, 2, 1.5], np.float32)}, 13),
    "resize_nearest_ceil_asym": ([N("Resize", ["x", "", "s"], ["y"], mode="nearest", nearest_mode="ceil",
                                    coordinate_transformation_mode="asymmetric")], X4,
                                 {"s": np.array([1, 1, 2, 2], np.float32)}, 13),
    "resize_nearest_floor_align": ([N("Resize", ["x", "", "", "z"], ["y"], mode="nearest", nearest_mode="floor",
                                      coordinate_transformation_mode="align_corners")], X4,
                                   {"z": i64(1, 4, 20, 17)}, 13),
    "resize_linear_half_pixel": ([N("Resize", ["x", "", "s"], ["y"], mode="linear")], X4,
                                 {"s": np.array([1, 1, 2, 2], np.float32)}, 17),
    "resize_linear_pytorch_half_pixel": ([N("Resize", ["x", "", "", "z"], ["y"], mode="linear",
                                            coordinate_transformation_mode="pytorch_half_pixel")], X4,
                                         {"z": i64(1, 4, 1, 22)}, 17),
    "resize_linear_align_corners": ([N("Resize", ["x", "", "", "z"], ["y"], mode="linear",
                                       coordinate_transformation_mode="align_corners")], X4,
                                    {"z": i64(1, 4, 19, 30)}, 17),
    "resize_linear_asymmetric_down": ([N("Resize", ["x", "", "s"], ["y"], mode="linear",
                                         coordinate_transformation_mode="asymmetric")], X4,
                                      {"s": np.array([1, 1, 0.5, 0.7], np.float32)}, 17),
    "resize_opset11_roi": ([N("Resize", ["x", "r", "s"], ["y"], mode="nearest")], X4,
                           {"r": np.zeros(0, np.float32), "s": np.array([1, 1, 3, 3], np.float32)}, 11),
    "resize_axes_18": ([N("Resize", ["x", "", "s"], ["y"], mode="linear", axes=[2, 3])], X4,
                       {"s": np.array([2, 2], np.float32)}, 18),
    "qdq": ([N("QuantizeLinear", ["x", "s", "z"], ["q"]), N("DequantizeLinear", ["q", "s", "z"], ["y"])], X4,
            {"s": np.array(0.02, np.float32), "z": np.array(3, np.int8)}, 17),
    "dq_per_channel_conv": ([N("DequantizeLinear", ["wq", "ws", "wz"], ["w"], axis=0), N("Conv", ["x", "w"], ["y"])],
                            X4, {"wq": RNG.integers(-127, 127, (3, 4, 1, 1)).astype(np.int8),
                                 "ws": np.array([0.1, 0.2, 0.05], np.float32), "wz": np.zeros(3, np.int8)}, 17),
    "min_max": ([N("Max", ["x", "lo"], ["a"]), N("Min", ["a", "hi"], ["y"])], X4,
                {"lo": np.array(0, np.float32), "hi": np.array(0.5, np.float32)}, 17),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_op_round_trip(case):
    nodes, inputs, inits, opset = CASES[case]
    check_round_trip(make_model(nodes, inputs, [("y", None)], inits, opset=opset))


def test_upsample_opset9():
    model = make_model([N("Upsample", ["x", "s"], ["y"], mode="nearest")], X4, [("y", None)],
                       {"s": np.array([1, 1, 2, 3], np.float32)}, opset=9)
    graph = check_round_trip(model)
    op = graph.ops[0]
    assert op.kind == "Resize" and op.attrs["coordinate_transformation_mode"] == "asymmetric"
    assert graph.tensors["y"].shape == (1, 4, 18, 33)


def _only_op(case):
    nodes, inputs, inits, opset = CASES[case]
    graph = check_round_trip(make_model(nodes, inputs, [("y", None)], inits, opset=opset))
    return graph, graph.ops[-1]


def test_conv_attrs_explicit():
    graph, op = _only_op("conv_same_upper")
    # 9x11 input, k=4, s=2: out 5x6; total pad (5-1)*2+4-9 = 3 rows, (6-1)*2+4-11 = 3 cols;
    # SAME_UPPER puts the extra one at the end, SAME_LOWER at the beginning
    assert op.attrs == {"kernel_shape": (4, 4), "strides": (2, 2), "dilations": (1, 1),
                        "pads": (1, 1, 2, 2), "group": 1}
    assert graph.tensors["y"].shape == (1, 3, 5, 6)
    _, op = _only_op("conv_same_lower")
    assert op.attrs["pads"] == (2, 2, 1, 1)


def test_clip_and_resize_attrs():
    _, op = _only_op("clip_max_only")
    assert op.inputs == ("x",) and op.attrs["min"] == -np.inf and op.attrs["max"] == pytest.approx(0.2)
    _, op = _only_op("resize_linear_align_corners")
    assert op.inputs == ("x",) and op.attrs["sizes"] == (1, 4, 19, 30)
    assert op.attrs["nearest_mode"] == "round_prefer_floor" and op.attrs["exclude_outside"] == 0


def test_constant_inputs_become_attrs():
    _, op = _only_op("slice_negative_step")
    assert op.inputs == ("x",) and op.attrs == {"starts": (8,), "ends": (-1,), "axes": (2,), "steps": (-2,)}
    _, op = _only_op("reshape")
    assert op.inputs == ("x",) and op.attrs["shape"] == (1, 36, 11)
    _, op = _only_op("pad_edge_axes_18")
    assert op.attrs["pads"] == (0, 0, 1, 2, 0, 0, 3, 0)
    _, op = _only_op("unsqueeze_13")
    assert op.attrs["axes"] == (0, 5)


def test_softmax_opset11_rewritten():
    graph, _ = _only_op("softmax_opset11_flatten")
    assert [op.kind for op in graph.ops] == ["Reshape", "Softmax", "Reshape"]
    graph, _ = _only_op("softmax_opset11_last")
    assert [op.kind for op in graph.ops] == ["Softmax"] and graph.ops[0].attrs["axis"] == 3


def test_dropout_becomes_identity():
    graph, op = _only_op("dropout")
    assert op.kind == "Identity"


def test_empty_node_names_made_unique():
    graph, _ = _only_op("sqrt")
    names = [op.name for op in graph.ops]
    assert names == ["Abs_0", "Sqrt_1"]


@pytest.mark.parametrize("node,opset,sizes", [
    (N("Split", ["x"], ["y", "y2", "y3"], axis=-1, split=[3, 3, 5]), 11, (3, 3, 5)),
    (N("Split", ["x"], ["y", "y2", "y3"], axis=3, num_outputs=3), 18, (4, 4, 3)),
    (N("Split", ["x"], ["y", "y2"], axis=1), 17, (2, 2))])
def test_split_all_outputs(node, opset, sizes):
    outputs = [(o, None) for o in node.output]
    graph = check_round_trip(make_model([node], X4, outputs, opset=opset))
    assert graph.ops[0].attrs == {"axis": 3 if len(sizes) == 3 else 1, "split": sizes}
