"""Malformed option values are usage errors (exit 2, the README's table), found before any work.

Every case of issue 13 item 8's option list, and the silent successes it found: ``check``
without a limit, ``--input-shape`` twice for one input, ``--sqnr-threshold nan``. Each runs
the real command group in-process; no model is loaded (the value is refused first), so the
model file need not even be valid for most cases, but a real one is given.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_USAGE

from .models import assert_clean, conv_net, run_cli, save


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    return save(tmp_path_factory.mktemp("options"), "net.onnx", conv_net())


# (command, options, strings the message must hold); {tmp} is a fresh folder, {model} the model.
USAGE_CASES = [
    ("check", ["--max-activations", "1XB"], ["--max-activations", "'1XB'"]),
    ("check", ["--max-activations", "-5KiB"], ["--max-activations", "'-5KiB'"]),
    ("check", ["--max-activations", "nan"], ["--max-activations", "'nan'"]),
    ("check", ["--max-activations", "0"], ["--max-activations", "above 0"]),
    ("check", ["--max-weights", "12 parsecs"], ["--max-weights", "'12 parsecs'"]),
    ("check", ["--max-latency-ms", "-1"], ["--max-latency-ms", "above 0"]),
    ("check", ["--max-latency-ms", "nan"], ["--max-latency-ms", "finite"]),
    ("check", ["--max-latency-ms", "inf"], ["--max-latency-ms", "finite"]),
    ("check", ["--max-latency-ms", "abc"], ["--max-latency-ms", "not a number"]),
    ("check", [], ["at least one limit", "--max-activations"]),
    ("compile", ["-o", "{tmp}/B", "--budget-activations", "1XB"], ["--budget-activations", "'1XB'"]),
    ("compile", ["-o", "{tmp}/B", "--budget-weights", "-5KiB"], ["--budget-weights"]),
    ("compile", ["-o", "{tmp}/B", "--budget-latency-ms", "-1"], ["--budget-latency-ms"]),
    ("compile", ["-o", "{tmp}/B", "--budget-latency-ms", "nan"], ["--budget-latency-ms"]),
    ("compile", ["-o", "{tmp}/B", "--samples", "0"], ["--samples", "0"]),
    ("compile", ["-o", "{tmp}/B", "--samples", "-2"], ["--samples"]),
    ("compile", ["-o", "{tmp}/B", "--kp-threshold", "abc"], ["--kp-threshold", "'abc'"]),
    ("compile", ["-o", "{tmp}/B", "--kp-threshold", "-0.1"], ["--kp-threshold"]),
    ("quantize", ["-o", "{tmp}/q.qdq.onnx", "--samples", "0"], ["--samples"]),
    ("quantize", ["-o", "{tmp}/q.qdq.onnx", "--sqnr-threshold", "nan"], ["--sqnr-threshold", "finite"]),
    ("quantize", ["-o", "{tmp}/q.qdq.onnx", "--sqnr-threshold", "inf"], ["--sqnr-threshold"]),
    ("quantize", ["-o", "{tmp}/q.qdq.onnx", "--report-samples", "-1"], ["--report-samples"]),
    ("eval", ["--synthetic", "{tmp}", "--threshold", "abc"], ["--threshold", "'abc'"]),
    ("eval", ["--synthetic", "{tmp}", "--threshold", "1.5"], ["--threshold"]),
    ("eval", ["--synthetic", "{tmp}", "--threshold", "nan"], ["--threshold"]),
    ("eval", ["--synthetic", "{tmp}", "--seed", "-1"], ["--seed"]),
    ("eval", ["--synthetic", "{tmp}", "--limit", "0"], ["--limit"]),
    ("inspect", ["--input-shape", "x=1,1,a,32"], ["--input-shape", "integers"]),
    ("plan", ["--input-shape", "x=1,1,32,32", "--input-shape", "x=1,1,64,64"], ["--input-shape", "'x'", "twice"]),
    ("compile", ["-o", "{tmp}/B", "--input-shape", "=1,1,32,32"], ["--input-shape", "NAME=D0,D1"]),
    ("estimate", ["--input-shape", "x=0,1,32,32"], ["--input-shape", "positive"]),
    ("zoo", ["export", "gideon", "-o", "{tmp}/z.onnx", "--desc-dim", "1024"], ["--desc-dim 1024"]),
    ("zoo", ["export", "gideon", "-o", "{tmp}/z.onnx", "--adaptive-threshold", "nan"], ["--adaptive-threshold"]),
    ("zoo", ["distill", "--teacher", "{model}", "--images", "{tmp}", "-o", "{tmp}/s.onnx", "--steps", "0"],
     ["--steps"]),
    ("zoo", ["distill", "--teacher", "{model}", "--images", "{tmp}", "-o", "{tmp}/s.onnx", "--crop", "-8"],
     ["--crop"]),
    ("zoo", ["distill", "--teacher", "{model}", "--images", "{tmp}", "-o", "{tmp}/s.onnx", "--kp-threshold", "2"],
     ["--kp-threshold"]),
    ("zoo", ["distill", "--teacher", "{model}", "--images", "{tmp}", "-o", "{tmp}/s.onnx", "--width", "250"],
     ["--width", "multiple of 8"]),
    ("zoo", ["distill", "--teacher", "{model}", "--images", "{tmp}", "-o", "{tmp}/s.onnx", "--lr", "0"],
     ["--lr"]),
    ("zoo", ["distill", "--teacher", "{model}", "--images", "{tmp}", "-o", "{tmp}/s.onnx", "--consensus", "1.5"],
     ["--consensus"]),
]


def _args(command: str, options: list[str], model: Path, tmp: Path) -> list[str]:
    options = [o.format(tmp=tmp, model=model) for o in options]
    return [command, *options] if command == "zoo" else [command, str(model), *options]


@pytest.mark.parametrize("command, options, names", USAGE_CASES,
                         ids=[" ".join([c, *o]).replace("{tmp}/", "") for c, o, _ in USAGE_CASES])
def test_a_malformed_option_value_is_a_usage_error(model, tmp_path, command, options, names):
    code, out, result = run_cli(*_args(command, options, model, tmp_path))
    assert_clean(code, out, result, EXIT_USAGE, names)
    assert "Error" in out   # click's usage report, not a one-line bad-input error
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a refused command wrote something"


def test_an_input_shape_that_does_not_fit_the_model_is_bad_input(model):
    """Well-formed, but the model's input is 4-D: bad input (3), as for every other model mismatch."""
    code, out, result = run_cli("inspect", model, "--input-shape", "x=1,1,32")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["net.onnx", "x"])


def test_check_with_a_limit_still_passes(model):
    code, out, result = run_cli("check", model, "--max-activations", "1MiB")
    assert_clean(code, out, result, EXIT_OK, ["ok:", "activations"])
    assert "()" not in out
