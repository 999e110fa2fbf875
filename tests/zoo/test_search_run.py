"""The search loop on a real teacher: resume == uninterrupted, `zoo search` errors and exit codes, --arch runs."""
from __future__ import annotations

import json

import onnx
import pytest
import torch
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_BUDGET, EXIT_OK, EXIT_USAGE
from gideon_deploy.zoo.distill.teacher import Teacher
from gideon_deploy.zoo.search.costtable import build_table
from gideon_deploy.zoo.search.search import SearchConfig, run_search
from gideon_deploy.zoo.search.space import Space, load_arch
from tests.conftest import MODELS

pytestmark = pytest.mark.torch
TEACHER = MODELS / "alike-t_192x256.onnx"
TINY = {"slots": 2, "ops": ("conv3", "residual3", "skip"), "widths": (16, 24), "desc_dim": 16}
TINY_ARGS = ["--slots", "2", "--ops", "conv3,residual3,skip", "--widths", "16,24", "--desc-dim", "16"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def _cfg(**kw) -> SearchConfig:
    return SearchConfig(steps=6, batch=1, crop=64, augs=1, warmup=0.2, space=dict(TINY), **kw)


def test_resumed_search_equals_the_uninterrupted_one(photos, cache, tmp_path):
    space, teacher = Space(**TINY), Teacher(TEACHER)
    table = build_table(space, cache=cache)
    full, s_full = run_search(teacher, [photos], space, table, _cfg(latency_ms=6.0), tmp_path / "a", cache)
    _, s_half = run_search(teacher, [photos], space, table, _cfg(latency_ms=6.0), tmp_path / "b", cache,
                           stop_after=3)
    assert s_half["steps"] == 3
    resumed, s_res = run_search(teacher, [photos], space, table, _cfg(latency_ms=6.0), tmp_path / "b", cache)
    assert s_res["steps_this_run"] == 3 and s_res["steps"] == 6
    a, b = full.net.state_dict(), resumed.net.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert float(full.net.alpha.detach().abs().sum()) > 0          # the logits did move
    assert s_full["sample"] == s_res["sample"] and s_full["history"] == s_res["history"]


def _search(photos, cache, out, *extra):
    return CliRunner().invoke(main, ["zoo", "search", "--teacher", str(TEACHER), "--images", str(photos),
                                     "--cache", str(cache), "--crop", "64", "--batch", "1", "--augs", "1",
                                     *TINY_ARGS, "-o", str(out), *extra])


@pytest.mark.parametrize("extra, code, fragment", [
    (["--latency-ms", "0.5"], EXIT_BUDGET, "impossible, the cheapest architecture of the search space takes"),
    (["--max-activations", "1KB"], EXIT_BUDGET, "impossible, the smallest activation peak"),
    (["--max-weights", "1KB"], EXIT_BUDGET, "impossible, the smallest weights"),
    (["--widths", "20"], EXIT_USAGE, "--widths 20"),
    (["--ops", "conv3,mlp"], EXIT_USAGE, "--ops"),
    (["--crop", "60"], EXIT_USAGE, "--crop 60"),
    (["--latency-ms", "-1"], EXIT_USAGE, "--latency-ms"),
])
def test_cli_search_bad_arguments(photos, cache, tmp_path, extra, code, fragment):
    out = tmp_path / "arch.json"
    out.write_text("previous")
    r = _search(photos, cache, out, *extra)
    assert r.exit_code == code, r.output
    assert fragment in r.output and "Traceback" not in r.output
    assert out.read_text() == "previous"


def test_cli_search_missing_teacher(photos, tmp_path):
    r = CliRunner().invoke(main, ["zoo", "search", "--teacher", str(tmp_path / "none.onnx"), "--images", str(photos),
                                  "-o", str(tmp_path / "a.json")])
    assert r.exit_code == EXIT_BAD_INPUT and "none.onnx: no such file" in r.output
    assert not (tmp_path / "a.json").exists()
    r = CliRunner().invoke(main, ["zoo", "search", "--images", str(photos), "-o", str(tmp_path / "a.json")])
    assert r.exit_code == EXIT_USAGE and "--teacher" in r.output


@pytest.mark.slow
def test_cli_search_then_distill_and_export_the_architecture(photos, cache, tmp_path):
    arch_path = tmp_path / "arch.json"
    r = _search(photos, cache, arch_path, "--steps", "4", "--latency-ms", "6")
    assert r.exit_code == EXIT_OK, r.output
    data = json.loads(arch_path.read_text())
    arch = load_arch(arch_path)
    est, exp = data["search"]["estimate"], data["search"]["expected"]
    assert est["latency_ms"] <= 6.0 and set(data["search"]["agreement"]) == {"latency_ms", "peak_bytes",
                                                                               "weights_bytes"}
    assert data["search"]["table"]["latency_ms"] == pytest.approx(est["latency_ms"], rel=0.01)
    assert exp["latency_ms"] > 0
    out = tmp_path / "s.onnx"
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", str(photos), "--arch",
                                  str(arch_path), "--steps", "2", "--batch", "1", "--crop", "64", "--augs", "1",
                                  "--val-every", "2", "--checkpoint", str(tmp_path / "ck"), "-o", str(out)])
    assert r.exit_code == EXIT_OK, r.output
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    assert json.loads(meta["arch"])["blocks"] == data["blocks"] and "distill" in meta
    assert 0 < float(meta["adaptive_threshold"]) <= 1 and arch.desc_dim == 16
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", str(photos), "--arch",
                                  str(arch_path), "--channels", "32", "-o", str(out)])
    assert r.exit_code == EXIT_USAGE and "--channels" in r.output
