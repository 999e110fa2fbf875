"""The density-calibrated threshold: hand-built heatmaps with known survivors, and a distillation's summary."""
from __future__ import annotations

import json

import numpy as np
import onnx
import pytest

from gideon_deploy.zoo.distill.threshold import density_level, survivor_levels

from .test_distill_train import TEACHER, TINY

pytestmark = pytest.mark.torch


def _peaks(values, shape=(48, 64), step=12):
    h = np.zeros(shape)
    coords = [(y, x) for y in range(8, shape[0] - 8, step) for x in range(8, shape[1] - 8, step)]
    for (y, x), v in zip(coords, values):
        h[y, x] = v
    return h


def test_survivors_and_the_density_level():
    a, b = _peaks([0.5, 0.4, 0.3, 0.2]), _peaks([0.45, 0.05])
    levels = survivor_levels([a, b])
    assert sorted(levels.tolist(), reverse=True) == [round(v * 65536) for v in (0.5, 0.45, 0.4, 0.3, 0.2, 0.05)]
    # two frames, 2 points per frame wanted: the 4th best level, 0.3
    assert density_level(levels, 2, 2.0) == round(0.3 * 65536)
    assert density_level(levels, 2, 1.2) == round(0.4 * 65536)     # ceil(2.4) = 3rd
    assert density_level(levels, 2, 50.0) == round(0.05 * 65536)    # fewer survivors than wanted: keep all
    assert density_level(np.zeros(0), 2, 2.0) == 1


def test_distill_exports_the_calibrated_threshold(photos, tmp_path):  # noqa: F811
    from gideon_deploy.zoo.distill import DistillConfig, distill

    out = tmp_path / "s.onnx"
    s = distill(TEACHER, [photos], out, student=TINY, checkpoint=tmp_path / "ck",
                config=DistillConfig(steps=2, batch=2, crop=64, augs=1, val_every=2))
    cal = s["threshold_calibration"]
    assert s["adaptive_threshold"] == cal["threshold"] == cal["level"] * 2.0 ** -16
    assert cal["kept_per_frame"] >= min(cal["target_per_frame"], 1.0) and cal["samples"] == 2
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    assert float(meta["adaptive_threshold"]) == pytest.approx(cal["threshold"])
    prov = json.loads(meta["distill"])
    assert prov["threshold_rule"] == "density" and prov["threshold_calibration"] == cal
    ema = distill(TEACHER, [photos], tmp_path / "e.onnx", student=TINY, checkpoint=tmp_path / "ck",
                  config=DistillConfig(steps=2, batch=2, crop=64, augs=1, val_every=2, threshold_rule="ema"))
    assert ema["steps_this_run"] == 0 and ema["adaptive_threshold"] == ema["ema_threshold"]
