"""Observers on known distributions; the streaming histogram merges exactly."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.errors import BadInputError
from gideon_deploy.quant.observers import StreamingHistogram, clipping_mse, kl_threshold, make_observer


def batches(x: np.ndarray, n: int = 10):
    return np.array_split(x, n)


def test_minmax_is_exact_and_contains_zero():
    obs = make_observer("minmax")
    for b in batches(np.linspace(0.5, 3.0, 1000)):
        obs.update(b)
    assert obs.range() == (0.0, 3.0)
    assert (obs.min, obs.max) == (0.5, 3.0)


def test_histogram_growth_keeps_every_value_and_bounded_bins():
    h = StreamingHistogram(bins=64)
    rng = np.random.default_rng(0)
    total = 0
    for scale in (0.01, 0.1, 1.0, 10.0, 100.0):
        x = rng.normal(0, scale, 500)
        h.update(x)
        total += x.size
        assert h.counts.size <= 64
    assert int(h.counts.sum()) == total
    # edges cover every value
    assert h.edges()[0] <= -100 * 0.5 and h.edges()[-1] + h.width >= 0


def test_histogram_doubling_matches_direct_binning():
    x = np.random.default_rng(1).uniform(-3, 5, 10000)
    h = StreamingHistogram(bins=128)
    h.update(x[:10] * 0.01)  # tiny first batch forces many doublings later
    h.update(x)
    direct = np.bincount(np.floor(np.concatenate([x[:10] * 0.01, x]) / h.width).astype(int) - h.k0,
                         minlength=h.counts.size)
    np.testing.assert_array_equal(h.counts, direct)


def test_percentile_clips_outliers_of_a_gaussian():
    rng = np.random.default_rng(2)
    x = rng.normal(0, 1, 200000)
    x[:3] = [40.0, -35.0, 50.0]
    obs = make_observer("percentile", percentile=99.9)
    for b in batches(x):
        obs.update(b)
    lo, hi = obs.range()
    # the 0.1% / 99.9% points of N(0,1) are -/+3.09
    assert -3.4 < lo < -2.8 and 2.8 < hi < 3.4
    assert obs.observed() == (-35.0, 50.0)


def test_entropy_threshold_clips_a_heavy_tail():
    rng = np.random.default_rng(3)
    x = rng.laplace(0, 1, 200000)
    obs = make_observer("entropy")
    for b in batches(x):
        obs.update(b)
    lo, hi = obs.range()
    assert 0 < hi < 0.8 * x.max() and lo > 0.8 * x.min()
    assert hi > 4.0  # keeps the bulk (99.9% of a Laplace(1) is inside +-6.9)


def test_entropy_keeps_uniform_range():
    # a uniform distribution has no tail: KL picks (close to) the full range
    hist = np.full(2048, 100)
    assert kl_threshold(hist, 1.0, 128) >= 0.95 * 2048


def test_entropy_one_sided_uses_255_levels():
    x = np.abs(np.random.default_rng(4).normal(0, 1, 100000))
    obs = make_observer("entropy")
    obs.update(x)
    lo, hi = obs.range()
    assert lo == 0.0 and 2.0 < hi <= x.max()


def test_mse_beats_minmax_on_outliers_and_keeps_uniform():
    rng = np.random.default_rng(5)
    x = rng.laplace(0, 1, 1000000)
    mse = make_observer("mse")
    mse.update(x)
    lo, hi = mse.range()
    assert 5.0 < hi < 20.0 and -20.0 < lo < -5.0  # optimum for 8 bits on Laplace(1) is near +-10
    centres = mse.hist.edges() + mse.hist.width / 2
    counts = mse.hist.counts.astype(float)
    assert clipping_mse(centres, counts, lo, hi) < 0.9 * clipping_mse(centres, counts, x.min(), x.max())
    u = make_observer("mse")
    u.update(rng.uniform(-1, 1, 100000))
    assert u.range()[1] > 0.95


def test_observer_rejects_nan_and_unknown_name():
    with pytest.raises(BadInputError, match="non-finite"):
        make_observer("minmax").update(np.array([1.0, np.nan]))
    with pytest.raises(BadInputError, match="unknown observer"):
        make_observer("kl")


def test_empty_observer_gives_zero_range():
    for name in ("minmax", "percentile", "entropy", "mse"):
        assert make_observer(name).range() == (0.0, 0.0)


def test_resolve_observer_reads_the_metadata_only_for_model():
    from gideon_deploy.errors import BadInputError
    from gideon_deploy.quant.observers import resolve_observer

    assert resolve_observer("model", {}) == "minmax"
    assert resolve_observer("model", {"quant_observer": "percentile"}) == "percentile"
    assert resolve_observer("mse", {"quant_observer": "percentile"}) == "mse"
    with pytest.raises(BadInputError, match="m.onnx: metadata quant_observer = 'x'"):
        resolve_observer("model", {"quant_observer": "x", "source": "m.onnx"})
