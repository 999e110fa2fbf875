"""The supernet: a sampled sub-network equals its exported ONNX; Gumbel sampling, annealing, expected cost."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from gideon_deploy.zoo.init import calibrate_norms, init_convs
from gideon_deploy.zoo.search.archnet import arch_onnx
from gideon_deploy.zoo.search.costtable import CostTable
from gideon_deploy.zoo.search.space import Space
from gideon_deploy.zoo.search.supernet import (ExpectedCost, SuperGideon, gumbel_sample, probabilities,
                                               step_generator, temperature)

pytestmark = pytest.mark.torch


def _supernet(space: Space) -> SuperGideon:
    net = SuperGideon(space)
    init_convs(net, 3, ("det_out", "desc_out"))
    for j in range(len(net.cands)):
        net.set_sample([j] * space.slots)
        calibrate_norms(net, 3)
    return net.eval()


@pytest.mark.parametrize("norm, act", [("batchnorm", "relu"), ("affine", "pwl")])
def test_sampled_subnetwork_equals_its_onnx(norm, act):
    """The supernet's forward on a sample == onnxruntime on the ONNX of the extracted sub-network."""
    import onnxruntime as ort

    space = Space(slots=3, widths=(16, 32), norm=norm, act=act, desc_dim=16, height=32, width=48)
    net = _supernet(space)
    # every op appears, narrower and wider than its input, with residual skips of both kinds
    samples = [[0, 1, 2], [5, 4, 14], [12, 13, 7], [10, 3, 11], [9, 8, 6]]
    x = torch.rand(1, 1, 32, 48, generator=torch.Generator().manual_seed(1))
    for smp in samples:
        net.set_sample(smp)
        with torch.no_grad():
            heat, desc = net(x)
        sub = net.subnet(smp)
        sess = ort.InferenceSession(arch_onnx(sub.arch, sub), providers=["CPUExecutionProvider"])
        oh, od = sess.run(None, {"image": x.numpy()})
        assert np.abs(oh - heat.numpy()).max() < 1e-4 * max(1.0, float(heat.abs().max())), sub.arch.blocks
        assert np.abs(od - desc.numpy()).max() < 1e-4, sub.arch.blocks


def test_gumbel_sampling_is_seeded_and_follows_softmax_over_tau():
    alpha = torch.tensor([[0.5, -0.2, 0.1, 0.0]])
    a1, g1 = gumbel_sample(alpha, 0.7, step_generator(5, 12))
    a2, g2 = gumbel_sample(alpha, 0.7, step_generator(5, 12))
    assert a1 == a2 and torch.equal(g1, g2) and float(g1[0]) == 1.0
    draws = [gumbel_sample(alpha, 0.7, step_generator(5, t))[0][0] for t in range(6000)]
    freq = np.bincount(draws, minlength=4) / len(draws)
    p = probabilities(alpha, 0.7)[0].numpy()
    assert np.abs(freq - p).max() < 0.02, (freq, p)   # Gumbel-max: P(i) = softmax(alpha / tau)_i
    assert [gumbel_sample(alpha, 0.7, step_generator(6, t))[0][0] for t in range(50)] != draws[:50]


def test_straight_through_gradient_reaches_the_logits():
    alpha = torch.zeros(2, 3, requires_grad=True)
    idx, gates = gumbel_sample(alpha, 1.0, step_generator(0, 0))
    gates.sum().backward()
    assert alpha.grad is not None and float(alpha.grad.abs().sum()) > 0


def test_temperature_anneals_exponentially():
    assert temperature(0, 100) == pytest.approx(5.0) and temperature(100, 100) == pytest.approx(0.05)
    assert temperature(50, 100) == pytest.approx((5.0 * 0.05) ** 0.5)
    taus = [temperature(t, 100) for t in range(101)]
    assert all(a > b for a, b in zip(taus, taus[1:]))


def _random_table(space: Space, seed: int = 0) -> CostTable:
    rng = np.random.default_rng(seed)
    fig = lambda: {"latency_ms": float(rng.uniform(0.1, 2)), "live_bytes": int(rng.integers(1000, 9000)),  # noqa: E731
                   "weights_bytes": int(rng.integers(100, 5000))}
    cands = space.candidates()
    cand = {(c, j): fig() for c in space.input_widths() for j, (op, _) in enumerate(cands) if op != "skip"}
    return CostTable(space, cand, {c: fig() for c in space.input_widths()}, fig())


def test_expected_cost_is_the_exact_expectation_over_architectures():
    """E[latency], E[weights] equal the probability-weighted mean of table.price over every architecture."""
    space = Space(slots=3, ops=("conv3", "residual5", "skip"), widths=(16, 32))
    table = _random_table(space)
    cost = ExpectedCost(table)
    alpha = torch.randn(3, len(space.candidates()), generator=torch.Generator().manual_seed(2))
    p = probabilities(alpha, 0.8).double()
    exp = cost(p)
    lat = wts = 0.0
    for combo in itertools.product(range(len(space.candidates())), repeat=3):
        w = float(np.prod([p[s, j] for s, j in enumerate(combo)]))
        c = table.price(space.arch(list(combo)))
        lat, wts = lat + w * c["latency_ms"], wts + w * c["weights_bytes"]
        one = cost.of_sample(list(combo))
        assert one["latency_ms"] == pytest.approx(c["latency_ms"]) and one["peak_bytes"] == c["peak_bytes"]
    assert float(exp["latency_ms"]) == pytest.approx(lat) and float(exp["weights_bytes"]) == pytest.approx(wts)


def test_cheapest_is_the_minimum_over_the_space():
    space = Space(slots=3, ops=("conv3", "residual5", "skip"), widths=(16, 32))
    table = _random_table(space, 4)
    every = [table.price(space.arch(list(c))) for c in itertools.product(range(5), repeat=3)]
    assert table.cheapest()[0] == pytest.approx(min(e["latency_ms"] for e in every))
    limit = sorted(e["peak_bytes"] for e in every)[len(every) // 2]
    best = min(e["latency_ms"] for e in every if e["peak_bytes"] <= limit)
    assert table.cheapest(limit)[0] == pytest.approx(best)
    assert table.smallest_peak() == min(e["peak_bytes"] for e in every)
