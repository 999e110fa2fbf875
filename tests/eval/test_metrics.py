"""Metrics against hand-built cases: known points, homographies, perfect and corrupted matches."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.eval import metrics as m
from gideon_deploy.eval.protocol import Detections, evaluate_pair

SHAPE = (192, 256)
H_VIEW = np.array([[0.9, 0.08, 12.0], [-0.05, 1.05, -6.0], [2e-4, -1e-4, 1.0]])


def _points(n, seed=0, margin=20):
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(margin, SHAPE[1] - margin, n), rng.uniform(margin, SHAPE[0] - margin, n)], 1)


def test_warp_points_and_inverse():
    p = _points(30)
    back = m.warp_points(m.warp_points(p, H_VIEW), np.linalg.inv(H_VIEW))
    np.testing.assert_allclose(back, p, atol=1e-9)
    np.testing.assert_allclose(m.warp_points([[1, 2]], np.diag([2.0, 3.0, 1.0])), [[2, 6]])


def test_shared_view_mask():
    pts = np.array([[10.0, 10.0], [250.0, 10.0], [300.0, 5.0]])
    shift = np.array([[1, 0, -20.0], [0, 1, 0], [0, 0, 1]])
    assert m.shared_view_mask(pts, shift, SHAPE).tolist() == [False, True, False]


def test_repeatability_perfect_under_a_homography():
    p1 = _points(100)
    r = m.repeatability(p1, m.warp_points(p1, H_VIEW), H_VIEW)
    assert (r.count1, r.count2, r.n1, r.n2) == (100, 100, 100, 100) and r.score == 1.0


def test_repeatability_known_fraction():
    grid = np.stack(np.meshgrid(np.arange(20, 240, 20.0), np.arange(20, 180, 20.0)), -1).reshape(-1, 2)
    n = len(grid)
    p2 = grid.copy()
    moved = np.arange(n) % 4 == 0                    # a quarter of the points move 5 px (> 3 px)
    p2[moved, 0] += 5.0
    p2[~moved] += [2.0, 2.0]                         # the rest move 2.83 px (<= 3 px)
    r = m.repeatability(grid, p2, np.eye(3))
    expected = (n - moved.sum()) / n
    assert r.score == pytest.approx(expected)
    assert r.count1 == r.count2 == n - moved.sum()


def test_repeatability_asymmetric_counts_and_empty():
    p1 = np.array([[50.0, 50.0], [100.0, 100.0]])
    p2 = np.array([[51.0, 50.0], [51.0, 51.0], [150.0, 10.0]])
    r = m.repeatability(p1, p2, np.eye(3))
    assert (r.count1, r.count2, r.n1, r.n2) == (1, 2, 2, 3) and r.score == pytest.approx(3 / 5)
    assert m.repeatability(np.zeros((0, 2)), p2, np.eye(3)).score == 0.0
    assert m.repeatability(np.zeros((0, 2)), np.zeros((0, 2)), np.eye(3)).score == 0.0


def test_mutual_nearest_neighbours_l2_and_hamming():
    d1 = np.array([[1.0, 0], [0, 1.0], [0.7, 0.7]])
    d2 = np.array([[0, 1.0], [1.0, 0.05]])
    assert m.mutual_nearest_neighbours(d1, d2).tolist() == [[0, 1], [1, 0]]
    b1 = np.array([[0b11110000], [0b00001111]], np.uint8)
    b2 = np.array([[0b00011111], [0b11100000]], np.uint8)
    assert m.mutual_nearest_neighbours(b1, b2, "hamming").tolist() == [[0, 1], [1, 0]]
    assert m.mutual_nearest_neighbours(np.zeros((0, 2)), d2).shape == (0, 2)


def _descs(n, d=32, seed=3):
    x = np.random.default_rng(seed).normal(size=(n, d))
    return (x / np.linalg.norm(x, axis=1, keepdims=True)).astype(np.float32)


def test_correctness_perfect_matches():
    p1 = _points(200)
    desc = _descs(200)
    perm = np.random.default_rng(5).permutation(200)   # image 2 lists the points in another order
    c = m.correctness(p1, desc, m.warp_points(p1, H_VIEW)[perm], desc[perm], H_VIEW, SHAPE)
    assert c.correct and c.error < 1e-3 and c.matches == 200


def test_correctness_shuffled_descriptors_fail():
    p1 = _points(200)
    desc = _descs(200)
    shuffled = desc[np.random.default_rng(6).permutation(200)]
    c = m.correctness(p1, desc, m.warp_points(p1, H_VIEW), shuffled, H_VIEW, SHAPE)
    assert not c.correct and c.error > 3.0


def test_correctness_too_few_matches_is_incorrect():
    p1 = _points(3)
    desc = _descs(3)
    c = m.correctness(p1, desc, p1, desc, np.eye(3), SHAPE)
    assert not c.correct and c.error == float("inf") and c.matches == 3


def test_corner_error():
    assert m.corner_error(np.eye(3), np.eye(3), SHAPE) == 0.0
    shift = np.array([[1, 0, 2.0], [0, 1, 0], [0, 0, 1]])
    assert m.corner_error(shift, np.eye(3), SHAPE) == pytest.approx(2.0)
    assert m.corner_error(None, np.eye(3), SHAPE) == float("inf")


def test_descriptor_spread_identity_and_extremes():
    d = _descs(2000, 64)
    s = m.descriptor_spread(d)
    assert s.theoretical == 0.125
    mean = d.astype(np.float64).mean(0)
    assert s.ratio ** 2 == pytest.approx(1 - mean @ mean, rel=1e-9)
    assert 0.97 < s.ratio <= 1.0                      # isotropic descriptors
    collapsed = np.tile(d[:1], (50, 1))
    assert m.descriptor_spread(collapsed).ratio == pytest.approx(0.0, abs=1e-7)


def test_evaluate_pair_perfect_and_shuffled():
    p1 = _points(400, seed=9, margin=5)
    p1 = p1[m.inside(m.warp_points(p1, H_VIEW), SHAPE)]   # both images see every point
    p1 = np.concatenate([p1, [[250.0, 3.0]]])            # ... but this one leaves image 2
    desc = _descs(len(p1))
    p2 = m.warp_points(p1[:-1], H_VIEW)
    good = evaluate_pair(Detections(p1, desc), Detections(p2, desc[:-1]), H_VIEW, SHAPE)
    assert good.repeatability == 1.0 and good.correct and good.points == (len(p2), len(p2))
    bad = evaluate_pair(Detections(p1, desc), Detections(p2, desc[-2::-1].copy()), H_VIEW, SHAPE)
    assert bad.repeatability == 1.0 and not bad.correct
