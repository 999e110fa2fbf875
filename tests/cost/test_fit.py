"""The fitted coefficients and the error table are regenerated from the published data."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gideon_deploy import pipeline
from gideon_deploy.cost import clocks_of
from gideon_deploy.cost.coeffs import load_coefficients
from gideon_deploy.cost.fit import EXCLUDED, _arrays, fit, nelder_mead, predict, predict_fast
from gideon_deploy.target import load_target
from tests.conftest import SHARED, require_shared

require_shared()

REPO = Path(__file__).resolve().parents[2]
BENCH = SHARED / "benchmarks" / "stm32n6"


@pytest.fixture(scope="module")
def rows():
    return pipeline.benchmark_rows(BENCH)


@pytest.mark.slow
def test_fit_and_table_regenerate_byte_for_byte(rows):
    target = load_target("stm32n6")
    report, toml_text, table = pipeline.fit_latency(target, BENCH)
    stale = "stale: cost.toml or the model changed; run `gideon-deploy fit-latency --bench " \
            "../shared/benchmarks/stm32n6 --write`"
    assert (REPO / "targets/stm32n6/cost_fit.toml").read_text() == toml_text, stale
    assert pipeline.latency_doc_path().read_text() == pipeline.latency_doc(table), stale
    summary = report.summary()
    # The published figures must stay honest: every MAPE is reported and finite.
    assert all(np.isfinite(v) for v in summary.values())
    # Every fitted or checked row has a leave-one-out prediction; a check row's comes from the
    # fit that saw neither it nor its network (the 4.0.0 twin).
    assert all(np.isfinite(p) for r, p in zip(report.rows, report.predicted_loo) if r.name not in EXCLUDED)
    i = next(i for i, r in enumerate(report.rows) if r.kind == "check")
    check = report.rows[i]
    twin = check.name.split(" @ ")[0]
    base = pipeline.latency_fit_start(target)
    clocks = clocks_of(target, "dk-overdrive")
    without = fit([r for r in rows if r.kind != "check" and r.name not in EXCLUDED and r.name != twin], base, clocks)
    assert report.predicted_loo[i] == pytest.approx(predict([check], without, clocks)[0], rel=1e-12)


def test_vectorised_objective_matches_the_model(rows):
    target = load_target("stm32n6")
    coeffs = load_coefficients(target)
    clocks = clocks_of(target, "dk-overdrive")
    slow = predict(rows, coeffs, clocks)
    fast = predict_fast(_arrays(rows, coeffs, clocks), coeffs, clocks)
    np.testing.assert_allclose(fast, slow, rtol=1e-9)
    assert len(rows) == 26 and all(r.features for r in rows)
    assert [r.kind for r in rows].count("check") == 3


def test_nelder_mead_finds_a_known_minimum():
    x, v = nelder_mead(lambda z: float(np.sum((z - np.array([1.0, -2.0, 0.5])) ** 2)), np.zeros(3))
    np.testing.assert_allclose(x, [1.0, -2.0, 0.5], atol=1e-4)
    assert v < 1e-8
