"""Distillation losses of the Gideon paper (section 2), the uncertainty weights and the EMA threshold.

Detection (CornerNet's focal loss with Gaussian soft labels)
    Teacher keypoints: the teacher heatmap's NMS survivors (radius 4) at or above
    0.005, binarised (teacher.py). Soft labels ``y = max_k exp(-|p - k|^2 / 2 sigma^2)``
    over keypoints k within ``radius`` pixels (sigma 1, radius 3), so ``y = 1``
    exactly at the keypoints. With the student probability p (full-resolution
    heatmap, softmax over 65 channels, dustbin dropped, pixel shuffle):

        L_det = -1/N_pos * sum_pixels { (1 - p)^a log p                 if y = 1
                                       (1 - y)^b p^a log(1 - p)         otherwise }

    a = 2, b = 4, N_pos = max(1, number of keypoints); logs are of p clamped to
    [eps, 1 - eps], eps = 1e-6. Zero when p equals the binary labels.

Descriptors (relational distillation)
    Student and teacher descriptor maps at 1/8 resolution, L2-normalised, as
    N = h*w vectors; self-similarity ``S = D D^T`` (cosine, N x N, the diagonal
    included); per row ``P = softmax(S_t / tau)``, ``Q = softmax(S_s / tau)``:

        L_desc = 1/N sum_i KL(P_i || Q_i) = 1/N sum_i sum_j P_ij (log P_ij - log Q_ij)

    averaged over the batch; tau = 0.1. Zero when the similarity matrices are
    equal; the descriptor sizes of student and teacher may differ.

Cross-view descriptors (an addition, not the paper's; train.py ``cross_view``)
    Two views a, b of one photo (two augmented samples, the same crop window):
    the cross-similarity ``S_ab = D_a D_b^T`` (N x N) of teacher and student,
    row-wise softmax at tau as above, in both directions:

        L_cross = 1/2N sum_i [ KL(P_ab,i || Q_ab,i) + KL(P_ba,i || Q_ba,i) ]

    averaged over the pairs. The teacher's rows peak at the cell that shows the
    same scene point in the other view, so the student learns to match across a
    viewpoint change, which within-image relations never ask of it. With a = b
    it equals L_desc of that image.

Balance (Kendall et al., uncertainty weighting)
    ``L = exp(-s_det) L_det + s_det + exp(-s_desc) L_desc + s_desc`` with learned
    log-variances s (initialised at 0) during training; validation uses the plain
    sum ``L_det + L_desc``.

Adaptive threshold
    The EMA of eval.keypoints (H7's definition, the one the post-processing uses):
    per frame the mean of the H*W/64 largest score levels, EMA momentum 0.9 in
    integer levels; updated with every training image's student heatmap. Its
    value in [0, 1] is ``level * 2^-16``, written to the ONNX metadata
    ``adaptive_threshold``.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ...eval.keypoints import ema_update, fixed_point_scores, top_pixel_mean

ALPHA, BETA = 2.0, 4.0
SIGMA, RADIUS = 1.0, 3
TAU = 0.1
EPS = 1e-6


def gaussian_soft_labels(keypoints: torch.Tensor, sigma: float = SIGMA, radius: int = RADIUS) -> torch.Tensor:
    """B x H x W binary keypoint maps -> soft labels (the max of the Gaussians around each keypoint)."""
    k = keypoints.float()
    h, w = k.shape[-2:]
    padded = F.pad(k, (radius, radius, radius, radius))
    out = torch.zeros_like(k)
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            g = float(np.exp(-(dy * dy + dx * dx) / (2.0 * sigma * sigma)))
            shifted = padded[..., radius + dy:radius + dy + h, radius + dx:radius + dx + w]
            out = torch.maximum(out, shifted * g)
    return out


def focal_loss(prob: torch.Tensor, keypoints: torch.Tensor, sigma: float = SIGMA,
               radius: int = RADIUS) -> torch.Tensor:
    """CornerNet focal loss of probabilities (B x H x W or B x 1 x H x W) against binary keypoints."""
    p = prob.reshape(keypoints.shape).clamp(EPS, 1.0 - EPS)
    y = gaussian_soft_labels(keypoints, sigma, radius)
    pos = keypoints > 0.5
    pos_term = (1.0 - p) ** ALPHA * torch.log(p)
    neg_term = (1.0 - y) ** BETA * p ** ALPHA * torch.log1p(-p)
    total = torch.where(pos, pos_term, neg_term).sum()
    return -total / pos.sum().clamp_min(1).to(p.dtype)


def similarity(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """B x D x h x w descriptor maps a, b -> B x N x N dot products S_ij = a_i . b_j."""
    return torch.einsum("bdi,bdj->bij", a.flatten(2), b.flatten(2))


def kl_along(log_p: torch.Tensor, log_q: torch.Tensor, dim: int) -> torch.Tensor:
    """KL(exp(log_p) || exp(log_q)) of the distributions along ``dim`` (that axis summed out)."""
    return (log_p.exp() * (log_p - log_q)).sum(dim)


def relation_log_probs(desc: torch.Tensor, tau: float = TAU) -> torch.Tensor:
    """B x D x h x w normalised descriptors -> B x N x N row-wise log softmax(S / tau)."""
    return torch.log_softmax(similarity(desc, desc) / tau, dim=-1)


def relational_kl(student: torch.Tensor, teacher: torch.Tensor, tau: float = TAU) -> torch.Tensor:
    """Mean over rows and batch of KL(softmax(S_t/tau) || softmax(S_s/tau))."""
    if student.shape[0] != teacher.shape[0] or student.shape[2:] != teacher.shape[2:]:
        raise ValueError(f"descriptor grids differ: student {tuple(student.shape)}, teacher {tuple(teacher.shape)}")
    log_q = relation_log_probs(student, tau)
    log_p = relation_log_probs(teacher, tau)
    return kl_along(log_p, log_q, -1).mean()        # over B x N rows


def cross_relational_kl(student_a: torch.Tensor, student_b: torch.Tensor, teacher_a: torch.Tensor,
                        teacher_b: torch.Tensor, tau: float = TAU) -> torch.Tensor:
    """Mean over rows, both directions and the pairs of KL(softmax(S_t,ab/tau) || softmax(S_s,ab/tau))."""
    shapes = {tuple(t.shape[:1]) + tuple(t.shape[2:]) for t in (student_a, student_b, teacher_a, teacher_b)}
    if len(shapes) != 1:
        raise ValueError(f"descriptor grids differ: {sorted(shapes)}")
    s_sim, t_sim = similarity(student_a, student_b) / tau, similarity(teacher_a, teacher_b) / tau
    return sum(kl_along(torch.log_softmax(t_sim, dim), torch.log_softmax(s_sim, dim), dim).mean()
               for dim in (-1, -2)) / 2             # rows of a over b, then rows of b over a


def cell_kl(student_logits: torch.Tensor, reference_logits: torch.Tensor) -> torch.Tensor:
    """Mean over cells and batch of KL(softmax(reference) || softmax(student)) along the 65 cell channels."""
    log_q = torch.log_softmax(student_logits, dim=1)
    log_p = torch.log_softmax(reference_logits, dim=1)
    return kl_along(log_p, log_q, 1).mean()


class UncertaintyWeights(nn.Module):
    """Kendall et al.: sum_i exp(-s_i) L_i + s_i with learned log-variances s_i."""

    def __init__(self, n: int = 2):
        super().__init__()
        self.log_vars = nn.Parameter(torch.zeros(n))

    def forward(self, *losses: torch.Tensor) -> torch.Tensor:
        stacked = torch.stack(list(losses))
        return (torch.exp(-self.log_vars) * stacked + self.log_vars).sum()


class AdaptiveThreshold:
    """EMA of the top-pixel mean level over frames (eval.keypoints' integer definition)."""

    def __init__(self, level: int | None = None):
        self.level = level

    def update(self, heatmap: np.ndarray) -> int:
        """Feed one H x W probability map; returns the new EMA level."""
        self.level = ema_update(self.level, top_pixel_mean(fixed_point_scores(heatmap).levels))
        return self.level

    def update_batch(self, heatmaps: torch.Tensor) -> int | None:
        for h in heatmaps.detach().reshape(-1, *heatmaps.shape[-2:]).cpu().numpy():
            self.update(h)
        return self.level

    @property
    def threshold(self) -> float | None:
        """The EMA as a probability (level * 2^-16), None before any frame."""
        if self.level is None:
            return None
        return float(fixed_point_scores(np.zeros((1, 1))).scale * self.level)
