"""`gideon-deploy quantize`: exit codes, errors, outputs."""
from __future__ import annotations

import json

import onnx
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_USAGE

from .helpers import small_model, write_arrays


@pytest.fixture()
def setup(tmp_path):
    model = tmp_path / "small.onnx"
    onnx.save(small_model(), model)
    calib = tmp_path / "calib"
    calib.mkdir()
    write_arrays(calib, (1, 1, 12, 16), n=3)
    return tmp_path, model, calib


def _run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_quantize_writes_qdq_and_report(setup):
    tmp, model, calib = setup
    out, rep = tmp / "out.qdq.onnx", tmp / "rep.json"
    r = _run("quantize", model, "--calib", calib, "-o", out, "--report", rep, "--quiet", "--report-samples", "2")
    assert r.exit_code == EXIT_OK, r.output
    onnx.checker.check_model(onnx.load(out))
    report = json.loads(rep.read_text())
    for name in ("score", "desc"):
        assert isinstance(report["outputs"][name]["sqnr_db"], float)
    assert "c1o" not in report["tensors"] and "r1" in report["tensors"]
    assert 0.0 <= report["ort_agreement"]["identical_fraction"] <= 1.0
    assert report["ort_agreement"]["max_lsb"] >= 0
    assert report["descriptors"]["desc"]["D"] == 8
    assert "SQNR" in r.output and "wrote" in r.output
    # deterministic: a second run writes the same bytes
    out2, rep2 = tmp / "out2.qdq.onnx", tmp / "rep2.json"
    assert _run("quantize", model, "--calib", calib, "-o", out2, "--report", rep2, "--quiet",
                "--report-samples", "2").exit_code == 0
    assert out.read_bytes() == out2.read_bytes()
    assert json.loads(rep2.read_text()) == {**report, "model": report["model"]}


def test_quantize_errors_have_exit_codes(setup):
    tmp, model, calib = setup
    empty = tmp / "empty"
    empty.mkdir()
    r = _run("quantize", model, "--calib", empty, "-o", tmp / "x.onnx")
    assert r.exit_code == EXIT_BAD_INPUT and "holds no images" in r.output
    r = _run("quantize", tmp / "missing.onnx", "--calib", calib, "-o", tmp / "x.onnx")
    assert r.exit_code == EXIT_BAD_INPUT
    r = _run("quantize", model, "--calib", calib, "-o", tmp / "x.onnx", "--observer", "kl")
    assert r.exit_code == EXIT_USAGE
    r = _run("quantize", model, "--calib", calib, "-o", tmp / "x.txt")
    assert r.exit_code == EXIT_BAD_INPUT and ".onnx" in r.output
    r = _run("quantize", model, "--calib", calib, "-o", tmp / "nodir" / "x.onnx", "--quiet")
    assert r.exit_code == EXIT_BAD_INPUT and "does not exist" in r.output
    assert not (tmp / "x.onnx").exists()


def test_quantize_rejects_wrong_arrays_and_qdq_input(setup):
    tmp, model, calib = setup
    bad = tmp / "bad"
    bad.mkdir()
    write_arrays(bad, (1, 3, 12, 16), n=1)
    r = _run("quantize", model, "--calib", bad, "-o", tmp / "x.onnx", "--quiet")
    assert r.exit_code == EXIT_BAD_INPUT and "sample0.npy" in r.output
    out = tmp / "q.onnx"
    assert _run("quantize", model, "--calib", calib, "-o", out, "--quiet", "--report-samples", "0").exit_code == 0
    r = _run("quantize", out, "--calib", calib, "-o", tmp / "again.onnx", "--quiet")
    assert r.exit_code == EXIT_BAD_INPUT and "already quantized" in r.output


@pytest.mark.parametrize("observer", ["percentile", "entropy", "mse"])
def test_quantize_every_observer(setup, observer):
    tmp, model, calib = setup
    r = _run("quantize", model, "--calib", calib, "-o", tmp / f"{observer}.onnx", "--observer", observer,
             "--quiet", "--samples", "5", "--report-samples", "1")
    assert r.exit_code == EXIT_OK, r.output
    assert f"observer {observer}" in r.output


def _with_observer(model, path, value):
    m = onnx.load(model)
    p = m.metadata_props.add()
    p.key, p.value = "quant_observer", value
    onnx.save(m, path)
    return path


def test_the_default_observer_follows_the_models_metadata(tmp_path):
    """--observer model (the default): the ONNX metadata quant_observer, else minmax; an explicit one wins."""
    tmp, model, calib = tmp_path, tmp_path / "small.onnx", tmp_path / "calib"
    onnx.save(small_model(h=48, w=64), model)      # enough values per tensor for percentile to differ from minmax
    calib.mkdir()
    write_arrays(calib, (1, 1, 48, 64), n=3)
    tagged = _with_observer(model, tmp / "tagged.onnx", "percentile")
    common = ("--calib", calib, "--quiet", "--samples", "3", "--report-samples", "1")
    runs = {}
    for label, src, extra in (("tagged", tagged, ()), ("tagged_pct", tagged, ("--observer", "percentile")),
                              ("tagged_mm", tagged, ("--observer", "minmax")), ("plain", model, ()),
                              ("plain_mm", model, ("--observer", "minmax"))):
        out = tmp / f"{label}.qdq.onnx"
        r = _run("quantize", src, "-o", out, *common, *extra)
        assert r.exit_code == EXIT_OK, r.output
        runs[label] = (r.output, out.read_bytes())
    assert "observer percentile" in runs["tagged"][0] and "observer minmax" in runs["plain"][0]
    assert "observer minmax" in runs["tagged_mm"][0]
    assert runs["tagged"][1] == runs["tagged_pct"][1] != runs["tagged_mm"][1]
    assert runs["plain"][1] == runs["plain_mm"][1]


def test_a_bad_observer_in_the_metadata_is_named(setup):
    tmp, model, calib = setup
    bad = _with_observer(model, tmp / "bad.onnx", "kl")
    r = _run("quantize", bad, "--calib", calib, "-o", tmp / "x.onnx", "--quiet")
    assert r.exit_code == EXIT_BAD_INPUT and "quant_observer" in r.output and "bad.onnx" in r.output
    assert not (tmp / "x.onnx").exists()
    r = _run("quantize", bad, "--calib", calib, "-o", tmp / "x.onnx", "--quiet", "--observer", "minmax")
    assert r.exit_code == EXIT_OK, r.output
