"""Opset variants, external data, Constant nodes, initializer inputs, shape-subgraph folding."""
from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from gideon_deploy.errors import BadInputError
from gideon_deploy.frontend import export_onnx, load_model, load_proto, run_float
from tests.frontend.onnx_build import check_round_trip, make_model, ort_run, random_feeds

N = helper.make_node
RNG = np.random.default_rng(3)


def w(*shape):
    return RNG.standard_normal(shape).astype(np.float32)


def _small_net(opset: int) -> onnx.ModelProto:
    """Conv/Clip/MaxPool/Resize/Pad/Squeeze/Unsqueeze/ReduceMean in the form the opset requires."""
    i64 = lambda *v: np.array(v, np.int64)  # noqa: E731
    inits = {"w": w(8, 3, 3, 3), "b": w(8), "lo": np.array(0, np.float32), "hi": np.array(6, np.float32),
             "scales": np.array([1, 1, 2, 2], np.float32), "pads": i64(0, 0, 1, 1, 0, 0, 1, 1), "ax": i64(0)}
    nodes = [N("Conv", ["x", "w", "b"], ["c"], pads=[1, 1, 1, 1], strides=[2, 2]),
             N("Clip", ["c", "lo", "hi"], ["r"]),
             N("MaxPool", ["r"], ["p"], kernel_shape=[2, 2], strides=[2, 2]),
             N("Resize", ["p", "", "scales"], ["u"], mode="linear", coordinate_transformation_mode="half_pixel"),
             N("Pad", ["u", "pads"], ["q"], mode="constant"),
             N("Squeeze", ["q", "ax"], ["s"]), N("Unsqueeze", ["s", "ax"], ["t"])]
    if opset >= 18:
        nodes.append(N("ReduceMean", ["t", "ax1"], ["y"], keepdims=1))
        inits["ax1"] = i64(1)
    else:
        nodes.append(N("ReduceMean", ["t"], ["y"], axes=[1], keepdims=1))
    if opset < 13:  # Squeeze/Unsqueeze took attributes
        nodes[5] = N("Squeeze", ["q"], ["s"], axes=[0])
        nodes[6] = N("Unsqueeze", ["s"], ["t"], axes=[0])
    if opset == 11:
        nodes[3] = N("Resize", ["p", "roi", "scales"], ["u"], mode="linear")
        inits["roi"] = np.zeros(0, np.float32)
    return make_model(nodes, [("x", [1, 3, 32, 40])], [("y", None)], inits, opset=opset)


@pytest.mark.parametrize("opset", [11, 13, 17, 18, 21])
def test_opset_variants(opset):
    graph = check_round_trip(_small_net(opset))
    assert [op.kind for op in graph.ops] == ["Conv", "Clip", "MaxPool", "Resize", "Pad", "Squeeze",
                                             "Unsqueeze", "ReduceMean"]
    assert graph.tensors["y"].shape == (1, 1, 18, 22)
    assert graph.metadata["opset"] == str(opset)


def test_external_data(tmp_path):
    model = _small_net(17)
    path = tmp_path / "ext.onnx"
    stored = onnx.ModelProto()
    stored.CopyFrom(model)  # save_model moves the tensors out of the proto it is given
    onnx.save_model(stored, str(path), save_as_external_data=True, all_tensors_to_one_file=True,
                    location="ext.weights", size_threshold=0)
    assert (tmp_path / "ext.weights").is_file()
    graph = load_model(path)
    feeds = random_feeds(graph)
    want = ort_run(model, feeds)[0]
    np.testing.assert_allclose(run_float(graph, feeds)["y"], want, atol=1e-5)
    (tmp_path / "ext.weights").unlink()
    with pytest.raises(BadInputError, match="external"):
        load_model(path)


def test_constant_nodes_and_initializer_inputs():
    value = numpy_helper.from_array(w(1, 3, 1, 1), "cv")
    nodes = [N("Constant", [], ["k"], value=value), N("Mul", ["x", "k"], ["m"]),
             N("Constant", [], ["f"], value_float=0.5), N("Add", ["m", "f"], ["a"]),
             N("Constant", [], ["ints"], value_ints=[1, 3, 80]), N("Reshape", ["a", "ints"], ["y"])]
    model = make_model(nodes, [("x", [1, 3, 8, 10])], [("y", None)])
    graph = check_round_trip(model)
    assert [op.kind for op in graph.ops] == ["Mul", "Add", "Reshape"]
    # an initializer also listed as a graph input (IR version < 4 style) is a constant, not an input
    model = make_model([N("Add", ["x", "bias"], ["y"])], [("x", [1, 4]), ("bias", [4])], [("y", None)],
                       {"bias": w(4)})
    graph = load_proto(model)
    assert graph.inputs == ("x",) and graph.tensors["bias"].is_const


def test_pytorch_flatten_shape_subgraph_folds():
    """Shape -> Gather -> Unsqueeze -> Concat -> Reshape (torch.flatten(x, 1)) becomes one Reshape."""
    i64 = lambda *v: np.array(v, np.int64)  # noqa: E731
    nodes = [N("Relu", ["x"], ["r"]), N("Shape", ["r"], ["s"]), N("Gather", ["s", "zero"], ["n"], axis=0),
             N("Unsqueeze", ["n", "ax"], ["n1"]), N("Concat", ["n1", "minus1"], ["target"], axis=0),
             N("Reshape", ["r", "target"], ["y"])]
    model = make_model(nodes, [("x", [2, 3, 4, 5])], [("y", None)],
                       {"zero": np.array(0, np.int64), "ax": i64(0), "minus1": i64(-1)}, opset=13)
    graph = check_round_trip(model)
    assert [op.kind for op in graph.ops] == ["Relu", "Reshape"]
    assert graph.ops[1].attrs["shape"] == (2, 60)


