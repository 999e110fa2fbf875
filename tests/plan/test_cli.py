"""`gideon-deploy plan` and `check`: exit codes, one line per violated limit, JSON for CI."""
from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from conftest import SHARED

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_BUDGET, EXIT_USAGE

pytestmark = pytest.mark.slow

MODEL = SHARED / "benchmarks" / "stm32n6" / "models" / "fdmobilenet_025_128_tfs_food101.onnx"
TILES = SHARED / "benchmarks" / "stm32n6" / "models" / "mobilenet_v2_035_128_fft_person.onnx"   # tiling lowers its peak


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def plan_json(shared, tmp_path_factory):
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    svg = path.with_suffix(".svg")
    result = run("plan", MODEL, "--target", "stm32n6", "--json", path, "--svg", svg)
    assert result.exit_code == 0, result.output
    assert "activations peak" in result.output and "npuRAM" in result.output
    assert svg.read_text().startswith("<svg")
    return json.loads(path.read_text())


def test_plan_json(plan_json):
    # the stem streams (the input beside conv1's output was the peak); nothing else is tiled
    assert plan_json["spilled_bytes"] == 0 and [s["streamed"] for s in plan_json["segments"]] == [True]
    assert plan_json["pools"]["npuRAM"]["size_bytes"] == 2883584
    assert 0 < plan_json["activations_peak_bytes"] <= plan_json["pools"]["npuRAM"]["used_bytes"]
    assert plan_json["lower_bound_bytes"] <= plan_json["activations_peak_bytes"]


def test_check_passes(plan_json, tmp_path):
    peak = plan_json["activations_peak_bytes"]
    result = run("check", MODEL, "--max-activations", f"{peak}", "--max-weights", "1MiB",
                 "--json", tmp_path / "v.json")
    assert result.exit_code == 0, result.output
    assert result.output.startswith("ok:")
    verdict = json.loads((tmp_path / "v.json").read_text())
    assert verdict["ok"] and verdict["checks"]["activations"]["actual"] == peak


def test_check_fails_with_one_line_per_limit(plan_json, tmp_path):
    peak, weights = plan_json["activations_peak_bytes"], plan_json["weights_bytes"]
    # below the input and output alone (their bytes are never shared without --share-io): no plan fits,
    # and the default plan is reported (a plan searched within peak - 1 may fit: the default plan,
    # with its streamed stem, is not always the smallest)
    limit = 1000
    result = run("check", MODEL, "--max-activations", f"{limit}B", "--max-weights", "10KB",
                 "--json", tmp_path / "v.json")
    assert result.exit_code == EXIT_BUDGET
    lines = [l for l in result.output.splitlines() if l.startswith("over budget")]
    assert lines == [f"over budget: activations {peak:,} B" + lines[0].split(f"{peak:,} B", 1)[1],
                     lines[1]]
    assert f"> limit {limit:,} B" in lines[0]
    assert f"weights {weights:,} B" in lines[1] and "> limit 10,000 B" in lines[1]
    verdict = json.loads((tmp_path / "v.json").read_text())
    assert not verdict["ok"] and len(verdict["violations"]) == 2


def test_check_auto_plans_within_the_limit_or_names_the_smallest_peak(shared, tmp_path):
    result = run("check", TILES, "--max-activations", "200KiB")   # default plan 240 KiB: --tile auto tiles
    assert result.exit_code == 0, result.output
    result = run("check", MODEL, "--max-activations", "1KiB", "--json", tmp_path / "v.json")
    assert result.exit_code == EXIT_BUDGET
    assert "over budget: activations" in result.output and "smallest activation peak found is" in result.output
    assert "smallest activation peak" in json.loads((tmp_path / "v.json").read_text())["no_plan_within_activations"]


def test_plan_budget_and_pareto(shared, tmp_path):
    result = run("plan", TILES, "--max-activations", "200KiB", "--pareto", "--no-tensors",
                 "--json", tmp_path / "p.json")
    assert result.exit_code == 0, result.output
    assert "memory/latency frontier" in result.output
    data = json.loads((tmp_path / "p.json").read_text())
    assert data["activations_peak_bytes"] <= 200 * 1024 and data["tiled"]
    lat = [p["latency_ms"] for p in data["frontier"]]
    assert lat == sorted(lat) and len(lat) >= 2
    result = run("plan", MODEL, "--max-activations", "1KiB")
    assert result.exit_code == EXIT_BUDGET and "smallest activation peak found is" in result.output


def test_check_bad_size_is_a_usage_error():
    result = run("check", MODEL, "--max-activations", "12 parsecs")
    assert result.exit_code == EXIT_USAGE         # option values are checked by click (docs/planner.md)
    assert "12 parsecs" in result.output


def test_unknown_target_is_bad_input():
    result = run("plan", MODEL, "--target", "nosuchboard")
    assert result.exit_code == EXIT_BAD_INPUT and "unknown target 'nosuchboard'" in result.output


class _Estimate:
    def __init__(self, ms):
        self.latency_ms = ms


def test_check_latency_calls_the_cost_model(shared, monkeypatch):
    import gideon_deploy.cost as cost

    seen = {}

    def fake_estimate(qgraph, plan, target, profile="dk-overdrive"):
        seen.update(plan=plan, target=target.name, profile=profile)
        return _Estimate(20.0)

    monkeypatch.setattr(cost, "estimate", fake_estimate)
    result = run("check", MODEL, "--max-latency-ms", "10", "--profile", "nominal")
    assert result.exit_code == EXIT_BUDGET
    assert "over budget: latency 20.000 ms > limit 10.000 ms" in result.output
    assert seen["target"] == "stm32n6" and seen["profile"] == "nominal" and seen["plan"].order
    assert run("check", MODEL, "--max-latency-ms", "25").exit_code == 0


def test_share_io_lets_intermediates_reuse_the_input_and_output(plan_json, tmp_path):
    """The default plan keeps the input and output bytes for the whole run (compile's default);
    --share-io plans them like any tensor: a lower peak on this model."""
    path = tmp_path / "shared.json"
    result = run("plan", MODEL, "--share-io", "--no-tensors", "--json", path)
    assert result.exit_code == 0, result.output
    assert json.loads(path.read_text())["activations_peak_bytes"] < plan_json["activations_peak_bytes"]
