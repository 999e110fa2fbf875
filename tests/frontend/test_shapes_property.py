"""Property tests: our shape functions and canonical pads agree with onnxruntime on random layer configs."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from onnx import helper

from gideon_deploy.errors import UnsupportedModelError
from tests.frontend.onnx_build import check_round_trip, make_model

N = helper.make_node
SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


@st.composite
def conv_configs(draw):
    groups = draw(st.sampled_from([1, 2, 4]))
    cin = groups * draw(st.integers(1, 2))
    cout = groups * draw(st.integers(1, 2))
    k = [draw(st.integers(1, 4)), draw(st.integers(1, 4))]
    s = [draw(st.integers(1, 3)), draw(st.integers(1, 3))]
    d = [draw(st.integers(1, 2)), draw(st.integers(1, 2))]
    auto_pad = draw(st.sampled_from(["NOTSET", "SAME_UPPER", "SAME_LOWER", "VALID"]))
    pads = [draw(st.integers(0, 2)) for _ in range(4)]
    h, w = draw(st.integers(6, 13)), draw(st.integers(6, 13))
    return groups, cin, cout, k, s, d, auto_pad, pads, h, w


@SETTINGS
@given(conv_configs())
def test_conv_shapes_match_ort(cfg):
    groups, cin, cout, k, s, d, auto_pad, pads, h, w = cfg
    attrs = dict(group=groups, kernel_shape=k, strides=s, auto_pad=auto_pad)
    if auto_pad == "NOTSET":
        attrs["pads"] = pads
    if auto_pad in ("NOTSET", "VALID"):
        attrs["dilations"] = d  # onnxruntime rejects SAME_* with dilations > 1
    weight = np.random.default_rng(0).standard_normal((cout, cin // groups, *k)).astype(np.float32)
    model = make_model([N("Conv", ["x", "w"], ["y"], **attrs)], [("x", [1, cin, h, w])], [("y", None)],
                       {"w": weight})
    try:
        graph = check_round_trip(model)
    except UnsupportedModelError as exc:  # a dilated kernel wider than the padded input
        assert "larger than the padded input" in exc.message
        return
    assert "auto_pad" not in graph.ops[0].attrs and len(graph.ops[0].attrs["pads"]) == 4


@SETTINGS
@given(st.sampled_from(["MaxPool", "AveragePool"]), st.integers(1, 4), st.integers(1, 3), st.integers(0, 1),
       st.sampled_from(["NOTSET", "SAME_UPPER", "VALID"]), st.lists(st.integers(0, 3), min_size=4, max_size=4),
       st.integers(5, 12), st.integers(0, 1))
def test_pool_shapes_match_ort(kind, k, s, ceil_mode, auto_pad, pads, size, include_pad):
    if auto_pad == "SAME_UPPER" and k < s:
        auto_pad = "VALID"  # onnxruntime computes negative SAME pads for kernel < stride and fails
    attrs = dict(kernel_shape=[k, k], strides=[s, s], ceil_mode=ceil_mode, auto_pad=auto_pad)
    if auto_pad == "NOTSET":
        attrs["pads"] = [min(p, k - 1) for p in pads]
    if kind == "AveragePool":
        attrs["count_include_pad"] = include_pad
    model = make_model([N(kind, ["x"], ["y"], **attrs)], [("x", [1, 2, size, size + 1])], [("y", None)])
    try:
        check_round_trip(model)
    except UnsupportedModelError as exc:  # only the documented limits may refuse
        assert any(m in exc.message for m in ("smaller than the kernel", "count_include_pad=1", "padded input"))


@SETTINGS
@given(st.sampled_from(["nearest", "linear"]),
       st.sampled_from(["half_pixel", "pytorch_half_pixel", "align_corners", "asymmetric"]),
       st.sampled_from(["round_prefer_floor", "round_prefer_ceil", "floor", "ceil"]),
       st.floats(0.3, 3.5), st.floats(0.3, 3.5), st.booleans())
def test_resize_matches_ort(mode, coord, nearest_mode, sh, sw, by_sizes):
    inits = {}
    if by_sizes:
        inits["z"] = np.array([1, 3, max(1, int(7 * sh)), max(1, int(9 * sw))], np.int64)
        inputs = ["x", "", "", "z"]
    else:
        inits["s"] = np.array([1, 1, sh, sw], np.float32)
        inputs = ["x", "", "s"]
    node = N("Resize", inputs, ["y"], mode=mode, coordinate_transformation_mode=coord, nearest_mode=nearest_mode)
    model = make_model([node], [("x", [1, 3, 7, 9])], [("y", None)], inits, opset=13)
    try:
        check_round_trip(model)
    except UnsupportedModelError as exc:  # a scale that floors a dim to 0
        assert "empty shape" in exc.message


@SETTINGS
@given(st.integers(1, 4), st.integers(1, 3), st.integers(1, 2), st.sampled_from(["NOTSET", "SAME_UPPER", "SAME_LOWER",
                                                                                  "VALID", "output_shape"]),
       st.lists(st.integers(0, 2), min_size=4, max_size=4), st.integers(0, 2), st.sampled_from([1, 2]))
def test_conv_transpose_shapes_match_ort(k, s, d, mode, pads, extra, groups):
    attrs = dict(kernel_shape=[k, k], strides=[s, s], dilations=[d, d], group=groups)
    if mode == "NOTSET":
        attrs["pads"] = [min(p, k - 1) for p in pads]
        attrs["output_padding"] = [min(extra, s - 1, d - 1 if d > 1 else s - 1)] * 2
    elif mode == "output_shape":
        full = [s * (5 - 1) + (k - 1) * d + 1, s * (7 - 1) + (k - 1) * d + 1]
        attrs["output_shape"] = [max(1, full[0] - extra), max(1, full[1] - extra)]
    else:
        attrs["auto_pad"] = mode
    weight = np.random.default_rng(1).standard_normal((2 * groups, 3, k, k)).astype(np.float32)
    model = make_model([N("ConvTranspose", ["x", "w"], ["y"], **attrs)], [("x", [1, 2 * groups, 5, 7])],
                       [("y", None)], {"w": weight})
    check_round_trip(model)


@SETTINGS
@given(st.lists(st.tuples(st.integers(-12, 12), st.integers(-14, 14), st.sampled_from([1, 2, 3, -1, -2])),
                min_size=1, max_size=3), st.permutations([0, 1, 2]))
def test_slice_matches_ort(specs, axes_order):
    axes = axes_order[:len(specs)]
    starts, ends, steps = (np.array([s[i] for s in specs], np.int64) for i in range(3))
    inits = {"s": starts, "e": ends, "a": np.array(axes, np.int64), "t": steps}
    model = make_model([N("Slice", ["x", "s", "e", "a", "t"], ["y"])], [("x", [4, 6, 9])], [("y", None)], inits)
    try:
        check_round_trip(model)
    except UnsupportedModelError as exc:  # a slice that selects nothing
        assert "empty shape" in exc.message