def test_expand_with_where_equal_subgraph_folds():
    """The torch export of x.expand(-1, 4, -1): ConstantOfShape/Equal/Where/Mul/Cast/Range on shapes."""
    i64 = lambda *v: np.array(v, np.int64)  # noqa: E731
    nodes = [N("Shape", ["x"], ["xs"]), N("Size", ["x"], ["numel"]),
             N("ConstantOfShape", ["three"], ["ones"], value=numpy_helper.from_array(i64(1), "v")),
             N("Mul", ["ones", "minus1"], ["neg"]), N("Equal", ["want", "neg"], ["is_neg"]),
             N("Where", ["is_neg", "ones", "want"], ["shape"]),
             N("Range", ["r0", "r3", "r1"], ["idx"]), N("Cast", ["idx"], ["idxf"], to=TensorProto.FLOAT),
             N("Expand", ["x", "shape"], ["e"]), N("Add", ["e", "idxf"], ["y"])]
    model = make_model(nodes, [("x", [2, 1, 3])], [("y", None)],
                       {"three": i64(3), "minus1": np.array(-1, np.int64), "want": i64(-1, 4, -1),
                        "r0": np.array(0, np.int64), "r3": np.array(3, np.int64), "r1": np.array(1, np.int64)})
    graph = check_round_trip(model)
    assert [op.kind for op in graph.ops] == ["Expand", "Add"]
    assert graph.ops[0].attrs["shape"] == (2, 4, 3)


def test_export_preserves_names_and_extra_outputs():
    graph = load_proto(_small_net(17))
    model = export_onnx(graph, extra_outputs=["c", "p"])
    onnx.checker.check_model(model)
    assert [o.name for o in model.graph.output] == ["y", "c", "p"]
    feeds = random_feeds(graph)
    got = run_float(graph, feeds, outputs=["p", "x", "w"])
    assert got["p"].shape == graph.tensors["p"].shape
    np.testing.assert_array_equal(got["x"], feeds["x"])
    np.testing.assert_array_equal(got["w"], graph.tensors["w"].data)


def test_unsorted_nodes_and_constant_output():
    """Nodes out of topological order are sorted; an output that folds to a constant still exports."""
    nodes = [N("Add", ["r", "r"], ["y"]), N("Relu", ["x"], ["r"]), N("Shape", ["x"], ["shape"])]
    model = make_model(nodes, [("x", [2, 3])], [("y", None), ("shape", None, TensorProto.INT64)])
    graph = check_round_trip(model)
    assert [op.kind for op in graph.ops] == ["Relu", "Add"]
    assert graph.tensors["shape"].is_const
    assert run_float(graph, random_feeds(graph))["shape"].tolist() == [2, 3]


def test_paddle_style_resize_sizes_subgraph_folds():
    """Paddle2ONNX: sizes = Concat(Shape[:2], Cast(Cast(Shape[2:4], float) * 2, int64)) -> Resize(sizes)."""
    i64 = lambda *v: np.array(v, np.int64)  # noqa: E731
    nodes = [N("Shape", ["x"], ["s"]),
             N("Slice", ["s", "b0", "b2", "a0"], ["nc"]), N("Slice", ["s", "b2", "b4", "a0"], ["hw"]),
             N("Cast", ["hw"], ["hwf"], to=TensorProto.FLOAT), N("Mul", ["hwf", "two"], ["hw2"]),
             N("Cast", ["hw2"], ["hw2i"], to=TensorProto.INT64), N("Concat", ["nc", "hw2i"], ["sizes"], axis=0),
             N("Resize", ["x", "", "", "sizes"], ["r"], mode="nearest", coordinate_transformation_mode="asymmetric",
               nearest_mode="floor"),
             N("Shape", ["r"], ["rs"]), N("Slice", ["rs", "b0", "b1", "a0"], ["n"]),
             N("Concat", ["n", "minus1"], ["flat"], axis=0), N("Reshape", ["r", "flat"], ["y"])]
    inits = {"b0": i64(0), "b1": i64(1), "b2": i64(2), "b4": i64(4), "a0": i64(0),
             "two": np.array([2.0], np.float32), "minus1": i64(-1)}
    graph = check_round_trip(make_model(nodes, [("x", [1, 3, 5, 7])], [("y", None)], inits, opset=13))
    assert [op.kind for op in graph.ops] == ["Resize", "Reshape"]
    assert graph.ops[0].attrs["sizes"] == (1, 3, 10, 14) and graph.ops[1].attrs["shape"] == (1, 420)


def test_large_broadcasts_stay_ops():
    """torch.zeros_like-style fills of a feature map are not folded into megabyte constants."""
    nodes = [N("Shape", ["x"], ["s"]),
             N("ConstantOfShape", ["s"], ["fill"], value=numpy_helper.from_array(np.array([0.5], np.float32), "v")),
             N("Add", ["x", "fill"], ["a"]),
             N("Expand", ["one", "s"], ["ones"]), N("Mul", ["a", "ones"], ["y"])]
    model = make_model(nodes, [("x", [1, 8, 96, 128])], [("y", None)], {"one": np.ones(1, np.float32)})
    graph = check_round_trip(model)
    assert [op.kind for op in graph.ops] == ["Expand", "Add", "Expand", "Mul"]
    assert max(t.size for t in graph.tensors.values() if t.is_const) == 1
