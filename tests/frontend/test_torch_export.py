"""Real PyTorch exports (legacy exporter, dynamic axes, no exporter constant folding) reduce to their layers."""
from __future__ import annotations

import io

import numpy as np
import onnx
import pytest

from gideon_deploy.errors import BadInputError
from gideon_deploy.frontend import load_proto, run_float
from tests.frontend.onnx_build import ort_run

def _net():
    import torch
    F = torch.nn.functional

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            g = torch.Generator().manual_seed(0)
            self.conv = torch.nn.Conv2d(1, 16, 3, stride=2, padding=1)
            self.bn = torch.nn.BatchNorm2d(16)
            self.head = torch.nn.Conv2d(16, 4 * 4, 1)
            with torch.no_grad():
                for p in self.parameters():
                    p.copy_(torch.randn(p.shape, generator=g) * 0.3)
                self.bn.running_mean.copy_(torch.randn(16, generator=g) * 0.1)
                self.bn.running_var.copy_(torch.rand(16, generator=g) + 0.5)

        def forward(self, x):
            y = F.relu6(self.bn(self.conv(x)))
            up = F.interpolate(y, scale_factor=2.0, mode="bilinear", align_corners=False)
            desc = F.normalize(y, p=2, dim=1)
            b, c, h, w = desc.shape
            flat = desc.reshape(b, c, h * w).transpose(1, 2)
            shuffled = F.pixel_shuffle(self.head(y), 4)
            return up, flat, F.pad(shuffled, (1, 1, 0, 2))

    with torch.random.fork_rng(devices=[]):  # layer constructors draw from the global RNG
        net = Net().eval()
    return net, torch


@pytest.mark.torch
@pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")
@pytest.mark.parametrize("opset", [11, 17])
def test_torch_dynamic_export(opset):
    net, torch = _net()
    buf = io.BytesIO()
    torch.onnx.export(net, (torch.zeros(1, 1, 32, 48),), buf, dynamo=False, opset_version=opset,
                      input_names=["image"], output_names=["up", "flat", "shuffled"],
                      dynamic_axes={"image": {0: "n", 2: "h", 3: "w"}}, do_constant_folding=False)
    model = onnx.load_from_string(buf.getvalue())
    raw_kinds = {n.op_type for n in model.graph.node}
    assert "Shape" in raw_kinds  # the dynamic export really has shape subgraphs
    with pytest.raises(BadInputError, match="--input-shape image="):
        load_proto(model)
    graph = load_proto(model, {"image": (1, 1, 40, 64)})
    kinds = [op.kind for op in graph.ops]
    assert not {"Shape", "Gather", "Concat", "ConstantOfShape", "Cast", "Constant"} & set(kinds), kinds
    assert kinds.count("Conv") == 2 and "BatchNormalization" in kinds and "DepthToSpace" in kinds
    assert graph.tensors["flat"].shape == (1, 20 * 32, 16)
    x = np.random.default_rng(0).standard_normal((1, 1, 40, 64)).astype(np.float32)
    want = ort_run(model, {"image": x})
    with torch.no_grad():
        ref = [t.numpy() for t in net(torch.from_numpy(x))]
    got = run_float(graph, {"image": x})
    for w, r, (name, g) in zip(want, ref, got.items()):
        np.testing.assert_allclose(g, w, atol=1e-5, err_msg=name)
        np.testing.assert_allclose(g, r, atol=1e-4, err_msg=name)
