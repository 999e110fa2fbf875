"""Distillation losses on hand-made tensors, the uncertainty weights and the EMA threshold."""
from __future__ import annotations

import math

import numpy as np
import pytest

import torch  # noqa: E402 - the zoo needs torch; the venv and CI have it

from gideon_deploy.zoo.distill.losses import (  # noqa: E402
    AdaptiveThreshold, UncertaintyWeights, cross_relational_kl, focal_loss, gaussian_soft_labels, relational_kl)

pytestmark = pytest.mark.torch


def test_soft_labels_are_one_at_keypoints_and_gaussian_around():
    kp = torch.zeros(1, 9, 9)
    kp[0, 4, 4] = 1.0
    y = gaussian_soft_labels(kp)
    assert y[0, 4, 4] == 1.0
    assert y[0, 4, 5] == pytest.approx(math.exp(-0.5))
    assert y[0, 5, 5] == pytest.approx(math.exp(-1.0))
    assert y[0, 4, 7] == pytest.approx(math.exp(-4.5))
    assert y[0, 4, 8] == 0.0 and y[0, 0, 0] == 0.0   # beyond radius 3


def test_focal_loss_zero_when_student_equals_binary_teacher():
    kp = torch.zeros(2, 16, 16)
    kp[0, 3, 5] = kp[1, 10, 2] = kp[1, 12, 12] = 1.0
    assert float(focal_loss(kp.clone(), kp)) == pytest.approx(0.0, abs=1e-4)


def test_focal_loss_known_value():
    kp = torch.tensor([[[1.0, 0.0, 0.0]]])
    p = torch.full((1, 1, 3), 0.5)
    y1, y2 = math.exp(-0.5), math.exp(-2.0)
    log_half = math.log(0.5)
    expected = -(0.25 * log_half + (1 - y1) ** 4 * 0.25 * log_half + (1 - y2) ** 4 * 0.25 * log_half)
    assert float(focal_loss(p, kp)) == pytest.approx(expected, rel=1e-5)


def test_focal_loss_penalises_near_misses_less_than_far_misses():
    kp = torch.zeros(1, 12, 12)
    kp[0, 6, 6] = 1.0
    near, far = torch.full((1, 12, 12), 1e-3), torch.full((1, 12, 12), 1e-3)
    near[0, 6, 7] = 0.9
    far[0, 1, 1] = 0.9
    assert float(focal_loss(near, kp)) < float(focal_loss(far, kp))


def _unit(x):
    return torch.nn.functional.normalize(x, dim=1)


def test_relational_kl_zero_for_equal_relations_even_across_dimensions():
    g = torch.Generator().manual_seed(0)
    teacher = _unit(torch.randn(2, 8, 3, 4, generator=g))
    assert float(relational_kl(teacher.clone(), teacher)) == pytest.approx(0.0, abs=1e-6)
    q, _ = torch.linalg.qr(torch.randn(16, 16, generator=g))      # rotate and embed in 16-d
    student = torch.einsum("ed,bdhw->behw", q[:, :8], teacher)
    assert float(relational_kl(student, teacher)) == pytest.approx(0.0, abs=1e-5)


def test_relational_kl_known_value():
    tau = 0.1
    teacher = torch.tensor([[[[1.0, 0.0]], [[0.0, 1.0]]]])        # 1 x 2 x 1 x 2: orthogonal
    student = torch.tensor([[[[1.0, 1.0]], [[0.0, 0.0]]]])        # both the same vector
    p = math.exp(1 / tau) / (math.exp(1 / tau) + 1.0)
    expected = p * math.log(p / 0.5) + (1 - p) * math.log((1 - p) / 0.5)
    assert float(relational_kl(student, teacher, tau)) == pytest.approx(expected, rel=1e-5)


def test_cross_view_kl_of_a_view_with_itself_is_the_relational_kl():
    g = torch.Generator().manual_seed(1)
    teacher, student = _unit(torch.randn(2, 8, 3, 4, generator=g)), _unit(torch.randn(2, 16, 3, 4, generator=g))
    assert float(cross_relational_kl(student, student, teacher, teacher)) == \
        pytest.approx(float(relational_kl(student, teacher)), rel=1e-5)


def test_cross_view_kl_zero_when_the_student_relates_the_views_as_the_teacher():
    g = torch.Generator().manual_seed(2)
    ta, tb = _unit(torch.randn(3, 8, 2, 5, generator=g)), _unit(torch.randn(3, 8, 2, 5, generator=g))
    q, _ = torch.linalg.qr(torch.randn(16, 16, generator=g))      # one rotation for both views
    sa, sb = (torch.einsum("ed,bdhw->behw", q[:, :8], t) for t in (ta, tb))
    assert float(cross_relational_kl(sa, sb, ta, tb)) == pytest.approx(0.0, abs=1e-5)
    assert float(cross_relational_kl(sb, sa, ta, tb)) > 0.1       # the views swapped: wrong correspondences


def test_cross_view_kl_known_value():
    tau = 0.1
    ta = torch.tensor([[[[1.0, 0.0]], [[0.0, 1.0]]]])             # view a: cells e1, e2
    tb = torch.tensor([[[[0.0, 1.0]], [[1.0, 0.0]]]])             # view b: the same two cells, swapped
    sa = sb = torch.tensor([[[[1.0, 1.0]], [[0.0, 0.0]]]])        # the student: one vector everywhere
    p = math.exp(1 / tau) / (math.exp(1 / tau) + 1.0)             # teacher rows: (1-p, p) and (p, 1-p)
    expected = p * math.log(p / 0.5) + (1 - p) * math.log((1 - p) / 0.5)
    assert float(cross_relational_kl(sa, sb, ta, tb, tau)) == pytest.approx(expected, rel=1e-5)
    with pytest.raises(ValueError, match="grids differ"):
        cross_relational_kl(sa, sb[..., :1], ta, tb)


def test_uncertainty_weights():
    w = UncertaintyWeights(2)
    a, b = torch.tensor(3.0), torch.tensor(0.5)
    assert float(w(a, b).detach()) == pytest.approx(3.5)
    with torch.no_grad():
        w.log_vars.copy_(torch.tensor([math.log(2.0), 0.0]))
    assert float(w(a, b).detach()) == pytest.approx(1.5 + math.log(2.0) + 0.5)


def test_adaptive_threshold_ema_in_integer_levels():
    ema = AdaptiveThreshold()
    assert ema.threshold is None
    a, b = np.zeros((8, 8)), np.zeros((8, 8))     # k = 64 / 64 = 1: the maximum
    a[2, 3], b[5, 5] = 0.5, 0.25
    assert ema.update(a) == 32768                 # first frame initialises
    assert ema.update(b) == (9 * 32768 + 16384) // 10
    assert ema.threshold == pytest.approx(((9 * 32768 + 16384) // 10) / 65536)
    ema2 = AdaptiveThreshold()
    ema2.update_batch(torch.from_numpy(np.stack([a, b])[:, None]))
    assert ema2.level == ema.level
