"""The cost table against `gideon-deploy estimate`: per candidate in its context, whole networks, the cache."""
from __future__ import annotations

import json
import random

import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.zoo.search import costtable
from gideon_deploy.zoo.search.archnet import arch_onnx
from gideon_deploy.zoo.search.costtable import build_table, context_arch, measure_arch
from gideon_deploy.zoo.search.space import Space
from gideon_deploy.target import load_target

pytestmark = pytest.mark.torch
SPACE = Space(slots=2, ops=("conv3", "residual3", "inception", "skip"), widths=(16, 32), desc_dim=16,
              height=64, width=64)


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cost")
    return build_table(SPACE, cache=cache), cache


def _estimate_cli(arch, tmp_path) -> float:
    model, js = tmp_path / "m.onnx", tmp_path / "e.json"
    model.write_bytes(arch_onnx(arch))
    r = CliRunner().invoke(main, ["estimate", str(model), "--json", str(js)])
    assert r.exit_code == 0, r.output
    return json.loads(js.read_text())["latency_ms"]


def test_table_matches_estimate_on_every_candidate_in_its_context(table, tmp_path):
    """Stem + (the conv3 setting the input width) + candidate + heads, from the table, == `estimate`."""
    t, _ = table
    for j, cand in enumerate(SPACE.candidates()):
        for cin in SPACE.input_widths():
            arch = context_arch(SPACE, None if cand[0] == "skip" else cand, cin)
            # the JSON has 6 decimals
            assert t.price(arch)["latency_ms"] == pytest.approx(_estimate_cli(arch, tmp_path), abs=2e-6), arch


def test_table_prices_whole_networks_as_estimate(table):
    t, _ = table
    rng, target = random.Random(0), load_target("stm32n6")
    n = len(SPACE.candidates())
    for _ in range(4):
        arch = SPACE.arch([rng.randrange(n) for _ in range(SPACE.slots)])
        price, real = t.price(arch), measure_arch(arch, target)
        assert price["latency_ms"] == pytest.approx(real["latency_ms"], rel=0.01), arch
        assert price["weights_bytes"] == real["weights_bytes"], arch
        assert price["peak_bytes"] == pytest.approx(real["peak_bytes"], rel=0.05), arch


def test_cache_is_used_and_keyed_by_the_package_version(table, monkeypatch):
    t, cache = table
    calls = []
    real = costtable.measure_onnx
    monkeypatch.setattr(costtable, "measure_onnx", lambda *a: calls.append(1) or real(*a))
    again = build_table(SPACE, cache=cache)
    assert calls == [] and again.to_json() == t.to_json()
    monkeypatch.setattr(costtable, "__version__", "0.0.0-other")
    small = Space(slots=1, ops=("conv3",), widths=(16,), desc_dim=16, height=64, width=64)
    build_table(small, cache=cache)
    # heads at 64 (a skip), heads at 16 = conv3/16 entered with 64 (one network), conv3/16 entered with 16
    assert len(calls) == 3
