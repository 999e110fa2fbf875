"""compile --kp-threshold: the generated C detects at the model's own threshold (its metadata
adaptive_threshold, the one eval applies) unless told otherwise; bad values are refused."""
from __future__ import annotations

import json
import re

import onnx
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_USAGE

from .tiny import tiny_onnx


def compile_with(tmp_path, tag: str, metadata: str | None, *options):
    model = tmp_path / f"{tag}.onnx"
    proto = tiny_onnx(h=16, w=24)
    if metadata is not None:
        onnx.helper.set_model_props(proto, {"adaptive_threshold": metadata})
    onnx.save(proto, str(model))
    out = tmp_path / f"build_{tag}"
    res = CliRunner().invoke(main, ["compile", str(model), "-o", str(out), "--samples", "2", "--name", "tiny",
                                    *options])
    return res, out


def kp_defines(out) -> dict[str, int]:
    text = (out / "c" / "tiny.h").read_text()
    return {m[0]: int(m[1]) for m in re.findall(r"#define TINY_KP_(\w+) (-?\d+)", text)}


def test_the_c_takes_the_models_metadata_threshold(tmp_path):
    res, meta = compile_with(tmp_path, "meta", "0.3")
    assert res.exit_code == 0, res.output
    assert "threshold 0.3 (the model's metadata adaptive_threshold)" in res.output
    res, told = compile_with(tmp_path, "told", None, "--kp-threshold", "0.3")
    assert res.exit_code == 0, res.output
    res, plain = compile_with(tmp_path, "plain", None)
    assert res.exit_code == 0, res.output
    assert "threshold 0.005 (default: the model has no adaptive_threshold metadata)" in res.output
    m, t, p = kp_defines(meta), kp_defines(told), kp_defines(plain)
    assert m["ENABLED"] == 1 and m["ADAPTIVE"] == 0
    assert m["THRESHOLD_LEVEL"] == t["THRESHOLD_LEVEL"] > p["THRESHOLD_LEVEL"]   # same grid, higher score
    summary = json.loads((meta / "summary.json").read_text())["keypoints"]
    assert summary["threshold"] == "0.3" and summary["threshold_level"] == m["THRESHOLD_LEVEL"]
    assert json.loads((meta / "gd_build.json").read_text())["keypoints"]["threshold"] == "0.3"   # verify's record


def test_an_explicit_threshold_or_adaptive_overrides_the_metadata(tmp_path):
    res, out = compile_with(tmp_path, "ada", "0.3", "--kp-threshold", "adaptive")
    assert res.exit_code == 0, res.output
    assert kp_defines(out)["ADAPTIVE"] == 1
    res, out = compile_with(tmp_path, "low", "0.3", "--kp-threshold", "0.005")
    assert res.exit_code == 0, res.output
    assert "threshold 0.005 (--kp-threshold)" in res.output


def test_a_bad_metadata_threshold_is_bad_input_before_any_output(tmp_path):
    res, out = compile_with(tmp_path, "bad", "high")
    assert res.exit_code == EXIT_BAD_INPUT, res.output
    assert "bad.onnx" in res.output and "adaptive_threshold='high'" in res.output
    assert not out.exists()
    res, out = compile_with(tmp_path, "big", "1.5")
    assert res.exit_code == EXIT_BAD_INPUT and "outside [0, 1]" in res.output and not out.exists()


def test_a_bad_kp_threshold_option_is_a_usage_error(tmp_path):
    res, out = compile_with(tmp_path, "opt", None, "--kp-threshold", "1.5")
    assert res.exit_code == EXIT_USAGE and "--kp-threshold" in res.output and not out.exists()
