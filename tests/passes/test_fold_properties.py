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


@st.composite
def chains(draw):
    steps = draw(st.lists(st.tuples(st.sampled_from(["Mul", "Add", "Sub", "Div"]), st.booleans(), st.booleans()),
                          min_size=1, max_size=4))
    return dict(steps=steps, before=draw(st.booleans()), pad=draw(st.sampled_from([0, 1])),
                seed=draw(st.integers(0, 2**16)))


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(chains())
def test_affine_chains_fold_or_collapse_to_one_affine(p):
    """(kind, constant first, per-channel or scalar) steps, placed before or after a conv."""
    rng = np.random.default_rng(p["seed"])
    inits = {"w": rng.normal(0, 0.5, (4, 4, 3, 3)).astype(np.float32)}
    nodes, cur = [], "x"
    if not p["before"]:
        nodes.append(helper.make_node("Conv", ["x", "w"], ["c"], name="conv", pads=[p["pad"]] * 4))
        cur = "c"
    for i, (kind, const_first, per_channel) in enumerate(p["steps"]):
        if kind == "Div":
            const_first = False  # c / x is not affine
        shape = (1, 4, 1, 1) if per_channel else ()
        inits[f"k{i}"] = rng.uniform(0.5, 2.0, shape).astype(np.float32) * rng.choice([-1, 1], shape).astype(np.float32)
        args = [f"k{i}", cur] if const_first else [cur, f"k{i}"]
        nodes.append(helper.make_node(kind, args, [f"a{i}"], name=f"op{i}"))
        cur = f"a{i}"
    if p["before"]:
        nodes.append(helper.make_node("Conv", [cur, "w"], ["y"], name="conv", pads=[p["pad"]] * 4))
    else:
        nodes.append(helper.make_node("Identity", [cur], ["y"], name="out"))
    g = check_equivalent(make_model(nodes, {"x": (1, 4, 6, 7)}, ["y"], inits), [fold_affine], tol=1e-5)
    left = [k for k in kinds(g) if k != "Identity"]
    assert left in (["Conv"], ["Affine", "Conv"]), left
    if not p["before"] or not p["pad"]:
        assert left == ["Conv"], "after a conv, or before an unpadded one, the chain folds"
