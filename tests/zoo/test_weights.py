"""Loading user state dicts: MagicLeap's superpoint_v1.pth layout and Gideon checkpoints."""
from __future__ import annotations

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from gideon_deploy import zoo
from gideon_deploy.errors import BadInputError
from gideon_deploy.zoo.superpoint import ENCODER, HEADS

pytestmark = pytest.mark.torch
torch.set_num_threads(1)

MAGICLEAP_KEYS = [f"{n}.{p}" for n in [e[0] for e in ENCODER] + [h[0] for h in HEADS] for p in ("weight", "bias")]


def magicleap_state_dict(seed: int = 11) -> dict:
    """A seeded state dict with superpoint_v1.pth's key names and shapes, written independently of the zoo."""
    g = torch.Generator().manual_seed(seed)
    shapes = {name: (cout, cin, 3, 3) for name, cin, cout in ENCODER}
    shapes.update({name: (cout, cin, k, k) for name, cin, cout, k in HEADS})
    sd = {}
    for name, shape in shapes.items():
        sd[f"{name}.weight"] = torch.randn(shape, generator=g) * (2.0 / (shape[1] * shape[2] * shape[3])) ** 0.5
        sd[f"{name}.bias"] = torch.randn(shape[0], generator=g) * 0.05
    return sd


def test_magicleap_key_names():
    assert MAGICLEAP_KEYS[:4] == ["conv1a.weight", "conv1a.bias", "conv1b.weight", "conv1b.bias"]
    assert sorted(zoo.build("superpoint", height=16, width=16).state_dict()) == sorted(MAGICLEAP_KEYS)
    assert len(MAGICLEAP_KEYS) == 24


def test_superpoint_loads_magicleap_state_dict(tmp_path):
    sd = magicleap_state_dict()
    path = tmp_path / "superpoint_v1.pth"
    torch.save(sd, path)
    model = zoo.build("superpoint", weights=str(path), height=64, width=64)
    for key, value in sd.items():
        assert torch.equal(model.state_dict()[key], value), key
    out = tmp_path / "sp.onnx"
    fig = zoo.export("superpoint", out, weights=str(path), height=64, width=64)
    proto = onnx.load(out)
    assert {p.key: p.value for p in proto.metadata_props}["weights"] == "superpoint_v1.pth"
    inits = {i.name: onnx.numpy_helper.to_array(i) for i in proto.graph.initializer}
    assert np.array_equal(inits["conv1a.weight"], sd["conv1a.weight"].numpy())
    x = np.random.default_rng(0).random((1, 1, 64, 64), dtype=np.float32)
    heat, desc = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, {"image": x})
    with torch.no_grad():
        t_heat, t_desc = model(torch.from_numpy(x))
    assert np.abs(heat - t_heat.numpy()).max() < 1e-5 and np.abs(desc - t_desc.numpy()).max() < 1e-5
    assert fig["params"] == 1_300_865


def test_checkpoint_wrappers_and_dataparallel_prefix(tmp_path):
    sd = magicleap_state_dict(3)
    path = tmp_path / "ckpt.pth"
    torch.save({"state_dict": {f"module.{k}": v for k, v in sd.items()}, "epoch": 7}, path)
    model = zoo.build("superpoint", weights=str(path), height=16, width=16)
    assert torch.equal(model.conv4b.weight, sd["conv4b.weight"])


def test_gideon_round_trip(tmp_path):
    trained = zoo.build("gideon", norm="batchnorm", seed=5)
    path = tmp_path / "gideon.pth"
    torch.save(trained.state_dict(), path)
    loaded = zoo.build("gideon", norm="batchnorm", weights=str(path))
    assert all(torch.equal(v, loaded.state_dict()[k]) for k, v in trained.state_dict().items())


@pytest.mark.parametrize("mutate, fragment", [
    (lambda sd: sd.pop("convDb.bias"), "missing: convDb.bias"),
    (lambda sd: sd.update({"conv5a.weight": torch.zeros(1)}), "unexpected: conv5a.weight"),
    (lambda sd: sd.update({"convPb.weight": torch.zeros(64, 256, 1, 1)}),
     "wrong shape: convPb.weight (64, 256, 1, 1) (expected (65, 256, 1, 1))"),
])
def test_mismatched_state_dicts_are_bad_input(tmp_path, mutate, fragment):
    sd = magicleap_state_dict()
    mutate(sd)
    path = tmp_path / "bad.pth"
    torch.save(sd, path)
    with pytest.raises(BadInputError) as info:
        zoo.build("superpoint", weights=str(path))
    assert fragment in info.value.message and str(path) in info.value.message


def test_unreadable_files_are_bad_input(tmp_path):
    not_torch = tmp_path / "model.onnx"
    not_torch.write_bytes(b"\x08\x07garbage")
    with pytest.raises(BadInputError, match="cannot read it"):
        zoo.build("superpoint", weights=str(not_torch))
    with pytest.raises(BadInputError, match="no such file"):
        zoo.build("superpoint", weights=str(tmp_path / "missing.pth"))
    listed = tmp_path / "list.pth"
    torch.save([1, 2, 3], listed)
    with pytest.raises(BadInputError, match="state dict"):
        zoo.build("superpoint", weights=str(listed))
    sd = magicleap_state_dict()
    sd["conv2a.weight"][0, 0, 0, 0] = float("nan")
    torch.save(sd, tmp_path / "nan.pth")
    with pytest.raises(BadInputError, match="not finite.*conv2a.weight"):
        zoo.build("superpoint", weights=str(tmp_path / "nan.pth"))
    with pytest.raises(BadInputError, match="does not fit zoo model 'gideon'"):
        zoo.build("gideon", weights=str(tmp_path / "nan.pth"))
