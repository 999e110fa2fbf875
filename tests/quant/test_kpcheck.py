"""compile's int8-vs-float32 keypoint agreement (quant/kpcheck.py) against an independent
computation: float32 on onnxruntime from the original ONNX, int8 on the interpreter from the
build's spec, detection by the eval specification, the 1-px match by brute force."""
from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime as ort
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.codegen.spec import load_spec
from gideon_deploy.eval import keypoints as K
from gideon_deploy.eval.perturb import dither_unit
from gideon_deploy.interp.int8 import quantize_array, run_int8
from gideon_deploy.quant import default_calibration_source
from gideon_deploy.quant.data import iter_calibration
from gideon_deploy.quant.kpcheck import SAMPLES

from tests.codegen.tiny import tiny_onnx

H, W, T = 32, 48, 0.05


def _points(smap, level, kp):
    k = K.detect_keypoints(smap, level, radius=kp["nms_radius"], border=kp["border"], top_k=kp["top_k"])
    return list(zip(k.xs.tolist(), k.ys.tolist()))


def _share_near(a, b) -> float:
    return sum(any((x - u) ** 2 + (y - v) ** 2 <= 1 for u, v in b) for x, y in a) / len(a)


def test_compile_reports_the_int8_keypoint_agreement_it_measures(tmp_path):
    model = tmp_path / "tiny.onnx"
    onnx.save(tiny_onnx(h=H, w=W), str(model))
    out = tmp_path / "build"
    res = CliRunner().invoke(main, ["compile", str(model), "-o", str(out), "--name", "tiny",
                                    "--kp-threshold", str(T)])
    assert res.exit_code == 0, res.output
    kp = json.loads((out / "summary.json").read_text())["keypoints"]
    got = kp["int8_vs_float32"]
    assert "int8 keypoints" in res.output and f"{got['agreement']:.2f} within 1 px" in res.output

    qgraph, params = load_spec(out)
    session = ort.InferenceSession(str(model), providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    hq = qgraph.tensor(qgraph.outputs[0]).quant
    offset = int(np.asarray(hq.zero_point).reshape(())) + 128
    agree, floor = [], []
    for x in iter_calibration(default_calibration_source(), (1, 2, H, W), samples=SAMPLES):
        f = K.fixed_point_scores(session.run(None, {name: x})[0].reshape(H, W).astype(np.float64))
        n = K.fixed_point_scores(session.run(None, {name: dither_unit(x)})[0].reshape(H, W).astype(np.float64))
        q = run_int8(qgraph, params, {qgraph.inputs[0]: quantize_array(x, qgraph.tensor(qgraph.inputs[0]).quant)})
        levels = q[qgraph.outputs[0]].reshape(H, W).astype(np.int32) + 128
        qmap = K.ScoreMap(levels, float(np.asarray(hq.scale).reshape(())), offset)
        fp = _points(f, K.threshold_level(T, f), kp)
        qp = _points(qmap, K.threshold_level(T, qmap), kp)
        npts = _points(n, K.threshold_level(T, n), kp)
        if qp:
            agree.append(_share_near(qp, fp))
        if npts:
            floor.append(_share_near(npts, fp))
    assert got["samples"] == len(agree) == SAMPLES
    assert abs(got["agreement"] - np.mean(agree)) < 1e-4      # rounded to 4 places in the summary
    assert abs(got["floor"] - np.mean(floor)) < 1e-4
    assert 0.0 < got["agreement"] < 1.0


def test_dither_unit_moves_each_value_by_at_most_one_grey_level():
    x = np.random.default_rng(0).random((1, 1, 40, 50)).astype(np.float32)
    x[0, 0, 0, :10], x[0, 0, 1, :10] = 0.0, 1.0
    y = dither_unit(x)
    steps = np.round((y - x) * 255.0)
    inside = (x > 1 / 255) & (x < 254 / 255)
    assert set(np.unique(steps[inside])) == {-1.0, 0.0, 1.0}
    assert y.dtype == np.float32 and y.min() >= 0.0 and y.max() <= 1.0
    assert np.array_equal(dither_unit(x), y) and not np.array_equal(dither_unit(x, 1), y)


def test_a_small_calibration_set_is_measured_once_per_input(tmp_path):
    from gideon_deploy.imageio import encode_png

    calib = tmp_path / "calib"
    calib.mkdir()
    rng = np.random.default_rng(1)
    for i in range(2):
        (calib / f"{i}.png").write_bytes(encode_png(rng.integers(0, 256, (H, W), dtype=np.uint8)))
    model = tmp_path / "tiny.onnx"
    onnx.save(tiny_onnx(h=H, w=W), str(model))
    res = CliRunner().invoke(main, ["compile", str(model), "-o", str(tmp_path / "b"), "--calib", str(calib),
                                    "--kp-threshold", str(T)])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["keypoints"]["int8_vs_float32"]["samples"] == 2
