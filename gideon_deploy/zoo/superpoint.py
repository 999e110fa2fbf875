"""SuperPoint in the MagicLeap layout (torch), loadable from superpoint_v1.pth.

Shared encoder: 3x3 convs conv1a (1->64), conv1b (64->64), pool, conv2a, conv2b
(64->64), pool, conv3a (64->128), conv3b (128->128), pool, conv4a, conv4b
(128->128); ReLU after each, 2x2 stride-2 max-pools. Detector: convPa 3x3
128->256 + ReLU, convPb 1x1 256->65; descriptor: convDa 3x3 128->256 + ReLU,
convDb 1x1 256->256. Every conv has a bias; there is no BatchNorm. The state
dict keys are MagicLeap's (conv1a.weight, conv1a.bias, ..., convDb.bias).

Outputs as Gideon's (see gideon.py): in eval mode (heatmap 1x1xHxW,
descriptors 1x256xH/8xW/8, L2-normalised at 1/8: the bilinear up-sampling of
the original demo is post-processing, not part of the network);
``forward_train`` returns GideonOutput(logits, descriptors_raw, descriptors).
"""
from __future__ import annotations

import torch
from torch import nn

from .gideon import GideonOutput, KeypointNet, normalize_descriptors
from .init import init_convs
from .options import SuperPointOptions

ENCODER = (("conv1a", 1, 64), ("conv1b", 64, 64), ("conv2a", 64, 64), ("conv2b", 64, 64),
           ("conv3a", 64, 128), ("conv3b", 128, 128), ("conv4a", 128, 128), ("conv4b", 128, 128))
POOL_AFTER = ("conv1b", "conv2b", "conv3b")
HEADS = (("convPa", 128, 256, 3), ("convPb", 256, 65, 1), ("convDa", 128, 256, 3), ("convDb", 256, 256, 1))
DESC_DIM = 256


class SuperPoint(KeypointNet):
    def __init__(self, opts: SuperPointOptions):
        super().__init__()
        self.options = opts
        self.relu = nn.ReLU()
        self.pool = nn.MaxPool2d(kernel_size=2, stride=2)
        for name, cin, cout in ENCODER:
            setattr(self, name, nn.Conv2d(cin, cout, 3, stride=1, padding=1))
        for name, cin, cout, k in HEADS:
            setattr(self, name, nn.Conv2d(cin, cout, k, stride=1, padding=k // 2))

    def forward_train(self, image: torch.Tensor) -> GideonOutput:
        x = image
        for name, _, _ in ENCODER:
            x = self.relu(getattr(self, name)(x))
            if name in POOL_AFTER:
                x = self.pool(x)
        logits = self.convPb(self.relu(self.convPa(x)))
        raw = self.convDb(self.relu(self.convDa(x)))
        return GideonOutput(logits, raw, normalize_descriptors(raw))


def build_superpoint(opts: SuperPointOptions) -> SuperPoint:
    """SuperPoint with MagicLeap weights from opts.weights, or seeded ones; in eval mode."""
    model = SuperPoint(opts)
    if opts.weights is not None:
        from .state_dict import load_state_dict_file

        model.load_state_dict(load_state_dict_file(opts.weights, model.state_dict(), "superpoint"))
    else:
        init_convs(model, opts.seed, linear_outputs=("convPb", "convDb"))
    return model.eval()
