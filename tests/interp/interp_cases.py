"""One small quantized graph per supported op (and variants), shared by the tests and
benchmarks/interp_agreement.py. Each case returns (builder, outputs, quantize kwargs, tol_ref)
where tol_ref is the allowed LSB distance from the float reference."""
from __future__ import annotations

import numpy as np

from interp_helpers import Builder

CASES = {}


def case(name, tol_ref=1, min_exact=0.9, **qkw):
    def deco(f):
        CASES[name] = (f, tol_ref, min_exact, qkw)
        return f
    return deco


def _conv(b, x, cin, cout, k, stride=1, pads=(0, 0, 0, 0), group=1, dil=1, clamp=None, bias=True, name="c"):
    w = b.weight(name + "_w", (cout, cin // group, k, k))
    ins = [x, w] + ([b.weight(name + "_b", (cout,), 0.2)] if bias else [])
    attrs = dict(kernel_shape=(k, k), strides=(stride, stride), pads=pads, dilations=(dil, dil), group=group)
    if clamp:
        attrs["clamp"] = clamp
    return b.op("Conv", ins, attrs, name=name)


@case("conv3x3")
def c_conv(b):
    return _conv(b, b.input("x", (1, 4, 9, 11)), 4, 6, 3, pads=(1, 1, 1, 1))


@case("conv_stride2_relu")
def c_conv_s2(b):
    return _conv(b, b.input("x", (1, 3, 12, 10)), 3, 8, 3, 2, (1, 1, 0, 1), clamp=(0.0, float("inf")))


@case("conv_relu6_dilated")
def c_conv_d(b):
    return _conv(b, b.input("x", (1, 4, 10, 10)), 4, 4, 3, 1, (2, 2, 2, 2), dil=2, clamp=(0.0, 6.0))


@case("conv_grouped")
def c_conv_g(b):
    return _conv(b, b.input("x", (1, 6, 8, 8)), 6, 4, 3, 1, (1, 1, 1, 1), group=2)


@case("conv_depthwise")
def c_dw(b):
    return _conv(b, b.input("x", (1, 5, 9, 9)), 5, 5, 3, 1, (1, 1, 1, 1), group=5)


@case("conv_depthwise_mult2_stride2")
def c_dw2(b):
    return _conv(b, b.input("x", (1, 3, 9, 9)), 3, 6, 3, 2, (1, 1, 1, 1), group=3)


@case("conv1x1_nobias_uint8", dtype="uint8")
def c_pw(b):
    return _conv(b, b.input("x", (1, 8, 5, 7), 0.0, 1.0), 8, 3, 1, bias=False)


@case("conv_transpose")
def c_convt(b):
    x = b.input("x", (1, 4, 5, 6))
    w = b.weight("w", (4, 3, 3, 3))
    return b.op("ConvTranspose", [x, w, b.weight("bias", (3,), 0.2)],
                dict(kernel_shape=(3, 3), strides=(2, 2), pads=(1, 1, 1, 1), dilations=(1, 1), group=1,
                     output_padding=(1, 1)))


@case("conv_transpose_grouped_dilated")
def c_convt2(b):
    x = b.input("x", (1, 4, 4, 5))
    w = b.weight("w", (4, 3, 2, 3))
    return b.op("ConvTranspose", [x, w],
                dict(kernel_shape=(2, 3), strides=(1, 2), pads=(0, 1, 1, 0), dilations=(2, 1), group=2,
                     output_padding=(0, 1)))


@case("gemm_transb0_uint8", dtype="uint8")
def c_gemm0(b):
    x = b.input("x", (3, 10), 0, 2)
    return b.op("Gemm", [x, b.weight("w", (10, 4)), b.weight("bias", (4,), 0.2)],
                dict(transB=0, alpha=1.0, beta=1.0, transA=0))


@case("add_uint8_sigmoid", dtype="uint8")
def c_add_u8(b):
    s = b.op("Add", [b.input("x", (1, 3, 4, 4)), b.input("y", (1, 3, 4, 4), -2, 3)])
    return b.op("Sigmoid", [s])


@case("pad_negative_crop")
def c_pad_neg(b):
    x = b.input("x", (1, 2, 5, 5))
    return b.op("Pad", [x, b.const("pads", np.array([0, 0, -1, 2, 0, 0, 1, -2], np.int64))], dict(mode="constant"))


@case("pad_edge_value")
def c_pad_edge(b):
    x = b.input("x", (1, 2, 4, 4))
    return b.op("Pad", [x, b.const("pads", np.array([0, 0, 2, 1, 0, 0, 1, 2], np.int64))], dict(mode="edge"))


@case("gemm")
def c_gemm(b):
    x = b.input("x", (2, 16))
    return b.op("Gemm", [x, b.weight("w", (5, 16)), b.weight("bias", (5,), 0.2)],
                dict(transB=1, alpha=1.0, beta=1.0, transA=0))


@case("matmul_const")
def c_matmul(b):
    x = b.input("x", (1, 3, 8))
    return b.op("MatMul", [x, b.weight("w", (8, 4))])


@case("add_residual")
def c_add(b):
    x, y = b.input("x", (1, 4, 5, 5)), b.input("y", (1, 4, 5, 5), -3, 2)
    return b.op("Add", [x, y], dict(clamp=(0.0, float("inf"))))


@case("sub_broadcast")
def c_sub(b):
    return b.op("Sub", [b.input("x", (1, 4, 5, 5)), b.input("y", (1, 4, 1, 5), -2, 2)])


@case("mul_activations")
def c_mul(b):
    return b.op("Mul", [b.input("x", (1, 3, 4, 4)), b.input("y", (1, 3, 4, 4), 0, 2)])


@case("mul_per_channel_const")
def c_mulc(b):
    return b.op("Mul", [b.input("x", (1, 4, 3, 3)), b.const("c", np.array([0.5, -2.0, 1.5, 3.0]).reshape(4, 1, 1))])


@case("add_per_channel_const_quantized", quantize_consts=True)
def c_addc(b):
    return b.op("Add", [b.input("x", (1, 4, 3, 3)), b.const("c", np.array([0.5, -1.0, 0.25, 2.0]).reshape(1, 4, 1, 1))])


# float constant: derive_params quantizes it to int8 while onnxruntime multiplies by the float itself
@case("mul_full_const_float", min_exact=0.75)
def c_mul_full(b):
    return b.op("Mul", [b.input("x", (1, 2, 3, 3)), b.const("c", np.linspace(-1, 2, 18).reshape(1, 2, 3, 3))])


@case("mul_full_const_quantized", quantize_consts=True)
def c_mul_full_q(b):
    return b.op("Mul", [b.input("x", (1, 2, 5, 5)), b.const("c", np.linspace(-1, 2, 50).reshape(1, 2, 5, 5))])


@case("affine_relu")
def c_affine(b):
    x = b.input("x", (1, 5, 4, 4))
    return b.op("Affine", [x, b.const("a", np.array([0.3, -1.2, 2.0, 0.01, 1.0])),
                           b.const("bb", np.array([0.1, 0.0, -0.5, 3.0, 0.2]))], dict(clamp=(0.0, float("inf"))))


@case("affine_quantized_consts", quantize_consts=True)
def c_affine_q(b):
    x = b.input("x", (1, 3, 4, 4))
    return b.op("Affine", [x, b.const("a", np.array([0.3, -1.2, 2.0])), b.const("bb", np.array([0.1, 0.0, -0.5]))])


@case("max_elementwise")
def c_max(b):
    return b.op("Max", [b.input("x", (1, 3, 4, 4)), b.input("y", (1, 3, 4, 4), -0.5, 3)])


@case("concat_rescale")
def c_concat(b):
    x, y = b.input("x", (1, 2, 4, 4)), b.input("y", (1, 3, 4, 4), -4, 1)
    return b.op("Concat", [x, y], dict(axis=1))


@case("maxpool")
def c_maxpool(b):
    return b.op("MaxPool", [b.input("x", (1, 3, 9, 8))],
                dict(kernel_shape=(2, 2), strides=(2, 2), pads=(0, 0, 0, 0), dilations=(1, 1), ceil_mode=0))


@case("maxpool_3x3_pad")
def c_maxpool3(b):
    return b.op("MaxPool", [b.input("x", (1, 2, 7, 7))],
                dict(kernel_shape=(3, 3), strides=(2, 2), pads=(1, 1, 1, 1), dilations=(1, 1), ceil_mode=0))


@case("avgpool_exclude_pad")
def c_avg(b):
    return b.op("AveragePool", [b.input("x", (1, 3, 7, 6))],
                dict(kernel_shape=(3, 3), strides=(2, 2), pads=(1, 1, 1, 1), count_include_pad=0, ceil_mode=0))


@case("avgpool_include_pad")
def c_avg2(b):
    return b.op("AveragePool", [b.input("x", (1, 2, 6, 6))],
                dict(kernel_shape=(2, 2), strides=(1, 1), pads=(1, 1, 0, 0), count_include_pad=1, ceil_mode=0))


@case("global_avgpool")
def c_gap(b):
    return b.op("GlobalAveragePool", [b.input("x", (1, 4, 6, 7))])


def _resize(b, mode, ctm, shape_in=(1, 2, 5, 6), out_hw=(10, 12), nearest="round_prefer_floor"):
    x = b.input("x", shape_in)
    sizes = b.const("sizes", np.array(list(shape_in[:2]) + list(out_hw), np.int64))
    attrs = dict(mode=mode, coordinate_transformation_mode=ctm)
    if mode == "nearest":
        attrs["nearest_mode"] = nearest
    return b.op("Resize", [x, "", "", sizes], attrs)


@case("resize_bilinear_half_pixel")
def c_rb1(b):
    return _resize(b, "linear", "half_pixel")


@case("resize_bilinear_align_corners")
def c_rb2(b):
    return _resize(b, "linear", "align_corners", out_hw=(9, 13))


@case("resize_bilinear_asymmetric_x8")
def c_rb3(b):
    return _resize(b, "linear", "asymmetric", (1, 2, 3, 4), (24, 32))


@case("resize_bilinear_pytorch_half_pixel")
def c_rb4(b):
    return _resize(b, "linear", "pytorch_half_pixel", out_hw=(7, 1))


@case("resize_nearest_asymmetric_floor")
def c_rn1(b):
    return _resize(b, "nearest", "asymmetric", nearest="floor")


@case("resize_nearest_half_pixel")
def c_rn2(b):
    return _resize(b, "nearest", "half_pixel", out_hw=(8, 9))


@case("resize_nearest_tf_half_pixel_for_nn")
def c_rn3(b):
    return _resize(b, "nearest", "tf_half_pixel_for_nn", out_hw=(7, 11))


@case("resize_nearest_align_corners_ceil")
def c_rn4(b):
    return _resize(b, "nearest", "align_corners", out_hw=(9, 8), nearest="ceil")


@case("resize_nearest_round_prefer_ceil_down")
def c_rn5(b):
    return _resize(b, "nearest", "half_pixel", (1, 2, 8, 9), (3, 4), nearest="round_prefer_ceil")


@case("resize_linear_fractional_scales")
def c_rl5(b):
    x = b.input("x", (1, 2, 4, 6))
    scales = b.const("scales", np.array([1.0, 1.0, 1.5, 0.75], np.float32))
    return b.op("Resize", [x, "", scales], dict(mode="linear", coordinate_transformation_mode="half_pixel"))


@case("depth_to_space_dcr")
def c_d2s(b):
    return b.op("DepthToSpace", [b.input("x", (1, 8, 3, 4))], dict(blocksize=2, mode="DCR"))


@case("depth_to_space_crd")
def c_d2s2(b):
    return b.op("DepthToSpace", [b.input("x", (1, 8, 3, 4))], dict(blocksize=2, mode="CRD"))


@case("space_to_depth")
def c_s2d(b):
    return b.op("SpaceToDepth", [b.input("x", (1, 2, 4, 6))], dict(blocksize=2))


@case("pad_constant")
def c_pad(b):
    x = b.input("x", (1, 2, 4, 4))
    return b.op("Pad", [x, b.const("pads", np.array([0, 0, 1, 2, 0, 0, 2, 1], np.int64))], dict(mode="constant"))


@case("pad_reflect")
def c_pad2(b):
    x = b.input("x", (1, 2, 4, 4))
    return b.op("Pad", [x, b.const("pads", np.array([0, 0, 1, 1, 0, 0, 2, 1], np.int64))], dict(mode="reflect"))


@case("reshape_transpose_flatten")
def c_rt(b):
    x = b.input("x", (1, 4, 3, 2))
    r = b.op("Reshape", [x, b.const("shape", np.array([1, 2, 2, 6], np.int64))], shape=(1, 2, 2, 6))
    t = b.op("Transpose", [r], dict(perm=(0, 3, 1, 2)))
    return b.op("Flatten", [t], dict(axis=1), shape=(1, 24))


@case("slice_gather")
def c_sg(b):
    x = b.input("x", (1, 6, 5, 5))
    s = b.op("Slice", [x, b.const("st", np.array([1, -1], np.int64)), b.const("en", np.array([5, -6], np.int64)),
                       b.const("ax", np.array([1, 3], np.int64)), b.const("sp", np.array([2, -2], np.int64))])
    return b.op("Gather", [s, b.const("idx", np.array([1, 0], np.int64))], dict(axis=1))


def _unary(kind, attrs=None, lo=-4.0, hi=4.0):
    def build(b):
        return b.op(kind, [b.input("x", (1, 3, 5, 5), lo, hi)], attrs or {})
    return build


for _kind, _attrs in [("Sigmoid", None), ("Tanh", None), ("HardSigmoid", dict(alpha=0.2, beta=0.5)),
                      ("HardSwish", None), ("LeakyRelu", dict(alpha=0.1)), ("Relu", None)]:
    case(f"unary_{_kind.lower()}")(_unary(_kind, _attrs))


for _kind, _lo, _hi in [("Exp", -3, 1), ("Elu", -3, 3), ("Softplus", -4, 4), ("Abs", -2, 1), ("Erf", -2, 2),
                        ("Sqrt", 0, 4), ("Log", 0.05, 4), ("Reciprocal", 0.2, 3), ("Neg", -1, 2)]:
    case(f"unary_{_kind.lower()}")(_unary(_kind, None, _lo, _hi))


@case("pow_const")
def c_pow(b):
    return b.op("Pow", [b.input("x", (1, 2, 4, 4), -2, 2), b.const("e", np.array(2.0))])


@case("div_per_channel_const")
def c_div(b):
    return b.op("Div", [b.input("x", (1, 3, 4, 4)), b.const("d", np.array([2.0, -0.5, 4.0]).reshape(3, 1, 1))])


@case("min_with_const_quantized", quantize_consts=True)
def c_min(b):
    return b.op("Min", [b.input("x", (1, 3, 4, 4), -2, 2), b.const("c", np.linspace(-1, 1, 16).reshape(1, 1, 4, 4))])


@case("reduce_mean_keepdims")
def c_rmean(b):
    return b.op("ReduceMean", [b.input("x", (1, 4, 5, 6))], dict(axes=(2, 3), keepdims=1))


@case("reduce_max_channels")
def c_rmax(b):
    return b.op("ReduceMax", [b.input("x", (1, 4, 5, 6))], dict(axes=(1,), keepdims=0))


@case("global_maxpool")
def c_gmp(b):
    return b.op("GlobalMaxPool", [b.input("x", (1, 4, 5, 6))])


@case("split_expand_tile")
def c_split(b):
    x = b.input("x", (1, 6, 3, 1))
    p, q = b.op("Split", [x, b.const("sp", np.array([2, 4], np.int64))], dict(axis=1), outputs=2, name="split")
    e = b.op("Expand", [p, b.const("shape", np.array([1, 2, 3, 4], np.int64))])
    t = b.op("Tile", [q, b.const("reps", np.array([1, 1, 1, 4], np.int64))])
    return b.op("Concat", [e, t], dict(axis=1))


@case("clip_standalone")
def c_clip(b):
    return b.op("Clip", [b.input("x", (1, 3, 4, 4), -3, 3), b.const("lo", np.array(-1.0)), b.const("hi", np.array(2.0))])


@case("prelu_per_channel")
def c_prelu(b):
    return b.op("PRelu", [b.input("x", (1, 3, 4, 4)), b.const("slope", np.array([0.1, 0.5, -0.2]).reshape(3, 1, 1))])


@case("softmax_channels")
def c_softmax(b):
    return b.op("Softmax", [b.input("x", (1, 65, 3, 4), -6, 6)], dict(axis=1))


@case("l2norm_channels")
def c_l2(b):
    return b.op("L2Norm", [b.input("x", (1, 16, 3, 4))], dict(axis=1, eps=1e-12))


# the float oracle keeps every intermediate in float: errors of 4 requantized ops add up
@case("chain_conv_pool_concat_resize", tol_ref=3)
def c_chain(b):
    x = b.input("x", (1, 3, 16, 16), 0, 1)
    c1 = _conv(b, x, 3, 8, 3, 1, (1, 1, 1, 1), clamp=(0.0, float("inf")), name="c1")
    p = b.op("MaxPool", [c1], dict(kernel_shape=(2, 2), strides=(2, 2), pads=(0, 0, 0, 0), dilations=(1, 1)))
    c2 = _conv(b, p, 8, 8, 3, 1, (1, 1, 1, 1), clamp=(0.0, float("inf")), name="c2")
    up = b.op("Resize", [c2, "", "", b.const("sz", np.array([1, 8, 16, 16], np.int64))],
              dict(mode="linear", coordinate_transformation_mode="half_pixel"))
    cat = b.op("Concat", [c1, up], dict(axis=1))
    return _conv(b, cat, 16, 4, 1, name="head")


def build_case(name: str, seed: int = 0):
    f, tol, min_exact, qkw = CASES[name]
    b = Builder(seed)
    out = f(b)
    return b, out, qkw, tol, min_exact
