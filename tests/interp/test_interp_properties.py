"""Property tests: random shapes, strides, pads, groups and quantization parameters.

Oracle: the float64 reference on the dequantized inputs, quantized to the output
grid; the integer result may differ by at most 1 LSB (the double rounding and
the tie rule). Row bands run through run_op with a pads override must equal the
corresponding rows of the whole-tensor result bit for bit (the planner's contract).
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from gideon_deploy.fixedpoint import quantize_multiplier, requantize
from gideon_deploy.interp.int8 import dequantize_array, quantize_array, run_int8, run_op
from gideon_deploy.intparams import derive_params
from gideon_deploy.ir import QuantInfo

from interp_helpers import Builder, float_expected, lsb_diff, quantize_graph

SETTINGS = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def qinfo(draw, dtype="int8"):
    scale = 10 ** draw(st.floats(-3, 0.5))
    lo = -128 if dtype == "int8" else 0
    zp = draw(st.integers(lo, lo + 255))
    return QuantInfo(np.array(scale, np.float32), np.array(zp, dtype), None, dtype)


def run_case(b: Builder, out: str, fixed: dict, seed: int):
    """Draw random integer inputs on the inputs' grids (fixed, or min-max of the builder's sample),
    calibrate every other tensor min-max on exactly those inputs, run both interpreters."""
    g = b.graph(out)
    rng = np.random.default_rng(seed)
    probe = quantize_graph(g, [b.sample], fixed={n: fixed[n] for n in g.inputs if n in fixed})
    q_inputs = {}
    for n in g.inputs:
        q = probe.tensor(n).quant
        lo, hi = (-128, 127) if q.dtype == "int8" else (0, 255)
        q_inputs[n] = rng.integers(lo, hi + 1, size=g.tensor(n).shape).astype(q.dtype)
        fixed = {**fixed, n: q}
    real = {n: dequantize_array(v, probe.tensor(n).quant) for n, v in q_inputs.items()}
    qg = quantize_graph(g, [real], fixed=fixed)
    params = derive_params(qg)
    ours = run_int8(qg, params, q_inputs)[out]
    ref = float_expected(qg, q_inputs)[out]
    if np.any(ref != ref.flat[0]):  # not a degenerate case: the integer result must vary too
        assert np.any(ours != ours.flat[0])
    return qg, params, q_inputs, ours, ref


@st.composite
def conv_geometry(draw):
    groups = draw(st.sampled_from([1, 1, 2, 3]))
    cin = groups * draw(st.integers(1, 3))
    depthwise = draw(st.booleans())
    if depthwise:
        groups, cin = cin, cin
    cout = groups * draw(st.integers(1, 3))
    k = draw(st.integers(1, 3))
    stride, dil = draw(st.integers(1, 3)), draw(st.integers(1, 2))
    pads = tuple(draw(st.integers(0, 2)) for _ in range(4))
    h, w = draw(st.integers(1, 10)), draw(st.integers(1, 10))
    return dict(groups=groups, cin=cin, cout=cout, k=k, stride=stride, dil=dil, pads=pads, h=h, w=w)


def build_conv(geo, seed):
    b = Builder(seed)
    x = b.input("x", (1, geo["cin"], geo["h"], geo["w"]))
    eff = (geo["k"] - 1) * geo["dil"] + 1
    assume(geo["h"] + geo["pads"][0] + geo["pads"][2] >= eff and geo["w"] + geo["pads"][1] + geo["pads"][3] >= eff)
    w = b.weight("w", (geo["cout"], geo["cin"] // geo["groups"], geo["k"], geo["k"]))
    bias = b.weight("b", (geo["cout"],), 0.3)
    out = b.op("Conv", [x, w, bias], dict(kernel_shape=(geo["k"],) * 2, strides=(geo["stride"],) * 2,
                                          pads=geo["pads"], dilations=(geo["dil"],) * 2, group=geo["groups"]),
               name="conv")
    return b, out


@SETTINGS
@given(geo=conv_geometry(), data=st.data(), seed=st.integers(0, 2 ** 16))
def test_conv_within_one_lsb_of_float(geo, data, seed):
    b, out = build_conv(geo, seed)
    fixed = {"x": qinfo(data.draw)}
    *_, ours, ref = run_case(b, out, fixed, seed)
    assert lsb_diff(ours, ref).max() <= 1


@SETTINGS
@given(geo=conv_geometry(), cut=st.floats(0.0, 1.0), seed=st.integers(0, 2 ** 16))
def test_conv_row_bands_equal_whole(geo, cut, seed):
    b, out = build_conv(geo, seed)
    qg, params, q_inputs, ours, _ = run_case(b, out, {}, seed)
    op, p = qg.op("conv"), params["conv"]
    oh = ours.shape[2]
    r = int(cut * oh)
    pieces = []
    for r0, r1 in ((0, r), (r, oh)):
        if r1 <= r0:
            continue
        top_in = r0 * p.stride_h - p.pad_top
        bot_in = (r1 - 1) * p.stride_h - p.pad_top + (p.weights.shape[2] - 1) * p.dilation_h + 1
        h = geo["h"]
        lo, hi = min(max(top_in, 0), h), min(max(bot_in, 0), h)
        hi = max(hi, lo)  # a band whose window lies wholly in the padding reads no real row
        band = q_inputs["x"][:, :, lo:hi]
        pads = (max(0, min(bot_in, 0) - top_in), p.pad_left, max(0, bot_in - max(top_in, h)), p.pad_right)
        pieces.append(run_op(qg, op, p, {"x": band}, pads=pads)[out])
    np.testing.assert_array_equal(np.concatenate(pieces, axis=2), ours)


@SETTINGS
@given(kind=st.sampled_from(["MaxPool", "AveragePool"]), k=st.integers(1, 3), s=st.integers(1, 3),
       pad=st.integers(0, 1), include=st.booleans(), h=st.integers(3, 9), w=st.integers(3, 9),
       data=st.data(), seed=st.integers(0, 2 ** 16))
def test_pool_within_one_lsb_and_bands(kind, k, s, pad, include, h, w, data, seed):
    assume(pad < k)
    b = Builder(seed)
    x = b.input("x", (1, 2, h, w))
    attrs = dict(kernel_shape=(k, k), strides=(s, s), pads=(pad,) * 4, ceil_mode=0)
    attrs.update(dict(dilations=(1, 1)) if kind == "MaxPool" else dict(count_include_pad=int(include)))
    out = b.op(kind, [x], attrs, name="pool")
    fixed = {"x": qinfo(data.draw)}
    qg, params, q_inputs, ours, ref = run_case(b, out, fixed, seed)
    assert lsb_diff(ours, ref).max() <= 1
    p, oh = params["pool"], ours.shape[2]
    r = oh // 2
    if r == 0:
        return
    bot_in = (r - 1) * s - p.pad_top + k  # the first r output rows read input rows [-pad_top, bot_in)
    first = run_op(qg, qg.op("pool"), p, {"x": q_inputs["x"][:, :, 0:min(bot_in, h)]},
                   pads=(p.pad_top, p.pad_left, max(0, bot_in - h), p.pad_right))[out]
    np.testing.assert_array_equal(first, ours[:, :, :r])


@SETTINGS
@given(op=st.sampled_from(["Add", "Sub", "Mul"]), shape2=st.sampled_from([(1, 3, 4, 5), (1, 3, 1, 5), (1, 1, 4, 1), (5,)]),
       data=st.data(), seed=st.integers(0, 2 ** 16))
def test_elementwise_within_one_lsb(op, shape2, data, seed):
    b = Builder(seed)
    x, y = b.input("x", (1, 3, 4, 5)), b.input("y", shape2)
    out = b.op(op, [x, y], name="e")
    fixed = {"x": qinfo(data.draw), "y": qinfo(data.draw)}
    *_, ours, ref = run_case(b, out, fixed, seed)
    assert lsb_diff(ours, ref).max() <= 1


@SETTINGS
@given(mode=st.sampled_from(["linear", "nearest"]),
       ctm=st.sampled_from(["half_pixel", "align_corners", "asymmetric", "pytorch_half_pixel"]),
       h=st.integers(1, 6), w=st.integers(1, 6), oh=st.integers(1, 14), ow=st.integers(1, 14),
       data=st.data(), seed=st.integers(0, 2 ** 16))
def test_resize_within_one_lsb(mode, ctm, h, w, oh, ow, data, seed):
    b = Builder(seed)
    x = b.input("x", (1, 2, h, w))
    sizes = b.const("sizes", np.array([1, 2, oh, ow], np.int64))
    out = b.op("Resize", [x, "", "", sizes], dict(mode=mode, coordinate_transformation_mode=ctm), name="r")
    fixed = {"x": qinfo(data.draw)}
    *_, ours, ref = run_case(b, out, fixed, seed)
    assert lsb_diff(ours, ref).max() <= 1


@SETTINGS
@given(kind=st.sampled_from(["Softmax", "L2Norm"]), c=st.integers(1, 80), data=st.data(), seed=st.integers(0, 2 ** 16))
def test_softmax_l2norm_within_one_lsb(kind, c, data, seed):
    b = Builder(seed)
    x = b.input("x", (1, c, 2, 3))
    out = b.op(kind, [x], dict(axis=1) if kind == "Softmax" else dict(axis=1, eps=1e-12), name="n")
    out_q = (QuantInfo(np.array(1 / 256, np.float32), np.array(-128, np.int8)) if kind == "Softmax"
             else QuantInfo(np.array(1 / 128, np.float32), np.array(0, np.int8)))
    fixed = {"x": qinfo(data.draw), "n": out_q}
    *_, ours, ref = run_case(b, out, fixed, seed)
    assert lsb_diff(ours, ref).max() <= 1


@SETTINGS
@given(acc=st.integers(-(2 ** 24), 2 ** 24), log_m=st.floats(-20, 3))
def test_requantize_within_one_of_exact(acc, log_m):
    real = 2.0 ** log_m
    m, s = quantize_multiplier(real)
    got = int(requantize(np.int64(acc), m, s))
    exact = acc * m * 2.0 ** (s - 31)
    assert abs(got - exact) <= 1.0


def test_quantize_array_rounds_half_to_even_and_saturates():
    q = QuantInfo(np.array(0.5, np.float32), np.array(1, np.int8))
    x = np.array([0.25, 0.75, -0.25, 100.0, -100.0])
    assert quantize_array(x, q).tolist() == [1, 3, 1, 127, -128]
