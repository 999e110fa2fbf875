"""The Gideon reference network (torch), as the paper describes it.

Input: 1x1xHxW grey image in [0, 1] (default 192x256).

- Stem, down-sampling fast: three 3x3 stride-2 conv-norm-act layers,
  1 -> 16 -> 32 -> 64 channels, at H/2, H/4 and H/8. The largest activation
  of the network is the first one (16 x H/2 x W/2, 192 KiB int8 at 192x256).
- Body: the block list (``--blocks``, default inception,residual,inception,
  residual), each a layers.BLOCKS entry at H/8 with ``channels`` (default 96)
  outputs; the first block takes the stem's 64 channels.
- Detector head: 3x3 conv-norm-act to 128, 1x1 conv (with bias) to 65 logits.
- Descriptor head: 3x3 conv-norm-act to 128, 1x1 conv (with bias) to D.

Outputs. ``forward_train`` (and ``forward`` in training mode) returns
GideonOutput(logits 65 x H/8 x W/8 before softmax, descriptors_raw D x H/8 x W/8,
descriptors = descriptors_raw L2-normalised along channels). In eval mode
(``model.eval()``, and so in the exported ONNX) ``forward`` returns
(heatmap 1x1xHxW, descriptors 1xDxH/8xW/8) where
heatmap = DepthToSpace_8(softmax_channels(logits)[:, :64]) (the dustbin dropped).
"""
from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .init import calibrate_norms, init_convs
from .layers import BLOCKS, ConvNormAct
from .options import GideonOptions

STEM_CHANNELS = (16, 32, 64)
HEAD_CHANNELS = 128
CELL = 8
L2_EPS = 1e-12


class GideonOutput(NamedTuple):
    logits: torch.Tensor
    descriptors_raw: torch.Tensor
    descriptors: torch.Tensor


def heatmap_from_logits(logits: torch.Tensor) -> torch.Tensor:
    """Nx65xhxw logits -> Nx1x8hx8w probabilities (softmax, dustbin dropped, pixel shuffle)."""
    prob = torch.softmax(logits, dim=1)[:, :-1]
    return F.pixel_shuffle(prob, CELL)


def normalize_descriptors(raw: torch.Tensor) -> torch.Tensor:
    """L2 normalisation along channels (exports as ReduceL2/Clip/Expand/Div)."""
    return F.normalize(raw, p=2.0, dim=1, eps=L2_EPS)


class KeypointNet(nn.Module):
    """A detector/descriptor network: forward_train gives logits and descriptors; eval mode, the exported pair."""

    def forward_train(self, image: torch.Tensor) -> GideonOutput:
        raise NotImplementedError

    def forward(self, image: torch.Tensor):
        out = self.forward_train(image)
        if self.training:
            return out
        return heatmap_from_logits(out.logits), out.descriptors


class StemBodyHeads(KeypointNet):
    """Gideon's skeleton: the fixed stem, a body (an nn.Sequential at H/8) and the two heads."""

    def build(self, norm: str, act: str, body: nn.Sequential, cin: int, desc_dim: int) -> None:
        """Registers stem, body, det_hidden, det_out, desc_hidden, desc_out (in that order)."""
        cna = lambda i, o, k, **kw: ConvNormAct(i, o, k, norm=norm, act=act, **kw)  # noqa: E731
        c1, c2, c3 = STEM_CHANNELS
        self.stem = nn.Sequential(cna(1, c1, 3, stride=2), cna(c1, c2, 3, stride=2), cna(c2, c3, 3, stride=2))
        self.body = body
        self.det_hidden = cna(cin, HEAD_CHANNELS, 3)
        self.det_out = nn.Conv2d(HEAD_CHANNELS, CELL * CELL + 1, 1)
        self.desc_hidden = cna(cin, HEAD_CHANNELS, 3)
        self.desc_out = nn.Conv2d(HEAD_CHANNELS, desc_dim, 1)

    def forward_train(self, image: torch.Tensor) -> GideonOutput:
        features = self.body(self.stem(image))
        logits = self.det_out(self.det_hidden(features))
        raw = self.desc_out(self.desc_hidden(features))
        return GideonOutput(logits, raw, normalize_descriptors(raw))


class Gideon(StemBodyHeads):
    def __init__(self, opts: GideonOptions):
        super().__init__()
        self.options = opts
        blocks, cin = [], STEM_CHANNELS[-1]
        for kind in opts.blocks:
            blocks.append(BLOCKS[kind](cin, opts.channels, opts.norm, opts.act))
            cin = opts.channels
        self.build(opts.norm, opts.act, nn.Sequential(*blocks), cin, opts.desc_dim)


def build_gideon(opts: GideonOptions) -> Gideon:
    """A seeded Gideon (or the state dict in opts.weights), in eval mode."""
    model = Gideon(opts)
    if opts.weights is not None:
        from .state_dict import load_state_dict_file

        model.load_state_dict(load_state_dict_file(opts.weights, model.state_dict(), "gideon"))
    else:
        init_convs(model, opts.seed, linear_outputs=("det_out", "desc_out"))
        calibrate_norms(model, opts.seed)
    return model.eval()
