"""Every kernel family of both back ends, bit for bit against the int8 interpreter, on the host
(gcc, ASan + UBSan) and on QEMU's Cortex-M55 (where CMSIS-NN runs its Helium code).

The cases are drawn from a seeded generator over the shapes that matter to the kernels: odd
channel counts (1, 3, 5, 17), strides 1 and 2, no / symmetric / one-sided padding,
dilation, groups, depthwise with channel multipliers, activation clamps; pools, binary ops
with and without broadcasting, fully connected layers, and every other family the portable
kernels have (they also run under the cmsis-nn back end). All cases of a back end are one C
program (tests/codegen/callfirmware.py): one build and one run per platform. Each case runs
on whole tensors and on random row bands.
"""
from __future__ import annotations

import numpy as np
import pytest
from onnx import helper, numpy_helper

from gideon_deploy.codegen.backend import PORTABLE, cmsis_backend
from gideon_deploy.codegen.cmsis_lib import open_cmsis_nn
from gideon_deploy.frontend.onnx_import import load_proto
from gideon_deploy.interp.int8 import run_int8
from gideon_deploy.passes import fold_model
from .callfirmware import Program, add_case, build_and_run, first_mismatch
from .test_kernels import conv_init, make_model
from .tiny import quantize_for_test

PADS = {"none": (0, 0, 0, 0), "same": None, "top_left": (1, 1, 0, 0), "bottom_right": (0, 0, 1, 1),
        "asym": (1, 0, 2, 1)}


