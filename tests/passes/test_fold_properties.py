"""Property test: BatchNorm between two convs, over shapes, groups, strides, dilations and pads.

Whatever the geometry, the folded graph must match onnxruntime on the original, and
the BN must stay an Affine exactly when folding it would be inexact (it follows a
ReLU, the next conv pads, and its shift is not zero).
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from onnx import helper

from gideon_deploy.passes import fold_affine, fold_batchnorm

from .builders import bn_node, check_equivalent, conv_node, kinds, make_model


@st.composite
def layouts(draw):
    group = draw(st.sampled_from([1, 2]))
    return dict(group=group, channels=2 * draw(st.integers(1, 3)), k=draw(st.sampled_from([1, 3])),
                pad=draw(st.sampled_from([0, 1])), stride=draw(st.sampled_from([1, 2])),
                dilation=draw(st.sampled_from([1, 2])), after_relu=draw(st.booleans()),
                shift=draw(st.booleans()), seed=draw(st.integers(0, 2**16)))


def _model(p):
    rng = np.random.default_rng(p["seed"])
    c, g = p["channels"], p["group"]
    inits = {"w1": rng.normal(0, 0.5, (c, 3, 3, 3)).astype(np.float32),
             "w2": rng.normal(0, 0.5, (4, c // g, p["k"], p["k"])).astype(np.float32),
             "b2": rng.normal(0, 0.5, 4).astype(np.float32)}
    nodes = [conv_node("x", "w1", None, "c1")]
    src = "c1"
    if p["after_relu"]:
        nodes.append(helper.make_node("Relu", ["c1"], ["r1"], name="relu"))
        src = "r1"
    nodes.append(bn_node(src, "bn", "n", inits, c, rng, shift=p["shift"]))
    pads = [p["pad"]] * 4
    nodes.append(helper.make_node("Conv", ["n", "w2", "b2"], ["y"], name="conv2", pads=pads, group=g,
                                  strides=[p["stride"]] * 2, dilations=[p["dilation"]] * 2))
    return make_model(nodes, {"x": (1, 3, 9, 11)}, ["y"], inits)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(layouts())
def test_batchnorm_between_convs_folds_exactly_or_stays_affine(p):
    g = check_equivalent(_model(p), [fold_batchnorm, fold_affine])
    must_stay = p["after_relu"] and p["pad"] and p["shift"]
    assert "BatchNormalization" not in kinds(g)
    assert ("Affine" in kinds(g)) == bool(must_stay), (p, kinds(g))
