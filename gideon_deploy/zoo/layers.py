"""Building blocks of the Gideon search space (torch).

Norm layers (each follows a bias-free convolution):

- ``affine``: y = x * gamma + beta with learnable per-channel gamma, beta. In
  ONNX this is a Mul and an Add by (1, C, 1, 1) constants: the "affine layers"
  that fold_affine folds into the convolution (w' = w * gamma, b' = beta).
- ``batchnorm``: nn.BatchNorm2d; exported in eval mode as BatchNormalization
  (y = (x - mean) / sqrt(var + eps) * gamma + beta), folded by fold_batchnorm.

Activations have a role: ``out`` ends a stem layer, a block or a head's hidden
layer; ``inner`` sits inside a block. ``relu`` is ReLU for both roles; ``pwl``
(the paper's piecewise-linear activations) is Hardtanh(-1, 1) (ONNX Clip) for
``inner`` and Hardsigmoid, max(0, min(1, x/6 + 1/2)) (ONNX HardSigmoid), for
``out``.

Blocks map (cin, H/8, W/8) -> (cout, H/8, W/8), all 'same' padded, stride 1;
conv, residual and bottleneck take a kernel size ``k`` (default 3, the
architecture search also uses 5):

- conv: kxk conv-norm-act.
- residual: kxk conv-norm-act(inner), kxk conv-norm, + skip, act. The skip is
  the identity, or a 1x1 conv-norm when cin != cout.
- bottleneck: 1x1 to cout/2 (inner), kxk (inner), 1x1 back to cout, + skip, act.
- inception: four parallel paths concatenated to cout channels, q = cout/4:
  1x1 -> q; 1x1 -> q then 3x3 -> q; 1x1 -> q/2 then 5x5 -> q;
  3x3 max-pool then 1x1 -> cout - 3q. Each path ends in norm + act(out).
"""
from __future__ import annotations

import torch
from torch import nn


class Affine(nn.Module):
    """Per-channel y = x * gamma + beta (learnable), the paper's alternative to BatchNorm."""

    def __init__(self, channels: int):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(channels))
        self.beta = nn.Parameter(torch.zeros(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.gamma.view(1, -1, 1, 1) + self.beta.view(1, -1, 1, 1)


def make_norm(norm: str, channels: int) -> nn.Module:
    return Affine(channels) if norm == "affine" else nn.BatchNorm2d(channels)


def make_act(act: str, role: str) -> nn.Module:
    if act == "relu":
        return nn.ReLU()
    return nn.Hardtanh(-1.0, 1.0) if role == "inner" else nn.Hardsigmoid()


class ConvNormAct(nn.Sequential):
    """Bias-free conv, norm, then an activation of the given role (or none)."""

    def __init__(self, cin: int, cout: int, k: int, *, norm: str, act: str,
                 role: str | None = "out", stride: int = 1):
        layers = [nn.Conv2d(cin, cout, k, stride=stride, padding=k // 2, bias=False),
                  make_norm(norm, cout)]
        if role is not None:
            layers.append(make_act(act, role))
        super().__init__(*layers)


class ConvBlock(nn.Module):
    def __init__(self, cin: int, cout: int, norm: str, act: str, k: int = 3):
        super().__init__()
        self.conv = ConvNormAct(cin, cout, k, norm=norm, act=act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class _SkipBlock(nn.Module):
    """Base of the residual and bottleneck blocks: act(branch(x) + skip(x))."""

    def __init__(self, cin: int, cout: int, norm: str, act: str, branch: nn.Module):
        super().__init__()
        self.branch = branch
        self.skip = nn.Identity() if cin == cout else ConvNormAct(cin, cout, 1, norm=norm, act=act, role=None)
        self.act = make_act(act, "out")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.branch(x) + self.skip(x))


class ResidualBlock(_SkipBlock):
    def __init__(self, cin: int, cout: int, norm: str, act: str, k: int = 3):
        branch = nn.Sequential(ConvNormAct(cin, cout, k, norm=norm, act=act, role="inner"),
                               ConvNormAct(cout, cout, k, norm=norm, act=act, role=None))
        super().__init__(cin, cout, norm, act, branch)


class BottleneckBlock(_SkipBlock):
    def __init__(self, cin: int, cout: int, norm: str, act: str, k: int = 3):
        mid = cout // 2
        branch = nn.Sequential(ConvNormAct(cin, mid, 1, norm=norm, act=act, role="inner"),
                               ConvNormAct(mid, mid, k, norm=norm, act=act, role="inner"),
                               ConvNormAct(mid, cout, 1, norm=norm, act=act, role=None))
        super().__init__(cin, cout, norm, act, branch)


class InceptionBlock(nn.Module):
    def __init__(self, cin: int, cout: int, norm: str, act: str):
        super().__init__()
        q = cout // 4
        cna = lambda i, o, k, role="out": ConvNormAct(i, o, k, norm=norm, act=act, role=role)  # noqa: E731
        self.path1 = cna(cin, q, 1)
        self.path3 = nn.Sequential(cna(cin, q, 1, "inner"), cna(q, q, 3))
        self.path5 = nn.Sequential(cna(cin, q // 2, 1, "inner"), cna(q // 2, q, 5))
        self.pool = nn.Sequential(nn.MaxPool2d(3, stride=1, padding=1), cna(cin, cout - 3 * q, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.path1(x), self.path3(x), self.path5(x), self.pool(x)], dim=1)


BLOCKS = {
    "conv": ConvBlock,
    "residual": ResidualBlock,
    "bottleneck": BottleneckBlock,
    "inception": InceptionBlock,
}
