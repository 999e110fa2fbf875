"""zoo affine: a BatchNorm student rewritten with Affine layers computes the same function.

Oracle: onnxruntime (graph optimisations off) on the BatchNorm source and on the
rewrite, on an input of its own (not the module's check input); and the
rewrite's graph against the zoo's own export of the affine options.
"""
from __future__ import annotations

import json
from collections import Counter

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_OK, BadInputError

pytestmark = pytest.mark.torch
TINY = {"blocks": "conv,residual", "channels": 16, "height": 64, "width": 96}


def _run(path, image):
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    s = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    return s.run(None, {"image": image})


@pytest.fixture(scope="module")
def bn_student(tmp_path_factory):
    """A BatchNorm student with statistics and scales far from the identity, written as a distilled ONNX."""
    import torch

    from gideon_deploy.zoo import build
    from gideon_deploy.zoo.distill import student_onnx

    module = build("gideon", norm="batchnorm", seed=4, **TINY)
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for m in module.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                n = m.num_features
                m.running_mean.copy_(torch.randn(n, generator=g) * 0.5)
                m.running_var.copy_(torch.rand(n, generator=g) * 3 + 0.05)
                m.weight.copy_(torch.rand(n, generator=g) + 0.5)
                m.bias.copy_(torch.randn(n, generator=g) * 0.2)
    data, _ = student_onnx(module, {"norm": "batchnorm", "seed": 4, **TINY}, 0.0625,
                           {"teacher": "t.onnx", "steps": 7})
    model = onnx.load_from_string(data)
    model.metadata_props.add(key="quant_observer", value="percentile")
    path = tmp_path_factory.mktemp("bn") / "bn.onnx"
    onnx.save(model, path)
    return path


def test_rewrite_computes_the_same_function_with_the_affine_graph(bn_student, tmp_path):
    from gideon_deploy.zoo import export
    from gideon_deploy.zoo.distill.affine import to_affine

    out = tmp_path / "a.onnx"
    fig = to_affine(bn_student, out)
    assert fig["path"] == str(out) and max(fig["max_abs_diff"].values()) < 1e-4
    yy, xx = np.mgrid[0:64, 0:96]
    image = (0.5 + 0.5 * np.sin(xx / 5.0) * np.cos(yy / 7.0)).astype(np.float32)[None, None]
    for a, b in zip(_run(bn_student, image), _run(out, image)):
        assert a.shape == b.shape and np.max(np.abs(a - b)) < 1e-4
        assert np.std(a) > 1e-3                      # not a trivially constant output
    seeded = tmp_path / "seeded.onnx"
    export("gideon", seeded, norm="affine", **TINY)
    ops = lambda p: [n.op_type for n in onnx.load(p).graph.node]  # noqa: E731
    assert ops(out) == ops(seeded) and "BatchNormalization" in Counter(ops(bn_student))
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    src = {p.key: p.value for p in onnx.load(bn_student).metadata_props}
    assert json.loads(meta["options"])["norm"] == "affine"
    assert {k: meta[k] for k in ("distill", "weights", "adaptive_threshold", "quant_observer")} == \
        {k: src[k] for k in ("distill", "weights", "adaptive_threshold", "quant_observer")}
    conv = json.loads(meta["norm_conversion"])
    assert conv["file"] == "bn.onnx" and conv["from"] == "batchnorm" and len(conv["sha256"]) == 16


def test_rewrite_is_deterministic(bn_student, tmp_path):
    from gideon_deploy.zoo.distill.affine import to_affine

    to_affine(bn_student, tmp_path / "1.onnx")
    to_affine(bn_student, tmp_path / "2.onnx")
    assert (tmp_path / "1.onnx").read_bytes() == (tmp_path / "2.onnx").read_bytes()


def test_a_wrong_map_is_caught_and_nothing_written(bn_student, tmp_path, monkeypatch):
    """The built-in check can fail: drop the mean term of beta and the rewrite no longer matches."""
    from gideon_deploy.zoo.distill import affine

    real = affine.affine_state

    def no_mean(bn, aff):
        sd = real(bn, aff)
        return {k: (v * 0 if k.endswith(".beta") else v) for k, v in sd.items()}

    monkeypatch.setattr(affine, "affine_state", no_mean)
    with pytest.raises(RuntimeError, match="differs"):
        affine.to_affine(bn_student, tmp_path / "bad.onnx")
    assert not (tmp_path / "bad.onnx").exists()


def test_cli_and_its_bad_input(bn_student, tmp_path):
    out = tmp_path / "a.onnx"
    r = CliRunner().invoke(main, ["zoo", "affine", str(bn_student), "-o", str(out)])
    assert r.exit_code == EXIT_OK, r.output
    assert "bn.onnx" in r.output and out.is_file()
    r = CliRunner().invoke(main, ["zoo", "affine", str(out), "-o", str(tmp_path / "b.onnx")])
    assert r.exit_code == EXIT_BAD_INPUT and "not batchnorm" in r.output and "a.onnx" in r.output
    assert not (tmp_path / "b.onnx").exists()
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not onnx")
    r = CliRunner().invoke(main, ["zoo", "affine", str(junk), "-o", str(tmp_path / "c.onnx")])
    assert r.exit_code == EXIT_BAD_INPUT and "junk.onnx" in r.output


def test_a_model_that_is_no_zoo_gideon_is_refused(tmp_path):
    from onnx import TensorProto, helper

    from gideon_deploy.zoo.distill.affine import to_affine

    g = helper.make_graph([helper.make_node("Relu", ["x"], ["y"])], "g",
                          [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1])],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, [1])])
    path = tmp_path / "relu.onnx"
    onnx.save(helper.make_model(g), path)
    with pytest.raises(BadInputError, match="relu.onnx: not a zoo Gideon"):
        to_affine(path, tmp_path / "o.onnx")