def conv_model(rng, cin, cout, k, stride, pads, dil, groups, act, h, w):
    inits = []
    ins = ["x"] + conv_init(rng, "c", (cout, cin // groups, k[0], k[1]), inits, bias=bool(rng.integers(0, 2)))
    nodes = [helper.make_node("Conv", ins, ["y"], kernel_shape=list(k), strides=[stride] * 2, dilations=[dil] * 2,
                              pads=list(pads), group=groups)]
    out = "y"
    if act == "relu":
        nodes.append(helper.make_node("Relu", ["y"], ["z"]))
        out = "z"
    elif act == "clip":
        inits += [numpy_helper.from_array(np.array(-0.5, np.float32), "lo"),
                  numpy_helper.from_array(np.array(1.5, np.float32), "hi")]
        nodes.append(helper.make_node("Clip", ["y", "lo", "hi"], ["z"]))
        out = "z"
    return make_model(nodes, [("x", [1, cin, h, w])], [out], inits)


def conv_specs(rng, count: int):
    """(cin, cout, kernel, stride, pads, dilation, groups) covering the families CMSIS-NN splits into."""
    fixed = [(17, 5, (1, 1), 1, "none", 1, 1), (3, 17, (1, 1), 2, "none", 1, 1), (5, 3, (3, 3), 1, "same", 1, 1),
             (1, 5, (3, 3), 2, "same", 1, 1), (17, 17, (3, 3), 2, "asym", 1, 1), (3, 5, (5, 5), 1, "top_left", 2, 1),
             (5, 5, (3, 3), 1, "same", 1, 5), (17, 17, (3, 3), 2, "bottom_right", 1, 17),
             (3, 6, (3, 3), 1, "same", 1, 3), (1, 5, (3, 3), 1, "same", 1, 1), (5, 5, (5, 5), 1, "asym", 2, 5),
             (6, 9, (3, 3), 1, "same", 1, 3), (1, 3, (1, 3), 1, "none", 1, 1), (5, 5, (1, 1), 1, "none", 1, 5),
             # one input channel (our Helium stem kernel, 16 output channels per pass, and its tails)
             (1, 16, (3, 3), 2, "asym", 1, 1), (1, 17, (3, 3), 2, "same", 1, 1), (1, 35, (5, 5), 1, "bottom_right", 2, 1)]
    specs = list(fixed)
    while len(specs) < count:
        cin, cout = (int(v) for v in rng.choice([1, 3, 5, 17], 2))
        kind = rng.choice(["conv", "depthwise", "grouped"])
        groups = 1
        if kind == "depthwise":
            groups, cout = cin, cin * int(rng.integers(1, 3))
        elif kind == "grouped" and cin > 1:
            groups, cin, cout = 2, 2 * cin, 2 * cout
        k = int(rng.choice([1, 3, 5]))
        specs.append((cin, cout, (k, k), int(rng.integers(1, 3)), str(rng.choice(list(PADS))),
                      int(rng.integers(1, 3)), groups))
    return specs


def conv_cases(rng, count: int):
    for cin, cout, k, stride, pads, dil, groups in conv_specs(rng, count):
        if PADS[pads] is None:
            pads_v = tuple(((kk - 1) * dil) // 2 for kk in k) * 2
        else:
            pads_v = tuple(min(p, (k[i % 2] - 1) * dil) for i, p in enumerate(PADS[pads]))
        span = [(kk - 1) * dil + 1 for kk in k]
        h = int(rng.integers(max(1, span[0] - pads_v[0] - pads_v[2]), 12))
        w = int(rng.integers(max(1, span[1] - pads_v[1] - pads_v[3]), 12))
        act = str(rng.choice(["none", "relu", "clip"]))
        yield f"conv{cin}x{cout}k{k[0]}{k[1]}s{stride}{pads}d{dil}g{groups}", conv_model(
            rng, cin, cout, k, stride, pads_v, dil, groups, act, h, w)


def prescaled(kind_nodes, inputs, channels, spread, inits=()):
    """A per-channel scale conv in front gives the op non-trivial input quantization."""
    inits = list(inits) + [numpy_helper.from_array(np.full((channels, 1, 1, 1), spread, np.float32), "s_w")]
    nodes = [helper.make_node("Conv", ["x0", "s_w"], ["x"], group=channels, kernel_shape=[1, 1])] + kind_nodes
    return make_model(nodes, inputs, ["y"], inits)


def other_cases(rng):
    for kind in ("MaxPool", "AveragePool"):
        for k, stride, pads, c in ((2, 2, (0, 0, 0, 0), 3), (3, 1, (1, 1, 1, 1), 17), (3, 2, (1, 0, 0, 1), 5)):
            attrs = dict(kernel_shape=[k, k], strides=[stride] * 2, pads=list(pads))
            if kind == "AveragePool":
                attrs["count_include_pad"] = int(rng.integers(0, 2))
            yield f"{kind}{k}s{stride}c{c}", prescaled([helper.make_node(kind, ["x"], ["y"], **attrs)],
                                                       [("x0", [1, c, 7, 9])], c, 2.0)
    for c in (1, 33):   # the Helium max pool's 16-lane tail
        yield f"MaxPool3s1c{c}", prescaled([helper.make_node("MaxPool", ["x"], ["y"], kernel_shape=[3, 3], strides=[1, 1],
                                                             pads=[1, 1, 1, 1])], [("x0", [1, c, 5, 6])], c, 2.0)
    for kind, c in (("Add", 1), ("Add", 3), ("Add", 17), ("Sub", 3)):   # the Helium add's 4-lane tail
        nodes = [helper.make_node(kind, ["x", "b"], ["y"])]
        yield f"{kind}c{c}", prescaled(nodes, [("x0", [1, c, 3, 5]), ("b", [1, c, 3, 5])], c, 3.0)
    for kind, c in (("Mul", 17), ("Mul", 3)):   # the Helium mul (dense operands)
        nodes = [helper.make_node(kind, ["x", "b"], ["y"])]
        yield f"{kind}c{c}", prescaled(nodes, [("x0", [1, c, 3, 5]), ("b", [1, c, 3, 5])], c, 3.0)
    for kind, c in (("Max", 17), ("Min", 5)):   # operands on the output's grid: the 16-lane path
        nodes = [helper.make_node(kind, ["x", "x"], ["y"])]
        yield f"{kind}same{c}", prescaled(nodes, [("x0", [1, c, 3, 5])], c, 3.0)
    for c in (1, 5, 17):   # the Helium average pool's 4-lane tail
        yield f"AveragePool3s1c{c}", prescaled(
            [helper.make_node("AveragePool", ["x"], ["y"], kernel_shape=[3, 3], strides=[1, 1], pads=[1, 1, 1, 1],
                              count_include_pad=c % 2)], [("x0", [1, c, 5, 6])], c, 2.0)
    for mode, c in (("linear", 17), ("linear", 5), ("nearest", 3), ("nearest", 17)):
        yield f"resize_{mode}{c}", prescaled([helper.make_node("Resize", ["x", "", "sc"], ["y"], mode=mode)],
                                             [("x0", [1, c, 3, 4])], c, 2.0,
                                             [numpy_helper.from_array(np.array([1, 1, 2, 1.5], np.float32), "sc")])
    for c, pads in ((3, [0, 0, 1, 2, 0, 0, 1, 1]), (5, [0, 1, 1, 0, 0, 2, 0, 1]), (17, [0, 0, 0, 1, 0, 0, 0, 0])):
        yield f"pad{c}", prescaled([helper.make_node("Pad", ["x", "pads", "cval"], ["y"], mode="constant")],
                                   [("x0", [1, c, 3, 4])], c, 2.0,
                                   [numpy_helper.from_array(np.array(pads, np.int64), "pads"),
                                    numpy_helper.from_array(np.array(0.75, np.float32), "cval")])
    for kind in ("Add", "Sub", "Mul", "Max"):
        for other in ((1, 5, 4, 6), (1, 1, 4, 6), (1, 5, 1, 1)):
            nodes = [helper.make_node(kind, ["x", "b"], ["y"])]
            yield f"{kind}{other}", prescaled(nodes, [("x0", [1, 5, 4, 6]), ("b", list(other))], 5, 3.0)
    for rows, k, n in ((1, 17, 5), (3, 5, 17)):
        inits = [numpy_helper.from_array(rng.normal(0, 0.5, (n, k)).astype(np.float32), "w"),
                 numpy_helper.from_array(rng.normal(0, 0.2, n).astype(np.float32), "bb")]
        yield f"gemm{rows}x{k}x{n}", make_model([helper.make_node("Gemm", ["x", "w", "bb"], ["y"], transB=1)],
                                                [("x", [rows, k])], ["y"], inits)
    yield "softmax", prescaled([helper.make_node("Softmax", ["x"], ["y"], axis=1)], [("x0", [1, 17, 3, 4])], 17, 4.0)
    # the Helium kernels' tails (4 and 16 lanes): odd channel counts, and Gideon's 65 / 64
    for c in (1, 3, 5, 65):
        yield f"softmax{c}", prescaled([helper.make_node("Softmax", ["x"], ["y"], axis=1)], [("x0", [1, c, 2, 3])],
                                       c, float(rng.uniform(0.5, 8.0)))
    for c in (1, 3, 5, 17, 64):
        eps = numpy_helper.from_array(np.array(1e-12, np.float32), "eps")
        nodes = [helper.make_node("ReduceL2", ["x"], ["n"], axes=[1], keepdims=1),
                 helper.make_node("Clip", ["n", "eps"], ["nc"]), helper.make_node("Div", ["x", "nc"], ["y"])]
        model = prescaled(nodes, [("x0", [1, c, 2, 3])], c, float(rng.uniform(0.5, 8.0)), [eps])
        model.opset_import[0].version = 13
        yield f"l2norm{c}", model
    for c, b, mode in ((1, 2, "DCR"), (3, 2, "CRD"), (5, 3, "DCR"), (1, 8, "DCR"), (17, 2, "DCR")):
        yield f"d2s{c}b{b}{mode}", prescaled(
            [helper.make_node("DepthToSpace", ["x"], ["y"], blocksize=b, mode=mode)], [("x0", [1, c * b * b, 3, 2])],
            c * b * b, 2.0)
    yield "sigmoid", prescaled([helper.make_node("Sigmoid", ["x"], ["y"])], [("x0", [1, 3, 5, 6])], 3, 4.0)
    yield "resize", prescaled([helper.make_node("Resize", ["x", "", "sc"], ["y"], mode="linear")],
                              [("x0", [1, 3, 4, 5])], 3, 2.0,
                              [numpy_helper.from_array(np.array([1, 1, 2, 2], np.float32), "sc")])
    yield "d2s", prescaled([helper.make_node("DepthToSpace", ["x"], ["y"], blocksize=2)], [("x0", [1, 8, 3, 4])], 8, 2.0)
    yield "concat", prescaled([helper.make_node("Concat", ["x", "x1"], ["y"], axis=1)],
                              [("x0", [1, 3, 4, 5]), ("x1", [1, 5, 4, 5])], 3, 2.0)
    yield "transpose", prescaled([helper.make_node("Transpose", ["x"], ["y"], perm=[0, 2, 3, 1])],
                                 [("x0", [1, 5, 3, 4])], 5, 2.0)


def collect(seed: int = 0):
    """(name, qgraph, params, interpreter values) of every case, deterministic."""
    rng = np.random.default_rng(seed)
    cases = []
    for name, model in list(conv_cases(rng, 43)) + list(other_cases(rng)):
        qg, params = quantize_for_test(fold_model(load_proto(model)), seed=len(cases))
        feeds = {n: rng.integers(-128, 128, qg.tensor(n).shape, dtype=np.int8) for n in qg.inputs}
        cases.append((name, qg, params, run_int8(qg, params, feeds, outputs="all")))
    return cases


@pytest.fixture(scope="module")
def cases():
    return collect()


@pytest.fixture(params=["portable", "cmsis-nn"])
def backend(request):
    """Each back end; cmsis-nn with the pinned CMSIS-NN of ../shared (skipped without it)."""
    if request.param == "portable":
        return PORTABLE
    return cmsis_backend(open_cmsis_nn(request.getfixturevalue("cmsis_nn").resolve()))


def program(cases, backend) -> Program:
    prog = Program()
    rng = np.random.default_rng(1)
    for i, (name, qg, params, ref) in enumerate(cases):
        for j, op in enumerate(qg.ops):
            add_case(prog, backend, qg, params, ref, op, f"k{i}_{j}", rng, bands=True)
    return prog


@pytest.mark.cc
@pytest.mark.slow
def test_every_family_on_the_host(cases, backend, tmp_path):
    results = build_and_run(program(cases, backend), backend, tmp_path, "host")
    assert len(results) > 150
    assert first_mismatch(results) is None, first_mismatch(results)


@pytest.mark.arm
@pytest.mark.qemu
@pytest.mark.slow
def test_every_family_on_the_cortex_m55(cases, backend, tmp_path):
    results = build_and_run(program(cases, backend), backend, tmp_path, "qemu")
    assert first_mismatch(results) is None, first_mismatch(results)


def test_the_cases_reach_every_cmsis_function(cases, cmsis_nn):
    """The cmsis-nn cases call every CMSIS-NN function the back end can choose."""
    prog = program(cases, cmsis_backend(open_cmsis_nn(cmsis_nn.resolve())))
    assert prog.functions >= {"arm_convolve_s8", "arm_convolve_1x1_s8", "arm_convolve_1x1_s8_fast",
                              "arm_depthwise_conv_s8_opt", "arm_depthwise_conv_s8",
                              "arm_fully_connected_per_channel_s8"}
