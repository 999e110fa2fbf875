"""The IR's invariants: verify() catches each broken rule; to_text() is stable."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.errors import BadInputError, InternalError
from gideon_deploy.ir import Graph, Op, Tensor, check_shape, unique_name


def _tiny() -> Graph:
    w = np.ones((4, 1, 3, 3), np.float32)
    tensors = {
        "x": Tensor("x", (1, 1, 8, 8)),
        "w": Tensor("w", w.shape, data=w),
        "y": Tensor("y", (1, 4, 8, 8)),
        "z": Tensor("z", (1, 4, 8, 8)),
    }
    ops = (
        Op("Conv", "conv", ("x", "w", ""), ("y",), {"pads": (1, 1, 1, 1), "strides": (1, 1)}),
        Op("Relu", "relu", ("y",), ("z",)),
    )
    return Graph(tensors, ops, ("x",), ("z",), name="tiny")


def test_valid_graph_verifies_and_queries():
    g = _tiny().verify()
    assert g.producer("y").name == "conv"
    assert [op.name for op in g.consumers("y")] == ["relu"]
    assert [t.name for t in g.activations()] == ["x", "y", "z"]
    assert g.tensor("w").is_const and g.tensor("y").nbytes == 4 * 64 * 4


def test_text_dump_is_stable_and_complete():
    text = _tiny().to_text()
    assert text == _tiny().to_text()
    assert "Conv[conv](%x, %w<const float32[4x1x3x3]>, _)" in text
    assert "pads=[1, 1, 1, 1]" in text and text.strip().endswith("return %z")


@pytest.mark.parametrize("breakage, message", [
    (lambda g: g.replace(ops=g.ops[::-1]), "before it is produced"),
    (lambda g: g.replace(outputs=("nope",)), "never produced"),
    (lambda g: g.replace(ops=g.ops + (Op("Relu", "relu", ("z",), ("q",)),)), "unknown tensor"),
    (lambda g: g.replace(ops=(g.ops[0], g.ops[0].replace(name="c2"))), "produced twice"),
    (lambda g: g.with_tensors([Tensor("y", (1, -4, 8, 8))]), "bad shape"),
    (lambda g: g.with_tensors([Tensor("w", (4, 1, 3, 3), data=np.ones((2, 2), np.float32))]), "data shape"),
])
def test_verify_names_the_violation(breakage, message):
    with pytest.raises(InternalError, match=message):
        breakage(_tiny()).verify()


def test_unique_name_and_check_shape():
    assert unique_name({"a", "a_1"}, "a") == "a_2"
    assert unique_name(set(), "b") == "b"
    assert check_shape("x", [1, 2]) == (1, 2)
    with pytest.raises(BadInputError, match="'x'"):
        check_shape("x", [1, 0])
