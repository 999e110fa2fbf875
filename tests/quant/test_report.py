"""Report pieces on hand-made values."""
from __future__ import annotations

import math

import numpy as np

from gideon_deploy.ir import Graph, Op, QuantInfo, Tensor
from gideon_deploy.quant.report import SQNR_CAP_DB, format_report, grid_range, sqnr_db, weight_spreads


def test_sqnr_hand_values():
    assert sqnr_db(100.0, 1.0) == 20.0
    assert sqnr_db(1.0, 0.0) == SQNR_CAP_DB
    assert math.isclose(sqnr_db(2.0, 1.0), 10 * math.log10(2))


def test_grid_range():
    q = QuantInfo(np.array(0.5, np.float32), np.array(-128, np.int8))
    assert grid_range(q) == (0.0, 127.5)


def test_weight_spread_flags_collapse():
    w = np.zeros((3, 2, 1, 1), np.float32)
    w[0, 0], w[1, 1], w[2] = 0.01, 4.0, 0.0  # absmax 0.01, 4, dead
    g = Graph({"x": Tensor("x", (1, 2, 1, 1)), "w": Tensor("w", w.shape, data=w), "y": Tensor("y", (1, 3, 1, 1))},
              (Op("Conv", "conv", ("x", "w"), ("y",), {"group": 1}),), ("x",), ("y",))
    spread = weight_spreads(g, threshold=100.0)["conv"]
    assert spread["dead_channels"] == 1 and math.isclose(spread["spread"], 400.0, rel_tol=1e-5)
    assert spread["flag"] is True
    report = {"outputs": {}, "tensors": {}, "weights": {"conv": spread}, "spread_threshold": 100.0,
              "sqnr_threshold_db": 20.0, "samples_evaluated": 0, "low_sqnr_ops": []}
    text = format_report(report)
    assert "conv (400)" in text


def test_descriptor_std_normalises_when_the_model_does_not():
    from gideon_deploy.quant.report import descriptor_std

    x = np.random.default_rng(0).normal(0, 3, (1, 64, 8, 8))
    assert math.isclose(descriptor_std(x, 1, False), 1 / 8, rel_tol=0.02)
    unit = x / np.linalg.norm(x, axis=1, keepdims=True)
    assert math.isclose(descriptor_std(unit, 1, True), descriptor_std(x, 1, False), rel_tol=1e-9)
